//! The `oscilens` application: the egui workbench (`gui`) and the command line (`cli`).
//! A library so that the UI tests drive the same code as the binary.

pub mod cli;
pub mod gui;

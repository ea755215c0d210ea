//! End-to-end runs of the `oscilens` binary, one module per family of commands; the
//! helpers they share are in `common`.

mod calibrate;
mod common;
mod demo_process;
mod dynamics;
mod events;
mod motion;
mod mutations;
mod reconstruct;
mod track;
mod video;

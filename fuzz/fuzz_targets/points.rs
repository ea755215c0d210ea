//! The points.csv reader on arbitrary text: see `text_readers.rs`.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;
#[path = "text_readers.rs"]
mod text_readers;

fuzz_target!(|data: &[u8]| {
    let path = common::input_file("points.csv", data);
    let _ = text_readers::read_text_input("points", &path);
});

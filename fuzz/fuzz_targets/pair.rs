//! The pair.json reader on arbitrary text: see `text_readers.rs`.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;
#[path = "text_readers.rs"]
mod text_readers;

fuzz_target!(|data: &[u8]| {
    let path = common::input_file("pair.json", data);
    let _ = text_readers::read_text_input("pair", &path);
});

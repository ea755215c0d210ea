//! The Phantom CINE reader on arbitrary bytes; every frame is read. Errors are fine;
//! panics and runaway allocations are not.
#![no_main]

use libfuzzer_sys::fuzz_target;
use oscilens_core::video::cine::CineReader;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::input_file("rec.cine", data);
    common::drain_frames(CineReader::open(&path));
});

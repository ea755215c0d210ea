//! The MP4 (H.264) reader on arbitrary bytes; every frame is read. Errors are fine;
//! panics and runaway allocations are not.
#![no_main]

use libfuzzer_sys::fuzz_target;
use oscilens_core::video::mp4::Mp4Reader;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::input_file("rec.mp4", data);
    common::drain_frames(Mp4Reader::open(&path));
});

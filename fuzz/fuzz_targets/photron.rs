//! The Photron reader on arbitrary bytes, split at the first NUL into the .cih text
//! and the .mraw; every frame is read. Errors are fine; panics and runaway
//! allocations are not.
#![no_main]

use libfuzzer_sys::fuzz_target;
use oscilens_core::video::photron::PhotronReader;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let split = data.iter().position(|&b| b == 0).unwrap_or(data.len());
    let cih = common::input_file("rec.cih", &data[..split]);
    std::fs::write(cih.with_extension("mraw"), data.get(split + 1..).unwrap_or(&[]))
        .expect("writable");
    common::drain_frames(PhotronReader::open(&cih));
});

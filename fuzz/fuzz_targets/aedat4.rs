//! The aedat4 reader on arbitrary bytes: errors are fine; panics, hangs and runaway
//! allocations are not.
#![no_main]

use libfuzzer_sys::fuzz_target;
use oscilens_core::events::aedat4::Aedat4Reader;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::input_file("aedat4", data);
    common::drain_events(Aedat4Reader::open(&path));
    // The packet interface decodes the IMU, trigger and frame streams too.
    if let Ok(mut r) = Aedat4Reader::open(&path) {
        for _ in 0..100_000 {
            if !matches!(r.next_packet(), Ok(Some(_))) {
                break;
            }
        }
    }
});

//! The dat reader on arbitrary bytes: errors are fine; panics, hangs and runaway
//! allocations are not.
#![no_main]

use libfuzzer_sys::fuzz_target;
use oscilens_core::events::dat::DatReader;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::input_file("dat", data);
    common::drain_events(DatReader::open(&path));
});

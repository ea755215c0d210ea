//! The evt2 reader on arbitrary bytes: errors are fine; panics, hangs and runaway
//! allocations are not.
#![no_main]

use libfuzzer_sys::fuzz_target;
use oscilens_core::events::evt2::Evt2Reader;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::input_file("evt2", data);
    common::drain_events(Evt2Reader::open(&path));
});

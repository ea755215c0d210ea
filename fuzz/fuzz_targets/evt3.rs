//! The evt3 reader on arbitrary bytes: errors are fine; panics, hangs and runaway
//! allocations are not.
#![no_main]

use libfuzzer_sys::fuzz_target;
use oscilens_core::events::evt3::Evt3Reader;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::input_file("evt3", data);
    common::drain_events(Evt3Reader::open(&path));
});

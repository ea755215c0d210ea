//! The event readers on the shared recordings, against the figures in
//! ../shared/data/README.md.

use std::path::PathBuf;

use oscilens_core::events::evt2::Evt2Reader;
use oscilens_core::events::{Event, EventSource, info};

fn data(name: &str) -> PathBuf {
    std::env::var_os("OSCILENS_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"))
        .join("events")
        .join(name)
}

#[test]
fn the_prophesee_evt2_sample_reads_as_documented() {
    let path = data("prophesee_gen3_640x480.evt2.raw");
    let mut reader = Evt2Reader::open(&path).unwrap();
    let mut first = Vec::new();
    reader.next_chunk(&mut first).unwrap();
    assert_eq!(
        first[0],
        Event {
            t_us: 1_317_888,
            x: 237,
            y: 121,
            on: true
        }
    );
    let s = info(&mut Evt2Reader::open(&path).unwrap()).unwrap();
    assert_eq!(
        (s.events, s.on, s.off),
        (539_481, 367_855, 539_481 - 367_855)
    );
    assert_eq!(
        (s.t_first_us, s.t_last_us),
        (Some(1_317_888), Some(1_367_888))
    );
    assert_eq!(
        (s.x_min, s.x_max, s.y_min, s.y_max),
        (Some(60), Some(599), Some(18), Some(475))
    );
}

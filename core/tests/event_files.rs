//! The event readers on the shared recordings, against the figures in
//! ../shared/data/README.md.

use std::path::PathBuf;

use oscilens_core::events::dat::DatReader;
use oscilens_core::events::evt2::Evt2Reader;
use oscilens_core::events::evt3::{Evt3Reader, TimeLowPolicy};
use oscilens_core::events::{Event, EventSource, info, open};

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

fn read_all(source: &mut dyn EventSource) -> Vec<Event> {
    let mut all = Vec::new();
    while source.next_chunk(&mut all).unwrap() {}
    all
}

#[test]
fn the_prophesee_evt3_sample_reads_as_documented_with_time_never_going_back() {
    let path = data("prophesee_gen4_1280x720.evt3.raw");
    let mut reader = Evt3Reader::open(&path).unwrap();
    let events = read_all(&mut reader);
    assert_eq!(reader.backward_time_lows(), 9);
    assert_eq!(reader.geometry(), Some((1280, 720)));
    assert_eq!(events.len(), 219_596);
    assert_eq!(events.iter().filter(|e| e.on).count(), 115_532);
    assert_eq!(
        events[0],
        Event {
            t_us: 11_718_656,
            x: 874,
            y: 200,
            on: false
        }
    );
    assert!(events.windows(2).all(|w| w[0].t_us <= w[1].t_us));
    assert_eq!(events.last().unwrap().t_us, 11_727_457);
    // In this file each of the nine is a TIME_LOW directly followed by a smaller one,
    // with no event between: the later word holds, and both policies agree.
    let as_written = read_all(&mut Evt3Reader::open_with(&path, TimeLowPolicy::AsWritten).unwrap());
    assert!(as_written == events);
    // `open` picks the EVT 3.0 decoder from the header of a .raw file.
    let s = info(open(&path).unwrap().as_mut()).unwrap();
    assert_eq!(
        (s.events, s.on, s.width, s.height),
        (219_596, 115_532, Some(1280), Some(720))
    );
}

#[test]
fn the_ncars_dat_sample_reads_as_documented() {
    let path = data("ncars_sample.dat");
    let mut reader = DatReader::open(&path).unwrap();
    let events = read_all(&mut reader);
    assert_eq!(
        events[0],
        Event {
            t_us: 0,
            x: 25,
            y: 8,
            on: false
        }
    );
    let s = info(open(&path).unwrap().as_mut()).unwrap();
    assert_eq!((s.events, s.on), (2_009, 1_350));
    assert_eq!((s.t_first_us, s.t_last_us), (Some(0), Some(99_952)));
    assert_eq!(
        (s.x_min, s.x_max, s.y_min, s.y_max),
        (Some(0), Some(77), Some(0), Some(41))
    );
}

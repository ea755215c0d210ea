//! The event readers on the shared recordings, against the figures in
//! ../shared/data/README.md.

use std::path::PathBuf;

use oscilens_core::events::aedat4::{Aedat4Reader, Packet, read_data_table};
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

#[test]
fn the_dvxplorer_aedat4_sample_reads_as_documented_with_every_stream() {
    let path = data("dvxplorer_320x240.aedat4");
    let mut reader = Aedat4Reader::open(&path).unwrap();
    assert_eq!(reader.geometry(), Some((320, 240)));
    let kinds: Vec<&str> = reader
        .streams()
        .iter()
        .map(|s| s.type_identifier.as_str())
        .collect();
    assert_eq!(kinds, ["EVTS", "IMUS", "TRIG"]);
    let events = read_all(&mut reader);
    assert_eq!(events.len(), 111_954);
    assert_eq!(events.iter().filter(|e| e.on).count(), 55_023);
    assert_eq!(
        events[0],
        Event {
            t_us: 1_605_537_493_718_345,
            x: 154,
            y: 204,
            on: false
        }
    );
    assert!(events.windows(2).all(|w| w[0].t_us <= w[1].t_us));
    // The summary (made from the packets' bytes, without events) counts the same.
    let s = info(open(&path).unwrap().as_mut()).unwrap();
    assert_eq!((s.events, s.on, s.off), (111_954, 55_023, 111_954 - 55_023));
    assert_eq!(
        (s.t_first_us, s.t_last_us),
        (Some(1_605_537_493_718_345), Some(1_605_537_494_308_262))
    );
    assert_eq!(
        (s.x_min, s.x_max, s.y_min, s.y_max),
        (Some(0), Some(319), Some(0), Some(239))
    );
    let imu = s.streams.iter().find(|s| s.kind == "IMUS").unwrap();
    assert_eq!(imu.elements, 475);
    // The file's own data table indexes the same packets the reader walked.
    let table = read_data_table(&path)
        .unwrap()
        .expect("the sample has a data table");
    for stream in &s.streams {
        let rows: Vec<_> = table
            .iter()
            .filter(|r| r[1] == i64::from(stream.id))
            .collect();
        assert_eq!(rows.len() as u64, stream.packets, "stream {}", stream.id);
        assert_eq!(
            rows.iter().map(|r| r[3] as u64).sum::<u64>(),
            stream.elements
        );
    }
    // Inertial samples decode with plausible values: gravity is about 1 g.
    let mut reader = Aedat4Reader::open(&path).unwrap();
    let mut samples = Vec::new();
    while let Some((_, packet)) = reader.next_packet().unwrap() {
        if let Packet::Imu(v) = packet {
            samples.extend(v);
        }
    }
    assert_eq!(samples.len(), 475);
    let g = samples[0]
        .accelerometer_g
        .iter()
        .map(|a| a * a)
        .sum::<f32>()
        .sqrt();
    assert!((g - 1.0).abs() < 0.2, "|a| = {g} g");
}

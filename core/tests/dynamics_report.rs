//! The dynamics report written and read back: the CSV files against the result, the
//! UFF file parsed by a reader of this test's own (datasets 15 and 58 record by
//! record), the summary's settings and SHA-256, the figures' PNGs; and the inputs the
//! analysis refuses.

use std::path::{Path, PathBuf};

use oscilens_core::dynamics::analysis::{
    AnalysisError, BandPass, DynamicsSettings, Histories, ReferenceSensor, analyse,
};
use oscilens_core::dynamics::figures::FIGURE_SIZE;
use oscilens_core::dynamics::files::{sha256_file, write_report};
use oscilens_core::synth::{SynthOptions, synthesize};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("oscilens-report-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// One dataset 58 as this test reads it.
struct Function {
    func_type: u32,
    node: usize,
    direction: usize,
    start: f64,
    step: f64,
    values: Vec<f64>,
}

/// Parses the UFF text: the nodes of dataset 15 (label, x, y, z) and every dataset 58.
fn parse_uff(text: &str) -> (Vec<(usize, [f64; 3])>, Vec<Function>) {
    let lines: Vec<&str> = text.lines().collect();
    let (mut nodes, mut functions) = (Vec::new(), Vec::new());
    let mut i = 0;
    let field = |line: &str, from: usize, to: usize| line[from..to].trim().to_string();
    while i < lines.len() {
        assert_eq!(
            lines[i],
            "    -1",
            "line {}: a dataset starts with -1",
            i + 1
        );
        let kind: u32 = lines[i + 1].trim().parse().unwrap();
        i += 2;
        match kind {
            15 => {
                while lines[i] != "    -1" {
                    let l = lines[i];
                    let label = field(l, 0, 10).parse().unwrap();
                    let xyz = [40, 53, 66].map(|c| field(l, c, c + 13).parse().unwrap());
                    nodes.push((label, xyz));
                    i += 1;
                }
            }
            58 => {
                let r6 = lines[i + 5];
                let r7 = lines[i + 6];
                let count: usize = field(r7, 10, 20).parse().unwrap();
                let mut values = Vec::new();
                let mut k = i + 11;
                while values.len() < count {
                    let l = lines[k];
                    values.extend(
                        (0..l.len() / 20)
                            .map(|c| field(l, 20 * c, 20 * c + 20).parse::<f64>().unwrap()),
                    );
                    k += 1;
                }
                functions.push(Function {
                    func_type: field(r6, 0, 5).parse().unwrap(),
                    node: field(r6, 41, 51).parse().unwrap(),
                    direction: field(r6, 51, 55).parse().unwrap(),
                    start: field(r7, 30, 43).parse().unwrap(),
                    step: field(r7, 43, 56).parse().unwrap(),
                    values,
                });
                i = k;
            }
            other => panic!("unexpected dataset {other}"),
        }
        assert_eq!(
            lines[i],
            "    -1",
            "line {}: the dataset ends with -1",
            i + 1
        );
        i += 1;
    }
    (nodes, functions)
}

fn csv_rows(path: &Path) -> (String, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_string();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    (header, rows)
}

#[test]
fn the_report_reads_back_as_written() {
    let rec = synthesize(&SynthOptions {
        frames: 400,
        ..SynthOptions::default()
    })
    .unwrap();
    let dir = temp_dir("readback");
    let truth_path = dir.join("truth.csv");
    rec.truth.write(&truth_path).unwrap();
    let settings = DynamicsSettings::default();
    let result = analyse(
        &Histories::trajectories(rec.truth.clone()),
        &settings,
        rec.rig.grid.beam,
    )
    .unwrap();
    let figures = write_report(&result, &[("histories", &truth_path)], &dir).unwrap();

    // shapes.csv holds every harmonic as the result has it.
    let (header, rows) = csv_rows(&dir.join("shapes.csv"));
    assert!(header.starts_with("marker,x_mm,y_mm,axis,freq_hz,amp_mm,phase_deg,amp_std_mm"));
    assert_eq!(rows.len(), 90);
    for row in &rows {
        let (j, axis) = (
            row[0].parse::<usize>().unwrap(),
            "xyz".find(&row[3]).unwrap(),
        );
        let h = result.harmonic(j, axis).unwrap();
        let amp: f64 = row[5].parse().unwrap();
        assert!((amp / h.harmonic.amplitude - 1.0).abs() < 1e-6, "{row:?}");
        let phase: f64 = row[6].parse().unwrap();
        assert!((phase - h.harmonic.phase_rad.to_degrees()).abs() < 1e-3);
    }
    let (header, rows) = csv_rows(&dir.join("modes.csv"));
    assert_eq!(header, "axis,freq_hz,mode,scale_mm,mac,residual_mm");
    let z = rows.iter().find(|r| r[0] == "z").unwrap();
    assert_eq!(z[2], "1");
    assert!(z[4].parse::<f64>().unwrap() > 0.999999);
    assert_eq!(
        csv_rows(&dir.join("spectra.csv")).0,
        "marker,axis,freq_hz,amp_mm"
    );
    assert_eq!(
        csv_rows(&dir.join("psd.csv")).0,
        "marker,axis,freq_hz,psd_mm2_per_hz"
    );

    // The UFF file: a node per marker at its mean position, a history and a spectrum
    // per marker and axis with the result's values.
    let (nodes, functions) = parse_uff(&std::fs::read_to_string(dir.join("report.uff")).unwrap());
    assert_eq!(nodes.len(), 30);
    for (label, xyz) in &nodes {
        let rest = result.rest[label - 1].unwrap();
        for a in 0..3 {
            assert!(
                (xyz[a] - rest[a]).abs() <= 1e-5 * rest[a].abs().max(1.0),
                "node {label}"
            );
        }
    }
    assert_eq!(functions.len(), 180);
    for f in functions.iter().filter(|f| f.func_type == 12) {
        let (_, _, s) = result
            .spectra
            .iter()
            .find(|(j, a, _)| *j + 1 == f.node && *a + 1 == f.direction)
            .unwrap();
        assert_eq!(f.values.len(), s.values.len());
        assert!((f.step - s.freq_hz[1]).abs() < 1e-9 * s.freq_hz[1].max(1.0) + 1e-5);
        let peak = s.values.iter().cloned().fold(0.0, f64::max);
        for (a, b) in f.values.iter().zip(&s.values) {
            assert!((a - b).abs() <= 1e-11 * peak.max(1e-300) + 1e-12 * b.abs() * 10.0);
        }
    }
    let history = functions
        .iter()
        .find(|f| f.func_type == 1 && f.node == 29 && f.direction == 3)
        .unwrap();
    assert_eq!(history.values.len(), 400);
    assert!((history.start - rec.truth.t_s[0]).abs() < 1e-9 && (history.step - 1e-3).abs() < 1e-9);
    let tip: Vec<f64> = (0..400).map(|f| rec.truth.get(f, 28).unwrap().z).collect();
    let mean = tip.iter().sum::<f64>() / 400.0;
    for (a, b) in history.values.iter().zip(&tip) {
        assert!((a - (b - mean)).abs() < 1e-9, "{a} vs {}", b - mean);
    }

    // The summary: the frequency, the settings, the input's SHA-256, the version.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let d = &summary["dynamics"];
    assert!((d["freq_hz"].as_f64().unwrap() / rec.frequency_hz - 1.0).abs() < 1e-3);
    assert_eq!(d["settings"]["window"], "flattop");
    assert_eq!(
        d["inputs"]["histories"]["sha256"],
        sha256_file(&truth_path).unwrap()
    );
    assert!(d["software"].as_str().unwrap().starts_with("oscilens "));
    assert_eq!(d["modes"][2]["mode"], 1);

    // The figures: PNGs of the stated size, the same pixels as the result drew.
    assert_eq!(figures.len(), 3);
    for f in &figures {
        let decoder = png::Decoder::new(std::io::BufReader::new(
            std::fs::File::open(dir.join(f.name)).unwrap(),
        ));
        let mut reader = decoder.read_info().unwrap();
        let mut pixels = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut pixels).unwrap();
        assert_eq!((info.width, info.height), FIGURE_SIZE, "{}", f.name);
        assert_eq!(&pixels[..info.buffer_size()], &f.rgb[..], "{}", f.name);
        // Not a blank page: the plot's lines and text darken a share of the pixels.
        let dark = f
            .rgb
            .chunks(3)
            .filter(|p| p.iter().all(|&c| c < 128))
            .count();
        assert!(dark > 2_000, "{}: {dark} dark pixels", f.name);
    }
}

#[test]
fn inputs_that_cannot_give_a_result_are_refused_with_the_reason() {
    let rec = synthesize(&SynthOptions {
        frames: 200,
        ..SynthOptions::default()
    })
    .unwrap();
    let mut uneven = rec.truth.clone();
    uneven.t_s[50] += 0.4e-3;
    let e = analyse(
        &Histories::trajectories(uneven),
        &DynamicsSettings::default(),
        None,
    )
    .unwrap_err();
    assert!(
        matches!(e, AnalysisError::UnevenTimes { frame: 50, .. }),
        "{e}"
    );

    let histories = Histories::trajectories(rec.truth.clone());
    let above_nyquist = DynamicsSettings {
        freq_hz: Some(700.0),
        ..DynamicsSettings::default()
    };
    let e = analyse(&histories, &above_nyquist, None).unwrap_err();
    assert!(e.to_string().contains("Nyquist"), "{e}");

    let dir = temp_dir("refused");
    let reference = dir.join("vibrometer.csv");
    let rows: String = (0..100)
        .map(|k| format!("{},{}\n", k as f64 * 1e-3, k % 7))
        .collect();
    std::fs::write(&reference, format!("t_s,tip_px\n{rows}")).unwrap();
    let wrong_unit = DynamicsSettings {
        reference: Some(ReferenceSensor {
            file: reference.clone(),
            marker: 28,
            axis: "z".into(),
            max_offset_s: None,
        }),
        ..DynamicsSettings::default()
    };
    let e = analyse(&histories, &wrong_unit, None).unwrap_err();
    assert!(e.to_string().contains("in px, the histories in mm"), "{e}");

    let no_band = DynamicsSettings {
        bandpass: Some(BandPass {
            lo_hz: 0.0,
            hi_hz: 600.0,
            order: 4,
        }),
        ..DynamicsSettings::default()
    };
    let e = analyse(&histories, &no_band, None).unwrap_err();
    assert!(e.to_string().contains("lets everything through"), "{e}");
}

#[test]
fn a_band_pass_keeps_the_mode_and_takes_off_a_drift() {
    let rec = synthesize(&SynthOptions {
        frames: 3000,
        ..SynthOptions::default()
    })
    .unwrap();
    // A slow drift of 0.5 mm/s on every marker's Z.
    let mut drifting = rec.truth.clone();
    for f in 0..drifting.frames() {
        for j in 0..drifting.markers {
            let mut p = drifting.get(f, j).unwrap();
            p.z += 0.5 * drifting.t_s[f];
            drifting.set(f, j, p);
        }
    }
    // At the true frequency both, so that the phases compare.
    let at_truth = DynamicsSettings {
        freq_hz: Some(rec.frequency_hz),
        ..DynamicsSettings::default()
    };
    let settings = DynamicsSettings {
        bandpass: Some(BandPass {
            lo_hz: 20.0,
            hi_hz: 60.0,
            order: 4,
        }),
        ..at_truth.clone()
    };
    let result = analyse(
        &Histories::trajectories(drifting),
        &settings,
        rec.rig.grid.beam,
    )
    .unwrap();
    let truth = analyse(
        &Histories::trajectories(rec.truth.clone()),
        &at_truth,
        rec.rig.grid.beam,
    )
    .unwrap();
    let (a, b) = (
        result.harmonic(28, 2).unwrap(),
        truth.harmonic(28, 2).unwrap(),
    );
    println!(
        "band-passed tip: {:.5} mm against {:.5} mm unfiltered without the drift",
        a.harmonic.amplitude, b.harmonic.amplitude
    );
    // Zero-phase, 4th order, 37.9 Hz well inside 20–60 Hz: the gain there is 1 to 0.1 %.
    assert!((a.harmonic.amplitude / b.harmonic.amplitude - 1.0).abs() < 1e-3);
    assert!((a.harmonic.phase_rad - b.harmonic.phase_rad).abs() < 1e-3);
    // The markers stay where they are (the band-pass takes the mean off the motion,
    // not off their positions), so the mode fit still places them along the beam.
    // (Z carries the drift's mean, 0.5 mm/s × 1.5 s.)
    let (rest, true_rest) = (result.rest[28].unwrap(), truth.rest[28].unwrap());
    assert!((rest.x - true_rest.x).abs() < 1e-9 && (rest.y - true_rest.y).abs() < 1e-9);
    assert!(
        (rest.z - true_rest.z - 0.75).abs() < 1e-3,
        "{rest:?} vs {true_rest:?}"
    );
    let z = result.modes.iter().find(|m| m.axis == 2).unwrap().fit;
    assert!(z.mode == 1 && z.mac > 0.9999, "{z:?}");
    // The drift is gone from the filtered histories' ends.
    let last = result.filtered.frames() - 1;
    let z_end = result.filtered.get(last, 0).unwrap().z;
    assert!(z_end.abs() < 0.01, "{z_end}");
}

/// Real tracks lose frames: one missing frame in every series still finds the
/// frequency, and a reference compared with a marker that has gaps is aligned right.
#[test]
fn gaps_in_every_series_neither_hide_the_frequency_nor_shift_the_alignment() {
    let rec = synthesize(&SynthOptions {
        frames: 1000,
        ..SynthOptions::default()
    })
    .unwrap();
    let mut gappy = rec.truth.clone();
    for j in 0..gappy.markers {
        for f in [100 + 7 * j, 500 + 3 * j] {
            gappy.positions[f * gappy.markers + j] = None;
        }
    }
    let dir = temp_dir("gaps");
    let reference = dir.join("vibrometer.csv");
    let offset_s = 0.0021;
    let rows: String = (0..2400)
        .map(|k| {
            let tau = -0.1 + k as f64 / 2000.0;
            format!(
                "{tau:.7},{:.7}\n",
                1e3 * rec.motion.position(28, tau - offset_s).z
            )
        })
        .collect();
    std::fs::write(&reference, format!("t_s,tip_um\n{rows}")).unwrap();
    let settings = DynamicsSettings {
        reference: Some(ReferenceSensor {
            file: reference,
            marker: 28,
            axis: "z".into(),
            max_offset_s: None,
        }),
        ..DynamicsSettings::default()
    };
    let result = analyse(
        &Histories::trajectories(gappy),
        &settings,
        rec.rig.grid.beam,
    )
    .unwrap();
    assert!(
        (result.freq_hz / rec.frequency_hz - 1.0).abs() < 1e-4,
        "{} Hz",
        result.freq_hz
    );
    let c = result.reference.unwrap().comparison;
    println!(
        "offset {:.4} ms (truth 2.1), RMSE {:.2e} mm",
        1e3 * c.offset_s,
        c.rmse
    );
    assert!((c.offset_s - offset_s).abs() < 1e-5, "{} s", c.offset_s);
}

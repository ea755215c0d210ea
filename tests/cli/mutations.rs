//! The mutation sweep: `trajectories.csv`, `tracks2d.csv` and `rig.json` of a synthetic
//! rig broken the ways a lab's files are (NaN, inf, 1e308, rows shuffled or repeated
//! with other values, negative and huge frames and ids, truncated lines, extra fields,
//! other separators, a byte-order mark, Windows line ends), each through the commands
//! that read it (`dynamics`, `rigid`, `triangulate`, `reconstruct`). Every run ends
//! within its time limit without a panic, and either writes the valid input's result
//! (byte for byte) or fails naming the file.
//!
//! `cargo test -p oscilens --test cli mutations -- --nocapture` prints the table.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::{strs, succeeds, synthesised, temp_dir};

/// What a mutated input must give.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Expect {
    /// The valid input's result, byte for byte.
    Same,
    /// A failure whose message names the file.
    Refused,
}

/// A command reading the mutated file, and the file it writes that is compared.
#[derive(Clone, Copy)]
struct Reader {
    name: &'static str,
    /// The arguments, given the mutated file and the output folder.
    args: fn(&Base, &Path, &Path) -> Vec<String>,
    /// The result compared, in the output folder.
    result: &'static str,
}

/// The valid inputs.
struct Base {
    dir: PathBuf,
}

impl Base {
    fn file(&self, name: &str) -> String {
        self.dir.join(name).display().to_string()
    }
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

const DYNAMICS: Reader = Reader {
    name: "dynamics",
    args: |b, input, out| {
        vec![
            "dynamics".into(),
            "--trajectories".into(),
            s(input),
            "--rig".into(),
            b.file("truth_rig.json"),
            "--freq-hz".into(),
            "37.9".into(),
            "--out".into(),
            s(out),
        ]
    },
    result: "shapes.csv",
};

const RIGID: Reader = Reader {
    name: "rigid",
    args: |_, input, out| {
        vec![
            "rigid".into(),
            "--trajectories".into(),
            s(input),
            "--markers".into(),
            "0-2".into(),
            "--out".into(),
            s(&out.join("sixdof.csv")),
        ]
    },
    result: "sixdof.csv",
};

/// `COMMAND --rig RIG --tracks TRACKS --out OUT`.
fn rig_and_tracks(command: &str, rig: String, tracks: String, out: &Path) -> Vec<String> {
    [
        command,
        "--rig",
        &rig,
        "--tracks",
        &tracks,
        "--out",
        &s(out),
    ]
    .map(String::from)
    .to_vec()
}

const TRIANGULATE_TRACKS: Reader = Reader {
    name: "triangulate",
    args: |b, input, out| rig_and_tracks("triangulate", b.file("truth_rig.json"), s(input), out),
    result: "trajectories.csv",
};

const RECONSTRUCT_TRACKS: Reader = Reader {
    name: "reconstruct",
    args: |b, input, out| rig_and_tracks("reconstruct", b.file("rig.json"), s(input), out),
    result: "trajectories.csv",
};

const TRIANGULATE_RIG: Reader = Reader {
    name: "triangulate",
    args: |b, input, out| rig_and_tracks("triangulate", s(input), b.file("tracks2d.csv"), out),
    result: "trajectories.csv",
};

const RECONSTRUCT_RIG: Reader = Reader {
    name: "reconstruct",
    args: |b, input, out| rig_and_tracks("reconstruct", s(input), b.file("tracks2d.csv"), out),
    result: "trajectories.csv",
};

/// Seeded draws (SplitMix64): which rows a mutation touches.
struct Draws(u64);

impl Draws {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// A CSV file as its header and rows of fields.
struct Table {
    header: String,
    rows: Vec<Vec<String>>,
}

impl Table {
    fn parse(text: &str) -> Self {
        let mut lines = text.lines();
        let header = lines.next().unwrap().to_string();
        let rows = lines
            .filter(|l| !l.is_empty())
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect();
        Self { header, rows }
    }

    fn text_with(&self, separator: &str, line_end: &str) -> String {
        let mut out = self.header.replace(',', separator) + line_end;
        for r in &self.rows {
            out += &r.join(separator);
            out += line_end;
        }
        out
    }

    fn text(&self) -> String {
        self.text_with(",", "\n")
    }

    fn column(&self, name: &str) -> usize {
        self.header.split(',').position(|c| c == name).unwrap()
    }

    /// Sets `column` of every twentieth row (seeded) to `value`.
    fn set_some(mut self, column: &str, value: &str, draws: &mut Draws) -> String {
        let c = self.column(column);
        let n = self.rows.len();
        for _ in 0..n.div_ceil(20) {
            let r = draws.below(n);
            self.rows[r][c] = value.into();
        }
        self.text()
    }

    /// Sets `column` of one row (seeded) to `value`.
    fn set_one(mut self, column: &str, value: &str, draws: &mut Draws) -> String {
        let c = self.column(column);
        let r = draws.below(self.rows.len());
        self.rows[r][c] = value.into();
        self.text()
    }

    /// The rows in a seeded order.
    fn shuffled(mut self, draws: &mut Draws) -> String {
        for i in (1..self.rows.len()).rev() {
            let j = draws.below(i + 1);
            self.rows.swap(i, j);
        }
        self.text()
    }

    /// A third of the rows given again, `shift` added to `column`, at seeded places.
    fn repeated(mut self, column: &str, shift: f64, draws: &mut Draws) -> String {
        let c = self.column(column);
        let n = self.rows.len();
        for _ in 0..n / 3 {
            let mut row = self.rows[draws.below(n)].clone();
            let v: f64 = row[c].parse().unwrap();
            row[c] = format!("{}", v + shift);
            let at = draws.below(self.rows.len() + 1);
            self.rows.insert(at, row);
        }
        self.text()
    }

    /// One row (seeded) with its last field cut off.
    fn truncated(mut self, draws: &mut Draws) -> String {
        let r = draws.below(self.rows.len());
        self.rows[r].pop();
        self.text()
    }

    /// One row (seeded) with a field more.
    fn extra_field(mut self, draws: &mut Draws) -> String {
        let r = draws.below(self.rows.len());
        self.rows[r].push("0.5".into());
        self.text()
    }

    /// The file cut in the middle of a row's fields.
    fn cut_mid_row(&self) -> String {
        let text = self.text();
        let middle = text.len() / 2;
        let at = text[middle..].find(',').map_or(middle, |k| middle + k);
        text[..at].to_string()
    }
}

/// The mutations of a CSV file: (name, the mutated text, what it must give).
/// `id` is the column of marker numbers; `value` a coordinate column and `shift`
/// what a repeated row adds to it.
fn csv_mutations(text: &str, value: &str, shift: f64) -> Vec<(String, String, Expect)> {
    use Expect::*;
    let t = || Table::parse(text);
    let mut d = Draws(30);
    let mut out = vec![
        (
            "NaN".to_string(),
            t().set_some(value, "NaN", &mut d),
            Refused,
        ),
        ("inf".into(), t().set_some(value, "inf", &mut d), Refused),
        ("-inf".into(), t().set_some(value, "-inf", &mut d), Refused),
        (
            "1e308".into(),
            t().set_some(value, "1e308", &mut d),
            Refused,
        ),
        ("shuffled rows".into(), t().shuffled(&mut d), Same),
        (
            "a third of the rows repeated with other values".into(),
            t().repeated(value, shift, &mut d),
            Refused,
        ),
        (
            "frame -3".into(),
            t().set_one("frame", "-3", &mut d),
            Refused,
        ),
        (
            "frame 10¹²".into(),
            t().set_one("frame", "1000000000000", &mut d),
            Refused,
        ),
        (
            "marker -1".into(),
            t().set_one("marker", "-1", &mut d),
            Refused,
        ),
        (
            "marker 10⁹".into(),
            t().set_one("marker", "1000000000", &mut d),
            Refused,
        ),
        (
            "time NaN".into(),
            t().set_one("t_s", "NaN", &mut d),
            Refused,
        ),
        (
            "time -1 s".into(),
            t().set_some("t_s", "-1", &mut d),
            Refused,
        ),
        ("a line truncated".into(), t().truncated(&mut d), Refused),
        ("an extra field".into(), t().extra_field(&mut d), Refused),
        ("cut in a row".into(), t().cut_mid_row(), Refused),
        ("header only".into(), t().header + "\n", Refused),
        ("';' separators".into(), t().text_with(";", "\n"), Refused),
        ("tab separators".into(), t().text_with("\t", "\n"), Refused),
        (
            "byte-order mark".into(),
            format!("\u{feff}{}", t().text()),
            Same,
        ),
        ("CRLF line ends".into(), t().text_with(",", "\r\n"), Same),
    ];
    if text.starts_with("frame,t_s,camera") {
        out.push((
            "camera cam9".into(),
            t().set_one("camera", "cam9", &mut d),
            Refused,
        ));
    }
    out
}

/// The mutations of `rig.json` (serde_json's pretty layout): (name, text, expect).
fn rig_mutations(text: &str, posed: bool) -> Vec<(String, String, Expect)> {
    use Expect::*;
    let first = |from: &str, to: &str| {
        assert!(text.contains(from), "{from} in the rig");
        text.replacen(from, to, 1)
    };
    let fx = "\"fx\": 1180.0";
    let width = "\"width\": 640";
    let mut out = vec![
        ("fx NaN".to_string(), first(fx, "\"fx\": NaN"), Refused),
        ("fx 1e999".into(), first(fx, "\"fx\": 1e999"), Refused),
        ("fx 1e308".into(), first(fx, "\"fx\": 1e308"), Refused),
        ("fx -1180".into(), first(fx, "\"fx\": -1180.0"), Refused),
        (
            "fx given twice".into(),
            first(fx, "\"fx\": 1180.0, \"fx\": 1500.0"),
            Refused,
        ),
        ("width 0".into(), first(width, "\"width\": 0"), Refused),
        (
            "width -640".into(),
            first(width, "\"width\": -640"),
            Refused,
        ),
        (
            "width 4·10⁹".into(),
            first(width, "\"width\": 4000000000"),
            Refused,
        ),
        (
            "k1 10⁶".into(),
            first(
                "\"dist\": [\n        -0.21",
                "\"dist\": [\n        1000000.0",
            ),
            Refused,
        ),
        (
            "fps 1e308".into(),
            first("\"fps\": 1000.0", "\"fps\": 1e308"),
            Refused,
        ),
        (
            "fps -1000".into(),
            first("\"fps\": 1000.0", "\"fps\": -1000.0"),
            Refused,
        ),
        (
            "rows -3".into(),
            first("\"rows\": 3", "\"rows\": -3"),
            Refused,
        ),
        (
            "rows 10¹²".into(),
            first("\"rows\": 3", "\"rows\": 1000000000000"),
            Refused,
        ),
        (
            "a marker at 1e308 mm".into(),
            first(
                "[\n        0.0,\n        10.0,",
                "[\n        1e308,\n        10.0,",
            ),
            Refused,
        ),
        (
            "cam2 named cam1".into(),
            first("\"name\": \"cam2\"", "\"name\": \"cam1\""),
            Refused,
        ),
        (
            "an unknown field".into(),
            first(fx, "\"focal_mm\": 8.0, \"fx\": 1180.0"),
            Refused,
        ),
        (
            "the keys in another order".into(),
            first(
                "\"width\": 640,\n      \"height\": 480,",
                "\"height\": 480,\n      \"width\": 640,",
            ),
            Same,
        ),
        (
            "cut in half".into(),
            text[..text.len() / 2].to_string(),
            Refused,
        ),
        ("empty".into(), String::new(), Refused),
        ("byte-order mark".into(), format!("\u{feff}{text}"), Same),
        ("CRLF line ends".into(), text.replace('\n', "\r\n"), Same),
    ];
    if posed {
        let r = "\"R\": [\n          [\n            ";
        let at = text.find(r).expect("a pose") + r.len();
        let end = at + text[at..].find(',').unwrap();
        let mut not_rotation = text.to_string();
        not_rotation.replace_range(at..end, "2.0");
        out.push(("R not a rotation".into(), not_rotation, Refused));
        let t = "\"t\": [\n          ";
        let at = text.find(t).expect("a translation") + t.len();
        let end = at + text[at..].find(',').unwrap();
        let mut far = text.to_string();
        far.replace_range(at..end, "1e308");
        out.push(("a camera 1e308 mm away".into(), far, Refused));
    }
    out
}

/// How one run ended.
#[derive(Debug)]
enum Outcome {
    /// Exit 0 and its result file's bytes.
    Wrote(Vec<u8>),
    /// A failure and its message.
    Failed(i32, String),
    /// Killed at the time limit.
    Hung,
}

const LIMIT: Duration = Duration::from_secs(60);

fn run(args: &[String], out: &Path, result: &str) -> Outcome {
    let _ = std::fs::remove_dir_all(out);
    std::fs::create_dir_all(out).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_oscilens"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("oscilens runs");
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
            return match status.code() {
                Some(0) => Outcome::Wrote(std::fs::read(out.join(result)).unwrap_or_default()),
                code => Outcome::Failed(code.unwrap_or(-1), err),
            };
        }
        if start.elapsed() > LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            return Outcome::Hung;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Runs every mutation of `file` (one of the base folder's) through `readers`;
/// returns the failures, and prints a row per run.
fn sweep(
    base: &Base,
    file: &str,
    mutations: Vec<(String, String, Expect)>,
    readers: &[Reader],
) -> Vec<String> {
    let work = temp_dir(&format!("mutations-{}", file.replace('.', "-")));
    let mut failures = Vec::new();
    for reader in readers {
        let valid = base.dir.join(file);
        let expected = match run(
            &(reader.args)(base, &valid, &work.join("valid")),
            &work.join("valid"),
            reader.result,
        ) {
            Outcome::Wrote(bytes) if !bytes.is_empty() => bytes,
            other => panic!("{} of the valid {file}: {other:?}", reader.name),
        };
        for (k, (name, text, expect)) in mutations.iter().enumerate() {
            let input = work.join(format!("m{k:02}-{file}"));
            std::fs::write(&input, text).unwrap();
            let out = work.join(format!("out{k:02}"));
            let outcome = run(&(reader.args)(base, &input, &out), &out, reader.result);
            let input_name = input.file_name().unwrap().to_str().unwrap();
            let (held, said) = match (&outcome, expect) {
                (Outcome::Wrote(bytes), Expect::Same) => {
                    (*bytes == expected, "the valid input's result".to_string())
                }
                (Outcome::Wrote(bytes), Expect::Refused) => (
                    false,
                    format!(
                        "exit 0 ({})",
                        if *bytes == expected {
                            "the valid result"
                        } else {
                            "another result"
                        }
                    ),
                ),
                (Outcome::Failed(code, err), expect) => {
                    let first = err
                        .lines()
                        .find(|l| l.starts_with("error") || l.contains("panicked"))
                        .or(err.lines().last())
                        .unwrap_or("")
                        .to_string();
                    let named = err.contains(input_name);
                    (
                        *expect == Expect::Refused
                            && *code != 101
                            && named
                            && !err.contains("panicked"),
                        format!("exit {code}: {first}"),
                    )
                }
                (Outcome::Hung, _) => (false, format!("no end within {LIMIT:?}")),
            };
            println!(
                "{} {file} × {name} → {} {said}",
                if held { "ok  " } else { "FAIL" },
                reader.name,
            );
            if !held {
                failures.push(format!("{file} × {name} → {}: {said}", reader.name));
            }
        }
    }
    failures
}

/// The synthetic rig (9 markers, 4 cameras, 64 frames) and its reconstruction.
fn base() -> Base {
    let dir = synthesised(
        "mutations-base",
        &["tracks", "--frames", "64", "--rows", "3"],
    );
    let base = Base { dir };
    let out = base.dir.join("r");
    let args = rig_and_tracks(
        "reconstruct",
        base.file("rig.json"),
        base.file("tracks2d.csv"),
        &out,
    );
    succeeds(&strs(&args));
    // Alone in the base folder: no covariance.csv or summary.json beside it.
    std::fs::copy(
        out.join("trajectories.csv"),
        base.dir.join("trajectories.csv"),
    )
    .unwrap();
    base
}

#[test]
fn mutated_trajectories_tracks_and_rigs_give_the_valid_result_or_an_error_naming_the_file() {
    let base = base();
    let read = |f: &str| std::fs::read_to_string(base.dir.join(f)).unwrap();
    let mut failures = sweep(
        &base,
        "trajectories.csv",
        csv_mutations(&read("trajectories.csv"), "z_mm", 5.0),
        &[DYNAMICS, RIGID],
    );
    failures.extend(sweep(
        &base,
        "tracks2d.csv",
        csv_mutations(&read("tracks2d.csv"), "u_px", 7.0),
        &[TRIANGULATE_TRACKS, RECONSTRUCT_TRACKS],
    ));
    failures.extend(sweep(
        &base,
        "rig.json",
        rig_mutations(&read("rig.json"), false),
        &[RECONSTRUCT_RIG],
    ));
    failures.extend(sweep(
        &base,
        "truth_rig.json",
        rig_mutations(&read("truth_rig.json"), true),
        &[TRIANGULATE_RIG],
    ));
    assert!(
        failures.is_empty(),
        "{} failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

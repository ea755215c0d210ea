//! 2-D marker tracks per camera and 3-D marker trajectories, with their CSV files.
//!
//! - `tracks2d.csv`: `frame,t_s,camera,marker,u_px,v_px` — camera by name, distorted
//!   pixels (centre of the top-left pixel at (0, 0)); a missing observation is a
//!   missing row.
//! - `points.csv`: `frame,t_s,point,u_px,v_px,zncc,iterations,sigma_px,status` — one
//!   row per natural-texture point and frame; `status` is `ok` or why the point is lost
//!   there (`zncc`, `diverged`, `left_frame`, `no_texture`, `fb_error`,
//!   `not_reached`, `epipolar`), and a lost
//!   point's u, v (and what was not measured) are empty. The earlier
//!   `frame,t_s,point,u_px,v_px,quality` (lost points without a row) is still read.
//! - `truth.csv`, `trajectories.csv`: `frame,t_s,marker,x_mm,y_mm,z_mm` in the world
//!   frame of the nominal grid.

use std::io::Write;
use std::path::Path;

use nalgebra::{Vector2, Vector3};

use crate::report::AtomicFile;
use crate::rig::{MAX_COORDINATE_MM, MAX_IMAGE_SIDE_PX, Rig, WorkingVolume};

/// Largest frame index accepted from a file (10 million frames: 2.8 h at 1000 fps);
/// beyond it a typo would make the reader allocate without bound.
pub const MAX_FRAME_INDEX: usize = 10_000_000;

/// Header of `tracks2d.csv`.
pub const TRACKS2D_HEADER: [&str; 6] = ["frame", "t_s", "camera", "marker", "u_px", "v_px"];
/// Header of `points.csv` (the natural-texture tracks of one camera).
pub const POINTS_HEADER: [&str; 9] = [
    "frame",
    "t_s",
    "point",
    "u_px",
    "v_px",
    "zncc",
    "iterations",
    "sigma_px",
    "status",
];
/// The earlier header of `points.csv`, still read.
pub const LEGACY_POINTS_HEADER: [&str; 6] = ["frame", "t_s", "point", "u_px", "v_px", "quality"];

/// One point in one frame, as `points.csv` holds it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointRow {
    /// Position (px); None when lost.
    pub pixel: Option<Vector2<f64>>,
    /// ZNCC (or NCC) of the fit.
    pub zncc: f64,
    /// Iterations of the fit, when the tracker counts them.
    pub iterations: Option<u32>,
    /// 1σ position uncertainty (px), when the tracker estimates it.
    pub sigma_px: Option<f64>,
    /// Kept, or why not.
    pub status: crate::track::subset::SubsetStatus,
}

/// A CSV written a line at a time and made to appear whole on [`Self::commit`]
/// ([`AtomicFile`]), errors naming the file.
struct StreamedCsv {
    path: String,
    file: std::io::BufWriter<AtomicFile>,
}

impl StreamedCsv {
    /// Starts `path` with `header`.
    fn create(path: &Path, header: &[&str]) -> Result<Self, TracksError> {
        let name = path.display().to_string();
        let file = AtomicFile::create(path).map_err(|source| TracksError::Io {
            path: name.clone(),
            source,
        })?;
        let mut out = Self {
            path: name,
            file: std::io::BufWriter::new(file),
        };
        out.line(format_args!("{}", header.join(",")))?;
        Ok(out)
    }

    /// Appends one line.
    fn line(&mut self, text: std::fmt::Arguments) -> Result<(), TracksError> {
        writeln!(self.file, "{text}").map_err(|source| TracksError::Io {
            path: self.path.clone(),
            source,
        })
    }

    /// Finishes the file.
    fn commit(self) -> Result<(), TracksError> {
        let path = self.path;
        let io = |source| TracksError::Io {
            path: path.clone(),
            source,
        };
        self.file
            .into_inner()
            .map_err(|e| io(e.into_error()))?
            .commit()
            .map_err(io)
    }
}

/// Writes `points.csv` a frame at a time (atomically: the file appears on
/// [`PointsWriter::commit`]), so that a long record is never held in memory.
pub struct PointsWriter(StreamedCsv);

impl PointsWriter {
    /// Starts `path` with its header.
    pub fn create(path: &Path) -> Result<Self, TracksError> {
        StreamedCsv::create(path, &POINTS_HEADER).map(Self)
    }

    /// Appends frame `frame` (at `t_s` s): one row per point, in point order.
    pub fn frame(&mut self, frame: usize, t_s: f64, rows: &[PointRow]) -> Result<(), TracksError> {
        use std::fmt::Write as _;
        // One line built in a reused buffer: a long record writes millions of rows.
        let mut line = String::with_capacity(96);
        for (k, r) in rows.iter().enumerate() {
            line.clear();
            let _ = write!(line, "{frame},{t_s},{k},");
            if let Some(p) = r.pixel {
                let _ = write!(line, "{:.6},{:.6}", p.x, p.y);
            } else {
                line.push(',');
            }
            line.push(',');
            if r.zncc.is_finite() {
                let _ = write!(line, "{:.5}", r.zncc);
            }
            line.push(',');
            if let Some(i) = r.iterations {
                let _ = write!(line, "{i}");
            }
            line.push(',');
            if let Some(s) = r.sigma_px.filter(|s| s.is_finite()) {
                let _ = write!(line, "{s:.6}");
            }
            line.push(',');
            line.push_str(r.status.name());
            self.0.line(format_args!("{line}"))?;
        }
        Ok(())
    }

    /// Finishes the file.
    pub fn commit(self) -> Result<(), TracksError> {
        self.0.commit()
    }
}

/// Writes `tracks2d.csv` a frame at a time (atomically, on
/// [`Tracks2dWriter::commit`]): rows in frame, camera, marker order.
pub struct Tracks2dWriter(StreamedCsv);

impl Tracks2dWriter {
    /// Starts `path` with its header.
    pub fn create(path: &Path) -> Result<Self, TracksError> {
        StreamedCsv::create(path, &TRACKS2D_HEADER).map(Self)
    }

    /// Appends the observations of camera `camera` (its name) in frame `frame` at
    /// `t_s` s: (marker, distorted pixel).
    pub fn observations(
        &mut self,
        frame: usize,
        t_s: f64,
        camera: &str,
        seen: impl IntoIterator<Item = (usize, Vector2<f64>)>,
    ) -> Result<(), TracksError> {
        for (marker, p) in seen {
            self.0.line(format_args!(
                "{frame},{t_s},{camera},{marker},{:.6},{:.6}",
                p.x, p.y
            ))?;
        }
        Ok(())
    }

    /// Finishes the file.
    pub fn commit(self) -> Result<(), TracksError> {
        self.0.commit()
    }
}

/// Header of `trajectories.csv` and `truth.csv`.
pub const TRAJECTORY_HEADER: [&str; 6] = ["frame", "t_s", "marker", "x_mm", "y_mm", "z_mm"];

/// Errors reading or writing track files.
#[derive(Debug, thiserror::Error)]
pub enum TracksError {
    /// The file could not be opened, read or written.
    #[error("{path}")]
    Io {
        /// File path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// The header is not the expected one.
    #[error("{path}: header is {found:?}, expected {expected:?}")]
    Header {
        /// File path.
        path: String,
        /// Header found.
        found: Vec<String>,
        /// Header expected.
        expected: Vec<String>,
    },
    /// A field cannot be read.
    #[error("{path}: line {line}, field {field}: {what}")]
    Field {
        /// File path.
        path: String,
        /// 1-based line number.
        line: u64,
        /// Column name.
        field: &'static str,
        /// What is wrong.
        what: String,
    },
}

/// One 2-D observation of a marker in a frame by a camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerObservation {
    /// Frame index.
    pub frame: u32,
    /// Camera index in the rig.
    pub camera: u16,
    /// Marker index (row·cols + col).
    pub marker: u32,
    /// Distorted pixel position (px).
    pub pixel: Vector2<f64>,
}

/// All 2-D tracks of a recording.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Tracks2d {
    /// Time of each frame (s), indexed by frame.
    pub t_s: Vec<f64>,
    /// Observations, in any order.
    pub observations: Vec<MarkerObservation>,
}

impl Tracks2d {
    /// Number of frames (one past the largest frame index).
    pub fn frames(&self) -> usize {
        self.t_s.len()
    }

    /// Reads `tracks2d.csv`, mapping camera names through the rig.
    pub fn read(path: &Path, rig: &Rig) -> Result<Self, TracksError> {
        let mut tracks = Tracks2d::default();
        let mut times = FrameTimes::default();
        let mut lines = Vec::new();
        // A rig without a grid (keypoints) takes any marker index.
        let markers = match rig.grid.markers() {
            0 => MAX_MARKERS,
            n => n,
        };
        for_each_row(path, &TRACKS2D_HEADER, |row| {
            let field = |i: usize, name: &'static str| row.field(i, name);
            let frame: u32 = field(0, "frame").parse()?;
            check_frame(&field(0, "frame"), frame as usize)?;
            let t_s: f64 = field(1, "t_s").parse_finite()?;
            let camera_name = field(2, "camera").text;
            let camera = rig.camera_index(camera_name).ok_or_else(|| {
                field(2, "camera").error(format!("camera {camera_name:?} is not in the rig"))
            })?;
            let marker: u32 = field(3, "marker").parse()?;
            if marker as usize >= markers {
                return Err(field(3, "marker").error(format!(
                    "marker {marker} is beyond the grid's {markers} markers"
                )));
            }
            let u: f64 = field(4, "u_px").parse_finite()?;
            let v: f64 = field(5, "v_px").parse_finite()?;
            // An observation is in the camera's image (a pixel's width of slack).
            let c = &rig.cameras[camera];
            for (value, size, name) in [(u, c.width, "u_px"), (v, c.height, "v_px")] {
                if !(-1.0..=size as f64 + 1.0).contains(&value) {
                    return Err(
                        field(if name == "u_px" { 4 } else { 5 }, name).error(format!(
                            "{} px is outside {}'s {} × {} px image",
                            crate::text::shown(value),
                            c.name,
                            c.width,
                            c.height
                        )),
                    );
                }
            }
            times.set(&field(1, "t_s"), frame as usize, t_s)?;
            tracks.observations.push(MarkerObservation {
                frame,
                camera: camera as u16,
                marker,
                pixel: Vector2::new(u, v),
            });
            lines.push(row.line);
            Ok(())
        })?;
        tracks.t_s = times.checked(path)?;
        // A (frame, camera, marker) given twice: both lines named. Each observation as
        // one sortable number: frame, camera, marker, then its line in the low 48 bits.
        let mut keys: Vec<u128> = tracks
            .observations
            .iter()
            .zip(&lines)
            .map(|(o, &line)| {
                (u128::from(o.frame) << 96)
                    | (u128::from(o.camera) << 80)
                    | (u128::from(o.marker) << 48)
                    | u128::from(line)
            })
            .collect();
        keys.sort_unstable();
        if let Some(w) = keys.windows(2).find(|w| w[0] >> 48 == w[1] >> 48) {
            let line = |k: u128| (k & ((1 << 48) - 1)) as u64;
            let (frame, camera, marker) = (w[0] >> 96, (w[0] >> 80) as u16, (w[0] >> 48) as u32);
            return Err(twice(
                path,
                (line(w[0]), line(w[1])),
                format!(
                    "frame {frame}, camera {}, marker {marker}",
                    rig.cameras[camera as usize].name
                ),
            ));
        }
        Ok(tracks)
    }

    /// Records the time of a frame, growing the frame list as needed.
    pub fn set_time(&mut self, frame: usize, t_s: f64) {
        if frame >= self.t_s.len() {
            self.t_s.resize(frame + 1, f64::NAN);
        }
        self.t_s[frame] = t_s;
    }

    /// Writes `tracks2d.csv` atomically.
    pub fn write(&self, path: &Path, rig: &Rig) -> Result<(), TracksError> {
        let mut out = Tracks2dWriter::create(path)?;
        for o in &self.observations {
            let t = self.t_s.get(o.frame as usize).copied().unwrap_or(f64::NAN);
            let cam = &rig.cameras[o.camera as usize].name;
            out.observations(o.frame as usize, t, cam, [(o.marker as usize, o.pixel)])?;
        }
        out.commit()
    }
}

/// 3-D marker positions per frame (mm), frame-major; `None` where not reconstructed.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectories {
    /// Markers per frame.
    pub markers: usize,
    /// Time of each frame (s).
    pub t_s: Vec<f64>,
    /// Position of marker j in frame f at index f·markers + j (mm).
    pub positions: Vec<Option<Vector3<f64>>>,
}

impl Trajectories {
    /// Empty trajectories for `frames` × `markers`.
    pub fn new(t_s: Vec<f64>, markers: usize) -> Self {
        let n = t_s.len() * markers;
        Self {
            markers,
            t_s,
            positions: vec![None; n],
        }
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.t_s.len()
    }

    /// Position of a marker in a frame.
    pub fn get(&self, frame: usize, marker: usize) -> Option<Vector3<f64>> {
        self.positions
            .get(frame * self.markers + marker)
            .copied()
            .flatten()
    }

    /// Sets the position of a marker in a frame.
    pub fn set(&mut self, frame: usize, marker: usize, p: Vector3<f64>) {
        self.positions[frame * self.markers + marker] = Some(p);
    }

    /// Writes `frame,t_s,marker,x_mm,y_mm,z_mm` atomically, skipping missing positions.
    pub fn write(&self, path: &Path) -> Result<(), TracksError> {
        let io = |source| TracksError::Io {
            path: path.display().to_string(),
            source,
        };
        let mut file = AtomicFile::create(path).map_err(io)?;
        writeln!(file, "{}", TRAJECTORY_HEADER.join(",")).map_err(io)?;
        for f in 0..self.frames() {
            for j in 0..self.markers {
                if let Some(p) = self.get(f, j) {
                    writeln!(
                        file,
                        "{f},{},{j},{:.6},{:.6},{:.6}",
                        self.t_s[f], p.x, p.y, p.z
                    )
                    .map_err(io)?;
                }
            }
        }
        file.commit().map_err(io)
    }

    /// Reads a trajectories or truth CSV with `markers` markers per frame.
    pub fn read(path: &Path, markers: usize) -> Result<Self, TracksError> {
        Self::read_rows(path, Some(markers), None)
    }

    /// Reads a trajectories CSV with as many markers as its largest marker index says.
    pub fn read_all(path: &Path) -> Result<Self, TracksError> {
        Self::read_rows(path, None, None)
    }

    /// Reads a trajectories CSV measured by `rig`: its grid's markers (any number
    /// without a grid), every position inside its working volume when its cameras'
    /// poses give one ([`Rig::working_volume`]).
    pub fn read_in(path: &Path, rig: &Rig) -> Result<Self, TracksError> {
        let markers = Some(rig.grid.markers()).filter(|&n| n > 0);
        Self::read_rows(path, markers, rig.working_volume())
    }

    fn read_rows(
        path: &Path,
        markers: Option<usize>,
        volume: Option<WorkingVolume>,
    ) -> Result<Self, TracksError> {
        let mut times = FrameTimes::default();
        let mut rows = Vec::new();
        let mut seen = 0;
        for_each_row(path, &TRAJECTORY_HEADER, |row| {
            let field = |i: usize, name: &'static str| row.field(i, name);
            let frame: usize = field(0, "frame").parse()?;
            check_frame(&field(0, "frame"), frame)?;
            let t: f64 = field(1, "t_s").parse_finite()?;
            let marker: usize = field(2, "marker").parse()?;
            let limit = markers.unwrap_or(MAX_MARKERS);
            if marker >= limit {
                let whose = if markers.is_some() {
                    "the grid's"
                } else {
                    "the supported"
                };
                return Err(field(2, "marker")
                    .error(format!("marker {marker} is beyond {whose} {limit} markers")));
            }
            let p = Vector3::new(
                field(3, "x_mm").parse_coordinate_mm()?,
                field(4, "y_mm").parse_coordinate_mm()?,
                field(5, "z_mm").parse_coordinate_mm()?,
            );
            if let Some(v) = &volume
                && !v.holds(&p)
            {
                return Err(field(3, "x_mm").error(format!(
                    "({}, {}, {}) mm is {:.0} mm from the rig's centre, outside its working volume of radius {:.0} mm ({} × the distance of its farthest camera or marker)",
                    p.x,
                    p.y,
                    p.z,
                    (p - v.centre_mm).norm(),
                    v.radius_mm,
                    crate::rig::WORKING_VOLUME_REACH
                )));
            }
            times.set(&field(1, "t_s"), frame, t)?;
            seen = seen.max(marker + 1);
            rows.push((frame, marker, p, row.line));
            Ok(())
        })?;
        let t_s = times.checked(path)?;
        let markers = markers.unwrap_or(seen);
        check_positions(path, t_s.len(), markers)?;
        let keys = rows.iter().map(|&(f, j, _, line)| (f, j, line));
        once_each(path, (t_s.len(), markers), keys, "marker")?;
        let mut out = Trajectories::new(t_s, markers);
        for (f, j, p, _) in rows {
            out.set(f, j, p);
        }
        Ok(out)
    }
}

/// Largest number of markers (or points) read from a file that does not say how many
/// it holds.
pub const MAX_MARKERS: usize = 100_000;

/// Most positions (frames × markers) held at once: 2²⁷, 4 GiB of trajectories; a
/// file asking for more is refused rather than exhausting the memory.
pub const MAX_POSITIONS: usize = 1 << 27;

/// Refuses `frames` × `markers` beyond [`MAX_POSITIONS`], naming the file.
pub fn check_positions(path: &Path, frames: usize, markers: usize) -> Result<(), TracksError> {
    if frames.saturating_mul(markers) > MAX_POSITIONS {
        return Err(TracksError::Field {
            path: path.display().to_string(),
            line: 0,
            field: "frame",
            what: format!(
                "{frames} frames × {markers} markers is more than the {MAX_POSITIONS} positions held at once"
            ),
        });
    }
    Ok(())
}

/// Reads `points.csv` as 2-D histories: point k's (u, v) in px as marker k's x and y
/// (z = 0); a lost point (status other than `ok`, or no row in the earlier format) is
/// missing.
pub fn read_points(path: &Path) -> Result<Trajectories, TracksError> {
    let legacy = match open_csv(path, &POINTS_HEADER) {
        Ok(_) => false,
        Err(TracksError::Header { found, .. })
            if found.iter().map(String::as_str).eq(LEGACY_POINTS_HEADER) =>
        {
            true
        }
        Err(e) => return Err(e),
    };
    let header: &[&str] = if legacy {
        &LEGACY_POINTS_HEADER
    } else {
        &POINTS_HEADER
    };
    let mut times = FrameTimes::default();
    let mut all_rows = Vec::new();
    let mut rows = Vec::new();
    let mut points = 0;
    for_each_row(path, header, |row| {
        let field = |i: usize, name: &'static str| row.field(i, name);
        let frame: usize = field(0, "frame").parse()?;
        check_frame(&field(0, "frame"), frame)?;
        let t: f64 = field(1, "t_s").parse_finite()?;
        let point: usize = field(2, "point").parse()?;
        if point >= MAX_MARKERS {
            return Err(field(2, "point").error(format!(
                "point {point} is beyond the supported {MAX_MARKERS} points"
            )));
        }
        times.set(&field(1, "t_s"), frame, t)?;
        points = points.max(point + 1);
        all_rows.push((frame, point, row.line));
        let ok = legacy
            || {
                let status = field(8, "status");
                match crate::track::subset::SubsetStatus::parse(status.text) {
                    Some(s) => s == crate::track::subset::SubsetStatus::Ok,
                    None => {
                        return Err(status.error(format!(
                        "expected ok, zncc, diverged, left_frame, no_texture or fb_error, found {:?}",
                        status.text
                    )));
                    }
                }
            };
        if ok {
            let p = Vector3::new(
                field(3, "u_px").parse_pixel()?,
                field(4, "v_px").parse_pixel()?,
                0.0,
            );
            rows.push((frame, point, p));
        }
        Ok(())
    })?;
    let t_s = times.checked(path)?;
    check_positions(path, t_s.len(), points)?;
    // A (frame, point) given twice, kept or lost.
    once_each(path, (t_s.len(), points), all_rows, "point")?;
    if let Some(f) = t_s.iter().position(|t| t.is_nan()) {
        return Err(TracksError::Field {
            path: path.display().to_string(),
            line: 0,
            field: "frame",
            what: format!(
                "frame {f} has no row: no point was tracked there, so its time is unknown"
            ),
        });
    }
    let mut out = Trajectories::new(t_s, points);
    for (f, j, p) in rows {
        out.set(f, j, p);
    }
    Ok(out)
}

/// Header of a list of points to track (`--points-file`): pixel positions in the
/// first frame.
pub const POINT_LIST_HEADER: [&str; 3] = ["point", "u_px", "v_px"];

/// Reads a point list (`point,u_px,v_px`): the points numbered 0, 1, 2, … in order,
/// each once, at finite positions.
pub fn read_point_list(path: &Path) -> Result<Vec<Vector2<f64>>, TracksError> {
    let mut out = Vec::new();
    for_each_row(path, &POINT_LIST_HEADER, |row| {
        let id = row.field(0, "point");
        let k: usize = id.parse()?;
        if k != out.len() {
            return Err(id.error(format!(
                "expected point {} (points are numbered 0, 1, 2, … in order, each once), found {k}",
                out.len()
            )));
        }
        out.push(Vector2::new(
            row.field(1, "u_px").parse_pixel()?,
            row.field(2, "v_px").parse_pixel()?,
        ));
        Ok(())
    })?;
    if out.is_empty() {
        return Err(TracksError::Field {
            path: path.display().to_string(),
            line: 1,
            field: "point",
            what: "no point listed".into(),
        });
    }
    Ok(out)
}

/// One CSV record with its place, for field errors that name the file and line.
struct Row<'a> {
    path: &'a str,
    line: u64,
    record: &'a csv::StringRecord,
}

impl Row<'_> {
    fn field(&self, i: usize, field: &'static str) -> FieldReader<'_> {
        FieldReader {
            path: self.path,
            line: self.line,
            field,
            text: self.record.get(i).unwrap_or(""),
        }
    }
}

/// Streams the records of a CSV file with the given header through `each`.
fn for_each_row(
    path: &Path,
    header: &[&str],
    mut each: impl FnMut(&Row) -> Result<(), TracksError>,
) -> Result<(), TracksError> {
    let name = path.display().to_string();
    let mut reader = open_csv(path, header)?;
    let mut record = csv::StringRecord::new();
    loop {
        match reader.read_record(&mut record) {
            Ok(false) => return Ok(()),
            Ok(true) => {}
            Err(e) => return Err(csv_error(&name, e)),
        }
        let line = record.position().map_or(0, |p| p.line());
        each(&Row {
            path: &name,
            line,
            record: &record,
        })?;
    }
}

fn open_csv(path: &Path, header: &[&str]) -> Result<csv::Reader<std::fs::File>, TracksError> {
    let name = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|source| TracksError::Io {
        path: name.clone(),
        source,
    })?;
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(file);
    let found: Vec<String> = reader
        .headers()
        .map_err(|e| csv_error(&name, e))?
        .iter()
        .map(str::to_string)
        .collect();
    if found.iter().map(String::as_str).ne(header.iter().copied()) {
        return Err(TracksError::Header {
            path: name,
            found,
            expected: header.iter().map(|s| s.to_string()).collect(),
        });
    }
    Ok(reader)
}

/// Each frame's time as the rows give it, with the line that gave it first: a frame
/// given two times, or times that do not rise with the frame, are refused.
#[derive(Default)]
struct FrameTimes {
    t_s: Vec<f64>,
    lines: Vec<u64>,
}

impl FrameTimes {
    /// The time `t` of `frame`, from the field `at`.
    fn set(&mut self, at: &FieldReader, frame: usize, t: f64) -> Result<(), TracksError> {
        if frame >= self.t_s.len() {
            self.t_s.resize(frame + 1, f64::NAN);
            self.lines.resize(frame + 1, 0);
        }
        match self.lines[frame] {
            0 => {
                self.t_s[frame] = t;
                self.lines[frame] = at.line;
            }
            first if self.t_s[frame] != t => {
                return Err(at.error(format!(
                    "frame {frame} is at {t} s here and at {} s on line {first}",
                    self.t_s[frame]
                )));
            }
            _ => {}
        }
        Ok(())
    }

    /// The times by frame (NaN for frames no row gives), once they rise with the frame;
    /// a file with no rows is refused.
    fn checked(self, path: &Path) -> Result<Vec<f64>, TracksError> {
        if self.t_s.is_empty() {
            return Err(TracksError::Field {
                path: path.display().to_string(),
                line: 2,
                field: "record",
                what: "the file has its header and no rows: nothing was measured".into(),
            });
        }
        let mut last: Option<(usize, f64)> = None;
        for (f, (&t, &line)) in self.t_s.iter().zip(&self.lines).enumerate() {
            if line == 0 {
                continue;
            }
            if let Some((g, before)) = last
                && t <= before
            {
                return Err(TracksError::Field {
                    path: path.display().to_string(),
                    line,
                    field: "t_s",
                    what: format!(
                        "frame {f} is at {t} s, not after frame {g} at {before} s: times rise with the frame"
                    ),
                });
            }
            last = Some((f, t));
        }
        Ok(self.t_s)
    }
}

/// Refuses a (frame, `what`) key given on two lines, naming both; the keys lie within
/// `frames` × `per_frame`.
fn once_each(
    path: &Path,
    (frames, per_frame): (usize, usize),
    keys: impl IntoIterator<Item = (usize, usize, u64)>,
    what: &str,
) -> Result<(), TracksError> {
    let mut lines = vec![0u64; frames * per_frame];
    for (f, j, line) in keys {
        let first = std::mem::replace(&mut lines[f * per_frame + j], line);
        if first != 0 {
            return Err(twice(path, (first, line), format!("frame {f}, {what} {j}")));
        }
    }
    Ok(())
}

/// A key given on two lines, both named.
fn twice(path: &Path, (first, second): (u64, u64), what: String) -> TracksError {
    TracksError::Field {
        path: path.display().to_string(),
        line: second,
        field: "record",
        what: format!("{what} is given twice: on line {first} and here"),
    }
}

fn check_frame(field: &FieldReader, frame: usize) -> Result<(), TracksError> {
    if frame > MAX_FRAME_INDEX {
        return Err(field.error(format!(
            "frame {frame} is beyond the largest supported frame index {MAX_FRAME_INDEX}"
        )));
    }
    Ok(())
}

fn csv_error(path: &str, e: csv::Error) -> TracksError {
    let line = e.position().map_or(0, |p| p.line());
    TracksError::Field {
        path: path.into(),
        line,
        field: "record",
        what: e.to_string(),
    }
}

/// One field of one CSV line, parsed with an error that names the place.
struct FieldReader<'a> {
    path: &'a str,
    line: u64,
    field: &'static str,
    text: &'a str,
}

impl FieldReader<'_> {
    fn error(&self, what: String) -> TracksError {
        TracksError::Field {
            path: self.path.into(),
            line: self.line,
            field: self.field,
            what,
        }
    }

    fn parse<T: std::str::FromStr>(&self) -> Result<T, TracksError> {
        self.text.parse().map_err(|_| {
            self.error(format!(
                "expected a number of type {}, found {:?}",
                std::any::type_name::<T>(),
                self.text
            ))
        })
    }

    /// A position coordinate (mm) within [`MAX_COORDINATE_MM`] of the origin.
    fn parse_coordinate_mm(&self) -> Result<f64, TracksError> {
        let v = self.parse_finite()?;
        if v.abs() > MAX_COORDINATE_MM {
            return Err(self.error(format!(
                "{v:e} mm is beyond ±{MAX_COORDINATE_MM:e} mm (10 km): no camera rig measures that far"
            )));
        }
        Ok(v)
    }

    /// A pixel coordinate within [`MAX_IMAGE_SIDE_PX`] of the image's origin.
    fn parse_pixel(&self) -> Result<f64, TracksError> {
        let v = self.parse_finite()?;
        if v.abs() > f64::from(MAX_IMAGE_SIDE_PX) {
            return Err(self.error(format!(
                "{} px is beyond ±{MAX_IMAGE_SIDE_PX} px: no image is that large",
                crate::text::shown(v)
            )));
        }
        Ok(v)
    }

    fn parse_finite(&self) -> Result<f64, TracksError> {
        let v: f64 = self.parse()?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.error(format!("expected a finite number, found {:?}", self.text)))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{SynthOptions, synthesize};

    fn temp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("oscilens-tracks-{name}-{}", std::process::id()))
    }

    #[test]
    fn a_row_given_twice_or_a_time_that_does_not_rise_is_refused_with_both_lines() {
        let path = temp("twice.csv");
        let header = "frame,t_s,marker,x_mm,y_mm,z_mm\n";
        let read = |body: &str| {
            std::fs::write(&path, format!("{header}{body}")).unwrap();
            Trajectories::read_all(&path).map_err(|e| e.to_string())
        };
        let name = path.display().to_string();
        // The same (frame, marker) with other values, lines 2 and 4.
        let e = read("0,0,0,1,2,3\n0,0,1,1,2,3\n0,0,0,1,2,5\n").unwrap_err();
        assert_eq!(
            e,
            format!(
                "{name}: line 4, field record: frame 0, marker 0 is given twice: on line 2 and here"
            )
        );
        // One frame at two times.
        let e = read("0,0,0,1,2,3\n0,0.5,1,1,2,3\n").unwrap_err();
        assert_eq!(
            e,
            format!("{name}: line 3, field t_s: frame 0 is at 0.5 s here and at 0 s on line 2")
        );
        // Times that go backwards.
        let e = read("0,0.1,0,1,2,3\n1,0.1,0,1,2,3\n").unwrap_err();
        assert!(
            e.contains("line 3, field t_s: frame 1 is at 0.1 s, not after frame 0"),
            "{e}"
        );
        // An absurd magnitude.
        let e = read("0,0,0,1,1e308,3\n").unwrap_err();
        assert_eq!(
            e,
            format!(
                "{name}: line 2, field y_mm: 1e308 mm is beyond ±1e7 mm (10 km): no camera rig measures that far"
            )
        );
        // points.csv: a (frame, point) twice.
        let points = temp("twice-points.csv");
        std::fs::write(
            &points,
            "frame,t_s,point,u_px,v_px,zncc,iterations,sigma_px,status\n0,0,0,1,1,0.99,3,0.01,ok\n0,0,0,2,2,0.99,3,0.01,ok\n",
        )
        .unwrap();
        let e = read_points(&points).unwrap_err().to_string();
        assert!(
            e.ends_with(
                "line 3, field record: frame 0, point 0 is given twice: on line 2 and here"
            ),
            "{e}"
        );
        // A pixel beyond any image.
        std::fs::write(
            &points,
            "frame,t_s,point,u_px,v_px,zncc,iterations,sigma_px,status\n0,0,0,1,1e308,0.99,3,0.01,ok\n",
        )
        .unwrap();
        let e = read_points(&points).unwrap_err().to_string();
        assert!(
            e.ends_with(
                "line 2, field v_px: 1e308 px is beyond ±100000 px: no image is that large"
            ),
            "{e}"
        );
        std::fs::remove_file(&points).unwrap();
        // A header and nothing else.
        let e = read("").unwrap_err();
        assert_eq!(
            e,
            format!(
                "{name}: line 2, field record: the file has its header and no rows: nothing was measured"
            )
        );
        // Shuffled rows are the same trajectories.
        let a = read("0,0,0,1,2,3\n1,0.1,0,4,5,6\n0,0,1,7,8,9\n").unwrap();
        let b = read("0,0,1,7,8,9\n1,0.1,0,4,5,6\n0,0,0,1,2,3\n").unwrap();
        assert_eq!(a, b);

        // tracks2d.csv: a (frame, camera, marker) twice, 7 px off.
        let rec = synthesize(&SynthOptions {
            frames: 2,
            ..SynthOptions::default()
        })
        .unwrap();
        let cam = &rec.rig.cameras[1].name;
        std::fs::write(
            &path,
            format!(
                "frame,t_s,camera,marker,u_px,v_px\n0,0,{cam},3,100,100\n0,0,{cam},4,120,100\n0,0,{cam},3,107,100\n"
            ),
        )
        .unwrap();
        let e = Tracks2d::read(&path, &rec.rig).unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "{name}: line 4, field record: frame 0, camera {cam}, marker 3 is given twice: on line 2 and here"
            )
        );
        // An observation outside the image.
        std::fs::write(
            &path,
            format!(
                "frame,t_s,camera,marker,u_px,v_px\n0,0,{cam},3,100,100\n0,0,{cam},4,120,4000\n"
            ),
        )
        .unwrap();
        let e = Tracks2d::read(&path, &rec.rig).unwrap_err().to_string();
        assert_eq!(
            e,
            format!("{name}: line 3, field v_px: 4000 px is outside {cam}'s 640 × 480 px image")
        );
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn a_tiny_file_cannot_ask_for_more_positions_than_are_held() {
        let path = temp("huge-points.csv");
        std::fs::write(
            &path,
            "frame,t_s,point,u_px,v_px,quality\n0,0,0,1,1,1\n9999999,9999.999,99999,1,1,1\n",
        )
        .unwrap();
        let e = read_points(&path).unwrap_err().to_string();
        assert!(e.contains("positions held at once"), "{e}");
    }

    #[test]
    fn tracks_and_trajectories_survive_a_round_trip() {
        let rec = synthesize(&SynthOptions {
            frames: 3,
            ..SynthOptions::default()
        })
        .unwrap();
        let path = temp("tracks.csv");
        rec.tracks.write(&path, &rec.rig).unwrap();
        let back = Tracks2d::read(&path, &rec.rig).unwrap();
        assert_eq!(back.observations.len(), rec.tracks.observations.len());
        for (a, b) in back.observations.iter().zip(&rec.tracks.observations) {
            assert_eq!((a.frame, a.camera, a.marker), (b.frame, b.camera, b.marker));
            assert!((a.pixel - b.pixel).norm() < 1e-6, "written with 6 decimals");
        }
        let path = temp("truth.csv");
        rec.truth.write(&path).unwrap();
        let back = Trajectories::read(&path, rec.truth.markers).unwrap();
        for f in 0..3 {
            for j in 0..rec.truth.markers {
                assert!((back.get(f, j).unwrap() - rec.truth.get(f, j).unwrap()).norm() < 1e-6);
            }
        }
    }

    #[test]
    fn wrong_header_and_absurd_frame_are_errors() {
        let rec = synthesize(&SynthOptions {
            frames: 1,
            ..SynthOptions::default()
        })
        .unwrap();
        let path = temp("header.csv");
        std::fs::write(&path, "frame,time,camera,marker,u,v\n").unwrap();
        let err = Tracks2d::read(&path, &rec.rig).unwrap_err();
        assert!(matches!(err, TracksError::Header { .. }), "{err}");
        std::fs::write(
            &path,
            "frame,t_s,camera,marker,u_px,v_px\n4000000000,0,cam1,0,1,1\n",
        )
        .unwrap();
        let err = Tracks2d::read(&path, &rec.rig).unwrap_err();
        assert!(
            err.to_string()
                .contains("line 2, field frame: frame 4000000000 is beyond"),
            "{err}"
        );
        std::fs::write(
            &path,
            "frame,t_s,camera,marker,u_px,v_px\n0,0,cam1,0,NaN,1\n",
        )
        .unwrap();
        let err = Tracks2d::read(&path, &rec.rig).unwrap_err();
        assert!(
            err.to_string()
                .contains("field u_px: expected a finite number"),
            "{err}"
        );
    }

    #[test]
    fn a_position_outside_the_rigs_working_volume_is_refused_with_its_line_and_the_bound() {
        let rec = synthesize(&SynthOptions {
            frames: 2,
            ..SynthOptions::default()
        })
        .unwrap();
        let volume = rec.true_rig.working_volume().unwrap();
        let path = temp("far.csv");
        let header = "frame,t_s,marker,x_mm,y_mm,z_mm\n";
        // 1 km: within the 10 km any file may hold, far beyond this rig's reach.
        std::fs::write(&path, format!("{header}0,0,0,1,2,3\n0,0,1,1,2,1000000\n")).unwrap();
        let e = Trajectories::read_in(&path, &rec.true_rig)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 3, field x_mm: (1, 2, 1000000) mm is")
                && e.contains(&format!("radius {:.0} mm", volume.radius_mm)),
            "{e}"
        );
        assert!(Trajectories::read_all(&path).is_ok(), "no rig, no volume");
        std::fs::write(&path, format!("{header}0,0,0,1,2,3\n0,0,1,1,2,30\n")).unwrap();
        let read = Trajectories::read_in(&path, &rec.true_rig).unwrap();
        assert_eq!(read.markers, rec.true_rig.grid.markers());
        std::fs::remove_file(&path).unwrap();
    }
}

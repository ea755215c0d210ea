//! The binocular method's measurement (000): one marker followed in the two views of
//! a stereo camera (two files, or the views of one side-by-side recording), each
//! view's pixels through the optional motion magnification and the single-target
//! tracker (or, for over-exposed or cluttered scenes, the preprocessing's centroid in
//! every frame), then triangulated with the stereo calibration: the marker's 3-D
//! history in the left camera's frame (its optical centre the origin, as in the
//! paper; mm).
//!
//! Over-exposure: the template tracker leaves the clipped pixels (and what the
//! interpolation reaches from them) out of its sub-pixel fit by default — a lamp's
//! hot spot that saturates the marker's rim otherwise pulls the track towards the
//! static light. What the light left in the rest of the template is the tracker's
//! static-light model's (`track::target`), applied when the view is finished; an
//! automatic exposure that wanders moves the centre of a clipped marker, and that
//! dependence is measured over the record and taken out (`track::exposure`).
//!
//! The click is snapped to the marker's centroid (the preprocessing's, polarity from
//! the clicked pixel against its surroundings) before the tracker starts: the tracker
//! gives positions relative to where it started, and the two views must start on the
//! same physical point — a click 0.3 px off in one view is 0.3 px of disparity, which
//! at 381 mm with an 18 mm baseline is 2.7 mm of depth.
//!
//! Magnification: tracking a magnified region measures 1 + α times the motion inside
//! the band, so each view's displacement from its first frame is divided by 1 + α
//! before the triangulation. Motion outside the band (a slow drift, the static
//! position) is not magnified and is divided as well: magnify a record whose motion
//! is the band's.

use std::path::Path;

use nalgebra::Vector2;

use super::PipelineError;
use super::magnify::Magnifier;
pub use super::magnify::{Magnification, MagnifyMethod};
use super::rig_files::{CameraSource, Side, Target, build_rig};
use super::triangulate::{TriangulateOptions, Triangulation, triangulate_tracks};
use crate::frames::FrameSource;
use crate::imgproc::GrayImage;
use crate::imgproc::preprocess::{PreprocessOptions, Preprocessed, Roi, preprocess};
use crate::progress::{Progress, Staged};
use crate::track::exposure::{ExposureCoupling, ExposureProbe, decouple_exposure};
use crate::track::target::{TargetOptions, TargetTracker};
use crate::tracks::{MarkerObservation, Tracks2d};

/// How the target is followed in each view.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct TargetSettings {
    /// The tracker; its template side is set from the marker's size (1.7 × its
    /// diameter, odd, at least 15 px) unless `template_px` is given.
    pub tracker: TargetOptions,
    /// The template's side (px), when not from the marker's size.
    pub template_px: Option<usize>,
    /// Follow the preprocessing's centroid in every frame instead of the template
    /// (its region of interest is ignored: the region around the last position is
    /// used; polarity from the click).
    pub preprocess: Option<PreprocessOptions>,
    /// Side of the region about the target that is magnified and preprocessed (px).
    pub region_px: usize,
    /// Magnification, when on.
    pub magnify: Option<Magnification>,
    /// Leave the pixels at the recording's full scale (clipped) out of the
    /// template's sub-pixel fit, unless the tracker names its own clipping level.
    pub mask_clipped: bool,
    /// Take the track's dependence on the camera's exposure out where it is
    /// significant (`track::exposure`): an automatic exposure that wanders from
    /// frame to frame moves a clipped marker's centre.
    pub decouple_exposure: bool,
}

impl Default for TargetSettings {
    /// The template tracker with clipped pixels masked, no preprocessing, a 96 px
    /// region, no magnification, the exposure decoupled.
    fn default() -> Self {
        Self {
            tracker: TargetOptions::default(),
            template_px: None,
            preprocess: None,
            region_px: 96,
            magnify: None,
            mask_clipped: true,
            decouple_exposure: true,
        }
    }
}

/// One view's target over the frames.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewTrack {
    /// The camera's name.
    pub name: String,
    /// The target's centre per frame (px, the view's pixels; None where lost), with
    /// any magnification divided back out.
    pub pixels: Vec<Option<Vector2<f64>>>,
    /// Where the click was snapped to (px).
    pub start_px: Vector2<f64>,
    /// Frames where the target was lost.
    pub lost: usize,
    /// Frames placed by the recent template (the reference did not match).
    pub bridged: usize,
    /// The template's side used (px; 0 with preprocessing).
    pub template_px: usize,
    /// How the centre depended on the camera's exposure, and whether that was
    /// taken out (None: not asked, too few frames, or a steady exposure).
    pub exposure: Option<ExposureCoupling>,
}

/// The measurement.
#[derive(Debug, Clone)]
pub struct TargetMeasurement {
    /// The stereo camera as a rig (the left camera's frame the world).
    pub rig: crate::rig::Rig,
    /// The two views (left, right).
    pub views: [ViewTrack; 2],
    /// The marker's positions (marker 0; the left camera's frame, mm) and figures.
    pub triangulation: Triangulation,
    /// The magnification applied, when on.
    pub magnification: Option<Magnification>,
}

fn session_error(what: String) -> PipelineError {
    PipelineError::Session { what }
}

/// A square region of `side` px about `centre`, inside a `w` × `h` frame.
fn region_about(centre: Vector2<f64>, side: usize, (w, h): (usize, usize)) -> Roi {
    let side_w = side.min(w);
    let side_h = side.min(h);
    let x = (centre.x.round() as i64 - (side_w / 2) as i64).clamp(0, (w - side_w) as i64);
    let y = (centre.y.round() as i64 - (side_h / 2) as i64).clamp(0, (h - side_h) as i64);
    Roi {
        x: x as usize,
        y: y as usize,
        width: side_w,
        height: side_h,
    }
}

fn crop(frame: &GrayImage, roi: &Roi) -> GrayImage {
    GrayImage::from_fn(roi.width, roi.height, |x, y| {
        frame.get(roi.x + x, roi.y + y)
    })
}

/// Whether the pixels about `at` are darker than the region's median.
fn dark_at(frame: &GrayImage, at: Vector2<f64>, roi: &Roi) -> bool {
    let region = crop(frame, roi);
    let mut values = region.data().to_vec();
    values.sort_by(f32::total_cmp);
    let median = values[values.len() / 2];
    let (cx, cy) = (at.x.round() as i64, at.y.round() as i64);
    let (mut sum, mut n) = (0.0, 0);
    for y in cy - 1..=cy + 1 {
        for x in cx - 1..=cx + 1 {
            if x >= 0 && y >= 0 && (x as usize) < frame.width() && (y as usize) < frame.height() {
                sum += frame.get(x as usize, y as usize);
                n += 1;
            }
        }
    }
    n > 0 && sum / (n as f32) < median
}

/// A view's pick as the workbench shows it: the marker found at the click.
#[derive(Debug, Clone)]
pub struct TargetPreview {
    /// The marker's centroid (px), where the tracker starts.
    pub start_px: Vector2<f64>,
    /// The marker's diameter (px, from its area).
    pub diameter_px: f64,
    /// The template's side the tracker will use (px; 0 with preprocessing).
    pub template_px: usize,
    /// The preprocessing of the region about the click, every step.
    pub region: Preprocessed,
}

/// The marker at the click `at` (px) in a view's first `frame`, with `settings`;
/// an error that says what to do where no marker stands out there.
pub fn preview_target(
    frame: &GrayImage,
    at: Vector2<f64>,
    settings: &TargetSettings,
) -> Result<TargetPreview, PipelineError> {
    let (start_px, diameter_px, _, region) = snap(frame, at, settings)?;
    Ok(TargetPreview {
        start_px,
        diameter_px,
        template_px: if settings.preprocess.is_some() {
            0
        } else {
            template_side(settings, diameter_px)
        },
        region,
    })
}

/// The marker in the region `roi` of a view's first `frame` (px): the component
/// nearest the region's centre that stands out of it (dark or bright, from the
/// centre against the region's median); an error that names the region where none
/// does, or where the nearest is far from the centre (more than a quarter of the
/// region's side).
pub fn find_in_region(
    frame: &GrayImage,
    roi: Roi,
    settings: &TargetSettings,
) -> Result<Vector2<f64>, PipelineError> {
    let (w, h) = (frame.width(), frame.height());
    if roi.width < 8 || roi.height < 8 || roi.x + roi.width > w || roi.y + roi.height > h {
        return Err(session_error(format!(
            "the region {},{} {}×{} px does not fit the {w}×{h} px view (at least 8×8)",
            roi.x, roi.y, roi.width, roi.height
        )));
    }
    let centre = Vector2::new(
        roi.x as f64 + (roi.width as f64 - 1.0) / 2.0,
        roi.y as f64 + (roi.height as f64 - 1.0) / 2.0,
    );
    snap_in(frame, centre, roi, settings)
        .map(|(at, ..)| at)
        .map_err(|_| {
            session_error(format!(
                "no marker stands out near the centre of the region {},{} {}×{} px in the first frame: give a region centred on the marker",
                roi.x, roi.y, roi.width, roi.height
            ))
        })
}

/// The template's side for a marker `diameter` px across.
fn template_side(settings: &TargetSettings, diameter: f64) -> usize {
    settings
        .template_px
        .unwrap_or_else(|| ((1.7 * diameter).round() as usize).max(15) | 1)
}

/// The marker at the click: its centroid and diameter (px), the preprocessing's
/// options that found it, and its every step.
fn snap(
    frame: &GrayImage,
    at: Vector2<f64>,
    settings: &TargetSettings,
) -> Result<(Vector2<f64>, f64, PreprocessOptions, Preprocessed), PipelineError> {
    let roi = region_about(at, settings.region_px, (frame.width(), frame.height()));
    snap_in(frame, at, roi, settings)
}

/// The marker nearest `at` in the region `roi` of `frame` (as [`snap`]).
fn snap_in(
    frame: &GrayImage,
    at: Vector2<f64>,
    roi: Roi,
    settings: &TargetSettings,
) -> Result<(Vector2<f64>, f64, PreprocessOptions, Preprocessed), PipelineError> {
    let mut options = settings.preprocess.unwrap_or_default();
    options.dark = dark_at(frame, at, &roi);
    options.roi = Some(roi);
    let found = preprocess(frame, &options, Some(at))
        .map_err(|e| session_error(format!("the target at ({:.1}, {:.1}) px: {e}", at.x, at.y)))?;
    let (Some(centre), Some(label)) = (found.centroid_px, found.marker) else {
        return Err(session_error(format!(
            "no marker at ({:.1}, {:.1}) px: nothing stands out of its {}×{} px surroundings; click the marker itself",
            at.x, at.y, roi.width, roi.height
        )));
    };
    if (centre - at).norm() > roi.width.max(roi.height) as f64 / 4.0 {
        return Err(session_error(format!(
            "the marker nearest the click at ({:.1}, {:.1}) px is at ({:.1}, {:.1}) px: click the marker itself",
            at.x, at.y, centre.x, centre.y
        )));
    }
    let area = found.areas[label as usize - 1] as f64;
    Ok((
        centre,
        2.0 * (area / std::f64::consts::PI).sqrt(),
        options,
        found,
    ))
}

/// Where a frame's target is found: the template or the preprocessing.
enum Follower {
    Template(Box<TargetTracker>),
    Centroid(PreprocessOptions),
}

/// One view's target being followed, frame by frame.
pub struct ViewFollower {
    name: String,
    settings: TargetSettings,
    magnifier: Option<Magnifier>,
    region: Option<Roi>,
    origin: Vector2<f64>,
    follower: Follower,
    gain: f64,
    last: Vector2<f64>,
    track: ViewTrack,
    /// Each frame's exposure against the first's, read from the whole view.
    probe: ExposureProbe,
    log_exposure: Vec<Option<f64>>,
}

impl ViewFollower {
    /// Starts on the view's `first` frame (`bit_depth` bits, `fps` frames/s) with
    /// the click at `at` (px).
    pub fn new(
        name: &str,
        first: GrayImage,
        bit_depth: u8,
        at: Vector2<f64>,
        fps: f64,
        settings: &TargetSettings,
    ) -> Result<Self, PipelineError> {
        let size = (first.width(), first.height());
        let (start, diameter, centroid_options, _) = snap(&first, at, settings)?;
        let probe = ExposureProbe::new(&first, ((1u32 << bit_depth) - 1) as f32);
        let template_px = template_side(settings, diameter);
        // The magnified region is fixed (each pixel filtered in time); without
        // magnification the tracker reads the frame itself.
        let region = settings
            .magnify
            .map(|_| region_about(start, settings.region_px, size));
        let magnifier = match settings.magnify {
            Some(m) => Some(
                Magnifier::new(m, fps)
                    .map_err(|e| session_error(format!("{name}: the magnification: {e}")))?,
            ),
            None => None,
        };
        let origin = region.map_or(Vector2::zeros(), |r| Vector2::new(r.x as f64, r.y as f64));
        let mut this = Self {
            name: name.to_string(),
            settings: settings.clone(),
            magnifier,
            region,
            origin,
            follower: Follower::Centroid(centroid_options),
            gain: 1.0 + settings.magnify.map_or(0.0, |m| m.alpha),
            last: start - origin,
            track: ViewTrack {
                name: name.to_string(),
                pixels: vec![Some(start)],
                start_px: start,
                lost: 0,
                bridged: 0,
                template_px: if settings.preprocess.is_some() {
                    0
                } else {
                    template_px
                },
                exposure: None,
            },
            probe,
            log_exposure: vec![Some(0.0)],
        };
        let first_image = this.image_of(first)?;
        if settings.preprocess.is_none() {
            let clip_level = settings.tracker.clip_level.or(settings
                .mask_clipped
                .then(|| ((1u32 << bit_depth) - 1) as f32));
            let options = TargetOptions {
                template_px,
                clip_level,
                ..settings.tracker.clone()
            };
            this.follower = Follower::Template(Box::new(
                TargetTracker::new(&first_image, start - origin, options)
                    .map_err(|e| session_error(format!("{name}: {e}")))?,
            ));
        }
        Ok(this)
    }

    /// The frame the follower reads: the magnified region, or the frame itself.
    fn image_of(&mut self, frame: GrayImage) -> Result<GrayImage, PipelineError> {
        match (&mut self.magnifier, &self.region) {
            (Some(m), Some(r)) => m
                .push(&crop(&frame, r))
                .map_err(|e| session_error(format!("{}: the magnification: {e}", self.name))),
            _ => Ok(frame),
        }
    }

    /// Follows the target into the next frame.
    pub fn step(&mut self, frame: GrayImage) -> Result<(), PipelineError> {
        self.log_exposure.push(self.probe.log_ratio(&frame));
        let image = self.image_of(frame)?;
        let last = self.last;
        let found = match &mut self.follower {
            Follower::Template(tracker) => {
                let t = tracker.track(&image);
                if !t.lost && !t.anchored {
                    self.track.bridged += 1;
                }
                (!t.lost).then_some(t.pixel)
            }
            Follower::Centroid(options) => {
                let side = (self.settings.region_px / 2).max(16);
                options.roi = Some(region_about(last, side, (image.width(), image.height())));
                preprocess(&image, options, Some(last))
                    .ok()
                    .and_then(|p| p.centroid_px)
                    .filter(|c| (c - last).norm() < side as f64 / 4.0)
            }
        };
        let start = self.track.start_px;
        match found {
            Some(p) => {
                self.last = p;
                let moved = p + self.origin - start;
                self.track.pixels.push(Some(start + moved / self.gain));
            }
            None => {
                self.track.lost += 1;
                self.track.pixels.push(None);
            }
        }
        Ok(())
    }

    /// The view's track so far: with a light model, held to a static light; its
    /// dependence on the exposure taken out where significant.
    pub fn finish(self) -> ViewTrack {
        let mut track = self.track;
        if let Follower::Template(tracker) = &self.follower {
            for (call, change) in tracker.static_light_corrections() {
                // Call k of the tracker is frame k + 1.
                if let Some(Some(p)) = track.pixels.get_mut(call + 1) {
                    *p += change / self.gain;
                }
            }
        }
        if self.settings.decouple_exposure {
            track.exposure = decouple_exposure(&mut track.pixels, &self.log_exposure);
        }
        track
    }
}

/// Follows the targets clicked at `views[k].2` (px, each view's first frame) in the
/// recordings `views[k].1` in lockstep, frame by frame: the views of one
/// side-by-side recording share each frame's decoding. `fps` where the recordings
/// carry no rate; all views must have as many frames.
pub fn track_views(
    views: &[(&str, &Path, Vector2<f64>)],
    fps: Option<f64>,
    settings: &TargetSettings,
    progress: &dyn Progress,
) -> Result<(Vec<ViewTrack>, f64), PipelineError> {
    let paths: Vec<&Path> = views.iter().map(|v| v.1).collect();
    // Decoding is most of the work: ahead on every core.
    let mut sources =
        crate::frames::split::open_views(&paths, crate::frames::ahead::default_readers())?;
    let rate = sources[0].fps().or(fps).ok_or_else(|| {
        session_error(format!(
            "{}: no frame rate in the recording: give one",
            paths[0].display()
        ))
    })?;
    let frames = sources[0].frames();
    for (source, path) in sources.iter().zip(&paths) {
        if source.frames() != frames {
            return Err(session_error(format!(
                "{} has {} frames and {} {frames}: the views of one camera have the same",
                path.display(),
                source.frames(),
                paths[0].display()
            )));
        }
    }
    let mut followers = Vec::new();
    for ((name, _, at), source) in views.iter().zip(sources.iter_mut()) {
        let first = source.read(0)?;
        followers.push(ViewFollower::new(
            name,
            first,
            source.bit_depth(),
            *at,
            rate,
            settings,
        )?);
    }
    for f in 1..frames {
        if progress.cancelled() {
            return Err(PipelineError::Cancelled);
        }
        for (follower, source) in followers.iter_mut().zip(sources.iter_mut()) {
            follower.step(source.read(f)?)?;
        }
        if f.is_multiple_of(16) || f + 1 == frames {
            progress.update("tracking the target", (f + 1) as f64 / frames as f64);
        }
    }
    Ok((
        followers.into_iter().map(ViewFollower::finish).collect(),
        rate,
    ))
}

/// The stereo camera of the stereo file `stereo` as a rig of two cameras, `left` and
/// `right` (the left camera's frame the world), at `fps` frames/s.
pub fn stereo_rig(stereo: &Path, fps: f64) -> Result<crate::rig::Rig, PipelineError> {
    let cameras = [("left", Side::Left), ("right", Side::Right)].map(|(name, side)| CameraSource {
        name: name.into(),
        file: stereo.to_path_buf(),
        side: Some(side),
    });
    build_rig(&cameras, Target::Keypoints, fps)
}

/// Measures the marker clicked at `left.1` and `right.1` (px, each view's first
/// frame) in the recordings `left.0` and `right.0` (a view suffix such as
/// `stereo.avi#left` opens one view of a side-by-side file), with the stereo file
/// `stereo`; `fps` where the recordings carry no rate.
pub fn measure_target(
    left: (&Path, Vector2<f64>),
    right: (&Path, Vector2<f64>),
    stereo: &Path,
    fps: Option<f64>,
    settings: &TargetSettings,
    progress: &dyn Progress,
) -> Result<TargetMeasurement, PipelineError> {
    let (views, rate) = track_views(
        &[("left", left.0, left.1), ("right", right.0, right.1)],
        fps,
        settings,
        progress,
    )?;
    let [l, r]: [ViewTrack; 2] = views.try_into().expect("two views");
    let t_s: Vec<f64> = (0..l.pixels.len()).map(|f| f as f64 / rate).collect();
    let rig = stereo_rig(stereo, rate)?;
    let mut tracks = Tracks2d {
        t_s,
        observations: Vec::new(),
    };
    for (camera, view) in [&l, &r].into_iter().enumerate() {
        for (frame, p) in view.pixels.iter().enumerate() {
            if let Some(pixel) = p {
                tracks.observations.push(MarkerObservation {
                    frame: frame as u32,
                    camera: camera as u16,
                    marker: 0,
                    pixel: *pixel,
                });
            }
        }
    }
    let triangulation = triangulate_tracks(
        &rig,
        &tracks,
        1,
        TriangulateOptions::default(),
        &Staged {
            inner: progress,
            stage: "triangulating",
        },
    )?;
    if triangulation.summary.points == 0 {
        return Err(session_error(
            "no frame gives a 3-D point: the two views' targets do not meet (are the clicks on the same marker, and the stereo file this camera's?)".into(),
        ));
    }
    Ok(TargetMeasurement {
        rig,
        views: [l, r],
        triangulation,
        magnification: settings.magnify,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dark disc of radius 8 px centred at (60.3, 44.7) on a plate at 200, 8 × 8
    /// subsamples per pixel.
    fn disc() -> GrayImage {
        GrayImage::from_fn(128, 96, |x, y| {
            let mut inside = 0;
            for sy in 0..8 {
                for sx in 0..8 {
                    let px = x as f64 - 0.5 + (sx as f64 + 0.5) / 8.0 - 60.3;
                    let py = y as f64 - 0.5 + (sy as f64 + 0.5) / 8.0 - 44.7;
                    inside += usize::from(px * px + py * py <= 64.0);
                }
            }
            200.0 - 170.0 * inside as f32 / 64.0
        })
    }

    #[test]
    fn a_click_beside_the_marker_previews_its_centroid_size_and_template() {
        let frame = disc();
        let p =
            preview_target(&frame, Vector2::new(62.0, 43.0), &TargetSettings::default()).unwrap();
        assert!(
            (p.start_px - Vector2::new(60.3, 44.7)).norm() < 0.02,
            "{}",
            p.start_px
        );
        assert!((p.diameter_px - 16.0).abs() < 0.5, "{}", p.diameter_px);
        assert_eq!(p.template_px, ((1.7 * p.diameter_px).round() as usize) | 1);
        assert!(p.region.cleaned.iter().filter(|&&m| m).count() > 150);
        // With the preprocessing's centroid per frame there is no template.
        let centroid = TargetSettings {
            preprocess: Some(PreprocessOptions::default()),
            ..TargetSettings::default()
        };
        assert_eq!(
            preview_target(&frame, Vector2::new(62.0, 43.0), &centroid)
                .unwrap()
                .template_px,
            0
        );
        // A click on the bare plate, far from the marker.
        let e = preview_target(
            &frame,
            Vector2::new(110.0, 80.0),
            &TargetSettings::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("click the marker itself"), "{e}");
        // Found in a region about it, not in one of the bare plate.
        let roi = |x, y| Roi {
            x,
            y,
            width: 40,
            height: 32,
        };
        let found = find_in_region(&frame, roi(44, 30), &TargetSettings::default()).unwrap();
        assert!((found - Vector2::new(60.3, 44.7)).norm() < 0.02, "{found}");
        let e = find_in_region(&frame, roi(80, 60), &TargetSettings::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no marker stands out near the centre of the region 80,60 40×32 px"),
            "{e}"
        );
        assert!(find_in_region(&frame, roi(100, 70), &TargetSettings::default()).is_err());
    }
}

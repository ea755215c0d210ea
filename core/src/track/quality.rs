//! Track quality of one camera, accumulated frame by frame as the tracker runs: per
//! marker (or keypoint) the fraction of frames it was found in, its mean match score
//! (NCC), its loss events (found in one frame, not in the next) and the frames it was
//! reported missing because a bright spot touched it.

use std::io::Write;
use std::path::Path;

use crate::report::AtomicFile;

/// Quality of one marker's track.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MarkerQuality {
    /// Frames it was found in.
    pub found: usize,
    /// Sum of its NCC over those frames.
    pub ncc_sum: f64,
    /// Times it was found in a frame and not in the next.
    pub losses: usize,
    /// Frames it was reported missing in because a bright spot touched it.
    pub spotted: usize,
    /// Whether it was found in the last frame recorded.
    found_last: bool,
}

impl MarkerQuality {
    /// Mean NCC over the frames it was found in (NaN when never found).
    pub fn mean_ncc(&self) -> f64 {
        if self.found == 0 {
            f64::NAN
        } else {
            self.ncc_sum / self.found as f64
        }
    }
}

/// Quality of one camera's tracks.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrackQuality {
    /// Frames recorded.
    pub frames: usize,
    /// One per marker.
    pub markers: Vec<MarkerQuality>,
}

impl TrackQuality {
    /// An empty record for `markers` markers.
    pub fn new(markers: usize) -> Self {
        Self {
            frames: 0,
            markers: vec![MarkerQuality::default(); markers],
        }
    }

    /// Adds one frame: each marker's NCC, None where it was not found.
    pub fn record(&mut self, ncc: impl IntoIterator<Item = Option<f64>>) {
        for (m, score) in self.markers.iter_mut().zip(ncc) {
            match score {
                Some(s) => {
                    m.found += 1;
                    m.ncc_sum += s;
                }
                None if m.found_last => m.losses += 1,
                None => {}
            }
            m.found_last = score.is_some();
        }
        self.frames += 1;
    }

    /// Adds one frame's markers reported missing because a spot touched them (call
    /// with [`TrackQuality::record`]'s frame).
    pub fn record_spotted(&mut self, spotted: impl IntoIterator<Item = bool>) {
        for (m, s) in self.markers.iter_mut().zip(spotted) {
            m.spotted += s as usize;
        }
    }

    /// Positions reported missing because a spot touched the marker.
    pub fn spotted(&self) -> usize {
        self.markers.iter().map(|m| m.spotted).sum()
    }

    /// Fraction of frames marker `j` was found in (0 with no frames).
    pub fn found_fraction(&self, j: usize) -> f64 {
        self.markers
            .get(j)
            .map_or(0.0, |m| m.found as f64 / self.frames.max(1) as f64)
    }

    /// Fraction of all marker positions found.
    pub fn overall_found_fraction(&self) -> f64 {
        let found: usize = self.markers.iter().map(|m| m.found).sum();
        found as f64 / (self.frames * self.markers.len()).max(1) as f64
    }

    /// Mean NCC over every found position (NaN when none).
    pub fn overall_mean_ncc(&self) -> f64 {
        let found: usize = self.markers.iter().map(|m| m.found).sum();
        let sum: f64 = self.markers.iter().map(|m| m.ncc_sum).sum();
        if found == 0 {
            f64::NAN
        } else {
            sum / found as f64
        }
    }

    /// Loss events of every marker.
    pub fn losses(&self) -> usize {
        self.markers.iter().map(|m| m.losses).sum()
    }
}

/// Header of `tracking_quality.csv`.
pub const QUALITY_HEADER: &str =
    "camera,marker,frames,found,found_fraction,mean_ncc,loss_events,missing_for_spot";

/// Writes `tracking_quality.csv` atomically: one row per camera and marker.
pub fn write_quality(path: &Path, cameras: &[(String, TrackQuality)]) -> std::io::Result<()> {
    let mut file = AtomicFile::create(path)?;
    writeln!(file, "{QUALITY_HEADER}")?;
    for (name, q) in cameras {
        for (j, m) in q.markers.iter().enumerate() {
            writeln!(
                file,
                "{name},{j},{},{},{:.5},{:.5},{},{}",
                q.frames,
                m.found,
                q.found_fraction(j),
                m.mean_ncc(),
                m.losses,
                m.spotted
            )?;
        }
    }
    file.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_found_frames_scores_and_losses() {
        let mut q = TrackQuality::new(2);
        q.record([Some(0.9), None]);
        q.record([None, None]);
        q.record([Some(0.7), Some(0.5)]);
        q.record([None, Some(0.7)]);
        assert_eq!(q.frames, 4);
        assert_eq!((q.markers[0].found, q.markers[0].losses), (2, 2));
        assert_eq!((q.markers[1].found, q.markers[1].losses), (2, 0));
        assert!((q.markers[0].mean_ncc() - 0.8).abs() < 1e-12);
        assert_eq!(q.found_fraction(1), 0.5);
        assert_eq!(q.found_fraction(7), 0.0);
        assert_eq!(q.overall_found_fraction(), 0.5);
        assert!((q.overall_mean_ncc() - 0.7).abs() < 1e-12);
        assert_eq!(q.losses(), 2);
        q.record_spotted([false, true]);
        q.record_spotted([false, true]);
        assert_eq!((q.markers[0].spotted, q.spotted()), (0, 2));
        assert!(TrackQuality::new(3).overall_mean_ncc().is_nan());
    }
}

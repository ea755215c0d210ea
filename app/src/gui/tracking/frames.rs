//! Frames of the session's cameras, read and uploaded on demand: each camera's folder
//! is listed once, and a few frames are kept as textures.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use egui::{Context, TextureHandle};
use oscilens_core::events::to_frames::EventFrameOptions;
use oscilens_core::frames::FrameSource;
use oscilens_core::imgproc::GrayImage;

/// A loaded frame of a camera.
pub struct LoadedFrame {
    /// Its grey levels.
    pub image: GrayImage,
    /// The same, on the GPU (averaged down where the frame is larger than a texture).
    pub texture: TextureHandle,
    /// The grey level the texture shows white.
    pub white: f32,
    /// Frames in the camera's folder.
    pub count: usize,
    /// Made from events: no optical image to snap a click on.
    pub made_from_events: bool,
    /// Bits per stored sample.
    pub bit_depth: u8,
}

/// Most frames kept loaded.
const MAX_LOADED: usize = 12;

/// Frames read so far, by folder and index; errors are kept to be shown.
#[derive(Default)]
pub struct FrameCache {
    frames: HashMap<(PathBuf, usize), Result<LoadedFrame, String>>,
    folders: HashMap<PathBuf, Result<Box<dyn FrameSource>, String>>,
    /// How frames are made from event recordings.
    events: EventFrameOptions,
}

impl FrameCache {
    /// Makes the frames of event recordings as `events` says from now on (what was
    /// read the other way is forgotten).
    pub fn set_event_frames(&mut self, events: EventFrameOptions) {
        if self.events != events {
            self.events = events;
            self.frames.clear();
            self.folders.clear();
        }
    }

    /// Frame `index` of the camera whose frames are in `folder`, read and uploaded
    /// once.
    pub fn get(
        &mut self,
        ctx: &Context,
        folder: &Path,
        index: usize,
    ) -> &Result<LoadedFrame, String> {
        let key = (folder.to_path_buf(), index);
        if self.frames.len() > MAX_LOADED && !self.frames.contains_key(&key) {
            self.frames.clear();
        }
        let folders = &mut self.folders;
        self.frames.entry(key).or_insert_with(|| {
            let source = folders
                .entry(folder.to_path_buf())
                .or_insert_with(|| {
                    oscilens_core::frames::open_with(folder, self.events).map_err(|e| e.to_string())
                })
                .as_mut()
                .map_err(|e| e.clone())?;
            let image = source.read(index).map_err(|e| e.to_string())?;
            let white = brightest(&image);
            let texture = grey_texture_to(
                ctx,
                &format!("frame {index} of {}", folder.display()),
                &image,
                white,
            );
            Ok(LoadedFrame {
                image,
                texture,
                white,
                count: source.frames(),
                made_from_events: source.made_from_events(),
                bit_depth: source.bit_depth(),
            })
        })
    }
}

/// Uploads grey levels as a texture, scaled so that the brightest is white; an image
/// wider or taller than the GPU's largest texture (2048 px with OpenGL on llvmpipe: a
/// 2560 × 720 side-by-side frame) is averaged down by the smallest whole factor that
/// fits — whoever draws it maps pixels by the image's size, not the texture's.
pub fn grey_texture(ctx: &Context, name: &str, image: &GrayImage) -> TextureHandle {
    grey_texture_to(ctx, name, image, brightest(image))
}

/// The brightest grey level of `image` (1 at least).
fn brightest(image: &GrayImage) -> f32 {
    image.data().iter().cloned().fold(1.0f32, f32::max)
}

/// The `side` × `side` pixels of `image` from (`x0`, `y0`) at full resolution (pixels
/// outside the image black), scaled as the frame's texture (`white` shown white): the
/// magnifier's source where the frame's texture is averaged down.
pub fn crop_texture(
    ctx: &Context,
    image: &GrayImage,
    (x0, y0): (i64, i64),
    side: usize,
    white: f32,
) -> TextureHandle {
    let grey = crop_grey(image, (x0, y0), side, white);
    let colour = egui::ColorImage::from_gray([side, side], &grey);
    ctx.load_texture("magnifier crop", colour, egui::TextureOptions::NEAREST)
}

/// The 8-bit grey levels of [`crop_texture`], row by row.
fn crop_grey(image: &GrayImage, (x0, y0): (i64, i64), side: usize, white: f32) -> Vec<u8> {
    let (w, h) = (image.width() as i64, image.height() as i64);
    (0..side * side)
        .map(|i| {
            let (x, y) = (x0 + (i % side) as i64, y0 + (i / side) as i64);
            if x < 0 || y < 0 || x >= w || y >= h {
                return 0;
            }
            let v = image.get(x as usize, y as usize) / white.max(1e-6) * 255.0;
            v.round().clamp(0.0, 255.0) as u8
        })
        .collect()
}

/// As [`grey_texture`], `white` the grey level shown white (e.g. the bit depth's
/// full scale).
pub fn grey_texture_to(ctx: &Context, name: &str, image: &GrayImage, white: f32) -> TextureHandle {
    let max = white.max(1e-6);
    let (w, h) = (image.width(), image.height());
    let side = ctx.input(|i| i.max_texture_side).max(1);
    let k = w.max(h).div_ceil(side).max(1);
    let (tw, th) = (w.div_ceil(k), h.div_ceil(k));
    let grey: Vec<u8> = (0..tw * th)
        .map(|i| {
            let (x0, y0) = ((i % tw) * k, (i / tw) * k);
            let (mut sum, mut n) = (0.0, 0);
            for y in y0..(y0 + k).min(h) {
                for x in x0..(x0 + k).min(w) {
                    sum += image.get(x, y);
                    n += 1;
                }
            }
            (sum / n as f32 / max * 255.0).round().clamp(0.0, 255.0) as u8
        })
        .collect();
    let colour = egui::ColorImage::from_gray([tw, th], &grey);
    ctx.load_texture(name, colour, egui::TextureOptions::NEAREST)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_magnifiers_crop_holds_the_frames_own_pixels() {
        // A 3000 px wide frame (wider than a 2048 px texture) with one bright pixel.
        let mut image = GrayImage::from_fn(3000, 4, |_, _| 10.0);
        image.set(2500, 1, 200.0);
        let crop = crop_grey(&image, (2499, 0), 3, 200.0);
        // Row 1, column 1 of the crop is the bright pixel, at full resolution.
        assert_eq!(crop[3 + 1], 255);
        assert_eq!(crop[3], (10.0f32 / 200.0 * 255.0).round() as u8);
        // Beyond the frame's edge: black.
        let edge = crop_grey(&image, (2998, 2), 3, 200.0);
        assert_eq!(&edge[6..], &[0, 0, 0], "row 4 is outside the 4-row frame");
        assert_eq!(edge[2], 0, "column 3000 is outside");
    }
}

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
    /// The same, on the GPU.
    pub texture: TextureHandle,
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
            let texture = grey_texture(
                ctx,
                &format!("frame {index} of {}", folder.display()),
                &image,
            );
            Ok(LoadedFrame {
                image,
                texture,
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
    let max = image.data().iter().cloned().fold(1.0f32, f32::max);
    grey_texture_to(ctx, name, image, max)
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

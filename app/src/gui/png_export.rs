//! Saving a region of a rendered frame as a PNG (8-bit RGBA), written atomically.

use std::path::Path;

use egui::{ColorImage, Rect};

/// Crops `rect` (points) out of a frame rendered at `pixels_per_point` and writes it
/// to `path` as PNG.
pub fn save_region(
    image: &ColorImage,
    rect: Rect,
    pixels_per_point: f32,
    path: &Path,
) -> Result<(), String> {
    let [w, h] = image.size;
    let x0 = ((rect.min.x * pixels_per_point).round().max(0.0) as usize).min(w);
    let y0 = ((rect.min.y * pixels_per_point).round().max(0.0) as usize).min(h);
    let x1 = ((rect.max.x * pixels_per_point).round().max(0.0) as usize).min(w);
    let y1 = ((rect.max.y * pixels_per_point).round().max(0.0) as usize).min(h);
    if x1 <= x0 || y1 <= y0 {
        return Err(format!(
            "the region {rect:?} lies outside the {w}×{h} frame"
        ));
    }
    let mut rgba = Vec::with_capacity((x1 - x0) * (y1 - y0) * 4);
    for y in y0..y1 {
        for p in &image.pixels[y * w + x0..y * w + x1] {
            rgba.extend_from_slice(&p.to_array());
        }
    }
    let mut bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut bytes, (x1 - x0) as u32, (y1 - y0) as u32);
        encoder.set_color(png::ColorType::Rgba);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
        writer.write_image_data(&rgba).map_err(|e| e.to_string())?;
    }
    oscilens_core::report::write_atomic(path, &bytes)
        .map_err(|e| format!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crops_the_region_at_the_pixel_scale() {
        let mut image = ColorImage::filled([40, 30], egui::Color32::BLACK);
        image.pixels[10 * 40 + 20] = egui::Color32::RED;
        let path = std::env::temp_dir().join(format!("oscilens-png-{}.png", std::process::id()));
        // 10×5 points at 2 px per point: pixels x 10..30, y 10..20.
        save_region(
            &image,
            Rect::from_min_size(egui::pos2(5.0, 5.0), egui::vec2(10.0, 5.0)),
            2.0,
            &path,
        )
        .unwrap();
        let decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (20, 10));
        // Pixel (20, 10) of the frame is pixel (10, 0) of the crop.
        assert_eq!(
            &buf[10 * 4..10 * 4 + 4],
            &[255, 0, 0, 255],
            "the red pixel at (20, 10)"
        );
        assert!(
            save_region(
                &image,
                Rect::from_min_size(egui::pos2(100.0, 100.0), egui::vec2(5.0, 5.0)),
                1.0,
                &path
            )
            .is_err()
        );
    }
}

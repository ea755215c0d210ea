//! Grey images and the operations the trackers need: an owned image and borrowed views
//! (`image`), bilinear and bicubic sampling (`sample`), cubic B-spline interpolation from
//! prefiltered coefficients with its gradient (`bspline`), PNG reading and writing at 8
//! and 16 bits (`io`), and one marker's extraction from an over-exposed or cluttered
//! scene (`preprocess`: threshold, morphology, components, centroid), and linear
//! Eulerian motion magnification (`magnify`), and uneven lighting divided out of a
//! target's photo (`flat_field`).
//!
//! Pixel convention, as everywhere in Oscilens: (0, 0) is the centre of the top-left
//! pixel, x grows to the right and y downwards; pixel (i, j) covers
//! [i − ½, i + ½] × [j − ½, j + ½]. Intensities are grey levels of the source bit
//! depth, stored as f32.

pub mod bspline;
pub mod filter;
pub mod flat_field;
pub mod image;
pub mod io;
pub mod magnify;
pub mod phase_magnify;
pub mod preprocess;
pub mod sample;

pub use image::{GrayImage, ImageView};
pub use io::{BitDepth, IMAGE_EXTENSIONS, ImageError, read_image, read_png, read_tiff, write_png};

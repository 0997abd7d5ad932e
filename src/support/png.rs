//! PNG files: the crate's one PNG writer. Rows of 8-bit pixels (RGB or grey),
//! row-major, `y` down, encoded with the `image` crate's default settings and
//! written atomically ([`super::output::write_atomically`]): never a half-written
//! file, and the same pixels give the same bytes.

use super::output::write_atomically;
use crate::{Error, Result};
use std::path::Path;

/// The pixel layouts written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PngPixels {
    /// Three bytes per pixel, red, green, blue.
    Rgb8,
    /// One byte per pixel.
    Grey8,
}

/// Write `pixels` (`width × height` pixels of `layout`) to `path` as a PNG.
pub fn write_png(
    path: &Path,
    width: u32,
    height: u32,
    pixels: &[u8],
    layout: PngPixels,
) -> Result<()> {
    use image::ImageEncoder;
    let (colour, channels) = match layout {
        PngPixels::Rgb8 => (image::ExtendedColorType::Rgb8, 3),
        PngPixels::Grey8 => (image::ExtendedColorType::L8, 1),
    };
    if pixels.len() != width as usize * height as usize * channels {
        return Err(Error::runtime(format!(
            "{}: {} bytes do not make a {width}×{height} image",
            path.display(),
            pixels.len()
        )));
    }
    write_atomically(path, |file| {
        image::codecs::png::PngEncoder::new(std::io::BufWriter::new(file))
            .write_image(pixels, width, height, colour)
            .map_err(|e| Error::runtime(format!("{}: cannot write PNG: {e}", path.display())))
    })
}

//! Small image tools for the report: 8-bit sRGB images (the film's encoder,
//! [`crate::render::film::to_srgb8`]), colour maps, panels, PNG files.
//!
//! Conventions: linear RGB images are `[f32; 3]` per pixel, row-major, row 0 at the
//! top. PNGs are 8-bit sRGB; a linear value `v` is shown as `encode(exposure · v)`
//! clamped to [0, 1] (the exposure is stated in the report). Scalar fields (raw
//! network output, error maps) are shown through a colour map over a stated range.

use crate::render::film::to_srgb8;
use crate::support::png::{write_png, PngPixels};
use crate::Result;
use std::path::Path;

/// An 8-bit sRGB image, row-major, three bytes per pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct Rgb8Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height × 3` bytes.
    pub data: Vec<u8>,
}

impl Rgb8Image {
    /// A `width × height` image filled with `colour`.
    pub fn filled(width: u32, height: u32, colour: [u8; 3]) -> Self {
        let mut data = Vec::with_capacity((width * height * 3) as usize);
        for _ in 0..width * height {
            data.extend_from_slice(&colour);
        }
        Rgb8Image {
            width,
            height,
            data,
        }
    }

    /// Colour of pixel `(x, y)`.
    pub fn get(&self, x: u32, y: u32) -> [u8; 3] {
        let i = ((y * self.width + x) * 3) as usize;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// Set pixel `(x, y)`.
    pub fn set(&mut self, x: u32, y: u32, colour: [u8; 3]) {
        let i = ((y * self.width + x) * 3) as usize;
        self.data[i..i + 3].copy_from_slice(&colour);
    }

    /// Copy `tile` into this image with its top-left corner at `(x, y)` (clipped).
    pub fn paste(&mut self, tile: &Rgb8Image, x: u32, y: u32) {
        for ty in 0..tile.height {
            for tx in 0..tile.width {
                if x + tx < self.width && y + ty < self.height {
                    self.set(x + tx, y + ty, tile.get(tx, ty));
                }
            }
        }
    }

    /// Write a PNG atomically (never a half-written file).
    pub fn write_png(&self, path: &Path) -> Result<()> {
        write_png(path, self.width, self.height, &self.data, PngPixels::Rgb8)
    }
}

/// Lay `tiles` out in a grid of `columns` columns with `gap` pixels of white between.
pub fn grid(tiles: &[Rgb8Image], columns: usize, gap: u32) -> Rgb8Image {
    if tiles.is_empty() || columns == 0 {
        return Rgb8Image::filled(1, 1, [255; 3]);
    }
    let cell_w = tiles.iter().map(|t| t.width).max().unwrap_or(1);
    let cell_h = tiles.iter().map(|t| t.height).max().unwrap_or(1);
    let rows = tiles.len().div_ceil(columns) as u32;
    let columns = columns.min(tiles.len()) as u32;
    let mut canvas = Rgb8Image::filled(
        columns * cell_w + (columns - 1) * gap,
        rows * cell_h + (rows - 1) * gap,
        [255; 3],
    );
    for (index, tile) in tiles.iter().enumerate() {
        let column = index as u32 % columns;
        let row = index as u32 / columns;
        canvas.paste(tile, column * (cell_w + gap), row * (cell_h + gap));
    }
    canvas
}

/// A linear RGB film as 8-bit sRGB with the linear factor `exposure` applied
/// ([`to_srgb8`]).
pub fn linear_to_srgb8(width: u32, height: u32, rgb: &[[f32; 3]], exposure: f32) -> Rgb8Image {
    assert_eq!(
        rgb.len(),
        (width * height) as usize,
        "one pixel per position"
    );
    Rgb8Image {
        width,
        height,
        data: to_srgb8(rgb, exposure),
    }
}

/// A colour map: piecewise-linear through evenly spaced sRGB stops.
#[derive(Clone, Copy, Debug)]
pub struct ColourMap(&'static [[u8; 3]]);

/// Viridis (perceptually uniform; for the raw network output σ(z) ∈ [0, 1]).
pub const VIRIDIS: ColourMap = ColourMap(&[
    [68, 1, 84],
    [72, 40, 120],
    [62, 74, 137],
    [49, 104, 142],
    [38, 130, 142],
    [31, 158, 137],
    [53, 183, 121],
    [110, 206, 88],
    [181, 222, 43],
    [253, 231, 37],
]);

/// Magma (for error heat maps).
pub const MAGMA: ColourMap = ColourMap(&[
    [0, 0, 4],
    [28, 16, 68],
    [79, 18, 123],
    [129, 37, 129],
    [181, 54, 122],
    [229, 80, 100],
    [251, 135, 97],
    [254, 194, 135],
    [252, 253, 191],
]);

impl ColourMap {
    /// Colour of `value` on `[low, high]` (clamped); NaN is shown mid-grey.
    pub fn colour(&self, value: f32, low: f32, high: f32) -> [u8; 3] {
        if value.is_nan() {
            return [128, 128, 128];
        }
        // Position t on the stops' scale, then linear between stops i and i + 1.
        let stops = self.0;
        let span = if high > low { high - low } else { 1.0 };
        let t = ((value - low) / span).clamp(0.0, 1.0) * (stops.len() - 1) as f32;
        let i = (t.floor() as usize).min(stops.len() - 2);
        let f = t - i as f32;
        let mut out = [0u8; 3];
        for c in 0..3 {
            let a = stops[i][c] as f32;
            let b = stops[i + 1][c] as f32;
            out[c] = (a + f * (b - a) + 0.5) as u8;
        }
        out
    }

    /// A scalar field through this map.
    pub fn apply(&self, width: u32, height: u32, values: &[f32], low: f32, high: f32) -> Rgb8Image {
        assert_eq!(values.len(), (width * height) as usize);
        let mut data = Vec::with_capacity(values.len() * 3);
        for &v in values {
            data.extend_from_slice(&self.colour(v, low, high));
        }
        Rgb8Image {
            width,
            height,
            data,
        }
    }
}

/// A mask image: `reference` filled grey, the boundary of `outlined` drawn red
/// (pixels of `outlined` with a 4-neighbour outside it or on the border).
pub fn outline_over(width: u32, height: u32, reference: &[bool], outlined: &[bool]) -> Rgb8Image {
    let n = (width * height) as usize;
    assert!(reference.len() == n && outlined.len() == n);
    let mut image = Rgb8Image::filled(width, height, [250, 250, 250]);
    let inside = |x: i64, y: i64| {
        x >= 0
            && y >= 0
            && x < width as i64
            && y < height as i64
            && outlined[(y * width as i64 + x) as usize]
    };
    for y in 0..height {
        for x in 0..width {
            let i = (y * width + x) as usize;
            if reference[i] {
                image.set(x, y, [150, 150, 150]);
            }
            let (xi, yi) = (x as i64, y as i64);
            if outlined[i]
                && !(inside(xi - 1, yi)
                    && inside(xi + 1, yi)
                    && inside(xi, yi - 1)
                    && inside(xi, yi + 1))
            {
                image.set(x, y, [220, 20, 30]);
            }
        }
    }
    image
}

/// Nearest-neighbour upscale by an integer factor (small masks read better larger).
pub fn upscale(image: &Rgb8Image, factor: u32) -> Rgb8Image {
    let factor = factor.max(1);
    let mut out = Rgb8Image::filled(image.width * factor, image.height * factor, [0; 3]);
    for y in 0..out.height {
        for x in 0..out.width {
            out.set(x, y, image.get(x / factor, y / factor));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_encoding_matches_the_standard_at_known_points() {
        use crate::render::film::srgb_encode;
        assert_eq!(srgb_encode(0.0), 0.0);
        assert!((srgb_encode(1.0) - 1.0).abs() < 1e-6);
        // 18 % grey encodes to about 0.4613.
        assert!((srgb_encode(0.18) - 0.4613).abs() < 1e-3);
        assert_eq!(srgb_encode(2.0), srgb_encode(1.0));
    }

    #[test]
    fn colour_map_hits_its_end_stops_and_clamps() {
        assert_eq!(VIRIDIS.colour(0.0, 0.0, 1.0), [68, 1, 84]);
        assert_eq!(VIRIDIS.colour(1.0, 0.0, 1.0), [253, 231, 37]);
        assert_eq!(VIRIDIS.colour(-5.0, 0.0, 1.0), [68, 1, 84]);
        assert_eq!(MAGMA.colour(9.0, 0.0, 1.0), [252, 253, 191]);
        assert_eq!(MAGMA.colour(f32::NAN, 0.0, 1.0), [128, 128, 128]);
    }

    #[test]
    fn outline_marks_only_the_boundary_of_a_square() {
        // A 3×3 square in a 5×5 mask: 8 boundary pixels, its centre stays grey.
        let square: Vec<bool> = (0..25)
            .map(|i| (1..4).contains(&(i % 5)) && (1..4).contains(&(i / 5)))
            .collect();
        let image = outline_over(5, 5, &square, &square);
        let red = (0..25)
            .filter(|&i| image.get(i % 5, i / 5) == [220, 20, 30])
            .count();
        assert_eq!(red, 8);
        assert_eq!(image.get(2, 2), [150, 150, 150]);
        assert_eq!(image.get(0, 0), [250, 250, 250]);
    }

    #[test]
    fn grid_places_tiles_with_gaps() {
        let a = Rgb8Image::filled(2, 2, [1, 2, 3]);
        let g = grid(&[a.clone(), a.clone(), a], 2, 1);
        assert_eq!((g.width, g.height), (5, 5));
        assert_eq!(g.get(3, 0), [1, 2, 3]);
        assert_eq!(g.get(2, 0), [255; 3]);
        assert_eq!(g.get(3, 3), [255; 3]);
    }
}

//! Film output and image error metrics.
//!
//! Conventions: images are row-major, `y` down, linear RGB in f32 (`[f32; 3]`
//! per pixel). EXR files hold that linear radiance unchanged (one RGB layer, f32,
//! lossless). PNG files are 8-bit sRGB: each channel is multiplied by the
//! exposure `2^stops` (default 0 stops, scale 1: a white Lambertian surface with
//! irradiance π reads 1.0), clamped to [0, 1], encoded with the sRGB transfer
//! curve (IEC 61966-2-1) and rounded. Every write is atomic (temporary file, then
//! rename): no half-written output.
//!
//! Metrics: the mean squared error is averaged over pixels *and* the three
//! channels, in f64; relative RMSE is RMSE divided by the reference's mean value.

use crate::support::output::write_atomically;
use crate::support::png::{write_png as write_png_pixels, PngPixels};
use crate::{Error, Result};
use std::path::Path;

/// sRGB transfer function (linear in [0, 1] → encoded in [0, 1]).
#[inline]
pub fn srgb_encode(linear: f32) -> f32 {
    let c = linear.clamp(0.0, 1.0);
    // Linear toe below 0.0031308, the 1/2.4 power curve above (they meet there).
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// Encode linear RGB to 8-bit sRGB bytes, each channel multiplied by the linear
/// `exposure` factor (`2^stops` for an exposure in stops) first. NaN reads as 0;
/// ±∞ clamp like every other value.
pub fn to_srgb8(rgb: &[[f32; 3]], exposure: f32) -> Vec<u8> {
    // Expose, clamp and encode, then round to the nearest of 256 levels.
    rgb.iter()
        .flat_map(|pixel| {
            pixel.map(|c| {
                let exposed = if c.is_nan() { 0.0 } else { c * exposure };
                (srgb_encode(exposed) * 255.0 + 0.5) as u8
            })
        })
        .collect()
}

fn check_size(path: &Path, width: u32, height: u32, len: usize) -> Result<()> {
    if width as usize * height as usize != len || len == 0 {
        return Err(Error::runtime(format!(
            "{}: image of {len} pixels does not match {width}×{height}",
            path.display()
        )));
    }
    Ok(())
}

/// Write linear RGB to an OpenEXR file (f32, RLE-compressed 64² tiles, atomically).
/// The tiles are stored in increasing order, so the same pixels give the same
/// bytes however the encoder's threads finish.
pub fn write_exr(path: &Path, width: u32, height: u32, rgb: &[[f32; 3]]) -> Result<()> {
    use exr::prelude::*;
    check_size(path, width, height, rgb.len())?;
    let w = width as usize;
    let channels = SpecificChannels::rgb(|Vec2(x, y): Vec2<usize>| {
        let p = rgb[y * w + x];
        (p[0], p[1], p[2])
    });
    let encoding = Encoding {
        line_order: LineOrder::Increasing,
        ..Encoding::FAST_LOSSLESS
    };
    let image = Image::from_encoded_channels((w, height as usize), encoding, channels);
    write_atomically(path, |file| {
        image
            .write()
            .to_buffered(std::io::BufWriter::new(file))
            .map_err(|e| {
                crate::Error::runtime(format!("{}: cannot write EXR: {e}", path.display()))
            })
    })
}

/// Read the RGB channels of the first layer of an OpenEXR file.
pub fn read_exr(path: &Path) -> Result<(u32, u32, Vec<[f32; 3]>)> {
    use exr::prelude::*;
    let image = read_first_rgba_layer_from_file(
        path,
        |resolution, _| {
            (
                resolution.width(),
                vec![[0.0f32; 3]; resolution.width() * resolution.height()],
            )
        },
        |(width, pixels): &mut (usize, Vec<[f32; 3]>),
         position,
         (r, g, b, _a): (f32, f32, f32, f32)| {
            pixels[position.y() * *width + position.x()] = [r, g, b];
        },
    )
    .map_err(|e| crate::Error::in_file(path, format!("cannot read EXR: {e}")))?;
    let size = image.layer_data.size;
    Ok((
        size.width() as u32,
        size.height() as u32,
        image.layer_data.channel_data.pixels.1,
    ))
}

/// Write 8-bit sRGB PNG with exposure `2^stops` (atomically).
pub fn write_png(
    path: &Path,
    width: u32,
    height: u32,
    rgb: &[[f32; 3]],
    exposure_stops: f32,
) -> Result<()> {
    check_size(path, width, height, rgb.len())?;
    let bytes = to_srgb8(rgb, exposure_stops.exp2());
    write_png_pixels(path, width, height, &bytes, PngPixels::Rgb8)
}

/// Write a single-channel image in [0, 1] as an 8-bit grey PNG (linear, no sRGB
/// curve: a visibility mask of 0.5 is byte 128).
pub fn write_grey_png(path: &Path, width: u32, height: u32, values: &[f32]) -> Result<()> {
    check_size(path, width, height, values.len())?;
    let bytes = values
        .iter()
        .map(|v| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8)
        .collect::<Vec<u8>>();
    write_png_pixels(path, width, height, &bytes, PngPixels::Grey8)
}

/// Write RGB values in [0, 1] as an 8-bit PNG without exposure or sRGB curve
/// (for data such as encoded normals).
pub fn write_data_png(path: &Path, width: u32, height: u32, rgb: &[[f32; 3]]) -> Result<()> {
    check_size(path, width, height, rgb.len())?;
    let bytes = rgb
        .iter()
        .flat_map(|p| p.map(|v| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8))
        .collect::<Vec<u8>>();
    write_png_pixels(path, width, height, &bytes, PngPixels::Rgb8)
}

/// The PNG written beside an EXR: same path with the extension `png`.
pub fn png_beside(path: &Path) -> std::path::PathBuf {
    path.with_extension("png")
}

/// Write `rgb` to `path` as EXR when it ends in `.exr`, else as PNG (exposure `stops`).
pub fn write_image(
    path: &Path,
    width: u32,
    height: u32,
    rgb: &[[f32; 3]],
    exposure_stops: f32,
) -> Result<()> {
    if is_exr(path) {
        write_exr(path, width, height, rgb)
    } else {
        write_png(path, width, height, rgb, exposure_stops)
    }
}

/// True when `path` ends in `.exr` (any case).
pub fn is_exr(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"))
}

/// Mean squared error over pixels and channels (f64). Panics if the lengths differ.
pub fn mean_squared_error(image: &[[f32; 3]], reference: &[[f32; 3]]) -> f64 {
    assert_eq!(image.len(), reference.len(), "images of different sizes");
    if image.is_empty() {
        return 0.0;
    }
    // Each pixel's error is already the mean over its channels: average over pixels.
    let sum: f64 = squared_error_map(image, reference)
        .iter()
        .map(|&e| e as f64)
        .sum();
    sum / image.len() as f64
}

/// Root of [`mean_squared_error`].
pub fn root_mean_squared_error(image: &[[f32; 3]], reference: &[[f32; 3]]) -> f64 {
    mean_squared_error(image, reference).sqrt()
}

/// RMSE divided by the mean of the reference's values (0 when that mean is 0).
pub fn relative_rmse(image: &[[f32; 3]], reference: &[[f32; 3]]) -> f64 {
    // The reference's mean over pixels and channels, in f64.
    let mean: f64 = reference
        .iter()
        .flat_map(|p| p.iter())
        .map(|&c| c as f64)
        .sum::<f64>()
        / (3 * reference.len().max(1)) as f64;
    if mean > 0.0 {
        root_mean_squared_error(image, reference) / mean
    } else {
        0.0
    }
}

/// Per-pixel squared error, averaged over the three channels (for heat maps).
pub fn squared_error_map(image: &[[f32; 3]], reference: &[[f32; 3]]) -> Vec<f32> {
    assert_eq!(image.len(), reference.len(), "images of different sizes");
    image
        .iter()
        .zip(reference)
        .map(|(a, b)| {
            // Σ over channels of the squared difference, in f64, then its mean.
            let d: f64 = (0..3)
                .map(|c| {
                    let e = a[c] as f64 - b[c] as f64;
                    e * e
                })
                .sum();
            (d / 3.0) as f32
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_curve_hits_its_anchor_points() {
        assert_eq!(srgb_encode(0.0), 0.0);
        assert!((srgb_encode(1.0) - 1.0).abs() < 1e-6);
        // The two branches meet at 0.0031308 (value ≈ 0.04045).
        assert!((srgb_encode(0.003_130_8) - 0.040_45).abs() < 1e-4);
        assert!((srgb_encode(0.214_041_14) - 0.5).abs() < 1e-4);
        // 2·2⁻¹ = 1 → 255; 0.5·2⁻¹ = 0.25 → 0.5371 → 137.
        assert_eq!(to_srgb8(&[[2.0, 0.5, 0.0]], 0.5), vec![255, 137, 0]);
    }

    #[test]
    fn metrics_match_hand_computed_values() {
        let a = [[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]];
        let b = [[1.0, 2.0, 0.0], [0.0, 3.0, 0.0]];
        // Squared errors 9/3 and 9/3 per pixel → MSE 3.
        assert!((mean_squared_error(&a, &b) - 3.0).abs() < 1e-12);
        assert!((root_mean_squared_error(&a, &b) - 3f64.sqrt()).abs() < 1e-12);
        assert!((relative_rmse(&a, &b) - 3f64.sqrt() / 1.0).abs() < 1e-12);
        assert_eq!(squared_error_map(&a, &b), vec![3.0, 3.0]);
    }

    #[test]
    fn exr_round_trips_bit_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.exr");
        let rgb: Vec<[f32; 3]> = (0..12)
            .map(|i| [i as f32 * 0.1, 1e-7 * i as f32, 1e4 + i as f32])
            .collect();
        write_exr(&path, 4, 3, &rgb).unwrap();
        let (w, h, back) = read_exr(&path).unwrap();
        assert_eq!((w, h), (4, 3));
        assert_eq!(back, rgb);
        write_png(&png_beside(&path), 4, 3, &rgb, 0.0).unwrap();
        assert!(dir.path().join("x.png").is_file());
    }

    #[test]
    fn exr_files_store_their_tiles_in_order_and_repeat_byte_for_byte() {
        // 300 × 200 is 5 × 4 tiles of 64², compressed in parallel.
        let dir = tempfile::tempdir().unwrap();
        let (width, height) = (300u32, 200u32);
        let rgb: Vec<[f32; 3]> = (0..width * height)
            .map(|i| {
                let f = (i as f32 * 0.618).fract();
                [f, (i % 7) as f32, if i % 3 == 0 { f } else { 0.0 }]
            })
            .collect();
        let paths: Vec<_> = (0..4)
            .map(|i| dir.path().join(format!("{i}.exr")))
            .collect();
        for path in &paths {
            write_exr(path, width, height, &rgb).unwrap();
        }
        let meta = exr::meta::MetaData::read_from_file(&paths[0], false).unwrap();
        assert_eq!(
            meta.headers[0].line_order,
            exr::meta::attribute::LineOrder::Increasing
        );
        let first = std::fs::read(&paths[0]).unwrap();
        for path in &paths[1..] {
            assert_eq!(std::fs::read(path).unwrap(), first, "{}", path.display());
        }
        assert_eq!(read_exr(&paths[0]).unwrap().2, rgb);
    }
}

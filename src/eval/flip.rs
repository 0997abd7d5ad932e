//! FLIP (Andersson et al., 2020), the perceptual image difference, through NVIDIA's
//! reference implementation (the `nv-flip` crate builds its C++ with `cc`).
//!
//! Convention: LDR-FLIP on 8-bit sRGB images, which is what a viewer of the PNGs
//! sees; linear renders are encoded with [`super::image::linear_to_srgb8`] at one
//! stated exposure first. The viewing condition is FLIP's default (0.7 m from a
//! 0.7 m wide monitor of 3840 pixels, about 67 pixels per degree). The result is
//! the mean of the per-pixel FLIP error in [0, 1] and its magma heat map.

use super::image::Rgb8Image;

/// The mean FLIP error and the per-pixel error map.
#[derive(Clone, Debug)]
pub struct FlipResult {
    /// Mean per-pixel error in [0, 1] (0 for identical images).
    pub mean: f32,
    /// Per-pixel error, row-major.
    pub error: Vec<f32>,
}

/// FLIP between a reference and a test image of the same size.
pub fn flip(reference: &Rgb8Image, test: &Rgb8Image) -> FlipResult {
    assert_eq!(
        (reference.width, reference.height),
        (test.width, test.height),
        "images of equal size"
    );
    // The per-pixel LDR-FLIP error map at the default viewing condition, then
    // its mean (FLIP's pooled statistic).
    let a = nv_flip::FlipImageRgb8::with_data(reference.width, reference.height, &reference.data);
    let b = nv_flip::FlipImageRgb8::with_data(test.width, test.height, &test.data);
    let error = nv_flip::flip(a, b, nv_flip::DEFAULT_PIXELS_PER_DEGREE);
    let pool = nv_flip::FlipPool::from_image(&error);
    FlipResult {
        mean: pool.mean(),
        error: error.to_vec(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn half_white(width: u32, height: u32, columns: u32) -> Rgb8Image {
        let mut image = Rgb8Image::filled(width, height, [0; 3]);
        for y in 0..height {
            for x in 0..columns {
                image.set(x, y, [255; 3]);
            }
        }
        image
    }

    #[test]
    fn identical_images_have_zero_error() {
        let image = half_white(32, 32, 13);
        let result = flip(&image, &image);
        assert_eq!(result.mean, 0.0);
        assert!(result.error.iter().all(|&e| e == 0.0));
    }

    #[test]
    fn black_against_white_is_near_the_maximum_error() {
        let black = Rgb8Image::filled(32, 32, [0; 3]);
        let white = Rgb8Image::filled(32, 32, [255; 3]);
        let result = flip(&black, &white);
        assert!(result.mean > 0.9 && result.mean <= 1.0, "{}", result.mean);
    }

    #[test]
    fn error_grows_with_the_area_that_differs_and_stays_local() {
        let black = Rgb8Image::filled(64, 64, [0; 3]);
        let small = flip(&black, &half_white(64, 64, 8)).mean;
        let large = flip(&black, &half_white(64, 64, 32)).mean;
        assert!(0.0 < small && small < large, "{small} {large}");
        // Far from the changed columns the error map is zero.
        let result = flip(&black, &half_white(64, 64, 8));
        assert_eq!(result.error[63], 0.0);
    }
}

//! How far apart two renders are: RMSE, relative RMSE (to the second image's
//! mean), the largest per-channel difference, and how many pixels are equal bit
//! for bit; with a third image, each one's relative RMSE against it (a reference
//! of many more samples), so that a difference can be set against Monte Carlo
//! noise. Pixels differing by more than 1e-4 relative are counted apart: more
//! than the rounding of a sum, so some sample took another path.
//!
//! Run: `cargo run --release --example image_difference -- A.exr B.exr [REFERENCE.exr]`.

use rayvis::render::film::read_exr;
use rayvis::render::{relative_rmse, root_mean_squared_error};
use std::path::Path;

fn load(path: &str) -> (u32, u32, Vec<[f32; 3]>) {
    read_exr(Path::new(path)).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2)
    })
}

fn main() {
    let paths: Vec<String> = std::env::args().skip(1).collect();
    if !(2..=3).contains(&paths.len()) {
        eprintln!("usage: image_difference A.exr B.exr [REFERENCE.exr]");
        std::process::exit(2);
    }
    let images: Vec<_> = paths.iter().map(|p| load(p)).collect();
    if images
        .iter()
        .any(|i| (i.0, i.1) != (images[0].0, images[0].1))
    {
        eprintln!("the images differ in size");
        std::process::exit(2);
    }
    let (a, b) = (&images[0].2, &images[1].2);
    let largest = a
        .iter()
        .zip(b)
        .flat_map(|(p, q)| (0..3).map(move |c| (p[c] - q[c]).abs()))
        .fold(0.0f32, f32::max);
    let equal = a.iter().zip(b).filter(|(p, q)| p == q).count();
    // Pixels that differ by more than f32 rounding of their sums.
    let differing = a
        .iter()
        .zip(b)
        .filter(|(p, q)| (0..3).any(|c| (p[c] - q[c]).abs() > 1e-4 * q[c].abs().max(1e-3)))
        .count();
    println!(
        "A vs B: RMSE {:.4e}, relative RMSE {:.4e}, largest difference {:.4e}, {equal} of {} \
         pixels equal, {differing} differ by more than 1e-4 relative",
        root_mean_squared_error(a, b),
        relative_rmse(a, b),
        largest,
        a.len()
    );
    if let Some((_, _, reference)) = images.get(2) {
        println!(
            "against the reference: A {:.4e}, B {:.4e} (relative RMSE)",
            relative_rmse(a, reference),
            relative_rmse(b, reference)
        );
    }
}

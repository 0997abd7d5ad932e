//! The spp sweep: the RMSE of the unbiased estimator falls as spp^(−1/2), and the
//! sweep writes its table and plot.

mod render_support;

use glam::Vec3;
use rayvis::accel::{build_backend, Backend};
use rayvis::render::sweep::{sweep, write_csv, write_json, write_plot};
use rayvis::render::ShadowBackends;
use render_support::*;

#[test]
fn rmse_falls_as_the_inverse_square_root_of_spp() {
    let scene = sphere_scene(
        vec![sphere_light(Vec3::new(1.0, 0.5, 2.5), 0.7, 4.0)],
        32,
        24,
    );
    let tracer = build_backend(Backend::Brute, &scene.geometry).unwrap();
    let shadows = ShadowBackends::same(tracer.as_ref());
    // Reference at 64× the largest count, so its own noise is negligible.
    let (result, _) = sweep(
        &scene,
        tracer.as_ref(),
        &shadows,
        &[1, 4, 16, 64],
        4096,
        &options(1, 3),
    )
    .unwrap();
    assert!(
        (result.slope_vs_spp + 0.5).abs() < 0.06,
        "slope {} ({:?})",
        result.slope_vs_spp,
        result.rows
    );
    for pair in result.rows.windows(2) {
        assert!(pair[1].rmse < pair[0].rmse * 0.7, "{:?}", result.rows);
    }
    let dir = tempfile::tempdir().unwrap();
    write_csv(&dir.path().join("s.csv"), &result).unwrap();
    write_json(&dir.path().join("s.json"), &result).unwrap();
    write_plot(&dir.path().join("s.png"), std::slice::from_ref(&result)).unwrap();
    let csv = std::fs::read_to_string(dir.path().join("s.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + result.rows.len());
    let png = image::open(dir.path().join("s.png")).unwrap();
    assert_eq!((png.width(), png.height()), (800, 560));
}

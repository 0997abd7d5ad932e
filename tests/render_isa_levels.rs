//! The renderer's lanes give the same image, bit for bit, at every instruction
//! set level this CPU runs (`rayvis::support::isa`): the tiles' loops use only
//! correctly rounded operations, so AVX-512, AVX2 and the baseline must agree.

mod render_support;

use glam::Vec3;
use rayvis::render::RenderOutput;
use rayvis::support::isa::{available_levels, with_isa, Isa};
use rayvis::support::threads::with_threads;
use render_support::{options, point, render_brute, sphere_light, sphere_scene};

/// The render at `level`, in a one-thread pool so that the forced level covers
/// every tile.
fn render_at(level: Isa, lights: Vec<rayvis::scene::Light>) -> RenderOutput {
    let scene = sphere_scene(lights, 40, 28);
    with_threads(1, || {
        with_isa(level, || render_brute(&scene, &options(4, 7)))
    })
    .unwrap()
}

fn bits(output: &RenderOutput) -> Vec<u32> {
    let rgb = output.rgb.iter().flatten();
    let mask = output.visibility_mask.iter().flatten();
    let normals = output.normals.iter().flatten().flatten();
    rgb.chain(mask)
        .chain(normals)
        .map(|v| v.to_bits())
        .collect()
}

#[test]
fn every_level_renders_the_same_bits() {
    let light_sets = [
        vec![point(Vec3::new(1.5, 1.0, 2.0), 20.0)],
        vec![
            sphere_light(Vec3::new(1.5, 1.0, 3.0), 0.5, 8.0),
            point(Vec3::new(-2.0, 0.5, 2.5), 10.0),
        ],
    ];
    for lights in light_sets {
        let baseline = render_at(Isa::Baseline, lights.clone());
        assert!(
            baseline.rgb.iter().flatten().any(|&v| v > 0.0),
            "a lit image"
        );
        for level in available_levels() {
            let output = render_at(level, lights.clone());
            assert!(bits(&output) == bits(&baseline), "{level:?}");
            assert_eq!(output.stats.shadow_rays, baseline.stats.shadow_rays);
        }
    }
}

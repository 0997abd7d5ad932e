//! The same render through Embree, the BVH and brute force: the camera and shadow
//! rays are identical, so the images may differ only on the rare ray that grazes
//! an edge (watertight tests may disagree by an ulp there).

use rayvis::accel::{build_backend, Backend};
use rayvis::render::{relative_rmse, render, RenderOptions, ShadowBackends};
use rayvis::scene::{Scene, SceneOverrides};
use std::path::Path;

fn load(name: &str, radius: f32) -> Scene {
    let mut scene = Scene::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenes")
            .join(name),
        &SceneOverrides {
            light_position: None,
            light_radius: Some(radius),
        },
    )
    .unwrap();
    scene.camera.width = 64;
    scene.camera.height = 48;
    scene
}

#[test]
fn embree_bvh_and_brute_force_render_the_same_image() {
    for (name, radius) in [
        ("sphere.toml", 0.0),
        ("bunny.toml", 0.5),
        ("torus.toml", 0.0),
    ] {
        let scene = load(name, radius);
        let options = RenderOptions {
            spp: 2,
            seed: 4,
            want_mask: true,
            ..RenderOptions::default()
        };
        let outputs: Vec<_> = [Backend::Brute, Backend::Bvh, Backend::Embree]
            .iter()
            .map(|&backend| {
                let tracer = build_backend(backend, &scene.geometry).unwrap();
                render(
                    &scene,
                    tracer.as_ref(),
                    &ShadowBackends::same(tracer.as_ref()),
                    &options,
                )
                .unwrap()
            })
            .collect();
        let reference = &outputs[0];
        assert!(reference.stats.shadow_rays > 0);
        for other in &outputs[1..] {
            let error = relative_rmse(&other.rgb, &reference.rgb);
            assert!(error < 1e-3, "{name}: relative RMSE {error}");
            let mask_a = reference.visibility_mask.as_ref().unwrap();
            let mask_b = other.visibility_mask.as_ref().unwrap();
            let differing = mask_a.iter().zip(mask_b).filter(|(a, b)| a != b).count();
            assert!(
                differing * 200 < mask_a.len(),
                "{name}: {differing} mask pixels differ"
            );
            assert_eq!(
                other.stats.shadow_rays, reference.stats.shadow_rays,
                "{name}"
            );
        }
    }
}

//! `rayvis crosscheck` end to end: JSON summary on the last stdout line with the
//! documented fields, exit 0 without mismatches outside the edge band, exit 2 on bad
//! input; and Embree scenes built from inside a rayon pool (commit moved off it).
//! Needs the `embree` feature (`tests/no_embree.rs` covers the build without it).
#![cfg(feature = "embree")]

use std::process::Command;

fn rayvis(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("rayvis runs")
}

#[test]
fn crosscheck_cube_reports_json_and_succeeds() {
    let output = rayvis(&[
        "crosscheck",
        "scenes/cube.toml",
        "--rays",
        "20000",
        "--seed",
        "3",
        "--threads",
        "2",
        "--json",
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(0), "{stderr}");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let last = stdout.lines().last().expect("a JSON line");
    let value: serde_json::Value = serde_json::from_str(last).expect("valid JSON");
    for field in [
        "rays",
        "mismatches",
        "mismatches_outside_edge_band",
        "embree_mrays_per_s",
        "bvh_mrays_per_s",
        "bvh_over_embree_time",
    ] {
        assert!(value.get(field).is_some(), "missing {field}: {last}");
    }
    assert_eq!(value["occlusion_rays"], 20000);
    assert_eq!(value["mismatches_outside_edge_band"], 0);
    assert!(value["embree_mrays_per_s"].as_f64().unwrap() > 0.0);
}

#[test]
fn crosscheck_bad_input_exits_2() {
    let missing = rayvis(&["crosscheck", "scenes/no_such_scene.toml", "--rays", "10"]);
    assert_eq!(missing.status.code(), Some(2));
    let zero = rayvis(&["crosscheck", "scenes/cube.toml", "--rays", "0"]);
    assert_eq!(zero.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&zero.stderr).contains("--rays"));
    let band = rayvis(&["crosscheck", "scenes/cube.toml", "--edge-band", "-1"]);
    assert_eq!(band.status.code(), Some(2));
}

#[test]
fn embree_builds_inside_a_rayon_pool() {
    use rayon::prelude::*;
    use rayvis::accel::embree::Embree;
    use rayvis::accel::Intersector;
    use rayvis::scene::procedural::icosphere;
    let geometry = icosphere(1.0, 2);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let hits: Vec<bool> = pool.install(|| {
        (0..4)
            .into_par_iter()
            .map(|_| {
                let embree = Embree::build(&geometry).expect("builds inside rayon");
                let ray =
                    rayvis::geometry::Ray::new(glam::Vec3::new(0.0, 0.0, 3.0), -glam::Vec3::Z);
                embree.intersect(&ray).is_some()
            })
            .collect()
    });
    assert_eq!(hits, vec![true; 4]);
}

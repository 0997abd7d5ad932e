//! `rayvis bench --json` through the binary on a tiny query set: the object has
//! every section's keys, the rates are positive and consistent with each other,
//! and the render section names its back ends.

use std::process::Command;

fn bench(args: &[&str]) -> serde_json::Value {
    let output = Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .arg("bench")
        .args(args)
        .output()
        .expect("run rayvis");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_str(stdout.lines().last().expect("a JSON line")).expect("valid JSON")
}

#[test]
fn bench_json_has_every_section() {
    let summary = bench(&[
        "scenes/sphere.toml",
        "--rays",
        "4000",
        "--repeats",
        "1",
        "--threads",
        "1",
        "--json",
    ]);
    assert_eq!(summary["rays"], 4000);
    let scene = &summary["scenes"][0];
    assert_eq!(scene["scene"], "scenes/sphere.toml");
    let one_thread = &scene["backends_one_thread"];
    let ratio = one_thread["bvh_over_embree_single_time"].as_f64().unwrap();
    assert!(ratio > 0.0 && ratio.is_finite(), "{one_thread}");
    let threaded = &scene["threaded"];
    let reference = threaded["reference"].as_str().unwrap();
    let expected = if cfg!(feature = "embree") {
        "embree"
    } else {
        "bvh"
    };
    assert_eq!(reference, expected);
    let (samples, raw) = (
        threaded["samples_per_s"].as_f64().unwrap(),
        threaded["raw_reference_rays_per_s"].as_f64().unwrap(),
    );
    let over = threaded["samples_over_raw"].as_f64().unwrap();
    assert!((over - samples / raw).abs() < 1e-9 * over.abs().max(1.0));
    for key in [reference, "bvh", "neural"] {
        let ns = threaded["query_ns"][key].as_f64().unwrap();
        assert!(ns > 0.0 && ns.is_finite(), "query_ns.{key} = {ns}");
    }
    // One `neural_<preset>` per preset `rayvis train --help` lists; the thesis's is `neural`.
    for name in rayvis::nn::preset::PresetName::ALL {
        let key = format!("neural_{}", name.as_str());
        let ns = threaded["query_ns"][&key].as_f64();
        assert!(
            ns.is_some_and(|ns| ns > 0.0 && ns.is_finite()),
            "query_ns.{key} = {ns:?}"
        );
    }
    assert_eq!(
        threaded["query_ns"]["neural_thesis"].as_f64(),
        threaded["query_ns"]["neural"].as_f64()
    );
    let renders = threaded["render"].as_array().unwrap();
    let names: Vec<&str> = renders
        .iter()
        .map(|r| r["visibility"].as_str().unwrap())
        .collect();
    let expected: &[&str] = if cfg!(feature = "embree") {
        &["embree", "bvh"]
    } else {
        &["bvh"]
    };
    assert_eq!(names, expected);
    assert!(renders
        .iter()
        .all(|r| r["camera_samples_per_s"].as_f64().unwrap() > 0.0));
}

#[test]
fn no_render_leaves_the_render_section_null() {
    let summary = bench(&[
        "scenes/sphere.toml",
        "--rays",
        "2000",
        "--repeats",
        "1",
        "--threads",
        "1",
        "--no-render",
        "--json",
    ]);
    assert!(summary["scenes"][0]["threaded"]["render"].is_null());
}

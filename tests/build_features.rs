//! The two builds, through the binary. With the `embree` feature (the default) the
//! binary links `libembree3`; without it (`cargo test --no-default-features`) it
//! links no Embree, every command runs on the BVH (the ground truth then), and each
//! request for Embree (`--backend embree`, `--visibility embree`, `crosscheck`) is
//! refused with exit code 2 and a message saying that this build has no Embree.

use std::process::{Command, Output};

#[cfg(not(feature = "embree"))]
fn rayvis(arguments: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .args(arguments)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("rayvis runs")
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// The shared libraries `ldd` lists for the binary under test.
fn linked_libraries() -> String {
    let output = Command::new("ldd")
        .arg(env!("CARGO_BIN_EXE_rayvis"))
        .output()
        .expect("ldd runs");
    assert!(output.status.success(), "ldd failed: {}", stderr(&output));
    String::from_utf8_lossy(&output.stdout).into_owned()
}

#[test]
#[cfg(feature = "embree")]
fn the_default_build_links_embree() {
    let libraries = linked_libraries();
    assert!(libraries.contains("libembree3"), "{libraries}");
}

#[test]
#[cfg(not(feature = "embree"))]
fn the_build_without_embree_links_no_embree() {
    let libraries = linked_libraries();
    assert!(!libraries.contains("embree"), "{libraries}");
    assert!(
        libraries.contains("libc.so"),
        "ldd listed nothing: {libraries}"
    );
}

/// Exit 2, the build-without-Embree message, and no file left in `dir`.
#[cfg(not(feature = "embree"))]
fn assert_refused(dir: &std::path::Path, arguments: &[&str], needle: &str) {
    let output = rayvis(arguments);
    let message = stderr(&output);
    assert_eq!(output.status.code(), Some(2), "{arguments:?}: {message}");
    assert!(
        message.contains("built without Embree") && message.contains(needle),
        "{arguments:?}: {message}"
    );
    assert_eq!(std::fs::read_dir(dir).unwrap().count(), 0, "{arguments:?}");
}

#[test]
#[cfg(not(feature = "embree"))]
fn embree_requests_are_refused_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let (npz, exr, run) = (out("d.npz"), out("r.exr"), out("run"));
    let sample = [
        "sample",
        "scenes/cube.toml",
        "-n",
        "100",
        "-o",
        &npz,
        "--backend",
        "embree",
    ];
    assert_refused(dir.path(), &sample, "--backend bvh");
    let render = [
        "render",
        "scenes/cube.toml",
        "-o",
        &exr,
        "--visibility",
        "embree",
    ];
    assert_refused(dir.path(), &render, "--visibility bvh");
    let train = [
        "train",
        "scenes/cube.toml",
        "-o",
        &run,
        "--backend",
        "embree",
        "--epochs",
        "1",
    ];
    assert_refused(dir.path(), &train, "--backend bvh");
    let crosscheck = ["crosscheck", "scenes/cube.toml", "--rays", "100"];
    assert_refused(dir.path(), &crosscheck, "crosscheck compares Embree");
}

#[test]
#[cfg(not(feature = "embree"))]
fn commands_run_on_the_bvh_without_embree() {
    let dir = tempfile::tempdir().unwrap();
    let npz = dir.path().join("d.npz");
    let output = rayvis(&[
        "sample",
        "scenes/cube.toml",
        "-n",
        "5000",
        "-o",
        npz.to_str().unwrap(),
        "--threads",
        "1",
        "--json",
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let summary: serde_json::Value = serde_json::from_str(
        String::from_utf8_lossy(&output.stdout)
            .lines()
            .last()
            .unwrap(),
    )
    .unwrap();
    assert_eq!(summary["backend"], "bvh", "{summary}");
    assert!(npz.is_file());

    let exr = dir.path().join("r.exr");
    let output = rayvis(&[
        "render",
        "scenes/cube.toml",
        "-o",
        exr.to_str().unwrap(),
        "--width",
        "32",
        "--height",
        "24",
        "--spp",
        "1",
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    assert!(exr.is_file());

    let output = rayvis(&[
        "bench",
        "scenes/cube.toml",
        "--rays",
        "4096",
        "--repeats",
        "1",
        "--no-render",
        "--threads",
        "1",
        "--json",
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let bench: serde_json::Value = serde_json::from_str(
        String::from_utf8_lossy(&output.stdout)
            .lines()
            .last()
            .unwrap(),
    )
    .unwrap();
    let scene = &bench["scenes"][0];
    assert!(
        scene["backends_one_thread"]["bvh_mrays_per_s"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    assert!(scene["backends_one_thread"]["embree_single_mrays_per_s"].is_null());
    assert_eq!(scene["threaded"]["reference"], "bvh");
}

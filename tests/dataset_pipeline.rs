//! The dataset pipeline end to end at library level: written files read back,
//! labels against a closed form, byte-identical output for any thread count, and
//! shards that concatenate to the unsharded arrays.
//!
//! The occluder is one analytic sphere (brute-force back end), so the label of
//! every ray has a closed form: the ray's line passes within the sphere's radius
//! of its centre, ahead of the origin.

use glam::Vec3;
use rayvis::accel::Backend;
use rayvis::dataset::job::{run_sample_job, SampleJob, LABEL_CONVENTION};
use rayvis::dataset::npz::read_npz;
use rayvis::dataset::write::Shard;
use rayvis::scene::{DirectionSampler, Geometry, RadialLaw, SamplingParams, Sphere};
use rayvis::support::threads::with_threads;
use std::path::Path;

const RADIUS: f32 = 0.8;

fn geometry() -> Geometry {
    Geometry {
        spheres: vec![Sphere {
            center: Vec3::ZERO,
            radius: RADIUS,
        }],
        ..Default::default()
    }
}

fn job(out: &Path, total: u64, shard: Shard) -> SampleJob {
    SampleJob {
        scene_name: "sphere".into(),
        scene_hash: "0123abcd".into(),
        params: SamplingParams {
            alpha: 0.25,
            r_min: 1.0,
            r_max: 7.0,
            radial: RadialLaw::Uniform,
            sampler: DirectionSampler::Cone,
        },
        total_samples: total,
        seed: 1234,
        shard,
        backend: Backend::Brute,
        measure_raw: false,
        out: out.to_path_buf(),
    }
}

fn run(job: &SampleJob, threads: usize) -> rayvis::dataset::job::SampleSummary {
    with_threads(threads, || run_sample_job(job, &geometry(), &|_| {}))
        .unwrap()
        .unwrap()
}

/// N not a multiple of the block or chunk size, so shards start mid-block.
const TOTAL: u64 = 3 * 4096 + 1001;

#[test]
fn labels_match_the_closed_form_and_metadata_is_complete() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.npz");
    let summary = run(&job(&out, TOTAL, Shard::WHOLE), 2);
    let data = read_npz(&out).unwrap();
    assert_eq!(data.y.len() as u64, TOTAL);
    let mut occluded = 0;
    for (row, &label) in data.x.chunks_exact(6).zip(&data.y) {
        let p = Vec3::from_slice(&row[..3]);
        let w = Vec3::from_slice(&row[3..]);
        let t = -p.dot(w);
        let miss2 = (p + t * w).length_squared() - RADIUS * RADIUS;
        // Skip rays that graze the sphere within rounding.
        if miss2.abs() > 1e-4 {
            assert_eq!(label, (t > 0.0 && miss2 < 0.0) as u8, "row {row:?}");
        }
        occluded += label as u64;
    }
    assert_eq!(summary.balance.occluded, occluded);
    let meta = &data.meta;
    assert_eq!(meta["label_convention"], LABEL_CONVENTION);
    assert_eq!(meta["format_version"], 1);
    assert_eq!(meta["scene_content_hash"], "0123abcd");
    assert_eq!(meta["seed"], 1234);
    assert_eq!(meta["sampling"]["r_max"], 7.0);
    assert_eq!(meta["sampling"]["radial"], "uniform");
    assert_eq!(meta["sampling"]["sampler"], "cone");
    assert_eq!(meta["shard"]["count"], 1);
    assert_eq!(meta["rows"], TOTAL);
    let fraction = meta["occluded_fraction"].as_f64().unwrap();
    assert!((fraction - occluded as f64 / TOTAL as f64).abs() < 1e-12);
    let band_total: u64 = summary.balance.bands.iter().map(|b| b.samples).sum();
    assert_eq!(band_total, TOTAL);
}

#[test]
fn same_seed_gives_identical_bytes_on_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.npz");
    let b = dir.path().join("b.npz");
    run(&job(&a, TOTAL, Shard::WHOLE), 1);
    run(&job(&b, TOTAL, Shard::WHOLE), 2);
    // Whole files, metadata included, are identical (fixed zip timestamps).
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

#[test]
fn shards_concatenate_to_the_unsharded_arrays() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole.npz");
    run(&job(&whole, TOTAL, Shard::WHOLE), 2);
    let whole = read_npz(&whole).unwrap();
    let count = 3;
    let mut x = Vec::new();
    let mut y = Vec::new();
    for index in 0..count {
        let path = dir.path().join(format!("part{index}.npz"));
        let shard = Shard { index, count };
        let summary = run(&job(&path, TOTAL, shard), 1 + index as usize % 2);
        let part = read_npz(&path).unwrap();
        assert_eq!(summary.first_row, shard.rows(TOTAL).start);
        assert_eq!(part.meta["shard"]["first_row"], summary.first_row);
        x.extend_from_slice(&part.x);
        y.extend_from_slice(&part.y);
    }
    assert_eq!(x, whole.x);
    assert_eq!(y, whole.y);
}

#[test]
fn a_failed_write_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.npz");
    let error = with_threads(1, || {
        run_sample_job(&job(&out, 0, Shard::WHOLE), &geometry(), &|_| {})
    })
    .unwrap()
    .unwrap_err();
    assert_eq!(error.exit_code(), 2);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

/// Optional: numpy itself opens the file. Runs when `$RAYVIS_PYTHON` (default
/// `python3`) can import numpy, and says so on stderr when it cannot; the
/// Rust-side reader checks above do not depend on it.
#[test]
fn numpy_load_opens_the_file_when_numpy_is_installed() {
    let python = std::env::var("RAYVIS_PYTHON").unwrap_or_else(|_| "python3".into());
    let has_numpy = std::process::Command::new(&python)
        .args(["-c", "import numpy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !has_numpy {
        eprintln!("skipped: {python} cannot import numpy (set RAYVIS_PYTHON)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.npz");
    run(&job(&out, TOTAL, Shard { index: 1, count: 2 }), 2);
    let ours = read_npz(&out).unwrap();
    let script = r#"
import json, sys, numpy as np
d = np.load(sys.argv[1])
x, y = d["x"], d["y"]
meta = json.loads(d["meta"].tobytes())
assert x.dtype == np.float32 and x.ndim == 2 and x.shape[1] == 6, x.shape
assert y.dtype == np.uint8 and y.shape == (x.shape[0],)
assert meta["rows"] == x.shape[0]
print(x.shape[0], int(y.sum()), repr(float(x.astype(np.float64).sum())), meta["label_convention"])
"#;
    let output = std::process::Command::new(&python)
        .args(["-c", script, out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let text = String::from_utf8_lossy(&output.stdout).to_string();
    let fields: Vec<&str> = text.trim().splitn(4, ' ').collect();
    assert_eq!(fields[0].parse::<usize>().unwrap(), ours.y.len());
    let occluded: u64 = ours.y.iter().map(|&v| v as u64).sum();
    assert_eq!(fields[1].parse::<u64>().unwrap(), occluded);
    let sum: f64 = ours.x.iter().map(|&v| v as f64).sum();
    let numpy_sum: f64 = fields[2].parse().unwrap();
    assert!(
        (numpy_sum - sum).abs() <= 1e-9 * sum.abs().max(1.0),
        "{numpy_sum} vs {sum}"
    );
    assert_eq!(fields[3], LABEL_CONVENTION);
}

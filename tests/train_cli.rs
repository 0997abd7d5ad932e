//! `rayvis train` as a user runs it: the `--json` contract, the run directory, and
//! exit code 2 (with a message naming the culprit) for every kind of bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/sphere.toml")
}

fn rayvis(arguments: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .arg("train")
        .args(arguments)
        .output()
        .unwrap()
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).to_string()
}

#[test]
fn a_tiny_run_prints_the_json_summary_last() {
    let directory = tempfile::tempdir().unwrap();
    let run = directory.path().join("run");
    let scene = scene();
    let output = rayvis(&[
        scene.to_str().unwrap(),
        "-o",
        run.to_str().unwrap(),
        "--epochs",
        "2",
        "--train-samples",
        "4096",
        "--val-samples",
        "1024",
        "--threads",
        "1",
        "--json",
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let stdout = String::from_utf8(output.stdout).unwrap();
    let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(summary["epochs"], 2);
    assert_eq!(summary["val_accuracy"].as_array().unwrap().len(), 2);
    assert_eq!(summary["val_loss"].as_array().unwrap().len(), 2);
    assert!(summary["best_epoch"].as_u64().unwrap() >= 1);
    assert!(summary["train_samples_per_s"].as_f64().unwrap() > 0.0);
    assert!(Path::new(summary["model"].as_str().unwrap()).is_file());
    // Continuing to 3 epochs reuses the checkpoints; a second plain run into the same directory is refused.
    let output = rayvis(&[
        scene.to_str().unwrap(),
        "--resume",
        run.to_str().unwrap(),
        "--epochs",
        "3",
        "--train-samples",
        "4096",
        "--val-samples",
        "1024",
        "--threads",
        "1",
        "--json",
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let stdout = String::from_utf8(output.stdout).unwrap();
    let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(summary["epochs"], 3);
    let output = rayvis(&[
        scene.to_str().unwrap(),
        "-o",
        run.to_str().unwrap(),
        "--epochs",
        "1",
    ]);
    assert_eq!(output.status.code(), Some(2), "{}", stderr(&output));
}

fn write_npz(path: &Path, x: ndarray::Array2<f32>, y: Option<ndarray::Array1<u8>>) {
    let mut npz = ndarray_npy::NpzWriter::new(std::fs::File::create(path).unwrap());
    npz.add_array("x", &x).unwrap();
    if let Some(y) = y {
        npz.add_array("y", &y).unwrap();
    }
    npz.finish().unwrap();
}

#[test]
fn bad_input_exits_with_code_two_and_names_the_problem() {
    let directory = tempfile::tempdir().unwrap();
    let run = directory.path().join("run");
    let good = directory.path().join("good.npz");
    let five_columns = directory.path().join("five.npz");
    let no_labels = directory.path().join("nolabels.npz");
    write_npz(
        &good,
        ndarray::Array2::zeros((16, 6)),
        Some(ndarray::Array1::zeros(16)),
    );
    write_npz(
        &five_columns,
        ndarray::Array2::zeros((16, 5)),
        Some(ndarray::Array1::zeros(16)),
    );
    write_npz(&no_labels, ndarray::Array2::zeros((16, 6)), None);
    let empty = directory.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let scene = scene();
    let (scene, run) = (scene.to_str().unwrap(), run.to_str().unwrap());
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec![scene, "-o", run, "--batch", "0"], "--batch"),
        (vec![scene, "-o", run, "--batch", "1"], "--batch"),
        (vec![scene, "-o", run, "--lr", "0"], "--lr"),
        (vec![scene, "-o", run, "--lr", "NaN"], "--lr"),
        (
            vec![scene, "-o", run, "--val-samples", "900000000000"],
            "--val-samples",
        ),
        (
            vec![scene, "--resume", empty.to_str().unwrap()],
            "no checkpoint",
        ),
        (
            vec![
                scene,
                "-o",
                run,
                "--data",
                five_columns.to_str().unwrap(),
                "--val",
                good.to_str().unwrap(),
            ],
            "`x`",
        ),
        (
            vec![
                scene,
                "-o",
                run,
                "--data",
                good.to_str().unwrap(),
                "--val",
                no_labels.to_str().unwrap(),
            ],
            "`y`",
        ),
        (vec!["/no/such/scene.toml", "-o", run], "scene.toml"),
    ];
    for (arguments, named) in cases {
        let output = rayvis(&arguments);
        let message = stderr(&output);
        assert_eq!(output.status.code(), Some(2), "{arguments:?}: {message}");
        assert!(
            message.contains(named),
            "{arguments:?}: message {message:?} should name {named}"
        );
    }
}

#[test]
fn training_on_sample_files_works() {
    let directory = tempfile::tempdir().unwrap();
    let train = directory.path().join("train.npz");
    let validation = directory.path().join("val.npz");
    // Labels by a closed form: occluded iff ω points within 60° of −p (a learnable cone).
    let make = |rows: usize, salt: usize| {
        let mut x = ndarray::Array2::<f32>::zeros((rows, 6));
        let mut y = ndarray::Array1::<u8>::zeros(rows);
        for i in 0..rows {
            let t = (i * 7919 + salt) as f32;
            let p = [t.sin() * 3.0, (t * 1.3).cos() * 3.0, (t * 0.7).sin() * 3.0];
            let w = [(t * 2.1).cos(), (t * 0.3).sin(), (t * 1.7).cos()];
            let norm = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt().max(1e-3);
            let dot = -(p[0] * w[0] + p[1] * w[1] + p[2] * w[2]) / norm;
            for j in 0..3 {
                x[[i, j]] = p[j];
                x[[i, 3 + j]] = w[j] / norm;
            }
            y[i] = (dot > 0.0) as u8;
        }
        (x, y)
    };
    let (x, y) = make(4096, 1);
    write_npz(&train, x, Some(y));
    let (x, y) = make(1024, 2);
    write_npz(&validation, x, Some(y));
    let run = directory.path().join("run");
    let scene = scene();
    let output = rayvis(&[
        scene.to_str().unwrap(),
        "-o",
        run.to_str().unwrap(),
        "--data",
        train.to_str().unwrap(),
        "--val",
        validation.to_str().unwrap(),
        "--preset",
        "thesis",
        "--epochs",
        "3",
        "--threads",
        "1",
        "--json",
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let stdout = String::from_utf8(output.stdout).unwrap();
    let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    let accuracy = summary["val_accuracy"]
        .as_array()
        .unwrap()
        .last()
        .unwrap()
        .as_f64()
        .unwrap();
    // The sign of p·ω is nearly linear in the thesis's raw features: 3 epochs of
    // batch 128 reach well above chance.
    assert!(accuracy > 0.8, "validation accuracy {accuracy}");
}

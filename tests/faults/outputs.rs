//! One no-clobber rule for every output (issue 23): without `--force` an
//! existing file (or report folder) is never replaced, whenever it appeared,
//! decided when the output is published; with `--force` it is. Concurrent
//! `train -o RUN` runs, symbolic links at output paths and file systems that
//! cannot publish without replacing.

use super::bounded::{assert_input_error, run_bounded, Ended};
use super::{repository, writes_into};
use rayvis::nn::encoding::Encoding;
use rayvis::nn::file::ModelMetadata;
use rayvis::nn::network::Network;
use rayvis::nn::spec::Architecture;
use rayvis::scene::{Scene, SceneOverrides};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

/// An untrained thesis-shaped model for the sphere scene at `path`.
pub fn write_sphere_model(path: &Path) {
    let scene = Scene::load(
        &repository().join("scenes/sphere.toml"),
        &SceneOverrides::default(),
    )
    .unwrap();
    let network = Network::new(Architecture::thesis(6), Encoding::Raw, 7).unwrap();
    let metadata = ModelMetadata::untrained_for_scene(&network, &scene);
    rayvis::nn::file::write(path, &network, &metadata, &[], &[]).unwrap();
}

/// `rayvis ARGUMENTS` in `directory`, with a time limit.
fn rayvis(directory: &Path, arguments: &[&str], seconds: u64) -> Ended {
    let mut command = Command::new(env!("CARGO_BIN_EXE_rayvis"));
    command.current_dir(directory).args(arguments);
    run_bounded(&mut command, Duration::from_secs(seconds))
}

/// Issue 23, bug 2: a file that appears at `render`'s output path after the
/// up-front check (here: once the scene is loaded) is kept, and the render
/// fails naming it, where it used to be replaced with exit 0.
#[test]
fn an_output_that_appears_during_a_render_is_not_replaced() {
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    let scene = repository().join("scenes/sphere.toml");
    let mut child = Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .current_dir(root)
        .args(["render", scene.to_str().unwrap(), "-o", "out.exr"])
        .args(["--spp", "64", "--threads", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // `effect:` lines come after every check and the scene load, before the render.
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let mut seen = Vec::new();
    for line in lines.by_ref() {
        let line = line.unwrap();
        seen.push(line.clone());
        if line.starts_with("effect:") {
            break;
        }
    }
    std::fs::write(root.join("out.exr"), "precious").unwrap();
    seen.extend(lines.map_while(|line| line.ok()));
    let status = child.wait().unwrap();
    let message = seen.join("\n");
    assert_eq!(status.code(), Some(2), "{message}");
    assert!(
        message.contains("out.exr") && message.contains("--force"),
        "{message}"
    );
    assert_eq!(std::fs::read(root.join("out.exr")).unwrap(), b"precious");
    assert!(!root.join("out.png").exists(), "{message}");
}

/// `eval`, `frontier` and `demo` refuse a report folder that holds files
/// unless `--force` (which then writes the report into it); the files stay.
#[test]
fn report_folders_are_not_replaced_without_force() {
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    write_sphere_model(&root.join("model.safetensors"));
    let scene = repository().join("scenes/sphere.toml");
    let scene = scene.to_str().unwrap();
    for folder in ["ev", "fr", "dm"] {
        std::fs::create_dir(root.join(folder)).unwrap();
        std::fs::write(root.join(folder).join("index.html"), "precious").unwrap();
    }
    let eval = |force: bool| {
        let mut arguments = vec!["eval", scene, "--model", "model.safetensors"];
        arguments.extend(["-o", "ev", "--quick"]);
        if force {
            arguments.push("--force");
        }
        rayvis(root, &arguments, 300)
    };
    let frontier = [
        "frontier",
        "--scene",
        scene,
        "--model",
        "model.safetensors",
        "-o",
        "fr",
        "--quick",
    ];
    let demo = [
        "demo",
        "-o",
        "dm",
        "--epochs",
        "1",
        "--train-samples",
        "1000",
    ];
    let refused: [(&str, Ended); 3] = [
        ("eval", eval(false)),
        ("frontier", rayvis(root, &frontier, 60)),
        ("demo", rayvis(root, &demo, 60)),
    ];
    for ((what, ended), folder) in refused.iter().zip(["ev", "fr", "dm"]) {
        assert_input_error(ended, &[folder, "--force"], what);
        assert_eq!(
            std::fs::read(root.join(folder).join("index.html")).unwrap(),
            b"precious",
            "{what}"
        );
    }
    let forced = eval(true);
    assert_eq!(forced.code, Some(0), "{}", forced.stderr);
    assert_ne!(
        std::fs::read(root.join("ev/index.html")).unwrap(),
        b"precious"
    );
}

/// Two `rayvis train -o RUN` at once: the second fails at once, naming the
/// first (its process id), and the first runs on untouched.
#[test]
fn a_second_train_into_a_running_run_directory_fails_at_once_naming_the_first() {
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    let scene = repository().join("scenes/sphere.toml");
    let arguments = |epochs: &'static str| {
        let mut all = vec![
            "train",
            scene.to_str().unwrap(),
            "-o",
            "run",
            "--epochs",
            epochs,
        ];
        all.extend_from_slice(&["--train-samples", "200000", "--val-samples", "1024"]);
        all.extend_from_slice(&["--threads", "1"]);
        all.into_iter().map(String::from).collect::<Vec<_>>()
    };
    std::fs::create_dir(root.join("run")).unwrap();
    let mut first = Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .current_dir(root)
        .args(arguments("50"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while !writes_into(first.id(), &root.join("run")) {
        assert!(
            started.elapsed().as_secs() < 60,
            "the first run never started"
        );
        assert!(first.try_wait().unwrap().is_none(), "the first run ended");
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut second = Command::new(env!("CARGO_BIN_EXE_rayvis"));
    second.current_dir(root).args(arguments("1"));
    let ended = run_bounded(&mut second, Duration::from_secs(20));
    let still_running = first.try_wait().unwrap().is_none();
    // SAFETY: kill(2) on our own child, not yet reaped.
    unsafe { libc::kill(first.id() as i32, libc::SIGTERM) };
    first.wait().unwrap();
    assert_input_error(&ended, &["run", &first.id().to_string()], "the second run");
    assert!(ended.took < Duration::from_secs(10), "{:?}", ended.took);
    assert!(still_running, "the first run was disturbed");
}

/// Symbolic links at an output path, decided once for every output: a dangling
/// link is refused before any work (it used to fail after the run as if a file
/// had appeared); a live one is refused without `--force` naming the link, and
/// with `--force` the link itself is replaced by the output, its target kept.
#[test]
fn symbolic_links_at_output_paths_are_decided_up_front() {
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    let scene = repository().join("scenes/sphere.toml");
    let sample = |out: &str, force: bool| {
        let mut arguments = vec!["sample", scene.to_str().unwrap(), "-n", "1000", "-o", out];
        arguments.extend(["--no-reference", "--threads", "1"]);
        if force {
            arguments.push("--force");
        }
        rayvis(root, &arguments, 60)
    };
    std::os::unix::fs::symlink("missing.npz", root.join("dangling.npz")).unwrap();
    std::fs::write(root.join("target.npz"), "precious").unwrap();
    std::os::unix::fs::symlink("target.npz", root.join("live.npz")).unwrap();
    for force in [false, true] {
        let ended = sample("dangling.npz", force);
        assert_input_error(
            &ended,
            &["dangling.npz", "symbolic link", "missing.npz"],
            "dangling",
        );
        assert!(!root.join("missing.npz").exists());
    }
    let ended = sample("live.npz", false);
    assert_input_error(&ended, &["live.npz", "symbolic link", "--force"], "live");
    let ended = sample("live.npz", true);
    assert_eq!(ended.code, Some(0), "{}", ended.stderr);
    let link = std::fs::symlink_metadata(root.join("live.npz")).unwrap();
    assert!(link.file_type().is_file(), "the link was written through");
    assert_eq!(std::fs::read(root.join("target.npz")).unwrap(), b"precious");
}

/// A file system that offers neither `renameat2(RENAME_NOREPLACE)` nor hard
/// links (some FUSE mounts; simulated with `RAYVIS_PUBLISH_WITHOUT`, the output
/// module's test hook) cannot publish without risking a replace: refused at
/// start-up without `--force`, where every output used to fail at the end.
#[test]
fn a_file_system_that_cannot_publish_safely_is_refused_at_start_up() {
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    let scene = repository().join("scenes/sphere.toml");
    let sample = |force: bool| {
        let mut command = Command::new(env!("CARGO_BIN_EXE_rayvis"));
        command
            .current_dir(root)
            .env("RAYVIS_PUBLISH_WITHOUT", "tmpfile,noreplace,link")
            .args([
                "sample",
                scene.to_str().unwrap(),
                "-n",
                "1000",
                "-o",
                "out.npz",
            ])
            .args(["--no-reference", "--threads", "1"]);
        if force {
            command.arg("--force");
        }
        run_bounded(&mut command, Duration::from_secs(60))
    };
    let refused = sample(false);
    assert_input_error(
        &refused,
        &["RENAME_NOREPLACE", "hard links", "--force"],
        "no --force",
    );
    assert!(refused.took < Duration::from_secs(5), "{:?}", refused.took);
    assert_eq!(std::fs::read_dir(root).unwrap().count(), 0);
    let forced = sample(true);
    assert_eq!(forced.code, Some(0), "{}", forced.stderr);
    assert!(root.join("out.npz").is_file());
}

/// A fresh `train -o RUN` into a folder that holds an earlier run's files
/// without checkpoints (its `best.safetensors` kept, say): refused naming them,
/// `--resume` and `--force`; with `--force` the run starts again there. The
/// check used to look at checkpoints only, and the model was replaced.
#[test]
fn a_fresh_train_does_not_replace_an_earlier_runs_files_without_force() {
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    std::fs::create_dir(root.join("run")).unwrap();
    std::fs::write(root.join("run/best.safetensors"), "precious").unwrap();
    let scene = repository().join("scenes/sphere.toml");
    let train = |force: bool| {
        let mut arguments = vec!["train", scene.to_str().unwrap(), "-o", "run"];
        arguments.extend(["--epochs", "1", "--train-samples", "2000"]);
        arguments.extend(["--val-samples", "100", "--threads", "1"]);
        if force {
            arguments.push("--force");
        }
        rayvis(root, &arguments, 120)
    };
    let refused = train(false);
    assert_input_error(
        &refused,
        &["best.safetensors", "--resume", "--force"],
        "without --force",
    );
    assert_eq!(
        std::fs::read(root.join("run/best.safetensors")).unwrap(),
        b"precious"
    );
    let forced = train(true);
    assert_eq!(forced.code, Some(0), "{}", forced.stderr);
    assert!(rayvis::nn::file::read(&root.join("run/best.safetensors")).is_ok());
}

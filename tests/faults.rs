//! Fault injection through the binary: what a killed, resumed, raced or starved
//! `rayvis` leaves behind.
//!
//! Contract under test (issue 13): a run stopped by SIGINT/SIGTERM exits 130/143
//! and leaves no partial file; one stopped by SIGKILL leaves no partial file under
//! any name a user would open; rerunning (`sample`) or resuming (`train`) after any
//! of these gives the same bytes as a run never stopped; resuming never damages
//! `best.safetensors`, however the run directory is spelled.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn repository() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rayvis_in(directory: &Path, arguments: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .current_dir(directory)
        .args(arguments)
        .output()
        .unwrap()
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// `rayvis train` on the analytic sphere with a few thousand rows an epoch.
fn train_arguments<'a>(scene: &'a str, epochs: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut arguments = vec![
        "train",
        scene,
        "--epochs",
        epochs,
        "--train-samples",
        "4096",
        "--val-samples",
        "1024",
        "--threads",
        "1",
    ];
    arguments.extend_from_slice(extra);
    arguments
}

/// Issue 13, bug 1: resuming a finished run under another spelling of its
/// directory (relative with `./`, absolute, trailing slash, through a symlink,
/// `-o` left out) must leave `best.safetensors` exactly as it was (the resumed
/// epochs do not improve on it: there are none).
#[test]
#[ignore = "issue 13 bug 1 reproduction: fails until resume stops copying best.safetensors onto itself"]
fn resuming_under_any_spelling_keeps_best_model() {
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    let scene = repository().join("scenes/sphere.toml");
    let scene = scene.to_str().unwrap();
    std::fs::create_dir(root.join("runs")).unwrap();
    let output = rayvis_in(root, &train_arguments(scene, "2", &["-o", "runs/a"]));
    assert!(output.status.success(), "{}", stderr(&output));
    let best = root.join("runs/a/best.safetensors");
    let original = std::fs::read(&best).unwrap();
    assert!(!original.is_empty());
    std::os::unix::fs::symlink(root.join("runs/a"), root.join("link")).unwrap();
    let absolute = root.join("runs/a");
    let absolute = absolute.to_str().unwrap();
    let spellings: [(&str, &str); 6] = [
        ("runs/a", "./runs/a"),
        ("./runs/a", "runs/a"),
        (absolute, "runs/a"),
        ("runs/a/", "runs/a"),
        ("link", "runs/a"),
        ("runs/a", "link/"),
    ];
    for (output_dir, resume_dir) in spellings {
        let output = rayvis_in(
            root,
            &train_arguments(scene, "2", &["-o", output_dir, "--resume", resume_dir]),
        );
        assert!(
            output.status.success(),
            "-o {output_dir} --resume {resume_dir}: {}",
            stderr(&output)
        );
        let now = std::fs::read(&best).unwrap();
        assert!(
            now == original,
            "-o {output_dir} --resume {resume_dir} changed best.safetensors ({} bytes, was {})",
            now.len(),
            original.len()
        );
    }
    let output = rayvis_in(root, &train_arguments(scene, "2", &["--resume", "./runs/a/"]));
    assert!(output.status.success(), "{}", stderr(&output));
    assert!(std::fs::read(&best).unwrap() == original, "--resume alone");
}

/// Names in `directory` other than `expected`.
fn strays(directory: &Path, expected: &[&str]) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(directory)
        .unwrap()
        .map(|entry| entry.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|name| !expected.contains(&name.as_str()))
        .collect();
    names.sort();
    names
}

/// True once the process `pid` holds a descriptor on a file inside `directory`
/// (a partial output, named or anonymous: `/proc` shows both under the directory).
fn writes_into(pid: u32, directory: &Path) -> bool {
    let Ok(entries) = std::fs::read_dir(format!("/proc/{pid}/fd")) else {
        return false;
    };
    entries.flatten().any(|entry| {
        std::fs::read_link(entry.path()).is_ok_and(|target| target.starts_with(directory))
    })
}

/// Start `rayvis sample` of `rows` bunny rows into `directory/out.npz`, wait until
/// it writes there, wait `extra` more, send `signal`; returns the exit status.
fn kill_sample(
    directory: &Path,
    rows: &str,
    signal: i32,
    extra: std::time::Duration,
) -> std::process::ExitStatus {
    let scene = repository().join("scenes/bunny.toml");
    let mut child = Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .current_dir(directory)
        .args(["sample", scene.to_str().unwrap(), "-n", rows, "-o", "out.npz"])
        .args(["--threads", "2", "--no-reference"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while !writes_into(child.id(), directory) {
        assert!(
            started.elapsed().as_secs() < 60,
            "rayvis sample never opened its output"
        );
        assert!(child.try_wait().unwrap().is_none(), "finished before the kill");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    std::thread::sleep(extra);
    assert!(child.try_wait().unwrap().is_none(), "finished before the kill");
    // SAFETY: kill(2) on our own child's pid, which has not been reaped yet.
    assert_eq!(unsafe { libc::kill(child.id() as i32, signal) }, 0);
    child.wait().unwrap()
}

/// Issue 13, bug 2: a `rayvis sample` stopped by SIGTERM, SIGINT or SIGKILL while
/// it writes leaves nothing in the output directory.
#[test]
#[ignore = "issue 13 bug 2 reproduction: fails until signals remove partial outputs"]
fn killed_sample_leaves_no_partial_file() {
    use std::os::unix::process::ExitStatusExt;
    for (signal, code) in [(libc::SIGTERM, Some(143)), (libc::SIGINT, Some(130)), (libc::SIGKILL, None)] {
        let directory = tempfile::tempdir().unwrap();
        let status = kill_sample(
            directory.path(),
            "100000000",
            signal,
            std::time::Duration::from_millis(300),
        );
        assert_eq!(
            strays(directory.path(), &[]),
            Vec::<String>::new(),
            "signal {signal} left files"
        );
        match code {
            Some(code) => assert_eq!(status.code(), Some(code), "signal {signal}: {status:?}"),
            None => assert_eq!(status.signal(), Some(signal)),
        }
    }
}

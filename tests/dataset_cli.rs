//! `rayvis sample` bad input through the binary: every case exits with code 2,
//! prints a message naming the flag or path, and leaves no file behind.

use std::path::Path;
use std::process::Command;

fn sample(args: &[&str]) -> (i32, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .arg("sample")
        .args(args)
        .output()
        .expect("run rayvis");
    (
        output.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

fn assert_refused(dir: &Path, args: &[&str], needle: &str) {
    let before = std::fs::read_dir(dir).unwrap().count();
    let (code, stderr) = sample(args);
    assert_eq!(code, 2, "{args:?}: {stderr}");
    assert!(
        stderr.contains(needle),
        "{args:?}: expected {needle:?} in {stderr:?}"
    );
    assert_eq!(
        std::fs::read_dir(dir).unwrap().count(),
        before,
        "{args:?} left a file"
    );
}

#[test]
fn bad_input_exits_2_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.npz");
    let out = out.to_str().unwrap();
    // The scene is never read for these: the flags are checked first.
    let scene = "scenes/bunny.toml";
    assert_refused(dir.path(), &[scene, "-n", "0", "-o", out], "-n");
    assert_refused(
        dir.path(),
        &[scene, "-n", "10", "-o", out, "--shard", "3/2"],
        "--shard",
    );
    assert_refused(
        dir.path(),
        &[scene, "-n", "10", "-o", out, "--shard", "0/0"],
        "--shard",
    );
    assert_refused(
        dir.path(),
        &[scene, "-n", "10", "-o", out, "--seed", "abc"],
        "--seed",
    );
    assert_refused(dir.path(), &[scene, "-n", "ten", "-o", out], "ten");
    let missing = dir.path().join("no/such/dir/d.npz");
    assert_refused(
        dir.path(),
        &[scene, "-n", "10", "-o", missing.to_str().unwrap()],
        "does not exist",
    );
    // /proc refuses new files even for root.
    assert_refused(
        dir.path(),
        &[scene, "-n", "10", "-o", "/proc/rayvis-test.npz"],
        "not writable",
    );
    assert_refused(
        dir.path(),
        &[scene, "-n", "10", "-o", out, "--radial", "log"],
        "--radial",
    );
}

#[test]
fn an_existing_output_is_kept_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.npz");
    std::fs::write(&out, b"precious").unwrap();
    assert_refused(
        dir.path(),
        &["scenes/bunny.toml", "-n", "10", "-o", out.to_str().unwrap()],
        "--force",
    );
    assert_eq!(std::fs::read(&out).unwrap(), b"precious");
}

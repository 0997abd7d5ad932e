//! Signals that meet a broken terminal (issue 23, bug 3): the stop message
//! cannot be written (stderr is `/dev/full`, or a pipe whose reader is gone),
//! and the process must still remove its partial output and exit 128 + signal.

use super::{repository, strays, writes_into};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Where the sampler's stderr goes.
enum BrokenStderr {
    /// `/dev/full`: every write fails with `ENOSPC`.
    Full,
    /// A pipe whose read end is closed: every write fails with `EPIPE`.
    ClosedPipe,
}

/// Start a long `sample` with a broken stderr, wait until it writes its output,
/// send `signal`; returns the exit code (None: still running 10 s later, then
/// killed) and what was left in the folder.
fn stop_with_broken_stderr(stderr: BrokenStderr, signal: i32) -> (Option<i32>, Vec<String>) {
    let directory = tempfile::tempdir().unwrap();
    let scene = repository().join("scenes/bunny.toml");
    let mut command = Command::new(env!("CARGO_BIN_EXE_rayvis"));
    command
        .current_dir(directory.path())
        .args(["sample", scene.to_str().unwrap(), "-n", "100000000"])
        .args(["-o", "h.npz", "--no-reference", "--threads", "2"])
        .stdout(Stdio::null());
    let mut child = match stderr {
        BrokenStderr::Full => command
            .stderr(
                std::fs::OpenOptions::new()
                    .write(true)
                    .open("/dev/full")
                    .unwrap(),
            )
            .spawn()
            .unwrap(),
        BrokenStderr::ClosedPipe => {
            let mut child = command.stderr(Stdio::piped()).spawn().unwrap();
            drop(child.stderr.take());
            child
        }
    };
    let started = Instant::now();
    while !writes_into(child.id(), directory.path()) {
        assert!(started.elapsed().as_secs() < 60, "never opened its output");
        assert!(
            child.try_wait().unwrap().is_none(),
            "ended before the signal"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(200));
    // SAFETY: kill(2) on our own child, not yet reaped.
    unsafe { libc::kill(child.id() as i32, signal) };
    let sent = Instant::now();
    let code = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status.code();
        }
        if sent.elapsed() > Duration::from_secs(10) {
            let _ = child.kill();
            child.wait().unwrap();
            break None;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    (code, strays(directory.path(), &[]))
}

/// SIGTERM, SIGINT and SIGHUP with stderr gone: exit 143, 130, 129 in time and
/// nothing left behind, where the signal thread used to panic on the failed
/// message while holding the output registry and leave the process hanging.
#[test]
fn a_signal_with_stderr_gone_still_stops_the_run() {
    let cases = [
        (BrokenStderr::Full, libc::SIGTERM, "SIGTERM, /dev/full"),
        (
            BrokenStderr::ClosedPipe,
            libc::SIGINT,
            "SIGINT, closed pipe",
        ),
        (
            BrokenStderr::ClosedPipe,
            libc::SIGHUP,
            "SIGHUP, closed pipe",
        ),
    ];
    for (stderr, signal, what) in cases {
        let (code, left) = stop_with_broken_stderr(stderr, signal);
        assert_eq!(code, Some(128 + signal), "{what}: hung or died otherwise");
        assert_eq!(left, Vec::<String>::new(), "{what}");
    }
}

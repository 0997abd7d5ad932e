//! Running `rayvis` so that a fault cannot take the test down with it: an
//! address-space limit (a runaway allocation aborts the child, not the machine)
//! and a wall-clock limit (a hang is killed and reported).

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// How a bounded run ended.
#[derive(Debug)]
pub struct Ended {
    /// The exit code (None: killed by a signal, or by the time limit).
    pub code: Option<i32>,
    /// Everything it wrote to stderr.
    pub stderr: String,
    /// True when it was still running at the time limit (then killed).
    pub timed_out: bool,
    /// How long it ran.
    pub took: Duration,
}

/// The address-space limit of [`rayvis_bounded`]: 6 GB, as the issue's
/// `ulimit -v 6000000`.
pub const MEMORY_LIMIT: u64 = 6_000_000 * 1024;

/// Limit the address space of `command`'s process to `bytes`.
pub fn limit_memory(command: &mut Command, bytes: u64) {
    use std::os::unix::process::CommandExt;
    // SAFETY: setrlimit is async-signal-safe; the closure runs in the child
    // between fork and exec and touches nothing else.
    unsafe {
        command.pre_exec(move || {
            let limit = libc::rlimit {
                rlim_cur: bytes,
                rlim_max: bytes,
            };
            if libc::setrlimit(libc::RLIMIT_AS, &limit) == 0 {
                Ok(())
            } else {
                Err(std::io::Error::last_os_error())
            }
        });
    }
}

/// Run `command` (stdout discarded) until it ends or `limit` passes; then it
/// is killed with SIGKILL and reported as timed out.
pub fn run_bounded(command: &mut Command, limit: Duration) -> Ended {
    let started = Instant::now();
    let mut child = command
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut pipe = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = std::io::Read::read_to_string(&mut pipe, &mut text);
        text
    });
    let mut timed_out = false;
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > limit {
            timed_out = true;
            let _ = child.kill();
            break child.wait().unwrap();
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    Ended {
        code: status.code(),
        stderr: reader.join().unwrap(),
        timed_out,
        took: started.elapsed(),
    }
}

/// `rayvis ARGUMENTS` in `directory` under [`MEMORY_LIMIT`] and `seconds`.
pub fn rayvis_bounded(directory: &Path, arguments: &[&str], seconds: u64) -> Ended {
    let mut command = Command::new(env!("CARGO_BIN_EXE_rayvis"));
    command.current_dir(directory).args(arguments);
    limit_memory(&mut command, MEMORY_LIMIT);
    run_bounded(&mut command, Duration::from_secs(seconds))
}

/// Assert that `ended` is an input error (exit 2, in time) whose message holds
/// every one of `words`.
pub fn assert_input_error(ended: &Ended, words: &[&str], what: &str) {
    assert!(
        !ended.timed_out,
        "{what}: still running after {:?}: {}",
        ended.took, ended.stderr
    );
    assert_eq!(ended.code, Some(2), "{what}: {}", ended.stderr);
    for word in words {
        assert!(
            ended.stderr.contains(word),
            "{what}: no {word:?} in: {}",
            ended.stderr
        );
    }
}

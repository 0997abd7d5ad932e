//! Fault injection through the binary: what a killed, resumed, raced or starved
//! `rayvis` leaves behind.
//!
//! Contract under test (issue 13): a run stopped by SIGINT/SIGTERM exits 130/143
//! and leaves no partial file; one stopped by SIGKILL leaves no partial file under
//! any name a user would open; rerunning (`sample`) or resuming (`train`) after any
//! of these gives the same bytes as a run never stopped; resuming never damages
//! `best.safetensors`, however the run directory is spelled.

mod bounded;
mod inputs;
mod model_files;
mod outputs;
mod runs;
mod signals;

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
    let output = rayvis_in(
        root,
        &train_arguments(scene, "2", &["--resume", "./runs/a/"]),
    );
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
        .args([
            "sample",
            scene.to_str().unwrap(),
            "-n",
            rows,
            "-o",
            "out.npz",
        ])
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
        assert!(
            child.try_wait().unwrap().is_none(),
            "finished before the kill"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    std::thread::sleep(extra);
    assert!(
        child.try_wait().unwrap().is_none(),
        "finished before the kill"
    );
    // SAFETY: kill(2) on our own child's pid, which has not been reaped yet.
    assert_eq!(unsafe { libc::kill(child.id() as i32, signal) }, 0);
    child.wait().unwrap()
}

/// Issue 13, bug 2: a `rayvis sample` stopped by SIGTERM, SIGINT or SIGKILL while
/// it writes leaves nothing in the output directory.
#[test]
fn killed_sample_leaves_no_partial_file() {
    use std::os::unix::process::ExitStatusExt;
    for (signal, code) in [
        (libc::SIGTERM, Some(143)),
        (libc::SIGINT, Some(130)),
        (libc::SIGKILL, None),
    ] {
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

/// A seeded stream of kill delays (the same moments on every run of the suite).
fn delays(seed: u64) -> impl FnMut(std::time::Duration) -> std::time::Duration {
    use rand::{Rng, SeedableRng};
    let mut random = rand_pcg::Pcg32::seed_from_u64(seed);
    move |span| span.mul_f64(random.random_range(0.0..1.0))
}

/// The bunny `sample` command writing `rows` rows to `out` in `directory`.
fn sample_command(directory: &Path, rows: &str, out: &str, named: bool) -> Command {
    let scene = repository().join("scenes/bunny.toml");
    let mut command = Command::new(env!("CARGO_BIN_EXE_rayvis"));
    command
        .current_dir(directory)
        .args(["sample", scene.to_str().unwrap(), "-n", rows, "-o", out])
        .args(["--threads", "2", "--no-reference", "--seed", "7"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    if named {
        command.env("RAYVIS_NAMED_PARTIALS", "1");
    }
    command
}

/// Run `command` to the end; panics with its stderr unless it succeeds.
fn run_ok(command: &mut Command) {
    let output = command.output().unwrap();
    assert!(output.status.success(), "{}", stderr(&output));
}

/// Start `command`, wait until it writes into `directory`, wait `delay` more and
/// send `signal` (unless it already ended); returns the output.
fn kill_at(
    mut command: Command,
    directory: &Path,
    delay: std::time::Duration,
    signal: i32,
) -> Output {
    let child = command.spawn().unwrap();
    let pid = child.id();
    let started = std::time::Instant::now();
    let mut child = Some(child);
    while !writes_into(pid, directory) && started.elapsed().as_secs() < 60 {
        if child.as_mut().unwrap().try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    std::thread::sleep(delay);
    let mut child = child.take().unwrap();
    if child.try_wait().unwrap().is_none() {
        // SAFETY: kill(2) on our own child, not yet reaped.
        unsafe { libc::kill(pid as i32, signal) };
    }
    child.wait_with_output().unwrap()
}

/// Kill `rayvis sample` with SIGTERM, SIGINT and SIGKILL at seeded moments while
/// it writes, with anonymous and with named partial files; after each, no stray
/// file once the same command has run again, and the output is byte-identical to
/// an uninterrupted run's.
#[test]
fn sample_killed_at_random_moments_then_rerun_gives_the_same_bytes() {
    use std::os::unix::process::ExitStatusExt;
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    let rows = "3000000";
    let started = std::time::Instant::now();
    run_ok(&mut sample_command(root, rows, "reference.npz", false));
    let span = started.elapsed();
    let reference = std::fs::read(root.join("reference.npz")).unwrap();
    std::fs::create_dir(root.join("runs")).unwrap();
    let runs = root.join("runs");
    let mut delay = delays(13);
    let mut injected = 0;
    for named in [false, true] {
        for signal in [
            libc::SIGTERM,
            libc::SIGINT,
            libc::SIGKILL,
            libc::SIGTERM,
            libc::SIGKILL,
        ] {
            let output = kill_at(
                sample_command(&runs, rows, "out.npz", named),
                &runs,
                delay(span),
                signal,
            );
            injected += 1;
            let finished = output.status.success();
            match (finished, signal) {
                (true, _) => {}
                (false, libc::SIGKILL) => assert_eq!(output.status.signal(), Some(libc::SIGKILL)),
                (false, _) => {
                    assert_eq!(
                        output.status.code(),
                        Some(128 + signal),
                        "{}",
                        stderr(&output)
                    );
                }
            }
            // An output that exists is complete (the signal came after its rename).
            let complete = runs.join("out.npz").exists();
            if complete {
                assert!(std::fs::read(runs.join("out.npz")).unwrap() == reference);
            } else if !finished && signal != libc::SIGKILL {
                assert!(
                    stderr(&output).contains("not written"),
                    "{}",
                    stderr(&output)
                );
            }
            // A signal handler or an anonymous partial leaves nothing at all.
            if signal != libc::SIGKILL || !named {
                let left = strays(&runs, if complete { &["out.npz"] } else { &[] });
                assert!(left.is_empty(), "signal {signal}, named {named}: {left:?}");
            }
            let mut again = sample_command(&runs, rows, "out.npz", named);
            if complete {
                again.arg("--force");
            }
            run_ok(&mut again);
            assert!(
                std::fs::read(runs.join("out.npz")).unwrap() == reference,
                "signal {signal}"
            );
            assert_eq!(
                strays(&runs, &["out.npz"]),
                Vec::<String>::new(),
                "after the rerun"
            );
            std::fs::remove_file(runs.join("out.npz")).unwrap();
        }
    }
    eprintln!(
        "faults injected into `rayvis sample`: {injected} kills, outputs identical: {injected}"
    );
}

/// Two `rayvis sample` runs writing the same name at once: one wins, the other
/// fails with a message saying why, the file is the complete dataset.
#[test]
fn racing_samples_into_one_name_leave_one_valid_file() {
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    let rows = "2000000";
    run_ok(&mut sample_command(root, rows, "reference.npz", false));
    let reference = std::fs::read(root.join("reference.npz")).unwrap();
    for round in 0..3 {
        let racers: Vec<_> = (0..2)
            .map(|_| {
                sample_command(root, rows, "same.npz", round == 2)
                    .spawn()
                    .unwrap()
            })
            .collect();
        let outputs: Vec<Output> = racers
            .into_iter()
            .map(|c| c.wait_with_output().unwrap())
            .collect();
        let winners = outputs.iter().filter(|o| o.status.success()).count();
        assert_eq!(winners, 1, "round {round}");
        let loser = outputs.iter().find(|o| !o.status.success()).unwrap();
        let message = stderr(loser);
        assert_eq!(loser.status.code(), Some(2), "{message}");
        assert!(
            message.contains("same.npz")
                && (message.contains("appeared while") || message.contains("exists")),
            "{message}"
        );
        assert!(std::fs::read(root.join("same.npz")).unwrap() == reference);
        assert_eq!(
            strays(root, &["reference.npz", "same.npz"]),
            Vec::<String>::new()
        );
        std::fs::remove_file(root.join("same.npz")).unwrap();
    }
}

/// A tmpfs of `megabytes` mounted on a fresh directory, unmounted on drop; None
/// where this process may not mount (not root, or in a container that forbids it).
struct SmallDisk(tempfile::TempDir);

impl SmallDisk {
    fn mount(megabytes: u32) -> Option<SmallDisk> {
        let directory = tempfile::tempdir().ok()?;
        let status = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={megabytes}m"), "tmpfs"])
            .arg(directory.path())
            .stderr(std::process::Stdio::null())
            .status()
            .ok()?;
        status.success().then_some(SmallDisk(directory))
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(self.0.path()).status();
    }
}

/// Bytes free to this user on the file system of `directory` (`statvfs`).
fn free_bytes(directory: &Path) -> u64 {
    let name = std::ffi::CString::new(directory.to_str().unwrap()).unwrap();
    // SAFETY: statvfs on a NUL-terminated path into a zeroed struct we own.
    unsafe {
        let mut stats: libc::statvfs = std::mem::zeroed();
        assert_eq!(libc::statvfs(name.as_ptr(), &mut stats), 0);
        stats.f_bavail as u64 * stats.f_frsize as u64
    }
}

/// A sample that fits the disk when it starts (so its free-space check passes),
/// slowed by brute-force labels, and a filler file that takes all but 64 kB
/// of the free space once the sample writes: the disk fills during its write.
fn fill_disk_during_sample(directory: &Path, named: bool) -> Output {
    let mut command = sample_command(directory, "20000", "out.npz", named);
    command.args(["--backend", "brute"]);
    let child = command.spawn().unwrap();
    let started = std::time::Instant::now();
    while !writes_into(child.id(), directory) {
        assert!(started.elapsed().as_secs() < 60, "never opened its output");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let filler = free_bytes(directory).saturating_sub(64 << 10);
    let file = std::fs::File::create(directory.join("filler")).unwrap();
    // Written, not sparse: tmpfs counts the pages.
    let block = vec![0x5au8; 1 << 20];
    let mut left = filler as usize;
    while left > 0 {
        let take = left.min(block.len());
        if std::io::Write::write_all(&mut &file, &block[..take]).is_err() {
            break;
        }
        left -= take;
    }
    drop(file);
    child.wait_with_output().unwrap()
}

/// A full disk (a 16 MB tmpfs, where the test may mount one, filled while the
/// sample writes: a run that cannot fit is refused before it starts) and a
/// file-size limit (`ulimit -f`, always): a clear message naming the output and
/// the cause, exit 1, nothing left behind; for `sample` (both kinds of partial
/// file) and for a model file written by `train`.
#[test]
fn a_full_disk_or_file_size_limit_gives_a_clear_error_and_leaves_nothing() {
    use std::os::unix::process::CommandExt;
    let limited = |command: &mut Command, bytes: u64| {
        // SAFETY: setrlimit is async-signal-safe; the closure runs in the child
        // between fork and exec and touches nothing else.
        unsafe {
            command.pre_exec(move || {
                let limit = libc::rlimit {
                    rlim_cur: bytes,
                    rlim_max: bytes,
                };
                if libc::setrlimit(libc::RLIMIT_FSIZE, &limit) == 0 {
                    Ok(())
                } else {
                    Err(std::io::Error::last_os_error())
                }
            });
        }
    };
    let mut cases = 0;
    let directory = tempfile::tempdir().unwrap();
    for named in [false, true] {
        let mut command = sample_command(directory.path(), "2000000", "out.npz", named);
        limited(&mut command, 8 << 20);
        let output = command.output().unwrap();
        let message = stderr(&output);
        assert_eq!(output.status.code(), Some(1), "{message}");
        assert!(
            message.contains("out.npz") && message.contains("ulimit -f"),
            "{message}"
        );
        assert_eq!(
            strays(directory.path(), &[]),
            Vec::<String>::new(),
            "{message}"
        );
        cases += 1;
    }
    // train: the model file is ~75 kB; the limit lets the scene load but not it.
    let scene = repository().join("scenes/sphere.toml");
    let mut command = Command::new(env!("CARGO_BIN_EXE_rayvis"));
    command.current_dir(directory.path()).args(train_arguments(
        scene.to_str().unwrap(),
        "1",
        &["-o", "run"],
    ));
    limited(&mut command, 16 << 10);
    let output = command.output().unwrap();
    let message = stderr(&output);
    assert_eq!(output.status.code(), Some(1), "{message}");
    assert!(message.contains("ulimit -f"), "{message}");
    let run = directory.path().join("run");
    let left: Vec<String> = strays(&run, &["checkpoints"])
        .into_iter()
        .chain(strays(&run.join("checkpoints"), &[]))
        .collect();
    assert!(
        left.iter()
            .all(|name| !name.starts_with(".rayvis-partial-")),
        "{left:?}"
    );
    assert!(!run.join("best.safetensors").exists());
    cases += 1;
    match SmallDisk::mount(16) {
        Some(disk) => {
            for named in [false, true] {
                let output = fill_disk_during_sample(disk.0.path(), named);
                let message = stderr(&output);
                assert_eq!(output.status.code(), Some(1), "{message}");
                assert!(
                    message.contains("out.npz") && message.contains("disk"),
                    "{message}"
                );
                assert_eq!(
                    strays(disk.0.path(), &["filler"]),
                    Vec::<String>::new(),
                    "{message}"
                );
                std::fs::remove_file(disk.0.path().join("filler")).unwrap();
                cases += 1;
            }
        }
        None => eprintln!("no tmpfs could be mounted here: the full-disk case was not run"),
    }
    eprintln!("disk-full / file-size-limit faults injected: {cases}");
}

/// Files a finished `train` run directory holds (the lock file is hidden).
const RUN_FILES: [&str; 9] = [
    ".rayvis-lock",
    "best.safetensors",
    "checkpoints",
    "confusion_matrix.json",
    "confusion_matrix.png",
    "learning_process.json",
    "learning_process.png",
    "metrics.jsonl",
    "training_curves.png",
];

/// `metrics.jsonl` without its wall-clock fields (the only ones that differ
/// between two runs of the same seed).
fn metrics_without_timings(run: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    text.lines()
        .map(|line| {
            let mut value: serde_json::Value = serde_json::from_str(line).unwrap();
            let object = value.as_object_mut().unwrap();
            object.remove("train_seconds");
            object.remove("train_samples_per_s");
            value
        })
        .collect()
}

/// What must match between an uninterrupted run and a stopped-then-resumed one:
/// `best.safetensors` byte for byte, the last checkpoint's network, optimiser and
/// best epoch, and the metrics less their timings.
fn assert_same_run(reference: &Path, run: &Path, epochs: u64, what: &str) {
    use rayvis::train::checkpoint;
    let best = |dir: &Path| std::fs::read(dir.join("best.safetensors")).unwrap();
    assert!(
        best(reference) == best(run),
        "{what}: best.safetensors differs"
    );
    let a = checkpoint::load(&checkpoint::path(reference, epochs)).unwrap();
    let b = checkpoint::load(&checkpoint::path(run, epochs)).unwrap();
    assert_eq!(a.network, b.network, "{what}");
    assert_eq!(a.adam, b.adam, "{what}");
    assert_eq!(a.record.best_epoch, b.record.best_epoch, "{what}");
    assert_eq!(
        metrics_without_timings(reference),
        metrics_without_timings(run),
        "{what}"
    );
    assert_eq!(strays(run, &RUN_FILES), Vec::<String>::new(), "{what}");
    let checkpoints: Vec<String> = (1..=epochs)
        .map(|e| format!("epoch-{e:03}.safetensors"))
        .collect();
    let names: Vec<&str> = checkpoints.iter().map(String::as_str).collect();
    assert_eq!(
        strays(&run.join("checkpoints"), &names),
        Vec::<String>::new(),
        "{what}"
    );
}

/// Kill `rayvis train` with SIGTERM and SIGKILL at seeded moments, then resume
/// (or start again when no epoch was saved): the result is the uninterrupted
/// run's, and a SIGTERM says which epoch is kept and how to resume.
#[test]
fn train_killed_at_random_moments_then_resumed_gives_the_same_result() {
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    let scene = repository().join("scenes/sphere.toml");
    let scene = scene.to_str().unwrap();
    let epochs = "3";
    let arguments = |extra: &[&'static str]| -> Vec<String> {
        let mut all: Vec<String> = [
            "train",
            scene,
            "--epochs",
            epochs,
            "--train-samples",
            "60000",
        ]
        .iter()
        .chain(&["--val-samples", "4096", "--threads", "2", "--seed", "5"])
        .map(|s| s.to_string())
        .collect();
        all.extend(extra.iter().map(|s| s.to_string()));
        all
    };
    let started = std::time::Instant::now();
    let output = rayvis_in(
        root,
        &arguments(&["-o", "reference"])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let span = started.elapsed();
    let mut delay = delays(31);
    let mut injected = 0;
    for (trial, signal) in [
        libc::SIGTERM,
        libc::SIGKILL,
        libc::SIGTERM,
        libc::SIGKILL,
        libc::SIGINT,
        libc::SIGKILL,
    ]
    .into_iter()
    .enumerate()
    {
        let run = format!("run{trial}");
        let mut command = Command::new(env!("CARGO_BIN_EXE_rayvis"));
        command
            .current_dir(root)
            .args(arguments(&[]))
            .args(["-o", &run])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped());
        std::fs::create_dir(root.join(&run)).unwrap();
        let output = kill_at(command, &root.join(&run), delay(span), signal);
        injected += 1;
        let message = stderr(&output);
        if signal != libc::SIGKILL && !output.status.success() {
            assert_eq!(output.status.code(), Some(128 + signal), "{message}");
            let resumable = message.contains("the last completed epoch");
            let hint = if resumable {
                "to continue:"
            } else {
                "to start again:"
            };
            assert!(message.contains(hint), "{message}");
            assert_eq!(message.contains("--resume"), resumable, "{message}");
        }
        // Never a partial file, whatever the signal (anonymous partials).
        let left: Vec<String> = strays(&root.join(&run), &RUN_FILES);
        assert!(left.is_empty(), "trial {trial}: {left:?}");
        let resumable = rayvis::train::checkpoint::latest(&root.join(&run))
            .unwrap()
            .is_some();
        let mut again = arguments(&["-o"]);
        again.push(run.clone());
        if resumable {
            again.extend(["--resume".to_string(), format!("./{run}/")]);
        } else {
            // What the stop message says: starting again takes --force.
            again.push("--force".to_string());
        }
        let output = rayvis_in(root, &again.iter().map(String::as_str).collect::<Vec<_>>());
        assert!(
            output.status.success(),
            "trial {trial}: {}",
            stderr(&output)
        );
        assert_same_run(
            &root.join("reference"),
            &root.join(&run),
            3,
            &format!("trial {trial}, signal {signal}"),
        );
    }
    eprintln!("faults injected into `rayvis train`: {injected} kills, resumed results identical: {injected}");
}

/// Model files are the same bytes for the same model, written twice in one
/// process (the metadata map's order used to change from one write to the next).
#[test]
fn model_files_are_byte_reproducible() {
    use rayvis::nn::file::{self, ModelMetadata};
    use rayvis::nn::network::Network;
    let directory = tempfile::tempdir().unwrap();
    let network = Network::new(
        rayvis::nn::spec::Architecture {
            input: 6,
            hidden: vec![8, 8],
            batch_norm: true,
        },
        rayvis::nn::encoding::Encoding::Raw,
        3,
    )
    .unwrap();
    let metadata = ModelMetadata {
        architecture: network.architecture.clone(),
        encoding: network.encoding,
        scene_hash: "hash".into(),
        scene_name: "name".into(),
        normalisation: None,
        sampling: None,
        epoch: 2,
        validation_accuracy: Some(0.75),
        ..ModelMetadata::untrained(&network)
    };
    let extra = [
        ("checkpoint".to_string(), "{}".to_string()),
        ("z".to_string(), "1".to_string()),
    ];
    let mut files = Vec::new();
    for k in 0..8 {
        let path = directory.path().join(format!("m{k}.safetensors"));
        file::write(&path, &network, &metadata, &extra, &[]).unwrap();
        files.push(std::fs::read(&path).unwrap());
        // What was written reads back.
        assert_eq!(file::read(&path).unwrap().network, network);
    }
    assert!(files.windows(2).all(|pair| pair[0] == pair[1]));
}

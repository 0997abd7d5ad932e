//! Stopping cleanly on SIGINT, SIGTERM and SIGHUP (Ctrl-C, `kill`, Slurm's
//! `scancel` and preemption, a closed terminal).
//!
//! Contract: after [`install`], the first of those signals makes a handler thread
//! (the `signal-hook` crate's iterator; no work happens in the signal context)
//! wait for any output being renamed into place, remove every partial output
//! ([`crate::support::output::discard_partials_for_exit`]), print to stderr what
//! was stopped, which outputs were not written, the run's progress note (the
//! trainer's last completed epoch) and how to resume, then exit with 128 + the
//! signal number (130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP) through
//! `_exit`, so no other thread runs on. Outputs already complete stay.
//!
//! The handler never panics on its way out: the message is written with
//! writes whose errors are ignored (stderr may be `/dev/full`, a closed pipe
//! after `| tee` was stopped, or a terminal gone with an ssh connection), so the
//! registry of outputs, which it keeps locked from the moment the partials are
//! removed, is never left held by a thread that died. Should the thread end any
//! other way, the default dispositions of the three signals are restored first,
//! so a later signal still ends the process.
//!
//! SIGXFSZ (a write past `ulimit -f`) gets a handler that does nothing, so the
//! write fails with `EFBIG` and is reported as an error naming the output instead
//! of the signal killing the process.

use crate::{Error, Result};
use std::io::IsTerminal;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

/// What the handler says about the run; each part may be unset.
struct Notes {
    /// The command being run.
    activity: Option<String>,
    /// How far it got (e.g. "epoch 3 of 30 was in progress").
    progress: Option<String>,
    /// Whether the run saved anything to continue from.
    resumable: bool,
    /// Commands that continue the run, and that start it again.
    resume: Option<(String, String)>,
}

static NOTES: Mutex<Notes> = Mutex::new(Notes {
    activity: None,
    progress: None,
    resumable: false,
    resume: None,
});

fn with_notes(change: impl FnOnce(&mut Notes)) {
    change(
        &mut NOTES
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner()),
    );
}

/// Record what the process is doing (said when a signal stops it).
pub fn set_activity(text: impl Into<String>) {
    with_notes(|notes| notes.activity = Some(text.into()));
}

/// Record how far the run got (said when a signal stops it; `None` clears it)
/// and whether it saved anything to continue from.
pub fn set_progress(text: Option<String>, resumable: bool) {
    with_notes(|notes| {
        notes.progress = text;
        notes.resumable = resumable;
    });
}

/// Record the commands that continue the run once something is saved
/// (`resume`), and that start it again before (`restart`).
pub fn set_resume_hint(resume: impl Into<String>, restart: impl Into<String>) {
    with_notes(|notes| notes.resume = Some((resume.into(), restart.into())));
}

/// The signals that stop a run.
const STOPPING: [i32; 3] = [
    signal_hook::consts::SIGINT,
    signal_hook::consts::SIGTERM,
    signal_hook::consts::SIGHUP,
];

/// Install the handlers (once, from the binary's `main`).
pub fn install() -> Result<()> {
    use signal_hook::consts::SIGXFSZ;
    let failed = |e: std::io::Error| Error::runtime(format!("cannot install signal handlers: {e}"));
    signal_hook::flag::register(SIGXFSZ, Arc::new(AtomicBool::new(false))).map_err(failed)?;
    let signals = signal_hook::iterator::Signals::new(STOPPING).map_err(failed)?;
    std::thread::Builder::new()
        .name("rayvis-signals".into())
        .spawn(move || {
            // Declared first, dropped last: after `signals` has unregistered.
            let _defaults = RestoreDefaults;
            let mut signals = signals;
            if let Some(signal) = signals.forever().next() {
                stop(signal);
            }
        })
        .map_err(failed)?;
    Ok(())
}

/// Puts back the default dispositions of [`STOPPING`] when dropped: signal-hook
/// unregistering its actions leaves its own handler in place, which would make
/// every later SIGINT, SIGTERM and SIGHUP do nothing.
struct RestoreDefaults;

impl Drop for RestoreDefaults {
    fn drop(&mut self) {
        for signal in STOPPING {
            // SAFETY: resetting a disposition to SIG_DFL has no preconditions.
            unsafe { libc::signal(signal, libc::SIG_DFL) };
        }
    }
}

/// The name of a handled signal.
fn signal_name(signal: i32) -> &'static str {
    match signal {
        signal_hook::consts::SIGINT => "SIGINT",
        signal_hook::consts::SIGTERM => "SIGTERM",
        signal_hook::consts::SIGHUP => "SIGHUP",
        _ => "a signal",
    }
}

/// Remove partial outputs, say what was stopped, exit with 128 + `signal`.
/// Nothing here may panic once the partials are gone (the registry stays
/// locked): the message is built under `catch_unwind` and written with errors
/// ignored.
fn stop(signal: i32) -> ! {
    let discarded = crate::support::output::discard_partials_for_exit();
    if let Ok(message) = std::panic::catch_unwind(|| stop_message(signal, &discarded)) {
        use std::io::Write;
        let mut stderr = std::io::stderr().lock();
        let _ = stderr.write_all(message.as_bytes());
        let _ = stderr.flush();
    }
    signal_hook::low_level::exit(128 + signal)
}

/// What the handler says: the signal and activity, the outputs `discarded`, the
/// run's progress and how to continue or start again; one line each.
fn stop_message(signal: i32, discarded: &[std::path::PathBuf]) -> String {
    let notes = NOTES
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    let mut lines = Vec::new();
    let mut stopped = format!("rayvis: stopped by {}", signal_name(signal));
    if let Some(activity) = &notes.activity {
        stopped += &format!(": {activity}");
    }
    lines.push(stopped);
    for output in discarded {
        lines.push(format!(
            "rayvis: {}: not written (unfinished; its partial data was removed)",
            output.display()
        ));
    }
    if let Some(progress) = &notes.progress {
        lines.push(format!("rayvis: {progress}"));
    }
    match (&notes.resume, notes.resumable) {
        (Some((resume, _)), true) => lines.push(format!("rayvis: to continue: {resume}")),
        (Some((_, restart)), false) => lines.push(format!("rayvis: to start again: {restart}")),
        (None, _) => {}
    }
    // Start on a fresh line if a progress bar was being drawn.
    let clear = if std::io::stderr().is_terminal() {
        "\r\x1b[2K"
    } else {
        ""
    };
    format!("{clear}{}\n", lines.join("\n"))
}

/// `arguments` as one shell command line (single-quoted where needed).
pub fn shell_line(arguments: &[String]) -> String {
    let quote = |argument: &String| {
        let plain = !argument.is_empty()
            && argument
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_./=,:+@%".contains(c));
        if plain {
            argument.clone()
        } else {
            format!("'{}'", argument.replace('\'', r"'\''"))
        }
    };
    arguments.iter().map(quote).collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shell_lines_quote_what_a_shell_would_split() {
        let arguments: Vec<String> = ["rayvis", "train", "my scene.toml", "it's", "-o", "run/a"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        assert_eq!(
            shell_line(&arguments),
            r"rayvis train 'my scene.toml' 'it'\''s' -o run/a"
        );
    }

    /// The disposition of `signal` now (SIG_DFL, SIG_IGN or a handler's address).
    fn disposition(signal: i32) -> libc::sighandler_t {
        // SAFETY: sigaction with a null new action only reads the current one.
        unsafe {
            let mut current: libc::sigaction = std::mem::zeroed();
            assert_eq!(libc::sigaction(signal, std::ptr::null(), &mut current), 0);
            current.sa_sigaction
        }
    }

    #[test]
    fn the_guard_restores_default_dispositions_that_unregistering_leaves_behind() {
        let signals = signal_hook::iterator::Signals::new(STOPPING).unwrap();
        drop(signals);
        // signal-hook's own handler is still installed after unregistering.
        assert!(STOPPING.iter().all(|&s| disposition(s) != libc::SIG_DFL));
        drop(RestoreDefaults);
        assert!(STOPPING.iter().all(|&s| disposition(s) == libc::SIG_DFL));
    }
}

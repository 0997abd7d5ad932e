//! The `rayvis` binary: parse the command line, run the library, map errors to
//! exit codes (2 for bad input or usage, 1 for other failures). SIGINT, SIGTERM
//! and SIGHUP stop it cleanly with 130, 143 and 129
//! ([`rayvis::support::interrupt`]).

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = match rayvis::cli::Cli::try_parse() {
        Ok(cli) => cli,
        Err(error) => {
            let code = if error.use_stderr() { 2 } else { 0 };
            let _ = error.print();
            return ExitCode::from(code);
        }
    };
    if let Err(error) = rayvis::support::isa::check_environment()
        .and_then(|()| rayvis::support::interrupt::install())
    {
        report(&error);
        return ExitCode::from(error.exit_code() as u8);
    }
    let arguments: Vec<String> = std::env::args().collect();
    rayvis::support::interrupt::set_activity(rayvis::support::interrupt::shell_line(&arguments));
    match rayvis::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            report(&error);
            ExitCode::from(error.exit_code() as u8)
        }
    }
}

/// Print `error` to stderr; a stderr that cannot be written (`/dev/full`, a
/// closed pipe) does not turn the exit code into a panic's.
fn report(error: &rayvis::Error) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "rayvis: error: {error}");
}

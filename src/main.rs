//! The `rayvis` binary: parse the command line, run the library, map errors to
//! exit codes (2 for bad input or usage, 1 for other failures).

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
    match rayvis::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("rayvis: error: {error}");
            ExitCode::from(error.exit_code() as u8)
        }
    }
}

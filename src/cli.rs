//! The command line: one clap surface for every job, dispatched to
//! [`crate::commands`]. Each command owns its argument struct in its own file.
//!
//! Exit codes: 0 success, 2 bad input or usage, 1 any other failure. Progress
//! goes to stderr; with `--json` the last line of stdout is one JSON object.

use clap::{Parser, Subcommand};

use crate::commands;
use crate::Result;

/// rayvis: learn shadow-ray visibility in ray space.
#[derive(Debug, Parser)]
#[command(name = "rayvis", version, about, long_about = None)]
pub struct Cli {
    /// The job to run.
    #[command(subcommand)]
    pub command: Command,
}

/// Every job rayvis does.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Describe a scene (.toml) or a mesh (.obj).
    Info(commands::info::Args),
    /// Trace the same rays through Embree and the BVH and compare.
    Crosscheck(commands::crosscheck::Args),
    /// Write an Algorithm-1 visibility dataset (.npz).
    Sample(commands::sample::Args),
    /// Train the visibility classifier.
    Train(commands::train::Args),
    /// Fit a trained model's exact-mode thresholds and store them in its file.
    Calibrate(commands::calibrate::Args),
    /// Render direct illumination.
    Render(commands::render::Args),
    /// Evaluate a trained model against ray tracing and write a report.
    Eval(commands::eval::Args),
    /// Every trained model against ray tracing on one accuracy–time frontier.
    Frontier(commands::frontier::Args),
    /// Throughput of every back end on fixed query sets.
    Bench(commands::bench::Args),
    /// Sample, train, evaluate and report on the bunny, in a few minutes.
    Demo(commands::demo::Args),
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Info(args) => commands::info::run(&args),
        Command::Crosscheck(args) => commands::crosscheck::run(&args),
        Command::Sample(args) => commands::sample::run(&args),
        Command::Train(args) => commands::train::run(&args),
        Command::Calibrate(args) => commands::calibrate::run(&args),
        Command::Render(args) => commands::render::run(&args),
        Command::Eval(args) => commands::eval::run(&args),
        Command::Frontier(args) => commands::frontier::run(&args),
        Command::Bench(args) => commands::bench::run(&args),
        Command::Demo(args) => commands::demo::run(&args),
    }
}

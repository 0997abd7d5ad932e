//! One module per subcommand: its clap arguments and its `run` function.

pub mod bench;
pub mod bench_dataset;
pub mod bench_ladder;
pub mod calibrate;
pub mod common;
pub mod crosscheck;
pub mod demo;
pub mod eval;
pub mod eval_args;
pub mod frontier;
pub mod info;
pub mod render;
pub mod sample;
pub mod train;
pub mod visibility_choice;

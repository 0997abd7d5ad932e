//! `rayvis bench` (being written).

use crate::{Error, Result};

/// Arguments of `rayvis bench`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run `rayvis bench`.
pub fn run(_args: &Args) -> Result<()> {
    Err(Error::runtime("`rayvis bench` is not implemented yet"))
}

//! `rayvis eval` (being written).

use crate::{Error, Result};

/// Arguments of `rayvis eval`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run `rayvis eval`.
pub fn run(_args: &Args) -> Result<()> {
    Err(Error::runtime("`rayvis eval` is not implemented yet"))
}

//! `rayvis crosscheck` (being written).

use crate::{Error, Result};

/// Arguments of `rayvis crosscheck`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run `rayvis crosscheck`.
pub fn run(_args: &Args) -> Result<()> {
    Err(Error::runtime("`rayvis crosscheck` is not implemented yet"))
}

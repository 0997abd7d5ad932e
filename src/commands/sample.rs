//! `rayvis sample` (being written).

use crate::{Error, Result};

/// Arguments of `rayvis sample`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run `rayvis sample`.
pub fn run(_args: &Args) -> Result<()> {
    Err(Error::runtime("`rayvis sample` is not implemented yet"))
}

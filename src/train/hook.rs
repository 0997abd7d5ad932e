//! A hook the epoch loop calls once per trained epoch with that epoch's model,
//! so that a layer above training (the evaluation's learning-process strip) can
//! look at what the network has learned so far without training importing it.
//!
//! Contract: the hook sees the model after the epoch's last step and before its
//! validation; it cannot change the run (the model is borrowed immutably), so the
//! run's bytes are the same with or without it. An error it returns stops the run
//! like any other error of the epoch. Hooks compare equal to each other (they are
//! not part of what decides a run's result).

use crate::nn::model::Model;
use crate::Result;
use std::sync::Arc;

/// What the hook is called with: the 1-based epoch and its model.
pub type EpochCallback = dyn Fn(u64, &Model) -> Result<()> + Send + Sync;

/// An optional per-epoch callback (none by default).
#[derive(Clone, Default)]
pub struct EpochHook(Option<Arc<EpochCallback>>);

impl EpochHook {
    /// A hook calling `callback`.
    pub fn new(callback: Arc<EpochCallback>) -> Self {
        EpochHook(Some(callback))
    }

    /// Call the hook, if any.
    pub fn call(&self, epoch: u64, model: &Model) -> Result<()> {
        match &self.0 {
            Some(callback) => callback(epoch, model),
            None => Ok(()),
        }
    }
}

impl std::fmt::Debug for EpochHook {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() {
            "EpochHook(set)"
        } else {
            "EpochHook(none)"
        })
    }
}

impl PartialEq for EpochHook {
    fn eq(&self, _other: &Self) -> bool {
        true
    }
}

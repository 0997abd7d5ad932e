//! Training loop: fresh Algorithm-1 data per epoch, validation, checkpoints, metrics.

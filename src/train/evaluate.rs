//! A model on labelled rows: the mean loss and the confusion, over fixed-size
//! tasks in parallel, summed in task order (the same numbers on any thread count).

use super::data::Rows;
use crate::geometry::Ray;
use crate::metrics::Confusion;
use crate::nn::loss::binary_cross_entropy;
use crate::nn::model::Model;
use rayon::prelude::*;

/// Rows per evaluation task.
const VALIDATION_TASK_ROWS: usize = 4096;

/// Mean loss and confusion of `model` on `rows`, in parallel, summed in a fixed order.
pub fn evaluate(model: &Model, rows: &Rows) -> (f64, Confusion) {
    let (loss, confusion, _) = evaluate_with_band(model, rows, None);
    (loss, confusion)
}

/// [`evaluate`], and the confusion over the rows flagged in `band` when given.
pub fn evaluate_with_band(
    model: &Model,
    rows: &Rows,
    band: Option<&[bool]>,
) -> (f64, Confusion, Option<Confusion>) {
    let no_flags = vec![false; VALIDATION_TASK_ROWS];
    let flags = |task: usize, len: usize| -> &[bool] {
        band.map_or(&no_flags[..len], |b| {
            &b[task * VALIDATION_TASK_ROWS..task * VALIDATION_TASK_ROWS + len]
        })
    };
    let parts: Vec<(f64, Confusion, Confusion)> = rows
        .x
        .par_chunks(VALIDATION_TASK_ROWS * Ray::ROW)
        .zip(rows.y.par_chunks(VALIDATION_TASK_ROWS))
        .enumerate()
        .map(|(task, (x, y))| {
            let mut logits = vec![0.0f32; y.len()];
            model.logits_batch(x, &mut logits);
            let (mut confusion, mut in_band) = (Confusion::default(), Confusion::default());
            let mut loss = 0.0f64;
            for ((&z, &label), &flag) in logits.iter().zip(y).zip(flags(task, y.len())) {
                loss += binary_cross_entropy(z, label as f32) as f64;
                confusion.add(label == 1, z > 0.0);
                if flag {
                    in_band.add(label == 1, z > 0.0);
                }
            }
            (loss, confusion, in_band)
        })
        .collect();
    let (loss, confusion, in_band) = parts.into_iter().fold(
        (0.0, Confusion::default(), Confusion::default()),
        |(l, c, b), (pl, pc, pb)| (l + pl, c.merged(pc), b.merged(pb)),
    );
    (
        loss / rows.len().max(1) as f64,
        confusion,
        band.map(|_| in_band),
    )
}

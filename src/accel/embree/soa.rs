//! Occlusion of rays given as columns, through Embree's structure-of-arrays
//! stream (`rtcOccludedNp`): Embree reads the caller's six coordinate columns in
//! place, so no ray structure is built per query.
//!
//! Contract: [`occluded`] answers `true` for ray `i` exactly when the unbounded
//! ray `(origin_i, direction_i)` is traceable ([`is_traceable`]) and Embree finds
//! a hit with `t > TNEAR`, as the other query paths do. Rays go in batches of
//! [`BATCH`]; each batch's constant components (`tnear`, `time`, `mask`, `id`,
//! `flags`) come from one aligned static table, and only `tfar` (which Embree
//! overwrites with −∞ on a hit) lives on the stack. Embree wants each component
//! array aligned to 16 bytes: a batch whose columns are not, or that holds an
//! untraceable ray, is first copied into aligned stack columns, with each
//! untraceable ray replaced by a harmless one and marked inactive (`tfar <
//! tnear`, Embree's rule for streams).

use super::scene::CommittedScene;
use super::{new_context, sys, TNEAR};
use crate::accel::bvh::validate::MAX_COORDINATE;

/// Rays per `rtcOccludedNp` call.
pub const BATCH: usize = 128;

/// `BATCH` values aligned for Embree's vector loads.
#[repr(C, align(64))]
#[derive(Clone, Copy)]
struct Aligned<T: Copy>([T; BATCH]);

/// The components that are the same for every ray of a batch. Embree's
/// occlusion queries read them and never write them.
struct Constants {
    tnear: Aligned<f32>,
    time: Aligned<f32>,
    mask: Aligned<u32>,
    zero: Aligned<u32>,
}

static CONSTANTS: Constants = Constants {
    tnear: Aligned([TNEAR; BATCH]),
    time: Aligned([0.0; BATCH]),
    mask: Aligned([u32::MAX; BATCH]),
    zero: Aligned([0; BATCH]),
};

/// True when the unbounded ray of lane `i` can be traced: every coordinate
/// finite and at most [`MAX_COORDINATE`] in magnitude, and a non-zero direction
/// (what [`is_traceable`](crate::accel::bvh::validate::is_traceable) checks).
#[inline(always)]
fn traceable(columns: &[&[f32]; 6], i: usize) -> bool {
    // Non-short-circuit `&`/`|` so that a loop over lanes has no branches.
    let bounded = columns
        .iter()
        .fold(true, |ok, c| ok & (c[i].abs() <= MAX_COORDINATE));
    bounded & ((columns[3][i] != 0.0) | (columns[4][i] != 0.0) | (columns[5][i] != 0.0))
}

/// Answers for the rays of `columns` (origin x, y, z, direction x, y, z; all
/// `occluded.len()` long) in `scene`, `rtcOccludedNp` batch by batch. Takes the
/// committed scene, not a raw handle, so that a safe call cannot pass Embree a
/// scene that is not committed or no longer exists.
pub fn occluded(scene: &CommittedScene, columns: [&[f32]; 6], occluded: &mut [bool]) {
    let scene = scene.handle();
    assert!(
        columns.iter().all(|c| c.len() == occluded.len()),
        "one answer per ray"
    );
    let mut context = new_context();
    let mut tfar = Aligned([f32::INFINITY; BATCH]);
    for (start, answers) in (0..occluded.len())
        .step_by(BATCH)
        .zip(occluded.chunks_mut(BATCH))
    {
        let n = answers.len();
        let batch: [&[f32]; 6] = std::array::from_fn(|c| &columns[c][start..start + n]);
        let aligned = batch
            .iter()
            .all(|c| (c.as_ptr() as usize).is_multiple_of(16));
        let all_traceable = (0..n).fold(true, |ok, i| ok & traceable(&batch, i));
        tfar.0[..n].fill(f32::INFINITY);
        if aligned && all_traceable {
            trace(scene, &mut context, batch, &mut tfar, n);
        } else {
            // Copy, with untraceable rays replaced by an inactive dummy.
            let mut copy = [Aligned([0.0f32; BATCH]); 6];
            for i in 0..n {
                if traceable(&batch, i) {
                    for c in 0..6 {
                        copy[c].0[i] = batch[c][i];
                    }
                } else {
                    copy[5].0[i] = 1.0;
                    tfar.0[i] = 0.0; // below tnear: inactive
                }
            }
            trace(
                scene,
                &mut context,
                std::array::from_fn(|c| &copy[c].0[..n]),
                &mut tfar,
                n,
            );
        }
        for (answer, &t) in answers.iter_mut().zip(&tfar.0[..n]) {
            *answer = t == f32::NEG_INFINITY;
        }
    }
}

/// One `rtcOccludedNp` over `n ≤ BATCH` rays whose columns are 16-byte aligned.
fn trace(
    scene: sys::RTCScene,
    context: &mut sys::RTCIntersectContext,
    batch: [&[f32]; 6],
    tfar: &mut Aligned<f32>,
    n: usize,
) {
    debug_assert!(n <= BATCH && batch.iter().all(|c| c.len() == n));
    debug_assert!(batch
        .iter()
        .all(|c| (c.as_ptr() as usize).is_multiple_of(16)));
    // Embree's occlusion writes only `tfar`; the other pointers are read-only
    // (the `*mut` of the C struct is not used for writing).
    let ray = sys::RTCRayNp {
        org_x: batch[0].as_ptr().cast_mut(),
        org_y: batch[1].as_ptr().cast_mut(),
        org_z: batch[2].as_ptr().cast_mut(),
        tnear: CONSTANTS.tnear.0.as_ptr().cast_mut(),
        dir_x: batch[3].as_ptr().cast_mut(),
        dir_y: batch[4].as_ptr().cast_mut(),
        dir_z: batch[5].as_ptr().cast_mut(),
        time: CONSTANTS.time.0.as_ptr().cast_mut(),
        tfar: tfar.0.as_mut_ptr(),
        mask: CONSTANTS.mask.0.as_ptr().cast_mut(),
        id: CONSTANTS.zero.0.as_ptr().cast_mut(),
        flags: CONSTANTS.zero.0.as_ptr().cast_mut(),
    };
    // SAFETY: the scene is committed; every component pointer addresses at least
    // `n` values aligned to 16 bytes (checked above, or the aligned statics and
    // stack arrays); Embree writes only through `tfar`, which is exclusively
    // borrowed here.
    unsafe { sys::rtcOccludedNp(scene, context, &ray, n as u32) };
}

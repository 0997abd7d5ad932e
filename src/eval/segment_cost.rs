//! What a shadow query costs on the renderer's own segments.
//!
//! Contract. [`price_segments`] hands every back end the same recorded batches
//! of a [`SegmentWorkload`] through [`Visibility::occluded`], batch by batch as
//! the renderer hands them, in parallel over batches on the current rayon pool:
//! the ground truth, the other geometric back ends, and per trained model its
//! learned back end (`neural_<NAME>`: routing, encoding, network, and ray tracing
//! of the segments with an end inside the bounding sphere, all inside the timed
//! call), its hybrid at one confidence (`hybrid_<NAME>`) and, given its
//! thresholds, its exact mode (`exact_<NAME>`), plus any further back ends the
//! caller names. Besides, per model, the network
//! alone (`neural_<NAME>` in `ns_per_network_query`) on the inputs the routing
//! hands it, grouped by the same batches.
//!
//! Timing. [`PricingSettings::rounds`] rounds; in each, every contender makes one
//! timed pass, in an order rotated by one place per round, so that none always
//! runs first or after the same neighbour; a pass answers the batches repeated
//! until at least [`PricingSettings::min_segments`] segments. The figure is the
//! median over the rounds of ns per segment (wall time × threads is not
//! applied: it is an inverse throughput at the pool's thread count), reported with
//! the lowest and the highest round.
//!
//! Answers. One untimed pass per back end gives its answers: `disagreements`
//! counts the segments where they differ from the ground truth's (0 for an exact
//! back end), and `routing` how the learned and hybrid back ends sent the
//! segments (network, visible without it, traced).

use super::segment_workload::SegmentWorkload;
use crate::geometry::Ray;
use crate::support::rounds::{median, rotated_rounds};
use crate::visibility::hybrid::{HybridVisibility, LogitThresholds};
use crate::visibility::neural::{
    segment_query, NeuralVisibility, QueryCounts, RayClassifier, SegmentQuery,
};
use crate::visibility::Visibility;
use crate::Result;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Instant;

/// How much to measure.
#[derive(Clone, Debug, PartialEq)]
pub struct PricingSettings {
    /// Timed rounds (the median is reported).
    pub rounds: usize,
    /// Fewest segments one timed pass answers (the batches are repeated).
    pub min_segments: u64,
    /// The hybrid's confidences τ: the first is `hybrid_<NAME>`, each other
    /// `hybrid_<NAME>@<τ>`.
    pub hybrid_confidences: Vec<f32>,
    /// The learned domain: bounding-sphere radius `r_min` and training radius `r_max`.
    pub r_min: f32,
    /// See `r_min`.
    pub r_max: f32,
}

impl PricingSettings {
    /// The commands' settings for a scene's learned domain: 5 rounds of at least
    /// 2¹⁹ segments, the hybrid at τ = 0.3.
    pub fn standard(r_min: f32, r_max: f32) -> Self {
        PricingSettings {
            rounds: 5,
            min_segments: 1 << 19,
            hybrid_confidences: vec![0.3],
            r_min,
            r_max,
        }
    }
}

/// A trained model to price, by the name its keys carry.
#[derive(Clone)]
pub struct PricedModel {
    /// The `NAME` of `neural_<NAME>` / `hybrid_<NAME>` / `exact_<NAME>`.
    pub name: String,
    /// The network.
    pub classifier: Arc<dyn RayClassifier>,
    /// Its exact-mode thresholds, when the exact mode is priced too.
    pub exact: Option<LogitThresholds>,
}

/// Every figure of one pricing (module docs); the `--json` object's `segments`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SegmentPricing {
    /// What was rendered to record the segments.
    pub workload: String,
    /// Segments of the workload (every back end answers all of them).
    pub segments: u64,
    /// Batches they came in.
    pub batches: u64,
    /// Of them, those the renderer hands a ray tracer (culled by the occluder's
    /// own sphere); the rest a tracer is never asked in a render.
    pub tracer_segments: u64,
    /// Self-shadowing segments of the same renders (always traced, not priced).
    pub self_shadow_segments: u64,
    /// The ground truth's key.
    pub reference: String,
    /// Timed rounds.
    pub rounds: usize,
    /// Segments answered per timed pass.
    pub segments_per_pass: u64,
    /// The confidence τ of `hybrid_<NAME>`.
    pub hybrid_confidence: f32,
    /// Every hybrid τ priced (`hybrid_<NAME>@<τ>` after the first).
    pub hybrid_confidences: Vec<f32>,
    /// Median ns per segment, by back end key.
    pub ns_per_segment: BTreeMap<String, f64>,
    /// `[lowest, highest]` round of ns per segment, by back end key.
    pub ns_per_segment_spread: BTreeMap<String, [f64; 2]>,
    /// Median ns per network query of each model's network alone, keyed
    /// `neural_<NAME>`.
    pub ns_per_network_query: BTreeMap<String, f64>,
    /// How each routing back end answered the workload.
    pub routing: BTreeMap<String, QueryCounts>,
    /// Answers that differ from the ground truth's, by back end key.
    pub disagreements: BTreeMap<String, u64>,
}

/// One thing timed in the rounds.
enum Contender {
    /// A back end answering the batches.
    Backend(Arc<dyn Visibility>),
    /// A network alone on the inputs of each batch (empty batches dropped).
    Network(Arc<dyn RayClassifier>, Vec<Vec<f32>>),
}

impl Contender {
    /// What one of its timed passes answers: batches repeated so that a pass
    /// has at least `min_segments` rows; returns (repetitions, rows per pass).
    fn pass_size(&self, workload: &SegmentWorkload, min_segments: u64) -> (u64, u64) {
        let rows = match self {
            Contender::Backend(_) => workload.segment_count(),
            Contender::Network(_, inputs) => network_rows(inputs),
        };
        let copies = min_segments.div_ceil(rows.max(1)).max(1);
        (copies, rows * copies)
    }
}

/// Price every back end on `workload` (module docs). `truth` is the ground
/// truth's key and back end; `others` further back ends (keys as given), timed
/// and checked like the geometric ones.
pub fn price_segments(
    workload: &SegmentWorkload,
    truth: (&str, Arc<dyn Visibility>),
    others: Vec<(String, Arc<dyn Visibility>)>,
    models: &[PricedModel],
    settings: &PricingSettings,
) -> Result<SegmentPricing> {
    let (reference, truth_backend) = truth;
    // Contenders: the truth, the others, then per model its learned back end,
    // its hybrid and its network alone.
    let mut contenders: Vec<(String, Contender)> = vec![(
        reference.to_string(),
        Contender::Backend(truth_backend.clone()),
    )];
    for (key, backend) in others {
        contenders.push((key, Contender::Backend(backend)));
    }
    let mut networks = Vec::new();
    for model in models {
        let neural = NeuralVisibility::new(
            model.classifier.clone(),
            truth_backend.clone(),
            settings.r_min,
            settings.r_max,
        );
        let key = format!("neural_{}", model.name);
        contenders.push((key.clone(), Contender::Backend(Arc::new(neural))));
        for (index, &tau) in settings.hybrid_confidences.iter().enumerate() {
            let hybrid = HybridVisibility::new(
                model.classifier.clone(),
                truth_backend.clone(),
                settings.r_min,
                settings.r_max,
                tau,
            )?;
            let hybrid_key = match index {
                0 => format!("hybrid_{}", model.name),
                _ => format!("hybrid_{}@{tau}", model.name),
            };
            contenders.push((hybrid_key, Contender::Backend(Arc::new(hybrid))));
        }
        if let Some(thresholds) = model.exact {
            let exact = HybridVisibility::with_thresholds(
                model.classifier.clone(),
                truth_backend.clone(),
                settings.r_min,
                settings.r_max,
                thresholds,
            );
            let exact_key = format!("exact_{}", model.name);
            contenders.push((exact_key, Contender::Backend(Arc::new(exact))));
        }
        let inputs = network_inputs(workload, settings.r_min, settings.r_max);
        networks.push((key, Contender::Network(model.classifier.clone(), inputs)));
    }
    // Answers and routing from one untimed pass each.
    let truth_answers = answers(truth_backend.as_ref(), workload);
    let mut disagreements = BTreeMap::new();
    let mut routing = BTreeMap::new();
    for (key, contender) in &contenders {
        if let Contender::Backend(backend) = contender {
            backend.reset_routing();
            let got = answers(backend.as_ref(), workload);
            let differ = got
                .iter()
                .zip(&truth_answers)
                .filter(|(a, b)| a != b)
                .count();
            disagreements.insert(key.clone(), differ as u64);
            if let Some(counts) = backend.routing() {
                routing.insert(key.clone(), counts);
            }
        }
    }
    let segments = workload.segment_count();
    let network_base = contenders.len();
    contenders.extend(networks);
    let times = timed_rounds(&contenders, workload, settings);
    // Per-segment figures for the back ends, per-query ones for the networks.
    let mut ns_per_segment = BTreeMap::new();
    let mut ns_per_segment_spread = BTreeMap::new();
    let mut ns_per_network_query = BTreeMap::new();
    for (index, ((key, contender), seconds)) in contenders.iter().zip(&times).enumerate() {
        let (_, rows) = contender.pass_size(workload, settings.min_segments);
        let ns: Vec<f64> = seconds
            .iter()
            .map(|s| s * 1e9 / rows.max(1) as f64)
            .collect();
        if index >= network_base {
            ns_per_network_query.insert(key.clone(), median(&ns));
        } else {
            ns_per_segment.insert(key.clone(), median(&ns));
            ns_per_segment_spread.insert(key.clone(), spread(&ns));
        }
    }
    let (_, segments_per_pass) = contenders[0].1.pass_size(workload, settings.min_segments);
    Ok(SegmentPricing {
        workload: workload.description.clone(),
        segments,
        batches: workload.batches.len() as u64,
        tracer_segments: workload.tracer_segments,
        self_shadow_segments: workload.self_shadow_segments,
        reference: reference.to_string(),
        rounds: settings.rounds.max(1),
        segments_per_pass,
        hybrid_confidence: settings.hybrid_confidences.first().copied().unwrap_or(0.0),
        hybrid_confidences: settings.hybrid_confidences.clone(),
        ns_per_segment,
        ns_per_segment_spread,
        ns_per_network_query,
        routing,
        disagreements,
    })
}

/// The network's input rows of each batch (as the learned back end routes it);
/// batches without a network query are left out.
fn network_inputs(workload: &SegmentWorkload, r_min: f32, r_max: f32) -> Vec<Vec<f32>> {
    workload
        .batches
        .iter()
        .map(|batch| {
            let mut rows = Vec::new();
            for segment in batch {
                if let SegmentQuery::Network { p, omega } = segment_query(segment, r_min, r_max) {
                    rows.extend_from_slice(&[p.x, p.y, p.z, omega.x, omega.y, omega.z]);
                }
            }
            rows
        })
        .filter(|rows| !rows.is_empty())
        .collect()
}

/// Rows of all network batches.
fn network_rows(inputs: &[Vec<f32>]) -> u64 {
    inputs
        .iter()
        .map(|rows| (rows.len() / Ray::ROW) as u64)
        .sum()
}

/// Every answer of `backend` on the workload, batch after batch.
fn answers(backend: &dyn Visibility, workload: &SegmentWorkload) -> Vec<bool> {
    let per_batch: Vec<Vec<bool>> = workload
        .batches
        .par_iter()
        .map(|batch| {
            let mut out = vec![false; batch.len()];
            backend.occluded(batch, &mut out);
            out
        })
        .collect();
    per_batch.concat()
}

/// Seconds of each contender's pass, per round (rotated order, module docs).
fn timed_rounds(
    contenders: &[(String, Contender)],
    workload: &SegmentWorkload,
    settings: &PricingSettings,
) -> Vec<Vec<f64>> {
    let mut passes: Vec<Box<dyn FnMut() -> f64 + '_>> = contenders
        .iter()
        .map(|(_, contender)| {
            let (copies, _) = contender.pass_size(workload, settings.min_segments);
            let pass = move || match contender {
                Contender::Backend(backend) => time_backend(backend.as_ref(), workload, copies),
                Contender::Network(classifier, inputs) => {
                    time_network(classifier.as_ref(), inputs, copies)
                }
            };
            Box::new(pass) as Box<dyn FnMut() -> f64 + '_>
        })
        .collect();
    let mut passes: Vec<&mut dyn FnMut() -> f64> = passes
        .iter_mut()
        .map(|pass| pass.as_mut() as &mut dyn FnMut() -> f64)
        .collect();
    rotated_rounds(&mut passes, settings.rounds)
}

/// One pass of `backend` over the batches repeated `copies` times.
fn time_backend(backend: &dyn Visibility, workload: &SegmentWorkload, copies: u64) -> f64 {
    let batches = &workload.batches;
    let total = batches.len() * copies as usize;
    let start = Instant::now();
    let occluded: usize = (0..total)
        .into_par_iter()
        .map_init(Vec::new, |out, index| {
            let batch = &batches[index % batches.len()];
            out.clear();
            out.resize(batch.len(), false);
            backend.occluded(batch, out);
            out.iter().filter(|&&o| o).count()
        })
        .sum();
    std::hint::black_box(occluded);
    start.elapsed().as_secs_f64()
}

/// One pass of the network alone over its batches repeated `copies` times.
fn time_network(classifier: &dyn RayClassifier, inputs: &[Vec<f32>], copies: u64) -> f64 {
    if inputs.is_empty() {
        return 0.0;
    }
    let total = inputs.len() * copies as usize;
    let start = Instant::now();
    let sum: f32 = (0..total)
        .into_par_iter()
        .map_init(Vec::new, |out, index| {
            let rows = &inputs[index % inputs.len()];
            out.clear();
            out.resize(rows.len() / Ray::ROW, 0.0);
            classifier.logits(rows, out);
            out.iter().sum::<f32>()
        })
        .sum();
    std::hint::black_box(sum);
    start.elapsed().as_secs_f64()
}

/// `[lowest, highest]` of `values` (`[0, 0]` for none).
fn spread(values: &[f64]) -> [f64; 2] {
    let lowest = values.iter().copied().fold(f64::INFINITY, f64::min);
    let highest = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if values.is_empty() {
        [0.0, 0.0]
    } else {
        [lowest, highest]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::visibility::neural::classifiers::SphereOracle;
    use glam::Vec3;
    use std::sync::atomic::{AtomicU64, Ordering};

    /// A back end that answers through brute force and adds up what it is
    /// handed: segment count and an order-free digest of the segments' bits.
    struct Counting {
        inner: BruteForce,
        segments: AtomicU64,
        digest: AtomicU64,
    }

    impl Visibility for Counting {
        fn name(&self) -> &str {
            "counting"
        }
        fn occluded(&self, segments: &[Ray], occluded: &mut [bool]) {
            self.segments
                .fetch_add(segments.len() as u64, Ordering::Relaxed);
            let digest = segments.iter().fold(0u64, |sum, ray| {
                let bits = ray.row().map(f32::to_bits);
                let hash = bits.iter().fold(0xcbf29ce484222325u64, |h, &b| {
                    (h ^ u64::from(b)).wrapping_mul(0x100000001b3)
                });
                sum.wrapping_add(hash)
            });
            self.digest.fetch_add(digest, Ordering::Relaxed);
            self.inner.occluded(segments, occluded);
        }
        fn traces_geometry(&self) -> bool {
            true
        }
    }

    #[test]
    fn every_back_end_is_handed_the_same_segments_and_exact_ones_agree() {
        let scene = crate::eval::fixtures::analytic_sphere_scene(40, 30);
        let brute = BruteForce::new(&scene.geometry);
        let workload = SegmentWorkload::record(&scene, &brute).unwrap();
        let counting = |_: ()| {
            Arc::new(Counting {
                inner: BruteForce::new(&scene.geometry),
                segments: AtomicU64::new(0),
                digest: AtomicU64::new(0),
            })
        };
        let (truth, other) = (counting(()), counting(()));
        // The analytic sphere's oracle is exact up to rounding at the silhouette.
        let oracle = PricedModel {
            name: "oracle".into(),
            classifier: Arc::new(SphereOracle {
                center: Vec3::ZERO,
                radius: crate::eval::fixtures::normalised_sphere_radius(),
                sharpness: 1e4,
            }),
            exact: Some(LogitThresholds {
                visible_at_most: -50.0,
                occluded_at_least: 50.0,
            }),
        };
        let settings = PricingSettings {
            rounds: 3,
            min_segments: 3 * workload.segment_count() + 1,
            ..PricingSettings::standard(1.0, 7.0)
        };
        let pricing = price_segments(
            &workload,
            ("truth", truth.clone()),
            vec![("other".to_string(), other.clone())],
            &[oracle],
            &settings,
        )
        .unwrap();
        // Four copies per pass (3·n + 1 rows), three timed rounds, plus one
        // untimed pass for the answers; the truth also answers the learned back
        // ends' fallbacks, so it is compared through `other` alone.
        let n = workload.segment_count();
        assert_eq!(pricing.segments, n);
        assert_eq!(pricing.segments_per_pass, 4 * n);
        assert_eq!(other.segments.load(Ordering::Relaxed), (3 * 4 + 1) * n);
        let once: u64 = workload.segments().fold(0, |sum, ray| {
            let bits = ray.row().map(f32::to_bits);
            sum.wrapping_add(bits.iter().fold(0xcbf29ce484222325u64, |h, &b| {
                (h ^ u64::from(b)).wrapping_mul(0x100000001b3)
            }))
        });
        assert_eq!(other.digest.load(Ordering::Relaxed), once.wrapping_mul(13));
        // Exact back ends agree; the learned ones answered every segment.
        assert_eq!(pricing.disagreements["other"], 0);
        assert_eq!(pricing.disagreements["truth"], 0);
        assert!(pricing.disagreements["neural_oracle"] <= n / 1000);
        let routing = pricing.routing["neural_oracle"];
        assert_eq!(routing.total(), n);
        assert!(routing.queried > 0);
        // The exact mode traces what its thresholds do not trust: no error.
        assert_eq!(pricing.disagreements["exact_oracle"], 0);
        for key in [
            "truth",
            "other",
            "neural_oracle",
            "hybrid_oracle",
            "exact_oracle",
        ] {
            let ns = pricing.ns_per_segment[key];
            let [low, high] = pricing.ns_per_segment_spread[key];
            assert!(
                ns > 0.0 && low <= ns && ns <= high,
                "{key}: {ns} in [{low}, {high}]"
            );
        }
        assert!(pricing.ns_per_network_query["neural_oracle"] > 0.0);
    }

    #[test]
    fn spread_of_a_few_rounds() {
        assert_eq!(spread(&[3.0, 1.0, 2.0]), [1.0, 3.0]);
        assert_eq!(spread(&[]), [0.0, 0.0]);
    }
}

//! Where a model's network query spends its time: the routing, each stage of the
//! encoding and each dense layer, timed on the renderer's own segments, beside
//! the analytic roofline ([`super::roofline`]).
//!
//! Contract. [`profile_model`] replays a [`SegmentWorkload`] batch by batch on
//! the calling thread (one thread: the figures are the cost of a query on one
//! core). Per batch it times the routing (`prepare_batch`, the learned back
//! end's bounding tests and sorting into queried, skipped and traced), then cuts
//! the batch's network inputs into blocks of [`BLOCK_ROWS`] rows, as
//! [`Model::logits_batch`] does, and runs each block through the production
//! functions one stage after another, reading the clock between stages:
//!
//! | stage | what runs |
//! |---|---|
//! | `encoding.base` | the base parameterisation (the chord: [`LiftedBase::encode_base`]) |
//! | `encoding.fourier` | the Fourier octaves, or the copy into the row without them ([`LiftedBase::lift`]) |
//! | `encoding.grid.points` | the points along the chord ([`chord_point_rows`]), in blocks of lanes ([`point_blocks`]) |
//! | `encoding.grid.corners` | per level, every block's 8 corner indices (dense or hashed) and trilinear weights ([`level_corners`]) |
//! | `encoding.grid.gathers` | per level, the table gathers and the interpolation ([`interpolate_level`]) |
//! | `layer.K.product` | hidden layer K's product `a · Wᵀ` ([`Model::layer_product`]) |
//! | `layer.K.bias_relu` | its bias and ReLU ([`Model::layer_bias_activation`]) |
//! | `output.product`, `output.bias` | the output layer's |
//!
//! A base that fills the whole row (no octaves, no grid: the thesis's raw
//! `(p, ω)`) is written in place and has no `encoding.fourier` stage. The grid's
//! lookup is fused in production ([`encode_grid`]); the profile runs it in its
//! two phases, which give the same bits, and times the fused lookup besides
//! (`grid_lookup_fused_ns_per_query`) so that the split's own cost shows.
//! `identical_logits` says whether the staged path's logits equal
//! [`Model::logits_batch`]'s bit for bit (they must).
//!
//! Timing. [`ProfileSettings::rounds`] rounds; in each, three passes — the
//! stages, the whole production forward pass ([`Model::logits_batch`] per batch,
//! `forward_ns_per_query`) and the fused grid lookup — in an order rotated by
//! one per round; a pass replays the workload until at least
//! [`ProfileSettings::min_queries`] network queries. Each figure is the median
//! over the rounds in ns per network query (routing also per segment). The sum
//! of the network stages (`stage_sum_ns_per_query`) exceeds the forward pass by
//! the clock reads (`clock_ns_per_query`: one read per stage and level, its cost
//! measured) and the split's buffers.

use super::roofline::{roofline, CacheHierarchy, Roofline};
use super::segment_workload::SegmentWorkload;
use crate::geometry::Ray;
use crate::nn::encoding::grid::split::{
    interpolate_level, level_corners, point_blocks, PointBlocks,
};
use crate::nn::encoding::grid::{chord_point_rows, encode_grid};
use crate::nn::encoding::part::Columns;
use crate::nn::encoding::{Encoder, GridLevel, GridSpec, LiftedBase};
use crate::nn::model::{Model, BLOCK_ROWS};
use crate::support::rounds::median;
use crate::visibility::neural::prepare_batch;
use glam::Vec3;
use serde::Serialize;
use std::ops::Range;
use std::time::Instant;

/// How much to measure.
#[derive(Clone, Debug, PartialEq)]
pub struct ProfileSettings {
    /// Rounds (the median is reported).
    pub rounds: usize,
    /// Fewest network queries one pass answers (the workload is replayed).
    pub min_queries: u64,
    /// The learned domain's bounding-sphere radius (the routing's).
    pub r_min: f32,
    /// The training region's outer radius (the routing's).
    pub r_max: f32,
}

/// One stage's time.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StageTime {
    /// The stage's name (module docs).
    pub stage: String,
    /// Median nanoseconds per network query.
    pub ns_per_query: f64,
    /// Its share of `stage_sum_ns_per_query`.
    pub share: f64,
}

/// The measured split of one model's query (module docs).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct InferenceSplit {
    /// How it was measured, in words.
    pub method: &'static str,
    /// Threads (always 1: the cost on one core).
    pub threads: usize,
    /// Rounds (medians over them).
    pub rounds: usize,
    /// Segments the routing saw per pass.
    pub segments_per_pass: u64,
    /// Network queries per pass.
    pub queries_per_pass: u64,
    /// Mean network queries per renderer batch (those with any).
    pub queries_per_batch: f64,
    /// Rows per block of the network ([`BLOCK_ROWS`]).
    pub block_rows: usize,
    /// The routing, per segment it sees.
    pub routing_ns_per_segment: f64,
    /// The routing, per network query.
    pub routing_ns_per_query: f64,
    /// The network's stages in order.
    pub stages: Vec<StageTime>,
    /// The sum of `stages`.
    pub stage_sum_ns_per_query: f64,
    /// The production forward pass ([`Model::logits_batch`]) on the same blocks.
    pub forward_ns_per_query: f64,
    /// `stage_sum_ns_per_query / forward_ns_per_query`.
    pub stage_sum_over_forward: f64,
    /// The clock reads' share of the stage sum (measured cost × reads).
    pub clock_ns_per_query: f64,
    /// The production grid lookup (corners, gathers and interpolation fused;
    /// `null` without a grid), to set against the two split stages.
    pub grid_lookup_fused_ns_per_query: Option<f64>,
    /// Whether the staged logits equal the forward pass's bit for bit.
    pub identical_logits: bool,
}

/// A model's measured split and its roofline.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ModelProfile {
    /// The measured split.
    pub split: InferenceSplit,
    /// The analytic counts.
    pub roofline: Roofline,
}

/// Profile `model` on `workload` (module docs).
pub fn profile_model(
    model: &Model,
    workload: &SegmentWorkload,
    settings: &ProfileSettings,
    caches: &CacheHierarchy,
) -> ModelProfile {
    ModelProfile {
        split: measure_split(model, workload, settings),
        roofline: roofline(model, caches),
    }
}

/// The grid part of a model's encoding, ready for the split.
struct GridPlan {
    spec: GridSpec,
    levels: Vec<GridLevel>,
    radius: f32,
    parameters: Range<usize>,
    columns: Columns,
}

/// The stages of one model, in the order they run, with the parts they need.
struct Plan<'a> {
    model: &'a Model,
    lifted: LiftedBase,
    lifted_columns: Columns,
    grid: Option<GridPlan>,
    names: Vec<String>,
}

impl<'a> Plan<'a> {
    fn new(model: &'a Model) -> Plan<'a> {
        let spec = *model.encoder().spec();
        let encoder = Encoder::new(&spec);
        let width = encoder.width();
        // EncodingSpec::parts: the lifted base first, then the grid when there is one.
        let placed = encoder.parts();
        let lifted = LiftedBase {
            base: spec.base,
            octaves: spec.fourier_octaves as usize,
            radius: spec.sphere_radius,
        };
        let lifted_columns = placed[0].columns(width);
        let grid = spec.grid.map(|grid| GridPlan {
            spec: grid,
            levels: grid.level_layout(),
            radius: spec.sphere_radius,
            parameters: placed[1].parameters.clone(),
            columns: placed[1].columns(width),
        });
        let mut names = vec!["encoding.base".to_string()];
        if !lifted.base_fills_the_row(lifted_columns) {
            names.push("encoding.fourier".into());
        }
        if grid.is_some() {
            for stage in ["points", "corners", "gathers"] {
                names.push(format!("encoding.grid.{stage}"));
            }
        }
        let layers = model.layer_shapes().len();
        for index in 0..layers {
            let (layer, bias) = match index + 1 == layers {
                true => ("output".to_string(), "bias"),
                false => (format!("layer.{index}"), "bias_relu"),
            };
            names.push(format!("{layer}.product"));
            names.push(format!("{layer}.{bias}"));
        }
        Plan {
            model,
            lifted,
            lifted_columns,
            grid,
            names,
        }
    }
}

/// The buffers of one block (reused).
#[derive(Default)]
struct Buffers {
    ping: Vec<f32>,
    pong: Vec<f32>,
    base: Vec<f32>,
    points: Vec<Vec3>,
    blocks: PointBlocks,
}

/// Seconds per stage, accumulated over a pass, and the clock reads made.
struct StageClock {
    seconds: Vec<f64>,
    reads: u64,
}

impl StageClock {
    /// Add the time since `since` to stage `stage`; the time now.
    #[inline]
    fn lap(&mut self, stage: usize, since: Instant) -> Instant {
        let now = Instant::now();
        self.seconds[stage] += (now - since).as_secs_f64();
        self.reads += 1;
        now
    }
}

/// One block (`rows ≤ BLOCK_ROWS` raw rows) through the stages; the logits stay
/// in the first `rows` floats of `buffers.ping`.
fn staged_block(plan: &Plan<'_>, raw: &[f32], buffers: &mut Buffers, clock: &mut StageClock) {
    let rows = raw.len() / Ray::ROW;
    let model = plan.model;
    let width = model.input_size();
    let Buffers {
        ping,
        pong,
        base,
        points,
        blocks,
    } = buffers;
    let mut stage = 0;
    let mut time = Instant::now();
    let encoded = &mut ping[..rows * width];
    // The lifted base (LiftedBase::encode_rows, its two steps apart).
    if plan.lifted.base_fills_the_row(plan.lifted_columns) {
        plan.lifted.base.encode(raw, plan.lifted.radius, encoded);
        time = clock.lap(stage, time);
        stage += 1;
    } else {
        plan.lifted.encode_base(raw, base);
        time = clock.lap(stage, time);
        plan.lifted.lift(base, encoded, plan.lifted_columns);
        time = clock.lap(stage + 1, time);
        stage += 2;
    }
    // The grid (GridPart's inference form, its lookup in two phases per level).
    if let Some(grid) = &plan.grid {
        let table = &model.encoder().parameters()[grid.parameters.clone()];
        let count = rows * grid.spec.points as usize;
        points.resize(count, Vec3::ZERO);
        chord_point_rows(&grid.spec, raw, grid.radius, points);
        let place = (grid.columns.stride, grid.columns.first);
        point_blocks(&grid.spec, &grid.levels, points, place, blocks);
        time = clock.lap(stage, time);
        for (index, level) in grid.levels.iter().enumerate() {
            level_corners(level, blocks);
            time = clock.lap(stage + 1, time);
            interpolate_level(&grid.spec, &grid.levels, index, blocks, table, encoded);
            time = clock.lap(stage + 2, time);
        }
        stage += 3;
    }
    // The dense layers (Model::layer_forward's two steps apart).
    for index in 0..model.layer_shapes().len() {
        model.layer_product(index, rows, ping, pong);
        time = clock.lap(stage, time);
        model.layer_bias_activation(index, rows, pong);
        time = clock.lap(stage + 1, time);
        stage += 2;
        std::mem::swap(ping, pong);
    }
}

/// The production grid lookup (`encode_grid`) of one block, timed alone (the
/// chord points before it are not).
fn fused_grid_block(plan: &Plan<'_>, raw: &[f32], buffers: &mut Buffers) -> f64 {
    let Some(grid) = &plan.grid else {
        return 0.0;
    };
    let rows = raw.len() / Ray::ROW;
    let table = &plan.model.encoder().parameters()[grid.parameters.clone()];
    buffers
        .points
        .resize(rows * grid.spec.points as usize, Vec3::ZERO);
    chord_point_rows(&grid.spec, raw, grid.radius, &mut buffers.points);
    let out = &mut buffers.ping[..rows * grid.columns.stride];
    let start = Instant::now();
    encode_grid(
        &grid.spec,
        &grid.levels,
        &buffers.points,
        table,
        out,
        grid.columns.stride,
        grid.columns.first,
    );
    start.elapsed().as_secs_f64()
}

/// One round's seconds: per stage, the routing, the forward pass, the fused
/// grid lookup; and the clock reads of the staged pass.
struct RoundSeconds {
    stages: Vec<f64>,
    routing: f64,
    forward: f64,
    fused_grid: f64,
    reads: u64,
}

/// The staged pass: the routing of every batch and the stages of its blocks,
/// the workload replayed `copies` times; the logits of the first copy in
/// `logits` when given.
fn staged_pass(
    plan: &Plan<'_>,
    workload: &SegmentWorkload,
    settings: &ProfileSettings,
    copies: u64,
    mut logits: Option<&mut Vec<f32>>,
    round: &mut RoundSeconds,
) {
    let widest = widest_row(plan.model);
    let mut buffers = Buffers {
        ping: vec![0.0; BLOCK_ROWS * widest],
        pong: vec![0.0; BLOCK_ROWS * widest],
        ..Buffers::default()
    };
    let mut clock = StageClock {
        seconds: vec![0.0; plan.names.len()],
        reads: 0,
    };
    for copy in 0..copies {
        for batch in &workload.batches {
            let start = Instant::now();
            let prepared = prepare_batch(batch, settings.r_min, settings.r_max);
            round.routing += start.elapsed().as_secs_f64();
            for raw in prepared.inputs.chunks(BLOCK_ROWS * Ray::ROW) {
                staged_block(plan, raw, &mut buffers, &mut clock);
                if let (0, Some(logits)) = (copy, logits.as_deref_mut()) {
                    logits.extend_from_slice(&buffers.ping[..raw.len() / Ray::ROW]);
                }
            }
        }
    }
    round.stages = clock.seconds;
    round.reads = clock.reads;
}

/// Floats of the widest row a block holds (the model's scratch width).
fn widest_row(model: &Model) -> usize {
    let shapes = model.layer_shapes();
    let layers = shapes.iter().map(|l| l.inputs.max(l.outputs));
    layers.max().unwrap_or(1).max(model.input_size())
}

/// The network inputs of each batch as the routing hands them (empty ones left out).
fn batch_inputs(workload: &SegmentWorkload, settings: &ProfileSettings) -> Vec<Vec<f32>> {
    (workload.batches.iter())
        .map(|batch| prepare_batch(batch, settings.r_min, settings.r_max).inputs)
        .filter(|inputs| !inputs.is_empty())
        .collect()
}

/// The production forward pass over every batch's inputs, `copies` times, in seconds.
fn forward_pass(model: &Model, inputs: &[Vec<f32>], copies: u64, out: &mut Vec<f32>) -> f64 {
    let start = Instant::now();
    let mut checksum = 0.0f32;
    for _ in 0..copies {
        for rows in inputs {
            out.resize(rows.len() / Ray::ROW, 0.0);
            model.logits_batch(rows, out);
            checksum += out[0];
        }
    }
    std::hint::black_box(checksum);
    start.elapsed().as_secs_f64()
}

/// The fused grid lookup over every block of every batch, `copies` times, in seconds.
fn fused_grid_pass(plan: &Plan<'_>, inputs: &[Vec<f32>], copies: u64) -> f64 {
    let widest = widest_row(plan.model);
    let mut buffers = Buffers {
        ping: vec![0.0; BLOCK_ROWS * widest],
        ..Buffers::default()
    };
    let mut seconds = 0.0;
    for _ in 0..copies {
        for rows in inputs {
            for raw in rows.chunks(BLOCK_ROWS * Ray::ROW) {
                seconds += fused_grid_block(plan, raw, &mut buffers);
            }
        }
    }
    seconds
}

/// Seconds of one clock read (the median of a few thousand).
fn clock_read_seconds() -> f64 {
    const READS: usize = 4096;
    let start = Instant::now();
    let mut last = start;
    for _ in 0..READS {
        last = std::hint::black_box(Instant::now());
    }
    (last - start).as_secs_f64() / READS as f64
}

/// The rounds of the three passes and their medians (module docs).
fn measure_split(
    model: &Model,
    workload: &SegmentWorkload,
    settings: &ProfileSettings,
) -> InferenceSplit {
    let plan = Plan::new(model);
    let inputs = batch_inputs(workload, settings);
    let queries: u64 = inputs.iter().map(|r| (r.len() / Ray::ROW) as u64).sum();
    let copies = settings.min_queries.div_ceil(queries.max(1)).max(1);
    let mut reference = Vec::new();
    for rows in &inputs {
        let mut out = vec![0.0f32; rows.len() / Ray::ROW];
        model.logits_batch(rows, &mut out);
        reference.extend(out);
    }
    let mut rounds = Vec::new();
    let mut staged_logits = Vec::new();
    let mut scratch = Vec::new();
    for round in 0..settings.rounds.max(1) {
        let mut seconds = RoundSeconds {
            stages: Vec::new(),
            routing: 0.0,
            forward: 0.0,
            fused_grid: 0.0,
            reads: 0,
        };
        for step in 0..3 {
            match (round + step) % 3 {
                0 => {
                    let logits = (round == 0).then_some(&mut staged_logits);
                    staged_pass(&plan, workload, settings, copies, logits, &mut seconds);
                }
                1 => seconds.forward = forward_pass(model, &inputs, copies, &mut scratch),
                _ => seconds.fused_grid = fused_grid_pass(&plan, &inputs, copies),
            }
        }
        rounds.push(seconds);
    }
    let bits = |values: &[f32]| values.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    let identical_logits = bits(&staged_logits) == bits(&reference);
    summarise(
        &plan,
        (workload, inputs.len()),
        &rounds,
        (copies, queries),
        clock_read_seconds(),
        identical_logits,
    )
}

/// The medians of `rounds` per query (module docs).
fn summarise(
    plan: &Plan<'_>,
    (workload, batches_with_queries): (&SegmentWorkload, usize),
    rounds: &[RoundSeconds],
    (copies, queries): (u64, u64),
    clock_read: f64,
    identical_logits: bool,
) -> InferenceSplit {
    let queries_per_pass = copies * queries;
    let segments_per_pass = copies * workload.segment_count();
    let per = |seconds: f64, count: u64| match count {
        0 => 0.0,
        count => seconds * 1e9 / count as f64,
    };
    let median_of = |value: &dyn Fn(&RoundSeconds) -> f64| {
        median(&rounds.iter().map(value).collect::<Vec<_>>())
    };
    let mut stages: Vec<StageTime> = (plan.names.iter().enumerate())
        .map(|(index, name)| StageTime {
            stage: name.clone(),
            ns_per_query: per(median_of(&|r| r.stages[index]), queries_per_pass),
            share: 0.0,
        })
        .collect();
    let stage_sum: f64 = stages.iter().map(|s| s.ns_per_query).sum();
    for stage in &mut stages {
        stage.share = if stage_sum > 0.0 {
            stage.ns_per_query / stage_sum
        } else {
            0.0
        };
    }
    let routing = median_of(&|r| r.routing);
    let forward = per(median_of(&|r| r.forward), queries_per_pass);
    let reads = rounds.first().map_or(0, |r| r.reads);
    InferenceSplit {
        method: "one thread; the renderer's batches replayed; the production stages run one after \
                 another per block, the clock read between them; medians over rounds",
        threads: 1,
        rounds: rounds.len(),
        segments_per_pass,
        queries_per_pass,
        queries_per_batch: queries as f64 / batches_with_queries.max(1) as f64,
        block_rows: BLOCK_ROWS,
        routing_ns_per_segment: per(routing, segments_per_pass),
        routing_ns_per_query: per(routing, queries_per_pass),
        stages,
        stage_sum_ns_per_query: stage_sum,
        forward_ns_per_query: forward,
        stage_sum_over_forward: if forward > 0.0 {
            stage_sum / forward
        } else {
            0.0
        },
        clock_ns_per_query: per(clock_read * reads as f64, queries_per_pass),
        grid_lookup_fused_ns_per_query: plan
            .grid
            .as_ref()
            .map(|_| per(median_of(&|r| r.fused_grid), queries_per_pass)),
        identical_logits,
    }
}

/// The profile of model `name` on stderr: the split, then the roofline.
pub fn print_profile(name: &str, profile: &ModelProfile) {
    let split = &profile.split;
    eprintln!(
        "  profile of {name} (1 thread, {} queries of {} segments per pass, {:.1} queries per \
         batch, median of {} rounds), ns per query:",
        split.queries_per_pass, split.segments_per_pass, split.queries_per_batch, split.rounds
    );
    eprintln!(
        "    routing {:.1} per query ({:.1} per segment)",
        split.routing_ns_per_query, split.routing_ns_per_segment
    );
    for stage in &split.stages {
        eprintln!(
            "    {}: {:.1} ({:.1} %)",
            stage.stage,
            stage.ns_per_query,
            100.0 * stage.share
        );
    }
    let fused = split
        .grid_lookup_fused_ns_per_query
        .map_or(String::new(), |ns| {
            format!("; the fused grid lookup {ns:.1}")
        });
    eprintln!(
        "    stages {:.1} (clock reads {:.1}) against the forward pass {:.1} = {:.2}×{fused}; \
         logits identical: {}",
        split.stage_sum_ns_per_query,
        split.clock_ns_per_query,
        split.forward_ns_per_query,
        split.stage_sum_over_forward,
        split.identical_logits
    );
    print_roofline(&profile.roofline);
}

/// The roofline's lines on stderr.
fn print_roofline(roofline: &Roofline) {
    let caches: Vec<String> = (roofline.caches.levels.iter())
        .map(|level| format!("{} {} KiB", level.name, level.bytes >> 10))
        .collect();
    let adds = &roofline.multiply_adds;
    eprintln!(
        "    roofline: {} multiply-adds per query (layers {:?}, interpolation {}), floor {:.0} \
         cycles; weights {} B ({})",
        adds.total,
        adds.per_layer,
        adds.interpolation,
        roofline.compute_bound_cycles,
        roofline.weight_bytes,
        roofline.weights_fit_in
    );
    if let Some(table) = &roofline.table {
        eprintln!(
            "    table: {} entries ({} B) gathered per query from {} B ({}); caches ({}): {}",
            table.entries_per_query,
            table.bytes_per_query,
            table.table_bytes,
            table.fits_in,
            roofline.caches.source,
            caches.join(", ")
        );
    }
}

//! Evaluation of learned visibility against ray tracing (thesis Chapter 5, plus
//! image metrics from later work): metrics, FLIP, images, the box projection, the
//! light sweep, per-ray accuracy, timing, the inference profile and roofline,
//! and the HTML report.

pub mod box_projection;
pub mod crop;
pub mod demo;
pub mod evaluate;
pub mod exact;
pub mod figures;
pub mod fixtures;
pub mod flip;
pub mod frontier;
pub mod frontier_page;
pub mod frontier_row;
pub mod ground;
pub mod hybrid_sweep;
pub mod image;
pub mod inference_profile;
pub mod learning;
pub mod model_info;
pub mod per_light;
pub mod per_ray;
pub mod query_end;
pub mod random_lights;
pub mod renderer_cost;
pub mod report;
pub mod report_cost;
pub mod report_lights;
pub mod report_text;
pub mod roofline;
pub mod seeds;
pub mod segment_cost;
pub mod segment_workload;
pub mod settings;
pub mod shadow_region;
pub mod summary;
pub mod sweep;
pub mod timing;

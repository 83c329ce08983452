//! Every WGSL source of the crate, embedded at compile time from `shaders/`.

/// `transform_points.wgsl`: a similarity transform of a point list (bring-up kernel).
pub const TRANSFORM_POINTS: &str = include_str!("../../shaders/transform_points.wgsl");

/// `population.wgsl`: the population evaluator's kernels (morph, scatter, fused
/// scatter, reduce).
pub const POPULATION: &str = include_str!("../../shaders/population.wgsl");

/// `fma_probe.wgsl`: the FMA-rate microbenchmark `bench` measures the device with.
pub const FMA_PROBE: &str = include_str!("../../shaders/fma_probe.wgsl");

/// All embedded shaders as (file name, source), for validation and for checking that
/// no file in `shaders/` is left unused.
pub const ALL: &[(&str, &str)] = &[
    ("transform_points.wgsl", TRANSFORM_POINTS),
    ("population.wgsl", POPULATION),
    ("fma_probe.wgsl", FMA_PROBE),
];

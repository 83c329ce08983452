//! Every WGSL source of the crate, embedded at compile time from `shaders/`, and the
//! modules made of them.

/// `transform_points.wgsl`: a similarity transform of a point list (bring-up kernel).
pub const TRANSFORM_POINTS: &str = include_str!("../../shaders/transform_points.wgsl");

/// `population.wgsl`: the population evaluator's kernels (morph, scatter, fused
/// scatter, reduce).
pub const POPULATION: &str = include_str!("../../shaders/population.wgsl");

/// `morph_subgroups.wgsl`: the morph sharing its loads across a subgroup, appended to
/// `population.wgsl` where the adapter has subgroups.
pub const MORPH_SUBGROUPS: &str = include_str!("../../shaders/morph_subgroups.wgsl");

/// `render.wgsl`: the headless mesh renderer's shaders.
pub const RENDER: &str = include_str!("../../shaders/render.wgsl");

/// `fma_probe.wgsl`: the FMA-rate microbenchmark `bench` measures the device with.
pub const FMA_PROBE: &str = include_str!("../../shaders/fma_probe.wgsl");

/// All embedded shader files as (file name, source), for checking that no file in
/// `shaders/` is left unused.
pub const ALL: &[(&str, &str)] = &[
    ("transform_points.wgsl", TRANSFORM_POINTS),
    ("population.wgsl", POPULATION),
    ("morph_subgroups.wgsl", MORPH_SUBGROUPS),
    ("fma_probe.wgsl", FMA_PROBE),
    ("render.wgsl", RENDER),
];

/// The population module, with the subgroup morph appended when `subgroups`.
pub fn population(subgroups: bool) -> String {
    if subgroups {
        format!("{POPULATION}\n{MORPH_SUBGROUPS}")
    } else {
        POPULATION.to_string()
    }
}

/// Every module the crate compiles, as (name, source): what naga must validate.
pub fn modules() -> Vec<(&'static str, String)> {
    vec![
        ("transform_points.wgsl", TRANSFORM_POINTS.to_string()),
        ("population.wgsl", population(false)),
        ("population.wgsl + morph_subgroups.wgsl", population(true)),
        ("fma_probe.wgsl", FMA_PROBE.to_string()),
        ("render.wgsl", RENDER.to_string()),
    ]
}

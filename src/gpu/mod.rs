//! The GPU side: a headless wgpu device (no window or surface), the WGSL sources in
//! `shaders/`, their Pod mirrors, and the kernels. Nothing here is needed to fit on the
//! CPU; everything here is checked against the CPU in the tests.

mod context;
mod error;
pub mod layout;
mod population;
mod probe;
pub mod shaders;
mod transform;

pub use context::{AdapterChoice, GpuContext, GpuOptions};
pub use error::GpuError;
pub use population::{
    GpuEvaluator, GpuEvaluatorOptions, GpuVariant, PopulationKernels, StageTimes,
};
pub use probe::measure_fma_rate;
pub use transform::transform_points;

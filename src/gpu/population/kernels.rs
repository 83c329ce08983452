//! The population kernels, compiled once per device.

use super::*;

/// The compiled kernels of `population.wgsl`, each with the layout wgpu derives from
/// what it uses.
pub struct PopulationKernels {
    /// Whether the morph is `morph_subgroups`.
    pub subgroups: bool,
    pub(super) morph: wgpu::ComputePipeline,
    pub(super) scatter: wgpu::ComputePipeline,
    pub(super) scatter_fused: wgpu::ComputePipeline,
    pub(super) reduce: wgpu::ComputePipeline,
}

impl PopulationKernels {
    /// Compiles the kernels on `ctx`'s device, with the subgroup morph where the
    /// device has subgroups of at least 8 lanes.
    ///
    /// # Errors
    /// [`GpuError::Validation`] when the device rejects a kernel.
    pub fn new(ctx: &GpuContext) -> Result<PopulationKernels, GpuError> {
        Self::with_subgroups(ctx, ctx.has_subgroups(MIN_SUBGROUP))
    }

    /// As [`PopulationKernels::new`], choosing the morph (`subgroups` needs the device
    /// to have them).
    ///
    /// # Errors
    /// As [`PopulationKernels::new`].
    pub fn with_subgroups(
        ctx: &GpuContext,
        subgroups: bool,
    ) -> Result<PopulationKernels, GpuError> {
        let dev = &ctx.device;
        ctx.validated("compiling population.wgsl", || {
            let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("population.wgsl"),
                source: wgpu::ShaderSource::Wgsl(shaders::population(subgroups).into()),
            });
            let pipeline = |name: &str| compute_pipeline(dev, &module, name);
            Ok(PopulationKernels {
                subgroups,
                morph: pipeline(if subgroups {
                    "morph_subgroups"
                } else {
                    "morph"
                }),
                scatter: pipeline("scatter"),
                scatter_fused: pipeline("scatter_fused"),
                reduce: pipeline("reduce"),
            })
        })
    }
}

fn compute_pipeline(
    dev: &wgpu::Device,
    module: &wgpu::ShaderModule,
    entry: &str,
) -> wgpu::ComputePipeline {
    dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: None,
        module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}

//! The device's own FMA rate, measured by `fma_probe.wgsl`: what `bench` divides each
//! kernel's floor by, so kernels are judged against this device, not a datasheet.

use std::time::Instant;

use super::{GpuContext, GpuError, shaders};

/// Flops per invocation of `fma_probe.wgsl`: ITERATIONS · 8 chains · 4 lanes · 2.
const FLOPS_PER_INVOCATION: f64 = 2048.0 * 8.0 * 4.0 * 2.0;

/// Median f32 flop rate (an FMA counts 2) over `repeats` dispatches of `workgroups`
/// workgroups of 64, after one warm-up; wall time around each synchronised submit.
///
/// # Errors
/// Device errors.
pub fn measure_fma_rate(
    ctx: &GpuContext,
    workgroups: u32,
    repeats: usize,
) -> Result<f64, GpuError> {
    let dev = &ctx.device;
    let (pipeline, bind_group) = ctx.validated("fma_probe", || {
        let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("fma_probe.wgsl"),
            source: wgpu::ShaderSource::Wgsl(shaders::FMA_PROBE.into()),
        });
        let pipeline = dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("fma_probe"),
            layout: None,
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        let sink = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("fma_probe sink"),
            size: workgroups as u64 * 64 * 16,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let bind_group = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("fma_probe bind group"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: sink.as_entire_binding(),
            }],
        });
        Ok((pipeline, bind_group))
    })?;
    let mut rates = Vec::with_capacity(repeats);
    for i in 0..=repeats {
        let mut enc = dev.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &bind_group, &[]);
            pass.dispatch_workgroups(workgroups, 1, 1);
        }
        let t = Instant::now();
        let idx = ctx.queue.submit([enc.finish()]);
        ctx.wait(idx, "fma_probe")?;
        let s = t.elapsed().as_secs_f64();
        if i > 0 {
            rates.push(workgroups as f64 * 64.0 * FLOPS_PER_INVOCATION / s);
        }
    }
    rates.sort_by(f64::total_cmp);
    Ok(rates[rates.len() / 2])
}

//! The bring-up kernel: a similarity transform of a point list on the GPU.

use wgpu::util::DeviceExt;

use super::layout::{PaddedPoint, TransformParams};
use super::{GpuContext, GpuError, shaders};
use crate::mesh::Similarity;

/// Maps `points` (#P×3, f32) by `s` on the GPU and reads the result back.
///
/// # Errors
/// [`GpuError::TooLarge`] when the points exceed one storage binding, and the errors of
/// [`GpuContext::validated`] and [`GpuContext::read_back`].
pub fn transform_points(
    ctx: &GpuContext,
    points: &[[f32; 3]],
    s: &Similarity,
) -> Result<Vec<[f32; 3]>, GpuError> {
    if points.is_empty() {
        return Ok(Vec::new());
    }
    let bytes = (points.len() * std::mem::size_of::<PaddedPoint>()) as u64;
    if bytes > ctx.max_storage_binding() {
        return Err(GpuError::TooLarge {
            what: format!("{} points", points.len()),
            requested: bytes,
            limit: ctx.max_storage_binding(),
        });
    }
    let dev = &ctx.device;
    let padded: Vec<PaddedPoint> = points
        .iter()
        .map(|&xyz| PaddedPoint { xyz, pad: 0.0 })
        .collect();
    ctx.validated("transform_points", || {
        let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("transform_points.wgsl"),
            source: wgpu::ShaderSource::Wgsl(shaders::TRANSFORM_POINTS.into()),
        });
        let storage = |binding, read_only| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("transform_points layout"),
            entries: &[
                storage(0, true),
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                storage(2, false),
            ],
        });
        let pipeline = dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("transform_points"),
            layout: Some(
                &dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                    label: Some("transform_points pipeline layout"),
                    bind_group_layouts: &[Some(&layout)],
                    immediate_size: 0,
                }),
            ),
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        let input = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("transform_points in"),
            contents: bytemuck::cast_slice(&padded),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let params = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("transform_points params"),
            contents: bytemuck::bytes_of(&TransformParams {
                rows: s.to_rows_f32(),
            }),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        // Poisoned, so a kernel that skips a point cannot pass for a correct one.
        let poison = vec![
            PaddedPoint {
                xyz: [f32::NAN; 3],
                pad: f32::NAN
            };
            points.len()
        ];
        let output = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("transform_points out"),
            contents: bytemuck::cast_slice(&poison),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        });
        let bind = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("transform_points bind group"),
            layout: &layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: input.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: params.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: output.as_entire_binding(),
                },
            ],
        });
        let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("transform_points"),
        });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("transform_points"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups((points.len() as u32).div_ceil(64), 1, 1);
        }
        ctx.queue.submit([enc.finish()]);
        Ok(output)
    })
    .and_then(|output| {
        let raw = ctx.read_back(&output, bytes, "transform_points")?;
        let out: &[PaddedPoint] = bytemuck::cast_slice(&raw);
        Ok(out.iter().map(|p| p.xyz).collect())
    })
}

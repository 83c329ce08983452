//! One chunk's passes: upload its free points, morph, scatter and reduce, and read its
//! errors back.

use super::resources::write_texels;
use super::*;

impl GpuEvaluator {
    /// Evaluates one chunk (at most `max_chunk` candidates) into `out`, adding its
    /// stage times to `times`.
    pub(super) fn evaluate_chunk(
        &mut self,
        chunk: &[Vec<DVec3>],
        out: &mut Vec<f64>,
        times: &mut StageTimes,
    ) -> Result<(), GpuError> {
        let n = chunk.len();
        let t0 = Instant::now();
        let mut params = self.params;
        params.candidates = n as u32;
        let stride = 4 * params.free4 as usize;
        let mut y = vec![[0f32; 4]; n * stride];
        for (c, cand) in chunk.iter().enumerate() {
            for (k, p) in cand.iter().enumerate() {
                y[c * stride + k] = [p.x as f32, p.y as f32, p.z as f32, 0.0];
            }
        }
        let block = self.block;
        let nblocks = n.div_ceil(block);
        let variant = self.options.variant;
        let (poison, profile) = (self.options.poison, self.options.profile);
        let synced = profile && !self.ctx.has_timestamps();
        let ctx = self.ctx.clone();
        let kernels = self.kernels.clone();
        let buffers = self.chunk_buffers(n)?;
        let q = &ctx.queue;
        q.write_buffer(&buffers.params, 0, bytemuck::bytes_of(&params));
        q.write_buffer(&buffers.y, 0, bytemuck::cast_slice(&y));
        if poison {
            let nan = f32::NAN.to_bits().to_le_bytes();
            q.write_buffer(&buffers.errors, 0, &nan.repeat(n));
            if variant == GpuVariant::Separate {
                let texels = n * params.vertices as usize;
                write_texels(q, &buffers.morphed, 16, &nan.repeat(4 * texels));
            }
        }
        times.upload += t0.elapsed().as_secs_f64();
        let samples_bytes = n as u64 * (params.planes * params.heights) as u64 * 4;
        let triangle_groups = params.triangles.div_ceil(WORKGROUP);
        let vertex_groups = params.vertices.div_ceil(WORKGROUP);
        // Each pass: (stage: 0 morph, 1 scatter, 2 reduce; its dispatches as
        // (pipeline, bind group, workgroups)); pass k writes timestamps 2k and 2k + 1.
        type Dispatch<'a> = (&'a wgpu::ComputePipeline, &'a wgpu::BindGroup, [u32; 3]);
        let mut passes: Vec<(usize, Vec<Dispatch>)> = Vec::new();
        let count = |b: usize| (n - b * block).min(block) as u32;
        match variant {
            GpuVariant::Separate => {
                passes.push((
                    0,
                    (0..nblocks)
                        .map(|b| {
                            (
                                &kernels.morph,
                                &buffers.morph_groups[b],
                                [vertex_groups, count(b).div_ceil(MORPH_BLOCK), 1],
                            )
                        })
                        .collect(),
                ));
                passes.push((
                    1,
                    vec![(
                        &kernels.scatter,
                        &buffers.scatter_group,
                        [triangle_groups, n as u32, 1],
                    )],
                ));
            }
            GpuVariant::Fused => passes.push((
                1,
                (0..nblocks)
                    .map(|b| {
                        (
                            &kernels.scatter_fused,
                            &buffers.fused_groups[b],
                            [triangle_groups, count(b), 1],
                        )
                    })
                    .collect(),
            )),
        }
        passes.push((
            2,
            vec![(&kernels.reduce, &buffers.reduce_group, [n as u32, 1, 1])],
        ));

        let t1 = Instant::now();
        let mut kernel_wall = [0.0f64; 3];
        let submission =
            ctx.validated("evaluating a population", || {
                let new_encoder = || {
                    ctx.device
                        .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                            label: Some("population"),
                        })
                };
                let mut enc = new_encoder();
                enc.clear_buffer(&buffers.samples, 0, Some(samples_bytes));
                for (k, (stage, dispatches)) in passes.iter().enumerate() {
                    let k = k as u32;
                    let timestamp_writes = buffers.queries.as_ref().map(|(set, _, _)| {
                        wgpu::ComputePassTimestampWrites {
                            query_set: set,
                            beginning_of_pass_write_index: Some(2 * k),
                            end_of_pass_write_index: Some(2 * k + 1),
                        }
                    });
                    {
                        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                            label: Some("population pass"),
                            timestamp_writes,
                        });
                        for (pipeline, group, [x, yy, z]) in dispatches {
                            pass.set_pipeline(pipeline);
                            pass.set_bind_group(0, *group, &[]);
                            pass.dispatch_workgroups(*x, *yy, *z);
                        }
                    }
                    if synced {
                        // No timestamps: time each kernel by its own synchronised submit.
                        let done = std::mem::replace(&mut enc, new_encoder());
                        let t = Instant::now();
                        let idx = q.submit([done.finish()]);
                        ctx.wait(idx, "a population kernel")?;
                        kernel_wall[*stage] += t.elapsed().as_secs_f64();
                    }
                }
                enc.copy_buffer_to_buffer(&buffers.errors, 0, &buffers.staging, 0, n as u64 * 4);
                if let Some((set, resolve, read)) = &buffers.queries {
                    let used = 2 * passes.len() as u32;
                    enc.resolve_query_set(set, 0..used, resolve, 0);
                    enc.copy_buffer_to_buffer(resolve, 0, read, 0, 48);
                }
                Ok(q.submit([enc.finish()]))
            })?;
        let errors = map_and_read(&ctx, &buffers.staging, n as u64 * 4, submission.clone())?;
        let errs: &[f32] = bytemuck::cast_slice(&errors);
        out.extend(errs.iter().map(|&e| e as f64));
        let wall = t1.elapsed().as_secs_f64();
        if profile {
            let kernels_s = if let Some((_, _, read)) = &buffers.queries {
                let raw = map_and_read(&ctx, read, 48, submission)?;
                let ticks: &[u64] = bytemuck::cast_slice(&raw);
                let period = q.get_timestamp_period() as f64 * 1e-9;
                let mut by_stage = [0.0; 3];
                for (k, (stage, _)) in passes.iter().enumerate() {
                    let ticks = ticks[2 * k + 1].saturating_sub(ticks[2 * k]);
                    by_stage[*stage] += ticks as f64 * period;
                }
                by_stage
            } else {
                kernel_wall
            };
            times.morph += kernels_s[0];
            times.scatter += kernels_s[1];
            times.reduce += kernels_s[2];
            times.readback += (wall - kernels_s.iter().sum::<f64>()).max(0.0);
            times.timestamps = buffers.queries.is_some();
        }
        times.chunks += 1;
        Ok(())
    }
}

/// Maps `buffer` after `submission`, copies its first `size` bytes out and unmaps it.
fn map_and_read(
    ctx: &GpuContext,
    buffer: &wgpu::Buffer,
    size: u64,
    submission: wgpu::SubmissionIndex,
) -> Result<Vec<u8>, GpuError> {
    let result = Arc::new(Mutex::new(None));
    let result_in = result.clone();
    buffer.map_async(wgpu::MapMode::Read, ..size, move |r| {
        *result_in.lock().expect("map result") = Some(r);
    });
    ctx.wait(submission, "a population evaluation")?;
    let mapped = result.lock().expect("map result").take();
    let fail = |message: String| GpuError::Readback {
        context: "population errors".into(),
        message,
    };
    match mapped {
        Some(Ok(())) => {}
        Some(Err(e)) => return Err(fail(e.to_string())),
        None => return Err(fail("the buffer was not mapped after the wait".into())),
    }
    let bytes = buffer
        .get_mapped_range(..size)
        .map_err(|e| fail(e.to_string()))?
        .to_vec();
    buffer.unmap();
    Ok(bytes)
}

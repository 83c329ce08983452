//! The GPU population evaluator (DESIGN §4): the CPU runs the GA; `population.wgsl`
//! morphs every candidate, scatters its triangles onto the sampling grid and reduces
//! E, for a whole population per submit. Pipelines are compiled once per device
//! ([`PopulationKernels`], shared by every evaluator on it); the buffers of one
//! (prototype, target) are made once, and the per-candidate buffers once per chunk
//! size, then reused every generation. A population larger than one storage binding
//! allows is evaluated in chunks, transparently.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use glam::DVec3;
use serde::{Deserialize, Serialize};
use wgpu::util::DeviceExt;

use super::layout::PopulationParams;
use super::{GpuContext, GpuError, shaders};
use crate::eval::{EvalError, Evaluator, check_population};
use crate::rbf::ReducedMorph;
use crate::sampling::SamplingSetup;

/// How the morph reaches the scatter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GpuVariant {
    /// A morph kernel writes every morphed vertex; the scatter reads its corners back.
    #[default]
    Separate,
    /// Each triangle invocation morphs its own three corners: no morphed-vertex buffer,
    /// about six times the morph's flops (each vertex sits in about six triangles).
    Fused,
}

impl std::fmt::Display for GpuVariant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            GpuVariant::Separate => "separate",
            GpuVariant::Fused => "fused",
        })
    }
}

impl std::str::FromStr for GpuVariant {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "separate" => Ok(GpuVariant::Separate),
            "fused" => Ok(GpuVariant::Fused),
            _ => Err(format!("unknown GPU variant '{s}' (separate or fused)")),
        }
    }
}

/// Options of a [`GpuEvaluator`]; `Default` is what `fit` uses.
#[derive(Debug, Clone, Default)]
pub struct GpuEvaluatorOptions {
    pub variant: GpuVariant,
    /// Bytes one per-candidate buffer may hold (default: the adapter's storage-binding
    /// limit). Lower it to force chunking.
    pub binding_limit: Option<u64>,
    /// Fill the morphed-vertex and error buffers with NaN before every dispatch, so a
    /// kernel that skips an element cannot pass for a correct one (tests).
    pub poison: bool,
    /// Time every stage of every evaluation ([`GpuEvaluator::last_profile`]).
    pub profile: bool,
}

/// Where the time of one evaluation went, seconds. Kernel times come from timestamp
/// queries where the adapter has them, otherwise from wall time around a
/// synchronised submit per kernel.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StageTimes {
    /// Host: converting the candidates and writing them to the queue.
    pub upload: f64,
    pub morph: f64,
    pub scatter: f64,
    pub reduce: f64,
    /// Wall time not spent in the three kernels nor in the upload: clearing, copies,
    /// submission, mapping and reading back.
    pub readback: f64,
    pub total: f64,
    pub chunks: usize,
    pub timestamps: bool,
}

impl StageTimes {
    /// Seconds spent in the kernels.
    pub fn kernels(&self) -> f64 {
        self.morph + self.scatter + self.reduce
    }
}

/// The compiled kernels of `population.wgsl` and their bind group layout.
pub struct PopulationKernels {
    layout: wgpu::BindGroupLayout,
    morph: wgpu::ComputePipeline,
    scatter: wgpu::ComputePipeline,
    scatter_fused: wgpu::ComputePipeline,
    reduce: wgpu::ComputePipeline,
}

const WORKGROUP: u32 = 64;
const MORPH_BLOCK: u32 = 4;

impl PopulationKernels {
    /// Compiles the kernels on `ctx`'s device.
    ///
    /// # Errors
    /// [`GpuError::Validation`] when the device rejects a kernel.
    pub fn new(ctx: &GpuContext) -> Result<PopulationKernels, GpuError> {
        let dev = &ctx.device;
        ctx.validated("compiling population.wgsl", || {
            let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("population.wgsl"),
                source: wgpu::ShaderSource::Wgsl(shaders::POPULATION.into()),
            });
            let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            };
            let read = wgpu::BufferBindingType::Storage { read_only: true };
            let write = wgpu::BufferBindingType::Storage { read_only: false };
            let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("population layout"),
                entries: &[
                    entry(0, wgpu::BufferBindingType::Uniform),
                    entry(1, read),
                    entry(2, read),
                    entry(3, read),
                    entry(4, write),
                    entry(5, read),
                    entry(6, read),
                    entry(7, write),
                    entry(8, read),
                    entry(9, write),
                ],
            });
            let pipeline_layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("population pipeline layout"),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
            let pipeline = |name: &str| {
                dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(name),
                    layout: Some(&pipeline_layout),
                    module: &module,
                    entry_point: Some(name),
                    compilation_options: Default::default(),
                    cache: None,
                })
            };
            Ok(PopulationKernels {
                morph: pipeline("morph"),
                scatter: pipeline("scatter"),
                scatter_fused: pipeline("scatter_fused"),
                reduce: pipeline("reduce"),
                layout,
            })
        })
    }
}

/// Buffers fixed for one (prototype, target).
struct FixedBuffers {
    mt: wgpu::Buffer,
    base: wgpu::Buffer,
    triangles: wgpu::Buffer,
    planes: wgpu::Buffer,
    target: wgpu::Buffer,
}

/// Buffers for up to `capacity` candidates, reused chunk after chunk.
struct ChunkBuffers {
    capacity: usize,
    params: wgpu::Buffer,
    y: wgpu::Buffer,
    morphed: wgpu::Buffer,
    samples: wgpu::Buffer,
    errors: wgpu::Buffer,
    staging: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    /// Query set of 6 timestamps (3 passes) and its resolve and read-back buffers.
    queries: Option<(wgpu::QuerySet, wgpu::Buffer, wgpu::Buffer)>,
}

/// E for whole populations on a GPU; see the module doc.
pub struct GpuEvaluator {
    ctx: Arc<GpuContext>,
    kernels: Arc<PopulationKernels>,
    options: GpuEvaluatorOptions,
    params: PopulationParams,
    fixed: FixedBuffers,
    chunk: Option<ChunkBuffers>,
    /// Largest chunk the binding limit allows.
    max_chunk: usize,
    last_profile: Option<StageTimes>,
}

impl GpuEvaluator {
    /// Uploads what is fixed for one fit: the reduced morph (transposed, f32), the
    /// prototype's triangles, the sampling planes and the target's samples.
    ///
    /// # Errors
    /// [`GpuError::TooLarge`] when the operator or one candidate exceeds a binding,
    /// and device errors.
    pub fn new(
        ctx: Arc<GpuContext>,
        kernels: Arc<PopulationKernels>,
        morph: &ReducedMorph,
        triangles: &[[u32; 3]],
        setup: &SamplingSetup,
        options: GpuEvaluatorOptions,
    ) -> Result<GpuEvaluator, GpuError> {
        let (nv, nf, ns) = (morph.vertices, morph.free.len(), setup.grid.len());
        let grid = &setup.grid;
        let limit = options
            .binding_limit
            .unwrap_or(u64::MAX)
            .min(ctx.max_storage_binding())
            .min(ctx.device.limits().max_buffer_size);
        let per_candidate = [
            ("free points", nf.max(1) as u64 * 16),
            ("samples", ns as u64 * 4),
            (
                "morphed vertices",
                match options.variant {
                    GpuVariant::Separate => nv as u64 * 16,
                    GpuVariant::Fused => 0,
                },
            ),
        ];
        let mut max_chunk = ctx.device.limits().max_compute_workgroups_per_dimension as u64;
        for (what, bytes) in per_candidate {
            if bytes > limit {
                return Err(GpuError::TooLarge {
                    what: format!("one candidate's {what}"),
                    requested: bytes,
                    limit,
                });
            }
            if let Some(fit) = limit.checked_div(bytes) {
                max_chunk = max_chunk.min(fit);
            }
        }
        let mt_bytes = (nv * nf.max(1) * 4) as u64;
        if mt_bytes > limit {
            return Err(GpuError::TooLarge {
                what: format!("the morph operator ({nv} vertices × {nf} points)"),
                requested: mt_bytes,
                limit,
            });
        }
        if ns == 0 || triangles.is_empty() || nv == 0 {
            return Err(GpuError::Validation {
                context: "GpuEvaluator::new".into(),
                message: "nothing to evaluate: no samples, triangles or vertices".into(),
            });
        }
        // The cull needs evenly spaced, ascending plane angles (what `fit` makes).
        let a = &grid.angles;
        let step = if a.len() > 1 {
            (a[a.len() - 1] - a[0]) / (a.len() - 1) as f64
        } else {
            0.0
        };
        let even = a.len() > 1
            && step > 0.0
            && a.iter()
                .enumerate()
                .all(|(i, &x)| (x - (a[0] + i as f64 * step)).abs() < 1e-9);
        let h = &grid.heights;
        let dy = if h.len() > 1 { h[1] - h[0] } else { 1.0 };
        let params = PopulationParams {
            vertices: nv as u32,
            free: nf as u32,
            candidates: 0,
            triangles: triangles.len() as u32,
            planes: a.len() as u32,
            heights: h.len() as u32,
            cull: even as u32,
            pad0: 0,
            axis_x: grid.axis_x as f32,
            axis_z: grid.axis_z as f32,
            y0: h[0] as f32,
            dy: dy as f32,
            alpha0: a[0] as f32,
            alpha_step: step.max(1e-6) as f32,
            penalty: setup.penalty as f32,
            pad1: 0.0,
        };
        let mut mt = vec![0f32; nv * nf.max(1)];
        for v in 0..nv {
            for k in 0..nf {
                mt[k * nv + v] = morph.m[v * nf + k] as f32;
            }
        }
        let base: Vec<[f32; 4]> = morph
            .base
            .iter()
            .map(|p| [p.x as f32, p.y as f32, p.z as f32, 0.0])
            .collect();
        let tris: Vec<u32> = triangles.iter().flatten().copied().collect();
        let planes: Vec<[f32; 2]> = (0..a.len())
            .map(|i| {
                let d = grid.direction(i);
                [d.x as f32, d.z as f32]
            })
            .collect();
        let target: Vec<f32> = setup.target.iter().map(|&r| r as f32).collect();
        let fixed = ctx.validated("uploading the prototype and target", || {
            let upload = |label, contents: &[u8]| {
                ctx.device
                    .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some(label),
                        contents,
                        usage: wgpu::BufferUsages::STORAGE,
                    })
            };
            Ok(FixedBuffers {
                mt: upload("morph operator", bytemuck::cast_slice(&mt)),
                base: upload("morph base", bytemuck::cast_slice(&base)),
                triangles: upload("triangles", bytemuck::cast_slice(&tris)),
                planes: upload("planes", bytemuck::cast_slice(&planes)),
                target: upload("target samples", bytemuck::cast_slice(&target)),
            })
        })?;
        Ok(GpuEvaluator {
            ctx,
            kernels,
            options,
            params,
            fixed,
            chunk: None,
            max_chunk: max_chunk.max(1) as usize,
            last_profile: None,
        })
    }

    /// Candidates per submit: the population, or what one binding holds.
    pub fn max_chunk(&self) -> usize {
        self.max_chunk
    }

    /// The stage times of the last evaluation, when profiling.
    pub fn last_profile(&self) -> Option<StageTimes> {
        self.last_profile
    }

    pub fn variant(&self) -> GpuVariant {
        self.options.variant
    }

    /// The buffers for chunks of up to `capacity` candidates, made when a larger chunk
    /// than before is asked for.
    fn chunk_buffers(&mut self, capacity: usize) -> Result<&ChunkBuffers, GpuError> {
        if self.chunk.as_ref().is_none_or(|c| c.capacity < capacity) {
            let made = self.make_chunk(capacity)?;
            self.chunk = Some(made);
        }
        Ok(self.chunk.as_ref().expect("chunk buffers"))
    }

    fn make_chunk(&self, capacity: usize) -> Result<ChunkBuffers, GpuError> {
        let ctx = &self.ctx;
        let dev = &ctx.device;
        let p = &self.params;
        ctx.validated("allocating population buffers", || {
            let buffer = |label, size: u64, usage| {
                dev.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: size.max(16),
                    usage,
                    mapped_at_creation: false,
                })
            };
            use wgpu::BufferUsages as U;
            let c = capacity as u64;
            let morphed_bytes = match self.options.variant {
                GpuVariant::Separate => c * p.vertices as u64 * 16,
                GpuVariant::Fused => 16,
            };
            let params = buffer(
                "population params",
                std::mem::size_of::<PopulationParams>() as u64,
                U::UNIFORM | U::COPY_DST,
            );
            let y = buffer(
                "free points",
                c * p.free.max(1) as u64 * 16,
                U::STORAGE | U::COPY_DST,
            );
            let morphed = buffer("morphed vertices", morphed_bytes, U::STORAGE | U::COPY_DST);
            let samples = buffer(
                "samples",
                c * (p.planes * p.heights) as u64 * 4,
                U::STORAGE | U::COPY_DST,
            );
            let errors = buffer("errors", c * 4, U::STORAGE | U::COPY_SRC | U::COPY_DST);
            let staging = buffer("errors read-back", c * 4, U::MAP_READ | U::COPY_DST);
            let f = &self.fixed;
            let entries = [
                &params,
                &f.mt,
                &f.base,
                &y,
                &morphed,
                &f.triangles,
                &f.planes,
                &samples,
                &f.target,
                &errors,
            ];
            let entries: Vec<wgpu::BindGroupEntry> = entries
                .iter()
                .enumerate()
                .map(|(i, b)| wgpu::BindGroupEntry {
                    binding: i as u32,
                    resource: b.as_entire_binding(),
                })
                .collect();
            let bind_group = dev.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("population bind group"),
                layout: &self.kernels.layout,
                entries: &entries,
            });
            let queries = (self.options.profile && ctx.has_timestamps()).then(|| {
                let set = dev.create_query_set(&wgpu::QuerySetDescriptor {
                    label: Some("population timestamps"),
                    ty: wgpu::QueryType::Timestamp,
                    count: 6,
                });
                let resolve = buffer("timestamps", 48, U::QUERY_RESOLVE | U::COPY_SRC);
                let read = buffer("timestamps read-back", 48, U::MAP_READ | U::COPY_DST);
                (set, resolve, read)
            });
            Ok(ChunkBuffers {
                capacity,
                params,
                y,
                morphed,
                samples,
                errors,
                staging,
                bind_group,
                queries,
            })
        })
    }

    /// Evaluates one chunk (at most `max_chunk` candidates) into `out`, adding its
    /// stage times to `times`.
    fn evaluate_chunk(
        &mut self,
        chunk: &[Vec<DVec3>],
        out: &mut Vec<f64>,
        times: &mut StageTimes,
    ) -> Result<(), GpuError> {
        let n = chunk.len();
        let t0 = Instant::now();
        let mut params = self.params;
        params.candidates = n as u32;
        let free = params.free.max(1) as usize;
        let mut y = vec![[0f32; 4]; n * free];
        for (c, cand) in chunk.iter().enumerate() {
            for (k, p) in cand.iter().enumerate() {
                y[c * free + k] = [p.x as f32, p.y as f32, p.z as f32, 0.0];
            }
        }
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
                let count = n * params.vertices as usize * 4;
                q.write_buffer(&buffers.morphed, 0, &nan.repeat(count));
            }
        }
        times.upload += t0.elapsed().as_secs_f64();
        let samples_bytes = n as u64 * (params.planes * params.heights) as u64 * 4;
        let groups = |count: u32, per: u32| count.div_ceil(per);
        // Each pass: (pipeline, workgroups, query slot, stage).
        let mut passes: Vec<(&wgpu::ComputePipeline, [u32; 3], u32)> = Vec::new();
        match variant {
            GpuVariant::Separate => {
                passes.push((
                    &kernels.morph,
                    [
                        groups(params.vertices, WORKGROUP),
                        groups(n as u32, MORPH_BLOCK),
                        1,
                    ],
                    0,
                ));
                passes.push((
                    &kernels.scatter,
                    [groups(params.triangles, WORKGROUP), n as u32, 1],
                    1,
                ));
            }
            GpuVariant::Fused => passes.push((
                &kernels.scatter_fused,
                [groups(params.triangles, WORKGROUP), n as u32, 1],
                1,
            )),
        }
        passes.push((&kernels.reduce, [n as u32, 1, 1], 2));

        let t1 = Instant::now();
        let mut kernel_wall = [0.0f64; 3];
        let submission =
            ctx.validated("evaluating a population", || {
                let mut enc = ctx
                    .device
                    .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                        label: Some("population"),
                    });
                enc.clear_buffer(&buffers.samples, 0, Some(samples_bytes));
                for &(pipeline, [x, yy, z], slot) in &passes {
                    let timestamp_writes = buffers.queries.as_ref().map(|(set, _, _)| {
                        wgpu::ComputePassTimestampWrites {
                            query_set: set,
                            beginning_of_pass_write_index: Some(2 * slot),
                            end_of_pass_write_index: Some(2 * slot + 1),
                        }
                    });
                    {
                        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                            label: Some("population pass"),
                            timestamp_writes,
                        });
                        pass.set_pipeline(pipeline);
                        pass.set_bind_group(0, &buffers.bind_group, &[]);
                        pass.dispatch_workgroups(x, yy, z);
                    }
                    if synced {
                        // No timestamps: time each kernel by its own synchronised submit.
                        let done = std::mem::replace(
                            &mut enc,
                            ctx.device
                                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                                    label: Some("population"),
                                }),
                        );
                        let t = Instant::now();
                        let idx = q.submit([done.finish()]);
                        ctx.wait(idx, "a population kernel")?;
                        kernel_wall[slot as usize] += t.elapsed().as_secs_f64();
                    }
                }
                enc.copy_buffer_to_buffer(&buffers.errors, 0, &buffers.staging, 0, n as u64 * 4);
                if let Some((set, resolve, read)) = &buffers.queries {
                    let used = if variant == GpuVariant::Fused {
                        2..6
                    } else {
                        0..6
                    };
                    enc.resolve_query_set(set, used.clone(), resolve, used.start as u64 * 8);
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
                let span = |s: usize| ticks[2 * s + 1].saturating_sub(ticks[2 * s]) as f64 * period;
                let morph = if variant == GpuVariant::Fused {
                    0.0
                } else {
                    span(0)
                };
                [morph, span(1), span(2)]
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

impl Evaluator for GpuEvaluator {
    fn evaluate(&mut self, population: &[Vec<DVec3>]) -> Result<Vec<f64>, EvalError> {
        check_population(population, self.params.free as usize)?;
        let t = Instant::now();
        let mut out = Vec::with_capacity(population.len());
        let mut times = StageTimes::default();
        for chunk in population.chunks(self.max_chunk) {
            self.evaluate_chunk(chunk, &mut out, &mut times)?;
        }
        times.total = t.elapsed().as_secs_f64();
        if self.options.profile {
            self.last_profile = Some(times);
        }
        Ok(out)
    }

    fn describe(&self) -> String {
        format!("gpu, {} ({})", self.ctx.info.name, self.options.variant)
    }
}

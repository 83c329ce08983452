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

use super::layout::{PopulationBlock, PopulationParams};
use super::{GpuContext, GpuError, shaders};
use crate::eval::{EvalError, Evaluator, check_population};
use crate::rbf::ReducedMorph;
use crate::sampling::SamplingSetup;

/// How the morph reaches the scatter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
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

/// The compiled kernels of `population.wgsl`, each with the layout wgpu derives from
/// what it uses.
pub struct PopulationKernels {
    /// Whether the morph is `morph_subgroups`.
    pub subgroups: bool,
    morph: wgpu::ComputePipeline,
    scatter: wgpu::ComputePipeline,
    scatter_fused: wgpu::ComputePipeline,
    reduce: wgpu::ComputePipeline,
}

const WORKGROUP: u32 = 64;
const MORPH_BLOCK: u32 = 4;
/// Lanes `morph_subgroups` needs in a subgroup.
const MIN_SUBGROUP: u32 = 8;
/// Texels per row of every texture (`TEXTURE_WIDTH` in the shader).
const TEXTURE_WIDTH: u32 = 4096;
/// vec4s in the shader's uniform arrays `y` and `planes` (64 KiB).
const UNIFORM_VEC4S: usize = 4096;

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

/// A 2D texture holding `texels` elements, TEXTURE_WIDTH a row.
fn texture(
    dev: &wgpu::Device,
    label: &str,
    format: wgpu::TextureFormat,
    texels: usize,
    usage: wgpu::TextureUsages,
) -> wgpu::Texture {
    let rows = (texels.max(1) as u32).div_ceil(TEXTURE_WIDTH);
    dev.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: TEXTURE_WIDTH,
            height: rows,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}

/// Writes `data` (whole texels) into the first texels of `tex`, row by row.
fn write_texels(q: &wgpu::Queue, tex: &wgpu::Texture, texel_bytes: usize, data: &[u8]) {
    let row_bytes = TEXTURE_WIDTH as usize * texel_bytes;
    for (r, chunk) in data.chunks(row_bytes).enumerate() {
        q.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: tex,
                mip_level: 0,
                origin: wgpu::Origin3d {
                    x: 0,
                    y: r as u32,
                    z: 0,
                },
                aspect: wgpu::TextureAspect::All,
            },
            chunk,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row_bytes as u32),
                rows_per_image: None,
            },
            wgpu::Extent3d {
                width: (chunk.len() / texel_bytes) as u32,
                height: 1,
                depth_or_array_layers: 1,
            },
        );
    }
}

fn view(t: &wgpu::Texture) -> wgpu::TextureView {
    t.create_view(&wgpu::TextureViewDescriptor::default())
}

/// What is fixed for one (prototype, target).
struct FixedResources {
    operator: wgpu::TextureView,
    base: wgpu::TextureView,
    triangles: wgpu::TextureView,
    planes: wgpu::Buffer,
    target: wgpu::TextureView,
}

/// Buffers for up to `capacity` candidates, reused chunk after chunk, with the bind
/// groups of every kernel (one per block of `block` candidates where a kernel reads
/// the free points from a uniform buffer).
struct ChunkBuffers {
    capacity: usize,
    params: wgpu::Buffer,
    y: wgpu::Buffer,
    morphed: wgpu::Texture,
    samples: wgpu::Buffer,
    errors: wgpu::Buffer,
    staging: wgpu::Buffer,
    morph_groups: Vec<wgpu::BindGroup>,
    fused_groups: Vec<wgpu::BindGroup>,
    scatter_group: wgpu::BindGroup,
    reduce_group: wgpu::BindGroup,
    /// Query set of 6 timestamps (3 passes) and its resolve and read-back buffers.
    queries: Option<(wgpu::QuerySet, wgpu::Buffer, wgpu::Buffer)>,
}

/// E for whole populations on a GPU; see the module doc.
pub struct GpuEvaluator {
    ctx: Arc<GpuContext>,
    kernels: Arc<PopulationKernels>,
    options: GpuEvaluatorOptions,
    params: PopulationParams,
    fixed: FixedResources,
    chunk: Option<ChunkBuffers>,
    /// Largest chunk the limits allow.
    max_chunk: usize,
    /// Candidates of one block: as many as one 64 KiB uniform window of free points
    /// holds, a multiple of 4, so every block starts on the 256-byte offset alignment.
    block: usize,
    last_profile: Option<StageTimes>,
}

impl GpuEvaluator {
    /// Uploads what is fixed for one fit: the reduced morph (f32), the prototype's
    /// triangles, the sampling planes and the target's samples.
    ///
    /// # Errors
    /// [`GpuError::TooLarge`] when the operator or one candidate exceeds a limit, and
    /// device errors.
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
        let limits = ctx.device.limits();
        if ns == 0 || triangles.is_empty() || nv == 0 {
            return Err(GpuError::Validation {
                context: "GpuEvaluator::new".into(),
                message: "nothing to evaluate: no samples, triangles or vertices".into(),
            });
        }
        let free4 = nf.max(1).div_ceil(4);
        // Each candidate's free points take 4 · free4 vec4s (zero-padded).
        let block = (UNIFORM_VEC4S / (4 * free4)) / 4 * 4;
        if block < MORPH_BLOCK as usize {
            return Err(GpuError::TooLarge {
                what: format!("{nf} free points (the GPU evaluator holds up to 255)"),
                requested: (nf * 16) as u64,
                limit: (UNIFORM_VEC4S * 16) as u64,
            });
        }
        if grid.angles.len() > UNIFORM_VEC4S {
            return Err(GpuError::TooLarge {
                what: format!("{} sampling planes", grid.angles.len()),
                requested: (grid.angles.len() * 16) as u64,
                limit: (UNIFORM_VEC4S * 16) as u64,
            });
        }
        let limit = options
            .binding_limit
            .unwrap_or(u64::MAX)
            .min(ctx.max_storage_binding())
            .min(limits.max_buffer_size);
        let max_texels = TEXTURE_WIDTH as u64 * limits.max_texture_dimension_2d as u64;
        let texture_bytes = max_texels * 16;
        let morphed_per_candidate = match options.variant {
            GpuVariant::Separate => nv as u64 * 16,
            GpuVariant::Fused => 0,
        };
        let per_candidate = [
            ("samples", ns as u64 * 4, limit),
            (
                "morphed vertices",
                morphed_per_candidate,
                limit.min(texture_bytes),
            ),
        ];
        let mut max_chunk = limits.max_compute_workgroups_per_dimension as u64;
        for (what, bytes, cap) in per_candidate {
            if bytes > cap {
                return Err(GpuError::TooLarge {
                    what: format!("one candidate's {what}"),
                    requested: bytes,
                    limit: cap,
                });
            }
            if let Some(fit) = cap.checked_div(bytes) {
                max_chunk = max_chunk.min(fit);
            }
        }
        let operator_texels = (free4 * nv) as u64;
        if operator_texels > max_texels || nv as u64 > max_texels {
            return Err(GpuError::TooLarge {
                what: format!("the morph operator ({nv} vertices × {nf} points)"),
                requested: operator_texels * 16,
                limit: texture_bytes,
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
            free4: free4 as u32,
            axis_x: grid.axis_x as f32,
            axis_z: grid.axis_z as f32,
            y0: h[0] as f32,
            dy: dy as f32,
            alpha0: a[0] as f32,
            alpha_step: step.max(1e-6) as f32,
            penalty: setup.penalty as f32,
            pad: 0.0,
        };
        let mut operator = vec![[0f32; 4]; free4 * nv];
        for v in 0..nv {
            for k in 0..nf {
                operator[(k / 4) * nv + v][k % 4] = morph.m[v * nf + k] as f32;
            }
        }
        let base: Vec<[f32; 4]> = morph
            .base
            .iter()
            .map(|p| [p.x as f32, p.y as f32, p.z as f32, 0.0])
            .collect();
        let tris: Vec<[u32; 4]> = triangles.iter().map(|t| [t[0], t[1], t[2], 0]).collect();
        let mut planes = vec![[0f32; 4]; UNIFORM_VEC4S];
        for (i, p) in planes.iter_mut().enumerate().take(a.len()) {
            let d = grid.direction(i);
            *p = [d.x as f32, d.z as f32, 0.0, 0.0];
        }
        let target: Vec<f32> = setup.target.iter().map(|&r| r as f32).collect();
        let dev = &ctx.device;
        let fixed = ctx.validated("uploading the prototype and target", || {
            use wgpu::TextureFormat as F;
            let usage = wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST;
            let upload = |label, format, texel_bytes: usize, data: &[u8]| {
                let t = texture(dev, label, format, data.len() / texel_bytes, usage);
                write_texels(&ctx.queue, &t, texel_bytes, data);
                view(&t)
            };
            Ok(FixedResources {
                operator: upload(
                    "morph operator",
                    F::Rgba32Float,
                    16,
                    bytemuck::cast_slice(&operator),
                ),
                base: upload(
                    "morph base",
                    F::Rgba32Float,
                    16,
                    bytemuck::cast_slice(&base),
                ),
                triangles: upload("triangles", F::Rgba32Uint, 16, bytemuck::cast_slice(&tris)),
                target: upload(
                    "target samples",
                    F::R32Float,
                    4,
                    bytemuck::cast_slice(&target),
                ),
                planes: dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("planes"),
                    contents: bytemuck::cast_slice(&planes),
                    usage: wgpu::BufferUsages::UNIFORM,
                }),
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
            block,
            last_profile: None,
        })
    }

    /// Candidates per submit: the population, or what the limits allow.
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
        let k = &self.kernels;
        ctx.validated("allocating population buffers", || {
            use wgpu::BufferUsages as U;
            let buffer = |label, size: u64, usage| {
                dev.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: size.max(16),
                    usage,
                    mapped_at_creation: false,
                })
            };
            let c = capacity as u64;
            let stride = 4 * p.free4 as u64 * 16;
            let blocks = capacity.div_ceil(self.block);
            let uniform_bytes = (UNIFORM_VEC4S * 16) as u64;
            let params = buffer(
                "population params",
                std::mem::size_of::<PopulationParams>() as u64,
                U::UNIFORM | U::COPY_DST,
            );
            // Each binding of `y` is a full 64 KiB window from its first candidate.
            let y = buffer(
                "free points",
                c * stride + uniform_bytes,
                U::UNIFORM | U::COPY_DST,
            );
            let entry_bytes = std::mem::size_of::<PopulationBlock>() as u64;
            let entries: Vec<PopulationBlock> = (0..blocks)
                .map(|b| PopulationBlock {
                    first: (b * self.block) as u32,
                    count: self.block as u32,
                    pad: [0; 62],
                })
                .collect();
            let blocks_buf = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("blocks"),
                contents: bytemuck::cast_slice(&entries),
                usage: U::UNIFORM,
            });
            let morphed_texels = match self.options.variant {
                GpuVariant::Separate => capacity * p.vertices as usize,
                GpuVariant::Fused => 1,
            };
            let morphed = texture(
                dev,
                "morphed vertices",
                wgpu::TextureFormat::Rgba32Float,
                morphed_texels,
                wgpu::TextureUsages::STORAGE_BINDING
                    | wgpu::TextureUsages::TEXTURE_BINDING
                    | wgpu::TextureUsages::COPY_DST,
            );
            let samples = buffer(
                "samples",
                c * (p.planes * p.heights) as u64 * 4,
                U::STORAGE | U::COPY_DST,
            );
            let errors = buffer("errors", c * 4, U::STORAGE | U::COPY_SRC | U::COPY_DST);
            let staging = buffer("errors read-back", c * 4, U::MAP_READ | U::COPY_DST);
            let f = &self.fixed;
            let morphed_view = view(&morphed);
            fn range(b: &wgpu::Buffer, offset: u64, size: u64) -> wgpu::BindingResource<'_> {
                wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: b,
                    offset,
                    size: std::num::NonZeroU64::new(size),
                })
            }
            let group = |pipeline: &wgpu::ComputePipeline,
                         entries: Vec<(u32, wgpu::BindingResource)>| {
                let entries: Vec<wgpu::BindGroupEntry> = entries
                    .into_iter()
                    .map(|(binding, resource)| wgpu::BindGroupEntry { binding, resource })
                    .collect();
                dev.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("population bind group"),
                    layout: &pipeline.get_bind_group_layout(0),
                    entries: &entries,
                })
            };
            let tv = wgpu::BindingResource::TextureView;
            // The window of `y` and the block entry starting at `first`, entry `e`.
            let window = |first: usize, e: usize| {
                vec![
                    (0, params.as_entire_binding()),
                    (1, tv(&f.operator)),
                    (2, tv(&f.base)),
                    (3, range(&y, first as u64 * stride, uniform_bytes)),
                    (4, range(&blocks_buf, e as u64 * entry_bytes, 16)),
                ]
            };
            let (mut morph_groups, mut fused_groups) = (Vec::new(), Vec::new());
            match self.options.variant {
                GpuVariant::Separate => {
                    for b in 0..blocks {
                        let mut e = window(b * self.block, b);
                        e.push((5, tv(&morphed_view)));
                        morph_groups.push(group(&k.morph, e));
                    }
                }
                GpuVariant::Fused => {
                    for b in 0..blocks {
                        let mut e = window(b * self.block, b);
                        e.push((7, tv(&f.triangles)));
                        e.push((8, f.planes.as_entire_binding()));
                        e.push((9, samples.as_entire_binding()));
                        fused_groups.push(group(&k.scatter_fused, e));
                    }
                }
            }
            let scatter_group = group(
                &k.scatter,
                vec![
                    (0, params.as_entire_binding()),
                    (6, tv(&morphed_view)),
                    (7, tv(&f.triangles)),
                    (8, f.planes.as_entire_binding()),
                    (9, samples.as_entire_binding()),
                ],
            );
            let reduce_group = group(
                &k.reduce,
                vec![
                    (0, params.as_entire_binding()),
                    (9, samples.as_entire_binding()),
                    (10, tv(&f.target)),
                    (11, errors.as_entire_binding()),
                ],
            );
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
                morph_groups,
                fused_groups,
                scatter_group,
                reduce_group,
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
        let morph = match (self.options.variant, self.kernels.subgroups) {
            (GpuVariant::Separate, true) => ", subgroup morph",
            _ => "",
        };
        format!(
            "gpu, {} ({}{morph})",
            self.ctx.describe(),
            self.options.variant
        )
    }
}

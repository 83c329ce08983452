//! The textures and buffers of one fit (made once) and of one chunk size (made once per
//! size, reused every generation).

use super::*;

/// A 2D texture holding `texels` elements, TEXTURE_WIDTH a row.
pub(super) fn texture(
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
pub(super) fn write_texels(q: &wgpu::Queue, tex: &wgpu::Texture, texel_bytes: usize, data: &[u8]) {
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

pub(super) fn view(t: &wgpu::Texture) -> wgpu::TextureView {
    t.create_view(&wgpu::TextureViewDescriptor::default())
}

/// What is fixed for one (prototype, target).
pub(super) struct FixedResources {
    pub(super) operator: wgpu::TextureView,
    pub(super) base: wgpu::TextureView,
    pub(super) triangles: wgpu::TextureView,
    pub(super) planes: wgpu::Buffer,
    pub(super) target: wgpu::TextureView,
}

/// Buffers for up to `capacity` candidates, reused chunk after chunk, with the bind
/// groups of every kernel (one per block of `block` candidates where a kernel reads
/// the free points from a uniform buffer).
pub(super) struct ChunkBuffers {
    pub(super) capacity: usize,
    pub(super) params: wgpu::Buffer,
    pub(super) y: wgpu::Buffer,
    pub(super) morphed: wgpu::Texture,
    pub(super) samples: wgpu::Buffer,
    pub(super) errors: wgpu::Buffer,
    pub(super) staging: wgpu::Buffer,
    pub(super) morph_groups: Vec<wgpu::BindGroup>,
    pub(super) fused_groups: Vec<wgpu::BindGroup>,
    pub(super) scatter_group: wgpu::BindGroup,
    pub(super) reduce_group: wgpu::BindGroup,
    /// Query set of 6 timestamps (3 passes) and its resolve and read-back buffers.
    pub(super) queries: Option<(wgpu::QuerySet, wgpu::Buffer, wgpu::Buffer)>,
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

    /// The buffers for chunks of up to `capacity` candidates, made when a larger chunk
    /// than before is asked for.
    pub(super) fn chunk_buffers(&mut self, capacity: usize) -> Result<&ChunkBuffers, GpuError> {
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
}

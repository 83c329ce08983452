//! A headless rasterizer on the GPU (lavapipe in CI): a mesh in the head frame drawn from
//! a framing camera, flat or smooth shaded, with feature points as dots that hide behind
//! the surface, read back into an image. Composites put views side by side; [`plot`]
//! draws the convergence curves.

mod error_map;
mod plot;

pub use error_map::{ErrorScale, error_colors, error_legend};
pub use plot::{Curve, convergence_plot, lines_plot};

use std::sync::Arc;

use glam::{DMat4, DVec3, DVec4};
use image::{Rgba, RgbaImage};
use wgpu::util::DeviceExt;

use crate::gpu::{GpuContext, GpuError, shaders};
use crate::mesh::TriMesh;

/// How normals are shared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Shading {
    /// One normal per triangle: facets show.
    Flat,
    /// Area-weighted vertex normals, interpolated.
    #[default]
    Smooth,
}

/// Where the camera looks from: degrees around the head (0 = front, 90 = the subject's
/// left) and above the eye line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewAngle {
    pub azimuth_deg: f64,
    pub elevation_deg: f64,
}

pub const FRONT: ViewAngle = ViewAngle {
    azimuth_deg: 0.0,
    elevation_deg: 0.0,
};
pub const THREE_QUARTER: ViewAngle = ViewAngle {
    azimuth_deg: 35.0,
    elevation_deg: 5.0,
};
pub const SIDE: ViewAngle = ViewAngle {
    azimuth_deg: 90.0,
    elevation_deg: 0.0,
};

/// A pinhole camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub eye: DVec3,
    pub target: DVec3,
    pub up: DVec3,
    pub fov_y_deg: f64,
}

impl Camera {
    /// A camera at `view` that fits `positions` (head frame: +Y up, +Z front) in the
    /// picture with a little margin.
    pub fn framing(positions: &[DVec3], view: ViewAngle) -> Camera {
        let (lo, hi) = positions.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let target = 0.5 * (lo + hi);
        let radius = 0.5 * (hi - lo).length().max(1e-9);
        let fov_y_deg: f64 = 30.0;
        let dist = 1.05 * radius / (0.5 * fov_y_deg.to_radians()).sin();
        let (a, e) = (
            view.azimuth_deg.to_radians(),
            view.elevation_deg.to_radians(),
        );
        let dir = DVec3::new(e.cos() * a.sin(), e.sin(), e.cos() * a.cos());
        Camera {
            eye: target + dist * dir,
            target,
            up: DVec3::Y,
            fov_y_deg,
        }
    }

    /// World to clip space (wgpu's depth range 0..1) for an image of `aspect` = w / h.
    pub fn view_proj(&self, aspect: f64) -> DMat4 {
        let dist = self.eye.distance(self.target);
        let proj =
            DMat4::perspective_rh(self.fov_y_deg.to_radians(), aspect, 0.05 * dist, 4.0 * dist);
        proj * DMat4::look_at_rh(self.eye, self.target, self.up)
    }
}

/// What to draw and how.
#[derive(Debug, Clone)]
pub struct RenderOptions {
    pub width: u32,
    pub height: u32,
    pub shading: Shading,
    pub color: [f32; 3],
    pub background: [u8; 4],
    pub point_color: [u8; 4],
    /// Radius of a feature point's dot, pixels.
    pub point_radius: f64,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 512,
            height: 512,
            shading: Shading::Smooth,
            color: [0.82, 0.74, 0.66],
            background: [255, 255, 255, 255],
            point_color: [200, 30, 30, 255],
            point_radius: 4.0,
        }
    }
}

/// Mirror of `Camera` in `render.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct CameraUniform {
    view_proj: [[f32; 4]; 4],
    light: [f32; 4],
    color: [f32; 4],
}

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// The render pipeline, made once per device.
pub struct Renderer {
    ctx: Arc<GpuContext>,
    pipeline: wgpu::RenderPipeline,
}

impl Renderer {
    /// # Errors
    /// [`GpuError::Validation`] when the device rejects the pipeline.
    pub fn new(ctx: Arc<GpuContext>) -> Result<Renderer, GpuError> {
        let dev = &ctx.device;
        let pipeline = ctx.validated("compiling render.wgsl", || {
            let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("render.wgsl"),
                source: wgpu::ShaderSource::Wgsl(shaders::RENDER.into()),
            });
            let attributes =
                wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x3];
            Ok(dev.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("render"),
                layout: None,
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[Some(wgpu::VertexBufferLayout {
                        array_stride: 36,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &attributes,
                    })],
                },
                primitive: wgpu::PrimitiveState {
                    topology: wgpu::PrimitiveTopology::TriangleList,
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::Less),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs_main"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: COLOR_FORMAT,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            }))
        })?;
        Ok(Renderer { ctx, pipeline })
    }

    /// Draws `mesh` (head frame) with `points` as dots from `camera`.
    ///
    /// # Errors
    /// Device errors.
    pub fn render(
        &self,
        mesh: &TriMesh,
        points: &[DVec3],
        camera: &Camera,
        opts: &RenderOptions,
    ) -> Result<RgbaImage, GpuError> {
        self.render_colored(mesh, None, points, camera, opts)
    }

    /// [`Renderer::render`] with a colour per vertex (RGB in 0..1, interpolated over
    /// each triangle) instead of `opts.color`.
    ///
    /// # Panics
    /// When `colors` is given for another number of vertices.
    pub fn render_colored(
        &self,
        mesh: &TriMesh,
        colors: Option<&[[f32; 3]]>,
        points: &[DVec3],
        camera: &Camera,
        opts: &RenderOptions,
    ) -> Result<RgbaImage, GpuError> {
        if let Some(c) = colors {
            assert_eq!(c.len(), mesh.vertex_count(), "one colour per vertex");
        }
        let (w, h) = (opts.width.max(1), opts.height.max(1));
        let view_proj = camera.view_proj(w as f64 / h as f64);
        let normals = mesh.vertex_normals();
        let mut vertices: Vec<[f32; 9]> = Vec::with_capacity(3 * mesh.triangle_count());
        for t in &mesh.triangles {
            let c = t.map(|v| mesh.positions[v as usize]);
            let face = (c[1] - c[0]).cross(c[2] - c[0]).normalize_or_zero();
            for (k, &v) in t.iter().enumerate() {
                let n = match opts.shading {
                    Shading::Flat => face,
                    Shading::Smooth => normals[v as usize],
                };
                let p = c[k];
                let rgb = colors.map_or(opts.color, |c| c[v as usize]);
                vertices.push([
                    p.x as f32, p.y as f32, p.z as f32, n.x as f32, n.y as f32, n.z as f32, rgb[0],
                    rgb[1], rgb[2],
                ]);
            }
        }
        let light = (camera.eye - camera.target).normalize();
        let uniform = CameraUniform {
            view_proj: view_proj.as_mat4().to_cols_array_2d(),
            light: [light.x as f32, light.y as f32, light.z as f32, 0.0],
            color: [opts.color[0], opts.color[1], opts.color[2], 1.0],
        };
        let ctx = &self.ctx;
        let dev = &ctx.device;
        let row = (w * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let (color_buf, depth_buf) = ctx.validated("rendering", || {
            let target = |format, usage| {
                dev.create_texture(&wgpu::TextureDescriptor {
                    label: Some("render target"),
                    size: wgpu::Extent3d {
                        width: w,
                        height: h,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage,
                    view_formats: &[],
                })
            };
            let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
            let color = target(COLOR_FORMAT, usage);
            let depth = target(DEPTH_FORMAT, usage);
            let vbuf = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("render vertices"),
                contents: bytemuck::cast_slice(&vertices),
                usage: wgpu::BufferUsages::VERTEX,
            });
            let ubuf = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("render camera"),
                contents: bytemuck::bytes_of(&uniform),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let group = dev.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("render bind group"),
                layout: &self.pipeline.get_bind_group_layout(0),
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: ubuf.as_entire_binding(),
                }],
            });
            let readback = |label| {
                dev.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: row as u64 * h as u64,
                    usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
                    mapped_at_creation: false,
                })
            };
            let (color_buf, depth_buf) = (readback("render colour"), readback("render depth"));
            let bg = opts.background.map(|c| c as f64 / 255.0);
            let mut enc = dev.create_command_encoder(&Default::default());
            {
                let color_view = color.create_view(&Default::default());
                let depth_view = depth.create_view(&Default::default());
                let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("render"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: &color_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color {
                                r: bg[0],
                                g: bg[1],
                                b: bg[2],
                                a: bg[3],
                            }),
                            store: wgpu::StoreOp::Store,
                        },
                    })],
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: &depth_view,
                        depth_ops: Some(wgpu::Operations {
                            load: wgpu::LoadOp::Clear(1.0),
                            store: wgpu::StoreOp::Store,
                        }),
                        stencil_ops: None,
                    }),
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &group, &[]);
                pass.set_vertex_buffer(0, vbuf.slice(..));
                pass.draw(0..vertices.len() as u32, 0..1);
            }
            for (tex, buf, aspect) in [
                (&color, &color_buf, wgpu::TextureAspect::All),
                (&depth, &depth_buf, wgpu::TextureAspect::DepthOnly),
            ] {
                enc.copy_texture_to_buffer(
                    wgpu::TexelCopyTextureInfo {
                        texture: tex,
                        mip_level: 0,
                        origin: wgpu::Origin3d::ZERO,
                        aspect,
                    },
                    wgpu::TexelCopyBufferInfo {
                        buffer: buf,
                        layout: wgpu::TexelCopyBufferLayout {
                            offset: 0,
                            bytes_per_row: Some(row),
                            rows_per_image: Some(h),
                        },
                    },
                    wgpu::Extent3d {
                        width: w,
                        height: h,
                        depth_or_array_layers: 1,
                    },
                );
            }
            ctx.queue.submit([enc.finish()]);
            Ok((color_buf, depth_buf))
        })?;
        let size = row as u64 * h as u64;
        let color = ctx.read_back(&color_buf, size, "the rendered image")?;
        let depth = ctx.read_back(&depth_buf, size, "the rendered depth")?;
        let mut img = RgbaImage::new(w, h);
        for y in 0..h {
            let line = &color[(y * row) as usize..(y * row + 4 * w) as usize];
            for x in 0..w {
                let i = 4 * x as usize;
                img.put_pixel(x, y, Rgba([line[i], line[i + 1], line[i + 2], line[i + 3]]));
            }
        }
        let depth_at = |x: u32, y: u32| {
            let i = (y * row + 4 * x) as usize;
            f32::from_le_bytes(depth[i..i + 4].try_into().expect("4 bytes")) as f64
        };
        for p in points {
            let c = view_proj * DVec4::new(p.x, p.y, p.z, 1.0);
            if c.w <= 0.0 {
                continue;
            }
            let ndc = c.truncate() / c.w;
            let px = (ndc.x + 1.0) * 0.5 * w as f64;
            let py = (1.0 - ndc.y) * 0.5 * h as f64;
            let (ix, iy) = (px.floor() as i64, py.floor() as i64);
            if ix < 0 || iy < 0 || ix >= w as i64 || iy >= h as i64 {
                continue;
            }
            // Hidden behind the surface: the depth there is nearer than the point.
            if depth_at(ix as u32, iy as u32) < ndc.z - 2e-4 {
                continue;
            }
            draw_disc(&mut img, px, py, opts.point_radius, Rgba(opts.point_color));
        }
        Ok(img)
    }
}

fn draw_disc(img: &mut RgbaImage, cx: f64, cy: f64, r: f64, color: Rgba<u8>) {
    let (w, h) = img.dimensions();
    let (x0, x1) = (
        (cx - r).floor().max(0.0) as u32,
        (cx + r).ceil().min(w as f64) as u32,
    );
    let (y0, y1) = (
        (cy - r).floor().max(0.0) as u32,
        (cy + r).ceil().min(h as f64) as u32,
    );
    for y in y0..y1 {
        for x in x0..x1 {
            let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
            if dx * dx + dy * dy <= r * r {
                img.put_pixel(x, y, color);
            }
        }
    }
}

/// Images in a row, top-aligned, on `background`.
pub fn side_by_side(images: &[RgbaImage], background: [u8; 4]) -> RgbaImage {
    let w = images.iter().map(|i| i.width()).sum::<u32>().max(1);
    let h = images.iter().map(|i| i.height()).max().unwrap_or(1);
    let mut out = RgbaImage::from_pixel(w, h, Rgba(background));
    let mut x = 0;
    for img in images {
        image::imageops::overlay(&mut out, img, x as i64, 0);
        x += img.width();
    }
    out
}

//! `#[repr(C)]` Pod mirrors of the WGSL structs, padded to WGSL's alignment rules in one
//! place; a test checks their sizes against naga's layout of the shaders.

use bytemuck::{Pod, Zeroable};

/// Mirror of `Params` in `transform_points.wgsl`: rows of [s·R | t].
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct TransformParams {
    pub rows: [[f32; 4]; 3],
}

/// A point padded to 16 bytes, as `vec4<f32>` arrays store it.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, PartialEq)]
pub struct PaddedPoint {
    pub xyz: [f32; 3],
    pub pad: f32,
}

/// Mirror of `Params` in `population.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, PartialEq)]
pub struct PopulationParams {
    pub vertices: u32,
    pub free: u32,
    pub candidates: u32,
    pub triangles: u32,
    pub planes: u32,
    pub heights: u32,
    pub cull: u32,
    pub free4: u32,
    pub axis_x: f32,
    pub axis_z: f32,
    pub y0: f32,
    pub dy: f32,
    pub alpha0: f32,
    pub alpha_step: f32,
    pub penalty: f32,
    pub pad: f32,
}

/// Mirror of `Block` in `population.wgsl`, padded to the 256-byte offset alignment of
/// uniform bindings so one buffer holds every block's entry.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, PartialEq)]
pub struct PopulationBlock {
    pub first: u32,
    pub count: u32,
    pub pad: [u32; 62],
}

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

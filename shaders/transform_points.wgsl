// Applies a similarity transform p' = s·R·p + t to every point: the GPU bring-up
// kernel, checked against the CPU in the tests, and the shape every later kernel
// follows (storage in, uniform parameters, storage out, bounds by arrayLength).

struct Params {
    // Row-major [s·R | t], one row per output coordinate.
    rows: array<vec4<f32>, 3>,
}

@group(0) @binding(0) var<storage, read> points_in: array<vec4<f32>>;
@group(0) @binding(1) var<uniform> params: Params;
@group(0) @binding(2) var<storage, read_write> points_out: array<vec4<f32>>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&points_in) {
        return;
    }
    let p = vec4<f32>(points_in[i].xyz, 1.0);
    points_out[i] = vec4<f32>(dot(params.rows[0], p), dot(params.rows[1], p), dot(params.rows[2], p), 0.0);
}

// The headless mesh renderer: positions through one view-projection matrix, Lambert
// shading with a light at the camera plus an ambient term, of a colour per vertex. Flat or smooth shading is
// chosen by the normals the host uploads (one per triangle or one per vertex), so one
// pipeline serves both.

struct Camera {
    view_proj: mat4x4<f32>,
    // Direction towards the light (the camera), world space.
    light: vec4<f32>,
    // Unused since colours are per vertex; kept so the uniform's layout stays put.
    color: vec4<f32>,
}

@group(0) @binding(0) var<uniform> camera: Camera;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec3<f32>,
}

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) color: vec3<f32>,
}

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var out: VertexOut;
    out.clip = camera.view_proj * vec4<f32>(v.position, 1.0);
    out.normal = v.normal;
    out.color = v.color;
    return out;
}

const AMBIENT: f32 = 0.25;

@fragment
fn fs_main(v: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    // Both sides lit, so open meshes (a neck, holes) look right from inside too.
    var n = normalize(v.normal);
    if !front {
        n = -n;
    }
    let lambert = max(dot(n, camera.light.xyz), 0.0);
    let shade = AMBIENT + (1.0 - AMBIENT) * lambert;
    return vec4<f32>(v.color * shade, 1.0);
}

// The device's own f32 FMA rate: eight independent vec4 FMA chains per invocation, so
// the rate is limited by arithmetic, not by latency or memory. `bench` divides each
// kernel's floor by this rate. Flops per invocation: ITERATIONS · 8 · 4 · 2.

@group(0) @binding(0) var<storage, read_write> sink: array<vec4<f32>>;

const ITERATIONS: u32 = 2048u;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let s = vec4<f32>(f32(gid.x) * 1e-9);
    let m = vec4<f32>(0.99999) + s;
    let c = vec4<f32>(1e-5);
    var a0 = vec4<f32>(1.0, 1.1, 1.2, 1.3) + s;
    var a1 = a0 + 0.01;
    var a2 = a0 + 0.02;
    var a3 = a0 + 0.03;
    var a4 = a0 + 0.04;
    var a5 = a0 + 0.05;
    var a6 = a0 + 0.06;
    var a7 = a0 + 0.07;
    for (var i = 0u; i < ITERATIONS; i++) {
        a0 = fma(a0, m, c);
        a1 = fma(a1, m, c);
        a2 = fma(a2, m, c);
        a3 = fma(a3, m, c);
        a4 = fma(a4, m, c);
        a5 = fma(a5, m, c);
        a6 = fma(a6, m, c);
        a7 = fma(a7, m, c);
    }
    // Written so no chain can be dropped.
    sink[gid.x] = a0 + a1 + a2 + a3 + a4 + a5 + a6 + a7;
}

// The morph of `population.wgsl` sharing its loads of y across a subgroup: appended to
// that file where the adapter has subgroups of at least 8 lanes. The plain morph has
// every lane read the same 32 values of y per operator row (8 candidates, 4 free
// points), which lavapipe turns into 32 gathers; here the first 8 lanes of a subgroup
// read them, four each, and broadcast them, a register move (measured with 4
// candidates: half the morph's time on lavapipe; 8 candidates took it 55 -> 51 ms at
// P = 1024, docs/gpu-evaluator.md).

@compute @workgroup_size(64)
fn morph_subgroups(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(subgroup_invocation_id) lane: u32,
) {
    let q0 = wid.y * MORPH_BLOCK;
    if q0 >= block.count {
        return;
    }
    // Every lane stays in (the loads below are shared across the subgroup).
    let v = min(gid.x, params.vertices - 1u);
    let b = textureLoad(base, texel(v), 0).xyz;
    let last = block.count - 1u;
    let stride = 4u * params.free4;
    // Lane l (mod 8) reads free point k + l % 4 of candidates l / 4, 2 + l / 4,
    // 4 + l / 4 and 6 + l / 4.
    let l = lane % 8u;
    let cl = l / 4u;
    let jl = l % 4u;
    let ra = min(q0 + cl, last) * stride + jl;
    let rb = min(q0 + 2u + cl, last) * stride + jl;
    let rc = min(q0 + 4u + cl, last) * stride + jl;
    let rd = min(q0 + 6u + cl, last) * stride + jl;
    var a0 = b;
    var a1 = b;
    var a2 = b;
    var a3 = b;
    var a4 = b;
    var a5 = b;
    var a6 = b;
    var a7 = b;
    for (var k4 = 0u; k4 < params.free4; k4++) {
        let m = textureLoad(morph_operator, texel(k4 * params.vertices + v), 0);
        let k = 4u * k4;
        let ya = y[ra + k].xyz;
        let yb = y[rb + k].xyz;
        let yc = y[rc + k].xyz;
        let yd = y[rd + k].xyz;
        a0 += m.x * subgroupBroadcast(ya, 0u) + m.y * subgroupBroadcast(ya, 1u) + m.z * subgroupBroadcast(ya, 2u) + m.w * subgroupBroadcast(ya, 3u);
        a1 += m.x * subgroupBroadcast(ya, 4u) + m.y * subgroupBroadcast(ya, 5u) + m.z * subgroupBroadcast(ya, 6u) + m.w * subgroupBroadcast(ya, 7u);
        a2 += m.x * subgroupBroadcast(yb, 0u) + m.y * subgroupBroadcast(yb, 1u) + m.z * subgroupBroadcast(yb, 2u) + m.w * subgroupBroadcast(yb, 3u);
        a3 += m.x * subgroupBroadcast(yb, 4u) + m.y * subgroupBroadcast(yb, 5u) + m.z * subgroupBroadcast(yb, 6u) + m.w * subgroupBroadcast(yb, 7u);
        a4 += m.x * subgroupBroadcast(yc, 0u) + m.y * subgroupBroadcast(yc, 1u) + m.z * subgroupBroadcast(yc, 2u) + m.w * subgroupBroadcast(yc, 3u);
        a5 += m.x * subgroupBroadcast(yc, 4u) + m.y * subgroupBroadcast(yc, 5u) + m.z * subgroupBroadcast(yc, 6u) + m.w * subgroupBroadcast(yc, 7u);
        a6 += m.x * subgroupBroadcast(yd, 0u) + m.y * subgroupBroadcast(yd, 1u) + m.z * subgroupBroadcast(yd, 2u) + m.w * subgroupBroadcast(yd, 3u);
        a7 += m.x * subgroupBroadcast(yd, 4u) + m.y * subgroupBroadcast(yd, 5u) + m.z * subgroupBroadcast(yd, 6u) + m.w * subgroupBroadcast(yd, 7u);
    }
    if gid.x >= params.vertices {
        return;
    }
    let out = (block.first + q0) * params.vertices + v;
    store_block(out, last - q0, a0, a1, a2, a3, a4, a5, a6, a7);
}

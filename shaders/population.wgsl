// Evaluates E for a chunk of candidates at once (DESIGN §4). The host clears `samples`
// to zero (MISSING) and then runs, per chunk:
//   morph          morphed[p][v] = base[v] + Σ_k M[v][k] · y[p][k]
//   scatter        one invocation per (triangle, candidate): the outermost radius of
//                  every sample the triangle crosses, by atomicMax on the bits of a
//                  positive f32 (their order is the order of the floats)
//   reduce         one workgroup per candidate: Σ (r_m − r_t)² + penalties
// or, fused, `scatter_fused` (each triangle morphs its own three corners) and `reduce`.
// The arithmetic mirrors `SampleGrid::scatter_into` and `sample_error` on the CPU,
// which the tests hold it to.
//
// Where the data lives is chosen for lavapipe (Mesa 22.3), which runs every
// storage-buffer load and store as a loop over the SIMD lanes with a branch per lane,
// while texel fetches are vector gathers and uniform-buffer reads at one address are a
// scalar load: read-only arrays are textures (2D, TEXTURE_WIDTH texels a row, element
// i at texel(i)), values every invocation of a workgroup reads alike are uniform
// buffers, and storage buffers hold only the atomics and the errors. On other GPUs the
// choice costs nothing.

struct Params {
    vertices: u32,
    free: u32,
    // Candidates in this chunk.
    candidates: u32,
    triangles: u32,
    planes: u32,
    heights: u32,
    // 1 when the plane angles are alpha0 + i·alpha_step, so a triangle tries only the
    // planes inside its angular wedge.
    cull: u32,
    // Texel rows of the operator: ceil(free / 4).
    free4: u32,
    axis_x: f32,
    axis_z: f32,
    // Sample heights are y0 + j·dy.
    y0: f32,
    dy: f32,
    alpha0: f32,
    alpha_step: f32,
    penalty: f32,
    pad: f32,
}

// The candidates whose free points are in `y`: `count` from `first` on.
struct Block {
    first: u32,
    count: u32,
    pad0: u32,
    pad1: u32,
}

const TEXTURE_WIDTH: u32 = 4096u;

fn texel(i: u32) -> vec2<u32> {
    return vec2<u32>(i % TEXTURE_WIDTH, i / TEXTURE_WIDTH);
}

@group(0) @binding(0) var<uniform> params: Params;
// The reduced morph operator: texel (k / 4) · vertices + v holds M[v][k .. k + 4].
@group(0) @binding(1) var morph_operator: texture_2d<f32>;
@group(0) @binding(2) var base: texture_2d<f32>;
// Free points of the candidates from block.first on, 4 · free4 vec4s each (zero
// beyond `free`).
@group(0) @binding(3) var<uniform> y: array<vec4<f32>, 4096>;
@group(0) @binding(4) var<uniform> block: Block;
// Morphed vertex p · vertices + v, written by `morph`, read by `scatter`.
@group(0) @binding(5) var morphed_out: texture_storage_2d<rgba32float, write>;
@group(0) @binding(6) var morphed: texture_2d<f32>;
// Corner indices of triangle t in texel t.
@group(0) @binding(7) var triangles: texture_2d<u32>;
// (sin α_i, cos α_i) per plane.
@group(0) @binding(8) var<uniform> planes: array<vec4<f32>, 4096>;
// samples[p * planes * heights + i * heights + j]: bits of the outermost radius, 0 = none.
@group(0) @binding(9) var<storage, read_write> samples: array<atomic<u32>>;
@group(0) @binding(10) var target_samples: texture_2d<f32>;
@group(0) @binding(11) var<storage, read_write> errors: array<f32>;

const PI: f32 = 3.14159265358979;
// Candidates per morph invocation.
const MORPH_BLOCK: u32 = 8u;
const REDUCE_SIZE: u32 = 64u;

// Σ_k M[v][k] · y[row + k] over the free points, added to `acc`.
fn morph_row(v: u32, row: u32, acc: vec3<f32>) -> vec3<f32> {
    var a = acc;
    for (var k4 = 0u; k4 < params.free4; k4++) {
        let m = textureLoad(morph_operator, texel(k4 * params.vertices + v), 0);
        a += weighted(m, row + 4u * k4);
    }
    return a;
}

// y[row + k] for the 4 free points from k, weighted by m.
fn weighted(m: vec4<f32>, row: u32) -> vec3<f32> {
    return m.x * y[row].xyz + m.y * y[row + 1u].xyz + m.z * y[row + 2u].xyz + m.w * y[row + 3u].xyz;
}

// Candidate i of an invocation's MORPH_BLOCK (its vertex at texel `out` + i ·
// vertices), where the block has it: `left` more candidates than the first.
fn store_morphed(out: u32, i: u32, left: u32, a: vec3<f32>) {
    if i <= left {
        textureStore(morphed_out, texel(out + i * params.vertices), vec4<f32>(a, 0.0));
    }
}

// An invocation's MORPH_BLOCK morphed vertices, from candidate 0's at texel `out`.
fn store_block(out: u32, left: u32, a0: vec3<f32>, a1: vec3<f32>, a2: vec3<f32>, a3: vec3<f32>,
               a4: vec3<f32>, a5: vec3<f32>, a6: vec3<f32>, a7: vec3<f32>) {
    store_morphed(out, 0u, left, a0);
    store_morphed(out, 1u, left, a1);
    store_morphed(out, 2u, left, a2);
    store_morphed(out, 3u, left, a3);
    store_morphed(out, 4u, left, a4);
    store_morphed(out, 5u, left, a5);
    store_morphed(out, 6u, left, a6);
    store_morphed(out, 7u, left, a7);
}

// One invocation per (vertex, MORPH_BLOCK candidates of the block); the candidates
// come from the workgroup id, so every lane reads the same y. Each operator texel
// fetched serves the eight; eight named accumulators, since lavapipe keeps a local
// array in per-lane scratch memory (eight in an array measured slower than four named
// ones).
@compute @workgroup_size(64)
fn morph(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let v = gid.x;
    let q0 = wid.y * MORPH_BLOCK;
    if v >= params.vertices || q0 >= block.count {
        return;
    }
    let b = textureLoad(base, texel(v), 0).xyz;
    let last = block.count - 1u;
    let stride = 4u * params.free4;
    let r0 = min(q0, last) * stride;
    let r1 = min(q0 + 1u, last) * stride;
    let r2 = min(q0 + 2u, last) * stride;
    let r3 = min(q0 + 3u, last) * stride;
    let r4 = min(q0 + 4u, last) * stride;
    let r5 = min(q0 + 5u, last) * stride;
    let r6 = min(q0 + 6u, last) * stride;
    let r7 = min(q0 + 7u, last) * stride;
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
        a0 += weighted(m, r0 + k);
        a1 += weighted(m, r1 + k);
        a2 += weighted(m, r2 + k);
        a3 += weighted(m, r3 + k);
        a4 += weighted(m, r4 + k);
        a5 += weighted(m, r5 + k);
        a6 += weighted(m, r6 + k);
        a7 += weighted(m, r7 + k);
    }
    let out = (block.first + q0) * params.vertices + v;
    store_block(out, last - q0, a0, a1, a2, a3, a4, a5, a6, a7);
}

// Signed distance from the full plane with direction (sin, cos) = sc (normal d × Y).
fn side(sc: vec2<f32>, q: vec3<f32>) -> f32 {
    return (q.x - params.axis_x) * sc.y - (q.z - params.axis_z) * sc.x;
}

// Distance from the axis along the half-plane's direction.
fn radius(sc: vec2<f32>, q: vec3<f32>) -> f32 {
    return (q.x - params.axis_x) * sc.x + (q.z - params.axis_z) * sc.y;
}

// Crossings of segment q0–q1 (in plane i) with the sample heights, kept if outermost.
fn add_segment(row: u32, i: u32, sc: vec2<f32>, q0: vec3<f32>, q1: vec3<f32>) {
    let lo = min(q0.y, q1.y);
    let hi = max(q0.y, q1.y);
    // One height of margin each way: the index arithmetic rounds on its own, and only
    // the test below, on a height that is the same value in every invocation, decides,
    // so two segments that share an end cannot both miss a height at it.
    let f_hi = floor((hi - params.y0) / params.dy) + 1.0;
    if f_hi < 0.0 {
        return;
    }
    let j_lo = u32(max(ceil((lo - params.y0) / params.dy) - 1.0, 0.0));
    let j_hi = min(u32(min(f_hi, 1e9)), params.heights - 1u);
    for (var j = j_lo; j <= j_hi; j++) {
        let h = params.y0 + f32(j) * params.dy;
        if h < lo || h > hi {
            continue;
        }
        var r: f32;
        if hi == lo {
            r = max(radius(sc, q0), radius(sc, q1));
        } else {
            let t = (h - q0.y) / (q1.y - q0.y);
            r = radius(sc, q0 + t * (q1 - q0));
        }
        if r > 0.0 {
            atomicMax(&samples[row + i * params.heights + j], bitcast<u32>(r));
        }
    }
}

// The point where the plane crosses the edge between corners p and q (sides fp, fq of
// opposite signs), computed from the lower-indexed corner: the two triangles of an
// edge then give bit-identical points, so the cut curve has no f32 cracks for a
// sample height to slip through.
fn edge_point(p: vec3<f32>, q: vec3<f32>, fp: f32, fq: f32, ip: u32, iq: u32) -> vec3<f32> {
    let flip = iq < ip;
    let a = select(p, q, flip);
    let b = select(q, p, flip);
    let fa = select(fp, fq, flip);
    let fb = select(fq, fp, flip);
    return a + (fa / (fa - fb)) * (b - a);
}

// Where plane i cuts triangle (c0, c1, c2), if it does; corners on the plane count as
// on its positive side, so each cut is found once. The two ends come in the CPU's
// order (edges 0→1, 1→2, 2→0), picked by selects: no local arrays, which lavapipe
// would keep in per-lane scratch memory.
fn cut_and_add(row: u32, i: u32, c0: vec3<f32>, c1: vec3<f32>, c2: vec3<f32>, ids: vec3<u32>) {
    let sc = planes[i].xy;
    let f0 = side(sc, c0);
    let f1 = side(sc, c1);
    let f2 = side(sc, c2);
    let p0 = f0 >= 0.0;
    let p1 = f1 >= 0.0;
    let p2 = f2 >= 0.0;
    if p0 == p1 && p1 == p2 {
        return;
    }
    let e01 = edge_point(c0, c1, f0, f1, ids.x, ids.y);
    let e12 = edge_point(c1, c2, f1, f2, ids.y, ids.z);
    let e20 = edge_point(c2, c0, f2, f0, ids.z, ids.x);
    // Corner 2 alone: edges 1→2, 2→0; corner 1 alone: 0→1, 1→2; corner 0 alone: 0→1, 2→0.
    let lone2 = p0 == p1;
    let lone1 = p0 == p2;
    let q0 = select(e01, e12, lone2);
    let q1 = select(select(e20, e12, lone1), e20, lone2);
    add_segment(row, i, sc, q0, q1);
}

fn scatter_triangle(p: u32, c0: vec3<f32>, c1: vec3<f32>, c2: vec3<f32>, ids: vec3<u32>) {
    let y_last = params.y0 + f32(params.heights - 1u) * params.dy;
    let ymin = min(c0.y, min(c1.y, c2.y));
    let ymax = max(c0.y, max(c1.y, c2.y));
    if ymax < params.y0 || ymin > y_last {
        return;
    }
    var i_lo = 0u;
    var i_hi = params.planes;
    if params.cull == 1u {
        let t0 = atan2(c0.x - params.axis_x, c0.z - params.axis_z);
        let t1 = atan2(c1.x - params.axis_x, c1.z - params.axis_z);
        let t2 = atan2(c2.x - params.axis_x, c2.z - params.axis_z);
        let lo = min(t0, min(t1, t2));
        let hi = max(t0, max(t1, t2));
        // Within π the wedge holds the triangle (see `SampleGrid::planes_meeting`);
        // a milliradian of margin covers the rounding of atan2 and of the division.
        if hi - lo <= PI {
            let f_lo = ceil((lo - 1e-3 - params.alpha0) / params.alpha_step);
            let f_hi = floor((hi + 1e-3 - params.alpha0) / params.alpha_step) + 1.0;
            i_lo = u32(clamp(f_lo, 0.0, f32(params.planes)));
            i_hi = u32(clamp(f_hi, 0.0, f32(params.planes)));
        } else {
            // Round the back (`triangle_planes` in src/sampling/grid.rs): one gap
            // between the sorted angles over π puts the corners in a wedge through
            // the back, holding the planes at or below its low end and at or above its
            // high end; on a head's front planes both are none, so the triangles along
            // the back seam no longer keep their SIMD group looping over every plane.
            let mid = max(min(t0, t1), min(max(t0, t1), t2));
            var wedge_lo = 0.0;
            var wedge_hi = 0.0;
            var through_back = true;
            if mid - lo > PI {
                wedge_lo = lo;
                wedge_hi = mid;
            } else if hi - mid > PI {
                wedge_lo = mid;
                wedge_hi = hi;
            } else {
                through_back = false;
            }
            if through_back {
                let n = f32(params.planes);
                let below = clamp(floor((wedge_lo + 1e-3 - params.alpha0) / params.alpha_step) + 1.0, 0.0, n);
                let above = clamp(ceil((wedge_hi - 1e-3 - params.alpha0) / params.alpha_step), 0.0, n);
                if below == 0.0 && above >= n {
                    i_hi = 0u;
                } else if below == 0.0 {
                    i_lo = u32(above);
                } else if above >= n {
                    i_hi = u32(below);
                }
            }
        }
    }
    let row = p * params.planes * params.heights;
    for (var i = i_lo; i < i_hi; i++) {
        cut_and_add(row, i, c0, c1, c2, ids);
    }
}

// The candidate comes from the workgroup id, so lavapipe sees it is the same for the
// whole workgroup (a scalar, not a per-lane value).
@compute @workgroup_size(64)
fn scatter(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let t = gid.x;
    let p = wid.y;
    if t >= params.triangles || p >= params.candidates {
        return;
    }
    let tri = textureLoad(triangles, texel(t), 0).xyz;
    let o = p * params.vertices;
    scatter_triangle(
        p,
        textureLoad(morphed, texel(o + tri.x), 0).xyz,
        textureLoad(morphed, texel(o + tri.y), 0).xyz,
        textureLoad(morphed, texel(o + tri.z), 0).xyz,
        tri,
    );
}

// Fused: one invocation per (triangle, candidate of the block), morphing its corners.
@compute @workgroup_size(64)
fn scatter_fused(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let t = gid.x;
    let q = wid.y;
    if t >= params.triangles || q >= block.count || block.first + q >= params.candidates {
        return;
    }
    let tri = textureLoad(triangles, texel(t), 0).xyz;
    let row = q * 4u * params.free4;
    scatter_triangle(
        block.first + q,
        morph_row(tri.x, row, textureLoad(base, texel(tri.x), 0).xyz),
        morph_row(tri.y, row, textureLoad(base, texel(tri.y), 0).xyz),
        morph_row(tri.z, row, textureLoad(base, texel(tri.z), 0).xyz),
        tri,
    );
}

var<workgroup> partial: array<f32, REDUCE_SIZE>;

@compute @workgroup_size(64)
fn reduce(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    // One workgroup per candidate; the guard is uniform across the workgroup.
    let p = wid.x;
    if p >= params.candidates {
        return;
    }
    let n = params.planes * params.heights;
    let row = p * n;
    var sum = 0.0;
    for (var s = lid; s < n; s += REDUCE_SIZE) {
        let t = textureLoad(target_samples, texel(s), 0).x;
        let m = bitcast<f32>(atomicLoad(&samples[row + s]));
        let has_t = t > 0.0;
        let has_m = m > 0.0;
        if has_t && has_m {
            sum += (m - t) * (m - t);
        } else if has_t != has_m {
            sum += params.penalty;
        }
    }
    partial[lid] = sum;
    workgroupBarrier();
    for (var w = REDUCE_SIZE / 2u; w > 0u; w /= 2u) {
        if lid < w {
            partial[lid] += partial[lid + w];
        }
        workgroupBarrier();
    }
    if lid == 0u {
        errors[p] = partial[0];
    }
}

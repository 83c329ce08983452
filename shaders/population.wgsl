// Evaluates E for a chunk of candidates at once (DESIGN §4). The host clears `samples`
// to zero (MISSING) and then runs, per chunk:
//   morph          morphed[p][v] = base[v] + Σ_k mt[k][v] · y[p][k]
//   scatter        one invocation per (triangle, candidate): the outermost radius of
//                  every sample the triangle crosses, by atomicMax on the bits of a
//                  positive f32 (their order is the order of the floats)
//   reduce         one workgroup per candidate: Σ (r_m − r_t)² + penalties
// or, fused, `scatter_fused` (each triangle morphs its own three corners) and `reduce`.
// The arithmetic mirrors `SampleGrid::scatter_into` and `sample_error` on the CPU,
// which the tests hold it to.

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
    pad0: u32,
    axis_x: f32,
    axis_z: f32,
    // Sample heights are y0 + j·dy.
    y0: f32,
    dy: f32,
    alpha0: f32,
    alpha_step: f32,
    penalty: f32,
    pad1: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
// The reduced morph operator, transposed: mt[k * vertices + v].
@group(0) @binding(1) var<storage, read> mt: array<f32>;
@group(0) @binding(2) var<storage, read> base: array<vec4<f32>>;
// Free feature points: y[p * free + k].
@group(0) @binding(3) var<storage, read> y: array<vec4<f32>>;
// morphed[p * vertices + v]; a one-element stub in the fused variant.
@group(0) @binding(4) var<storage, read_write> morphed: array<vec4<f32>>;
// Corner indices, three per triangle.
@group(0) @binding(5) var<storage, read> triangles: array<u32>;
// (sin α_i, cos α_i) per plane.
@group(0) @binding(6) var<storage, read> planes: array<vec2<f32>>;
// samples[p * planes * heights + i * heights + j]: bits of the outermost radius, 0 = none.
@group(0) @binding(7) var<storage, read_write> samples: array<atomic<u32>>;
@group(0) @binding(8) var<storage, read> target_samples: array<f32>;
@group(0) @binding(9) var<storage, read_write> errors: array<f32>;

const PI: f32 = 3.14159265358979;
// Candidates per morph invocation: each operator entry loaded once serves four.
const MORPH_BLOCK: u32 = 4u;
const REDUCE_SIZE: u32 = 64u;

@compute @workgroup_size(64)
fn morph(@builtin(global_invocation_id) gid: vec3<u32>) {
    let v = gid.x;
    if v >= params.vertices {
        return;
    }
    let p0 = gid.y * MORPH_BLOCK;
    let last = params.candidates - 1u;
    let r0 = min(p0, last) * params.free;
    let r1 = min(p0 + 1u, last) * params.free;
    let r2 = min(p0 + 2u, last) * params.free;
    let r3 = min(p0 + 3u, last) * params.free;
    let b = base[v];
    var a0 = b;
    var a1 = b;
    var a2 = b;
    var a3 = b;
    for (var k = 0u; k < params.free; k++) {
        let m = mt[k * params.vertices + v];
        a0 += m * y[r0 + k];
        a1 += m * y[r1 + k];
        a2 += m * y[r2 + k];
        a3 += m * y[r3 + k];
    }
    let out = p0 * params.vertices + v;
    morphed[out] = a0;
    if p0 + 1u <= last {
        morphed[out + params.vertices] = a1;
    }
    if p0 + 2u <= last {
        morphed[out + 2u * params.vertices] = a2;
    }
    if p0 + 3u <= last {
        morphed[out + 3u * params.vertices] = a3;
    }
}

// Signed distance from the full plane i (normal d_i × Y).
fn side(i: u32, q: vec3<f32>) -> f32 {
    let sc = planes[i];
    return (q.x - params.axis_x) * sc.y - (q.z - params.axis_z) * sc.x;
}

// Distance from the axis along the direction of half-plane i.
fn radius(i: u32, q: vec3<f32>) -> f32 {
    let sc = planes[i];
    return (q.x - params.axis_x) * sc.x + (q.z - params.axis_z) * sc.y;
}

// Crossings of segment q0–q1 (in plane i) with the sample heights, kept if outermost.
fn add_segment(row: u32, i: u32, q0: vec3<f32>, q1: vec3<f32>) {
    let lo = min(q0.y, q1.y);
    let hi = max(q0.y, q1.y);
    let f_hi = floor((hi - params.y0) / params.dy);
    if f_hi < 0.0 {
        return;
    }
    let j_lo = u32(max(ceil((lo - params.y0) / params.dy), 0.0));
    let j_hi = min(u32(min(f_hi, 1e9)), params.heights - 1u);
    for (var j = j_lo; j <= j_hi; j++) {
        let h = params.y0 + f32(j) * params.dy;
        if h < lo || h > hi {
            continue;
        }
        var r: f32;
        if hi == lo {
            r = max(radius(i, q0), radius(i, q1));
        } else {
            let t = (h - q0.y) / (q1.y - q0.y);
            r = radius(i, q0 + t * (q1 - q0));
        }
        if r > 0.0 {
            atomicMax(&samples[row + i * params.heights + j], bitcast<u32>(r));
        }
    }
}

// Where plane i cuts the triangle, if it does; corners on the plane count as on its
// positive side, so each cut is found once.
fn cut_and_add(row: u32, i: u32, c: array<vec3<f32>, 3>) {
    let f = array<f32, 3>(side(i, c[0]), side(i, c[1]), side(i, c[2]));
    let pos = array<bool, 3>(f[0] >= 0.0, f[1] >= 0.0, f[2] >= 0.0);
    if pos[0] == pos[1] && pos[1] == pos[2] {
        return;
    }
    var ends: array<vec3<f32>, 2>;
    var k = 0u;
    for (var e = 0u; e < 3u; e++) {
        let a = e;
        let b = (e + 1u) % 3u;
        if pos[a] != pos[b] {
            let t = f[a] / (f[a] - f[b]);
            ends[k] = c[a] + t * (c[b] - c[a]);
            k++;
        }
    }
    add_segment(row, i, ends[0], ends[1]);
}

fn scatter_triangle(p: u32, c: array<vec3<f32>, 3>) {
    let y_last = params.y0 + f32(params.heights - 1u) * params.dy;
    let ymin = min(c[0].y, min(c[1].y, c[2].y));
    let ymax = max(c[0].y, max(c[1].y, c[2].y));
    if ymax < params.y0 || ymin > y_last {
        return;
    }
    var i_lo = 0u;
    var i_hi = params.planes;
    if params.cull == 1u {
        let t0 = atan2(c[0].x - params.axis_x, c[0].z - params.axis_z);
        let t1 = atan2(c[1].x - params.axis_x, c[1].z - params.axis_z);
        let t2 = atan2(c[2].x - params.axis_x, c[2].z - params.axis_z);
        let lo = min(t0, min(t1, t2));
        let hi = max(t0, max(t1, t2));
        // Within π the wedge holds the triangle (see `SampleGrid::planes_meeting`);
        // one plane of margin on each side covers the rounding of atan2.
        if hi - lo <= PI {
            let f_lo = ceil((lo - params.alpha0) / params.alpha_step) - 1.0;
            let f_hi = floor((hi - params.alpha0) / params.alpha_step) + 2.0;
            i_lo = u32(clamp(f_lo, 0.0, f32(params.planes)));
            i_hi = u32(clamp(f_hi, 0.0, f32(params.planes)));
        }
    }
    let row = p * params.planes * params.heights;
    for (var i = i_lo; i < i_hi; i++) {
        cut_and_add(row, i, c);
    }
}

@compute @workgroup_size(64)
fn scatter(@builtin(global_invocation_id) gid: vec3<u32>) {
    let t = gid.x;
    let p = gid.y;
    if t >= params.triangles || p >= params.candidates {
        return;
    }
    let o = p * params.vertices;
    let c = array<vec3<f32>, 3>(
        morphed[o + triangles[3u * t]].xyz,
        morphed[o + triangles[3u * t + 1u]].xyz,
        morphed[o + triangles[3u * t + 2u]].xyz,
    );
    scatter_triangle(p, c);
}

@compute @workgroup_size(64)
fn scatter_fused(@builtin(global_invocation_id) gid: vec3<u32>) {
    let t = gid.x;
    let p = gid.y;
    if t >= params.triangles || p >= params.candidates {
        return;
    }
    let v0 = triangles[3u * t];
    let v1 = triangles[3u * t + 1u];
    let v2 = triangles[3u * t + 2u];
    var a0 = base[v0];
    var a1 = base[v1];
    var a2 = base[v2];
    let r = p * params.free;
    for (var k = 0u; k < params.free; k++) {
        let yk = y[r + k];
        let row = k * params.vertices;
        a0 += mt[row + v0] * yk;
        a1 += mt[row + v1] * yk;
        a2 += mt[row + v2] * yk;
    }
    scatter_triangle(p, array<vec3<f32>, 3>(a0.xyz, a1.xyz, a2.xyz));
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
        let t = target_samples[s];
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

//! The error function's samples: the paper's walk agrees with the per-triangle scatter,
//! both give known radii on known shapes, E counts what it should, and cylindrical
//! projection lands on the surface.

use std::path::Path;

use facemorph::detect::detect_head_points;
use facemorph::mesh::{LoadOptions, TriMesh, load_obj};
use facemorph::rig::prototype::builtin_head;
use facemorph::sampling::{
    LANES, LaneScratch, MISSING, PlaneWalker, RangeImage, SampleGrid, SamplingParams,
    SamplingSetup, VertexLanes, sample_error, sample_error_lanes,
};
use glam::DVec3;

use crate::support::ict_dir;

/// A closed cylinder-like tube of radius `r` around the y axis from y0 to y1 (open at
/// both ends), `n` sides.
fn tube(r: f64, y0: f64, y1: f64, n: u32, rows: u32) -> TriMesh {
    let mut p = Vec::new();
    for j in 0..=rows {
        let y = y0 + (y1 - y0) * j as f64 / rows as f64;
        for i in 0..n {
            let a = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
            p.push(DVec3::new(r * a.sin(), y, r * a.cos()));
        }
    }
    let mut t = Vec::new();
    for j in 0..rows {
        for i in 0..n {
            let (a, b) = (j * n + i, j * n + (i + 1) % n);
            let (c, d) = (a + n, b + n);
            t.push([a, b, d]);
            t.push([a, d, c]);
        }
    }
    TriMesh::new(p, t)
}

#[test]
fn scatter_finds_the_radius_of_a_tube_and_nothing_beyond_it() {
    let r = 5.0;
    let m = tube(r, -3.0, 3.0, 256, 6);
    let angles: Vec<f64> = (0..9).map(|i| -1.5 + 0.375 * i as f64).collect();
    let grid = SampleGrid::new(
        0.0,
        0.0,
        angles,
        (0..12).map(|j| -4.05 + j as f64 * 0.7).collect(),
    );
    let s = grid.scatter(&m.positions, &m.triangles);
    let inscribed = r * (std::f64::consts::PI / 256.0).cos();
    for i in 0..9 {
        for j in 0..12 {
            let y = grid.heights[j];
            let v = s[i * 12 + j];
            if (-3.0..=3.0).contains(&y) {
                assert!(
                    v >= inscribed - 1e-9 && v <= r + 1e-9,
                    "plane {i} height {y}: {v}"
                );
            } else {
                assert_eq!(v, MISSING, "no surface at height {y}");
            }
        }
    }
}

#[test]
fn culling_planes_by_angle_changes_no_sample() {
    // A grid whose angles do not ascend tries every plane for every triangle: the
    // reference for the culled scatter, on a full turn (wrapping at the back) and on
    // the front half of the built-in head.
    let head = builtin_head();
    let top = detect_head_points(&head.mesh).unwrap().top_of_head;
    let heights: Vec<f64> = (0..80).map(|j| -12.0 + 0.33 * j as f64).collect();
    for (m, span) in [
        (72usize, std::f64::consts::PI),
        (36, 0.5 * std::f64::consts::PI),
    ] {
        let angles: Vec<f64> = (0..m)
            .map(|i| -span + 2.0 * span * i as f64 / m as f64)
            .collect();
        // Reversed order: same planes, no ascending order, so no cull.
        let reversed: Vec<f64> = angles.iter().rev().copied().collect();
        let culled = SampleGrid::new(top.x, top.z, angles, heights.clone());
        let full = SampleGrid::new(top.x, top.z, reversed, heights.clone());
        let a = culled.scatter(&head.mesh.positions, &head.mesh.triangles);
        let b = full.scatter(&head.mesh.positions, &head.mesh.triangles);
        let n = heights.len();
        let present = a.iter().filter(|&&r| r > MISSING).count();
        assert!(present > a.len() / 2, "{present} of {}", a.len());
        for i in 0..m {
            for j in 0..n {
                assert_eq!(a[i * n + j], b[(m - 1 - i) * n + j], "plane {i} height {j}");
            }
        }
    }
}

#[test]
fn the_lock_step_scatter_in_f32_gives_each_lane_the_scalar_scatters_samples() {
    // Sixteen different surfaces on the built-in head's triangles: jittered per vertex
    // (so lanes cut different planes, edges and heights), one scaled and moved, one
    // lifted out of the band of heights (no samples at all). Each lane, scattered in
    // f32, must be the f64 scalar scatter of its surface to f32's precision, with the
    // same samples present but for a crossing at a triangle's very edge (none seen),
    // on a culled grid of the front, a full turn (triangles wrapping at the back),
    // unevenly spaced planes (counted by search, not arithmetic) and a grid with no cull
    // (angles not ascending); E per lane must be `sample_error`'s on its samples; and
    // the kernel picked for this processor must give the portable one's samples.
    let head = builtin_head();
    let top = detect_head_points(&head.mesh).unwrap().top_of_head;
    let heights: Vec<f64> = (0..80).map(|j| -12.0 + 0.33 * j as f64).collect();
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut noise = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    // Rounded to f32 first, so both scatters see the same surfaces.
    let surfaces: Vec<Vec<DVec3>> = (0..LANES)
        .map(|l| {
            head.mesh
                .positions
                .iter()
                .map(|&p| match l {
                    0 => p,
                    1 => p * 1.07 + DVec3::new(0.3, -0.5, 0.2),
                    2 => p + DVec3::new(0.0, 500.0, 0.0),
                    _ => p + 0.005 * l as f64 * DVec3::new(noise(), noise(), noise()),
                })
                .map(|p| p.as_vec3().as_dvec3())
                .collect()
        })
        .collect();
    let vertices: Vec<VertexLanes> = (0..head.mesh.vertex_count())
        .map(|v| {
            let mut lanes = [[0.0; LANES]; 3];
            for (l, s) in surfaces.iter().enumerate() {
                lanes[0][l] = s[v].x as f32;
                lanes[1][l] = s[v].y as f32;
                lanes[2][l] = s[v].z as f32;
            }
            lanes
        })
        .collect();
    let front: Vec<f64> = (0..36).map(|i| -1.5 + 3.0 * i as f64 / 35.0).collect();
    let turn: Vec<f64> = (0..72)
        .map(|i| -std::f64::consts::PI + std::f64::consts::TAU * i as f64 / 72.0)
        .collect();
    let unordered: Vec<f64> = front.iter().rev().copied().collect();
    let uneven: Vec<f64> = (0..24).map(|i| -1.4 + 0.005 * (i * i) as f64).collect();
    let mut scratch = LaneScratch::default();
    let mut worst_loose = 0;
    for angles in [front, turn, unordered, uneven] {
        let grid = SampleGrid::new(top.x, top.z, angles, heights.clone());
        let mut out = vec![[0.0; LANES]; grid.len()];
        grid.scatter_lanes(&vertices, &head.mesh.triangles, &mut out, &mut scratch);
        // The processor's kernel (AVX-512 where it has it) is the portable one's to
        // the bit.
        let mut portable = vec![[0.0; LANES]; grid.len()];
        grid.scatter_lanes_portable(&vertices, &head.mesh.triangles, &mut portable, &mut scratch);
        for (k, (a, b)) in out.iter().zip(&portable).enumerate() {
            assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits), "sample {k}");
        }
        let target = grid.scatter(&surfaces[0], &head.mesh.triangles);
        let e = sample_error_lanes(&target, &out, 0.7);
        for (l, s) in surfaces.iter().enumerate() {
            let alone = grid.scatter(s, &head.mesh.triangles);
            let present = alone.iter().filter(|&&r| r > MISSING).count();
            assert_eq!(present == 0, l == 2, "lane {l}: {present} samples");
            let lane: Vec<f64> = out.iter().map(|r| r[l] as f64).collect();
            let (mut flipped, mut loose) = (0, 0);
            for (k, (&a, &b)) in alone.iter().zip(&lane).enumerate() {
                if (a > MISSING) != (b > MISSING) {
                    flipped += 1;
                    continue;
                }
                // Radii of about 1 (the head's units), f32 carrying about 1e-7 of
                // them; a crossing on a segment almost along the ray (a jittered,
                // folded surface) magnifies that, so a few may be looser.
                let gap = (a - b).abs();
                assert!(gap < 1e-3, "lane {l}, sample {k}: {a} against {b}");
                loose += (gap > 1e-5) as usize;
            }
            assert_eq!(
                flipped, 0,
                "lane {l}: samples present in one precision only"
            );
            assert!(loose <= 2, "lane {l}: {loose} samples apart by over 1e-5");
            worst_loose = worst_loose.max(loose);
            assert_eq!(e[l].to_bits(), sample_error(&target, &lane, 0.7).to_bits());
        }
    }
    eprintln!("at most {worst_loose} samples a lane apart by over 1e-5");
}

#[test]
fn sample_error_sums_squares_and_penalties() {
    let t = [1.0, 2.0, MISSING, 4.0, MISSING];
    let m = [1.5, 2.0, 3.0, MISSING, MISSING];
    assert_eq!(sample_error(&t, &m, 10.0), 0.25 + 0.0 + 10.0 + 10.0 + 0.0);
    assert_eq!(sample_error(&t, &t, 10.0), 0.0);
}

fn setup_for(mesh: &TriMesh) -> (SamplingSetup, u32) {
    let points = detect_head_points(mesh).unwrap();
    let setup = SamplingSetup::new(&points, SamplingParams::default(), |g| {
        g.scatter(&mesh.positions, &mesh.triangles)
    });
    (setup, points.vertices[0])
}

/// Fraction of samples where walk and scatter agree to 1e-9, and the worst gap.
fn compare_walk_and_scatter(mesh: &TriMesh) -> (f64, f64) {
    let topo = mesh.check(Path::new("m")).unwrap();
    let (setup, top) = setup_for(mesh);
    let walker = PlaneWalker::new(&mesh.triangles, &topo, mesh.vertex_count());
    let walked = walker.walk(&setup.grid, &mesh.positions, top);
    let agree = walked
        .iter()
        .zip(&setup.target)
        .filter(|(a, b)| (*a - *b).abs() < 1e-9)
        .count();
    let worst = walked
        .iter()
        .zip(&setup.target)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    (agree as f64 / walked.len() as f64, worst)
}

#[test]
fn the_walk_agrees_with_the_scatter_on_the_builtin_head() {
    let head = builtin_head();
    let (agree, worst) = compare_walk_and_scatter(&head.mesh);
    assert_eq!(agree, 1.0, "worst difference {worst}");
    // And the samples are real: most rays meet the face.
    let (setup, _) = setup_for(&head.mesh);
    let present = setup.target.iter().filter(|&&r| r > MISSING).count();
    assert!(
        present as f64 > 0.95 * setup.target.len() as f64,
        "{present} of {}",
        setup.target.len()
    );
}

#[test]
fn the_walk_crosses_the_holes_of_the_ict_heads_like_the_scatter() {
    let Some(dir) = ict_dir() else { return };
    for file in ["prototype_5k.obj", "targets/identity_03.obj"] {
        let (mesh, _) = load_obj(&dir.join(file), &LoadOptions::default()).unwrap();
        let (agree, worst) = compare_walk_and_scatter(&mesh);
        eprintln!(
            "{file}: walk = scatter on {:.1}% of samples, worst {worst}",
            100.0 * agree
        );
        assert!(
            agree == 1.0,
            "{file}: walk and scatter agree on only {:.1}% (worst {worst})",
            100.0 * agree
        );
    }
}

#[test]
fn projection_lands_on_the_surface() {
    let r = 5.0;
    let m = tube(r, -3.0, 3.0, 360, 6);
    let img = RangeImage::new(&m.positions, &m.triangles, 0.0, 0.0, (-3.0, 3.0), 720, 100);
    for p in [
        DVec3::new(1.0, 0.5, 1.0),
        DVec3::new(-7.0, -2.0, 3.0),
        DVec3::new(0.0, 2.9, -9.0),
    ] {
        let q = img.project(p);
        let rq = (q.x * q.x + q.z * q.z).sqrt();
        assert!((rq - r).abs() < 2e-3, "{p} -> {q} (radius {rq})");
        assert_eq!(q.y, p.y);
        // Same direction around the axis.
        assert!((q.x.atan2(q.z) - p.x.atan2(p.z)).abs() < 1e-9);
    }
    // Above the tube there is nothing to project onto: the point stays.
    let p = DVec3::new(1.0, 5.0, 1.0);
    assert_eq!(img.project(p), p);
}

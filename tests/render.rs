//! The headless renderer on lavapipe: a unit cube from a known camera against the image
//! worked out by hand, dots hidden behind the surface, and the views of a head.

use std::sync::Arc;

use facemorph::mesh::TriMesh;
use facemorph::render::{Camera, FRONT, RenderOptions, Renderer, SIDE, Shading, side_by_side};
use glam::DVec3;

use crate::support::gpu_or_skip;

fn cube() -> TriMesh {
    let p: Vec<DVec3> = (0..8)
        .map(|i| {
            DVec3::new(
                if i & 1 == 0 { -1.0 } else { 1.0 },
                if i & 2 == 0 { -1.0 } else { 1.0 },
                if i & 4 == 0 { -1.0 } else { 1.0 },
            )
        })
        .collect();
    let quads = [
        [4, 5, 7, 6],
        [0, 2, 3, 1],
        [1, 3, 7, 5],
        [0, 4, 6, 2],
        [2, 6, 7, 3],
        [0, 1, 5, 4],
    ];
    let t = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    TriMesh::new(p, t)
}

#[test]
fn a_cube_seen_face_on_is_the_square_worked_out_by_hand() {
    let Some(ctx) = gpu_or_skip() else { return };
    let r = Renderer::new(Arc::new(ctx)).unwrap();
    let camera = Camera {
        eye: DVec3::new(0.0, 0.0, 5.0),
        target: DVec3::ZERO,
        up: DVec3::Y,
        fov_y_deg: 30.0,
    };
    let opts = RenderOptions {
        width: 128,
        height: 128,
        shading: Shading::Flat,
        color: [0.5, 0.25, 1.0],
        ..Default::default()
    };
    // A dot on the front face shows; one at the centre is hidden.
    let front_dot = DVec3::new(0.5, 0.5, 1.0);
    let img = r
        .render(&cube(), &[front_dot, DVec3::ZERO], &camera, &opts)
        .unwrap();
    // The front face (z = 1, 4 away) spans ±1 / (4 tan 15°) of the half-height.
    let half = 64.0 / (4.0 * 15f64.to_radians().tan());
    let face = [128u8, 64, 255];
    let (mut wrong_in, mut wrong_out) = (0, 0);
    for y in 0..128u32 {
        for x in 0..128u32 {
            let (dx, dy) = ((x as f64 + 0.5 - 64.0).abs(), (y as f64 + 0.5 - 64.0).abs());
            let px = img.get_pixel(x, y).0;
            // The dot's own pixels: checked below.
            let dot = (x as f64 + 0.5 - 64.0 - 0.5 * half)
                .hypot(y as f64 + 0.5 - 64.0 + 0.5 * half)
                < opts.point_radius + 1.5;
            if dx.max(dy) < half - 1.5 && !dot {
                let off = (0..3)
                    .map(|c| (px[c] as i32 - face[c] as i32).abs())
                    .max()
                    .unwrap();
                if off > 2 {
                    wrong_in += 1;
                }
            } else if dx.max(dy) > half + 1.5 && px != [255, 255, 255, 255] {
                wrong_out += 1;
            }
        }
    }
    assert_eq!((wrong_in, wrong_out), (0, 0), "half-size {half}");
    // The dot: red at the point's pixel; nothing at the hidden centre.
    let (dx, dy) = ((64.0 + 0.5 * half) as u32, (64.0 - 0.5 * half) as u32);
    assert_eq!(img.get_pixel(dx, dy).0, opts.point_color);
    assert_ne!(img.get_pixel(64, 64).0, opts.point_color);
}

#[test]
fn the_head_views_frame_the_whole_head() {
    let Some(ctx) = gpu_or_skip() else { return };
    let r = Renderer::new(Arc::new(ctx)).unwrap();
    let head = facemorph::rig::prototype::builtin_head();
    let opts = RenderOptions {
        width: 96,
        height: 128,
        ..Default::default()
    };
    let mut views = Vec::new();
    for view in [FRONT, SIDE] {
        let cam = Camera::framing(&head.mesh.positions, view);
        let img = r.render(&head.mesh, &[], &cam, &opts).unwrap();
        // The border is background all round, and most of the middle is head.
        let bg = [255u8, 255, 255, 255];
        for x in 0..96 {
            assert_eq!(img.get_pixel(x, 0).0, bg);
            assert_eq!(img.get_pixel(x, 127).0, bg);
        }
        let covered = img.pixels().filter(|p| p.0 != bg).count();
        assert!(covered > 96 * 128 / 5, "{covered} pixels of head");
        views.push(img);
    }
    let both = side_by_side(&views, [255, 255, 255, 255]);
    assert_eq!(both.dimensions(), (192, 128));
    assert_eq!(both.get_pixel(96 + 48, 64), views[1].get_pixel(48, 64));
}

#[test]
fn the_convergence_plot_draws_both_curves() {
    use facemorph::ga::GenerationStats;
    let history: Vec<GenerationStats> = (0..50)
        .map(|g| GenerationStats {
            generation: g,
            best: 100.0 / (1.0 + g as f64),
            mean: 300.0 / (1.0 + g as f64),
            mutation_rate: 0.3,
            evaluations: 64 * (g + 1),
            elapsed_s: g as f64 * 0.1,
        })
        .collect();
    let img = facemorph::render::convergence_plot(&history, "test", 320, 200).unwrap();
    assert_eq!(img.dimensions(), (320, 200));
    let count = |f: &dyn Fn([u8; 4]) -> bool| img.pixels().filter(|p| f(p.0)).count();
    let red = count(&|p| p[0] > 200 && p[1] < 60 && p[2] < 60);
    let blue = count(&|p| p[2] > 200 && p[0] < 60 && p[1] < 60);
    assert!(red > 100 && blue > 100, "red {red}, blue {blue}");
    // Best lies below mean: the red pixels' mean row is lower on the image.
    let mean_row = |f: &dyn Fn([u8; 4]) -> bool| {
        let rows: Vec<u32> = img
            .enumerate_pixels()
            .filter(|(_, _, p)| f(p.0))
            .map(|(_, y, _)| y)
            .collect();
        rows.iter().sum::<u32>() as f64 / rows.len() as f64
    };
    assert!(
        mean_row(&|p| p[0] > 200 && p[1] < 60 && p[2] < 60)
            > mean_row(&|p| p[2] > 200 && p[0] < 60 && p[1] < 60)
    );
}

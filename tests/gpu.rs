//! GPU bring-up on lavapipe (or any adapter): the kernel agrees with the CPU on fresh
//! random points, and oversize requests are refused with a clear message.

use facemorph::gpu::{GpuError, transform_points};
use facemorph::mesh::{Axis, AxisConvention, Similarity};
use glam::DVec3;
use rand::{Rng, SeedableRng};

use crate::support::gpu_or_skip;

#[test]
fn transform_points_matches_the_cpu_on_random_points() {
    let Some(ctx) = gpu_or_skip() else { return };
    eprintln!("adapter: {}", ctx.describe());
    let seed: u64 = rand::random();
    eprintln!("seed {seed}");
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    for n in [1usize, 63, 64, 1000, 4097] {
        let s = Similarity {
            rotation: AxisConvention::new(Axis::NegZ, Axis::PosX)
                .unwrap()
                .rotation(),
            scale: rng.random_range(0.001..100.0),
            translation: DVec3::new(
                rng.random_range(-50.0..50.0),
                rng.random_range(-50.0..50.0),
                rng.random_range(-50.0..50.0),
            ),
        };
        let pts: Vec<[f32; 3]> = (0..n)
            .map(|_| {
                [
                    rng.random_range(-20.0..20.0),
                    rng.random_range(-20.0..20.0),
                    rng.random_range(-20.0..20.0),
                ]
            })
            .collect();
        let gpu = transform_points(&ctx, &pts, &s).unwrap();
        assert_eq!(gpu.len(), n);
        for (i, (p, g)) in pts.iter().zip(&gpu).enumerate() {
            let c = s.apply(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            let g = DVec3::new(g[0] as f64, g[1] as f64, g[2] as f64);
            // f32 has 24 bits: relative to the magnitudes involved.
            let tol = 1e-5 * (s.scale * 40.0 + s.translation.length());
            assert!(
                (c - g).length() <= tol,
                "n={n} point {i}: GPU {g} CPU {c} (seed {seed})"
            );
        }
    }
}

#[test]
fn an_oversize_request_is_refused_clearly() {
    let Some(ctx) = gpu_or_skip() else { return };
    let n = (ctx.max_storage_binding() / 16 + 1) as usize;
    let pts = vec![[0.0f32; 3]; n];
    let e = transform_points(&ctx, &pts, &Similarity::IDENTITY).unwrap_err();
    assert!(matches!(e, GpuError::TooLarge { .. }), "{e}");
    assert!(e.to_string().contains("storage binding"), "{e}");
}

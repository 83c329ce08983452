//! Step 1: the built-in prototype head. Builds it, writes it with its rig, and draws
//! front, three-quarter and side views (a small CPU rasteriser, until the renderer of
//! the `render` module exists) so a person can look at it.
//!
//! `cargo run --example 01_builtin_prototype -- OUT_DIR`

use std::path::PathBuf;

use facemorph::mesh::TriMesh;
use facemorph::rig::prototype::{builtin_head, builtin_prototype};
use glam::DVec3;

fn main() -> anyhow::Result<()> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "prototype-views".into()),
    );
    std::fs::create_dir_all(&out)?;
    let proto = builtin_prototype();
    proto.save(&out, "prototype")?;
    let head = builtin_head();
    let marks: Vec<DVec3> = head
        .landmarks
        .iter()
        .map(|&v| head.mesh.positions[v as usize])
        .collect();
    let feats: Vec<DVec3> = proto
        .rig
        .feature_points
        .iter()
        .map(|f| head.mesh.positions[f.vertex as usize])
        .collect();
    let (w, h) = (420u32, 520u32);
    let mut img = image::RgbImage::new(3 * w, h);
    for (k, yaw) in [0.0f64, 40.0, 90.0].iter().enumerate() {
        draw(
            &mut img,
            k as u32 * w,
            w,
            h,
            &head.mesh,
            yaw.to_radians(),
            &marks,
            &feats,
        );
    }
    let path = out.join("views.png");
    img.save(&path)?;
    println!(
        "wrote {} and {}",
        path.display(),
        out.join("prototype.rig.json").display()
    );
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn draw(
    img: &mut image::RgbImage,
    x0: u32,
    w: u32,
    h: u32,
    mesh: &TriMesh,
    yaw: f64,
    marks: &[DVec3],
    feats: &[DVec3],
) {
    // Rotate the head by yaw about +Y (turning its face towards the viewer's right).
    let rot = |p: DVec3| {
        DVec3::new(
            p.x * yaw.cos() + p.z * yaw.sin(),
            p.y,
            -p.x * yaw.sin() + p.z * yaw.cos(),
        )
    };
    let b = mesh.bbox();
    let scale = 0.9 * (h as f64) / b.size().y;
    let c = b.center();
    let to_px = |p: DVec3| {
        let q = rot(p - c);
        (
            w as f64 / 2.0 + q.x * scale,
            h as f64 / 2.0 - q.y * scale,
            q.z,
        )
    };
    let normals = mesh.vertex_normals();
    let mut depth = vec![f64::NEG_INFINITY; (w * h) as usize];
    let light = DVec3::new(-0.4, 0.5, 1.0).normalize();
    for t in &mesh.triangles {
        let v: Vec<(f64, f64, f64)> = t
            .iter()
            .map(|&i| to_px(mesh.positions[i as usize]))
            .collect();
        let n: Vec<DVec3> = t.iter().map(|&i| rot(normals[i as usize])).collect();
        let (minx, maxx) = (
            v.iter().map(|p| p.0).fold(f64::MAX, f64::min),
            v.iter().map(|p| p.0).fold(f64::MIN, f64::max),
        );
        let (miny, maxy) = (
            v.iter().map(|p| p.1).fold(f64::MAX, f64::min),
            v.iter().map(|p| p.1).fold(f64::MIN, f64::max),
        );
        let area = (v[1].0 - v[0].0) * (v[2].1 - v[0].1) - (v[2].0 - v[0].0) * (v[1].1 - v[0].1);
        if area.abs() < 1e-12 {
            continue;
        }
        for py in (miny.floor().max(0.0) as u32)..=(maxy.ceil().min(h as f64 - 1.0) as u32) {
            for px in (minx.floor().max(0.0) as u32)..=(maxx.ceil().min(w as f64 - 1.0) as u32) {
                let (fx, fy) = (px as f64 + 0.5, py as f64 + 0.5);
                let w0 = ((v[1].0 - fx) * (v[2].1 - fy) - (v[2].0 - fx) * (v[1].1 - fy)) / area;
                let w1 = ((v[2].0 - fx) * (v[0].1 - fy) - (v[0].0 - fx) * (v[2].1 - fy)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = w0 * v[0].2 + w1 * v[1].2 + w2 * v[2].2;
                let idx = (py * w + px) as usize;
                if z > depth[idx] {
                    depth[idx] = z;
                    let nn = (w0 * n[0] + w1 * n[1] + w2 * n[2]).normalize();
                    let shade = 0.18 + 0.82 * nn.dot(light).max(0.0);
                    let col = [
                        (235.0 * shade) as u8,
                        (205.0 * shade) as u8,
                        (185.0 * shade) as u8,
                    ];
                    img.put_pixel(x0 + px, py, image::Rgb(col));
                }
            }
        }
    }
    for (pts, col) in [(feats, [40u8, 90, 230]), (marks, [220u8, 30, 30])] {
        for p in pts {
            let (px, py, z) = to_px(*p);
            let (ix, iy) = (px as i64, py as i64);
            if ix < 1
                || iy < 1
                || ix >= w as i64 - 1
                || iy >= h as i64 - 1
                || z < depth[(iy as u32 * w + ix as u32) as usize] - 0.3 * scale
            {
                continue;
            }
            for dy in -1..=1 {
                for dx in -1..=1 {
                    img.put_pixel(x0 + (ix + dx) as u32, (iy + dy) as u32, image::Rgb(col));
                }
            }
        }
    }
}

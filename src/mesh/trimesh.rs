//! The triangle mesh type shared by every stage: positions in f64 (the CPU reference
//! precision) and triangles as vertex-index triples, counter-clockwise seen from outside.

use std::path::Path;

use glam::DVec3;

use super::{MeshError, MeshTopology, Similarity};

/// An indexed triangle mesh.
///
/// `positions`: #V×3 in the mesh's own units; `triangles`: #T×3 indices into
/// `positions`, counter-clockwise seen from outside. The order of `positions` is the
/// mesh's identity (a prototype's vertex *i* is the same point of the face in every
/// morph), so no operation here reorders it.
#[derive(Debug, Clone, PartialEq)]
pub struct TriMesh {
    pub positions: Vec<DVec3>,
    pub triangles: Vec<[u32; 3]>,
}

/// An axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: DVec3,
    pub max: DVec3,
}

impl Aabb {
    /// Extent along each axis (max − min).
    pub fn size(&self) -> DVec3 {
        self.max - self.min
    }

    /// The centre of the box.
    pub fn center(&self) -> DVec3 {
        0.5 * (self.min + self.max)
    }

    /// Length of the diagonal: a scale for tolerances that do not depend on units.
    pub fn diagonal(&self) -> f64 {
        self.size().length()
    }

    /// The smallest box holding all `points`; `None` when there are none.
    pub fn from_points<'a>(points: impl IntoIterator<Item = &'a DVec3>) -> Option<Aabb> {
        let mut it = points.into_iter();
        let first = *it.next()?;
        let mut b = Aabb {
            min: first,
            max: first,
        };
        for p in it {
            b.min = b.min.min(*p);
            b.max = b.max.max(*p);
        }
        Some(b)
    }
}

impl TriMesh {
    pub fn new(positions: Vec<DVec3>, triangles: Vec<[u32; 3]>) -> Self {
        TriMesh {
            positions,
            triangles,
        }
    }

    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Bounding box of the vertices that triangles use (stray points are ignored, as
    /// they are by every other stage). Panics on a mesh without triangles, which
    /// [`TriMesh::check`] rejects.
    pub fn bbox(&self) -> Aabb {
        let used = self.referenced_vertices();
        Aabb::from_points(
            self.positions
                .iter()
                .zip(&used)
                .filter(|(_, u)| **u)
                .map(|(p, _)| p),
        )
        .expect("a checked mesh has triangles")
    }

    /// `true` for each vertex that at least one triangle uses.
    pub fn referenced_vertices(&self) -> Vec<bool> {
        let mut used = vec![false; self.positions.len()];
        for t in &self.triangles {
            for &i in t {
                used[i as usize] = true;
            }
        }
        used
    }

    /// The mesh without the vertices no triangle uses (the rest in their order, the
    /// triangles in theirs), where it has any: they are no part of its surface, and
    /// the cues that find a head's axes look at every vertex.
    pub fn without_unused_vertices(&self) -> Option<TriMesh> {
        let used = self.referenced_vertices();
        if used.iter().all(|u| *u) {
            return None;
        }
        let mut new_index = vec![u32::MAX; self.positions.len()];
        let mut positions = Vec::new();
        for v in (0..self.positions.len()).filter(|&v| used[v]) {
            new_index[v] = positions.len() as u32;
            positions.push(self.positions[v]);
        }
        let triangles = (self.triangles.iter())
            .map(|t| t.map(|v| new_index[v as usize]))
            .collect();
        Some(TriMesh::new(positions, triangles))
    }

    /// The three corner positions of triangle `t`.
    pub fn corners(&self, t: usize) -> [DVec3; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// Area-weighted normal of triangle `t` (length = 2 × area).
    pub fn triangle_normal(&self, t: usize) -> DVec3 {
        let [a, b, c] = self.corners(t);
        (b - a).cross(c - a)
    }

    /// Total surface area.
    pub fn area(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| 0.5 * self.triangle_normal(t).length())
            .sum()
    }

    /// Unit vertex normals, area-weighted; zero for unreferenced vertices.
    pub fn vertex_normals(&self) -> Vec<DVec3> {
        let mut n = vec![DVec3::ZERO; self.positions.len()];
        for (t, tri) in self.triangles.iter().enumerate() {
            let tn = self.triangle_normal(t);
            for &i in tri {
                n[i as usize] += tn;
            }
        }
        n.iter().map(|v| v.normalize_or_zero()).collect()
    }

    /// Signed volume enclosed (positive for outward-facing, closed surfaces); for open
    /// surfaces this depends on the origin and is only a sign check.
    pub fn signed_volume(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.corners(t);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    /// Whether the triangles face into the surface rather than out of it: the area-
    /// weighted sum of their normals' components away from the surface's centroid is
    /// negative. For a closed surface that sum is three times its signed volume; a
    /// head open at the neck or cut to its face, a part of a convex-ish whole, keeps the
    /// sign of the whole (every held-out head, front halves and face scans among them,
    /// faces out).
    pub fn faces_inward(&self) -> bool {
        let (mut centre, mut area) = (DVec3::ZERO, 0.0);
        for t in 0..self.triangles.len() {
            let [a, b, c] = self.corners(t);
            let w = 0.5 * (b - a).cross(c - a).length();
            centre += w * (a + b + c) / 3.0;
            area += w;
        }
        if area <= 0.0 {
            return false;
        }
        let centre = centre / area;
        let outward: f64 = (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.corners(t);
                0.5 * (b - a).cross(c - a).dot((a + b + c) / 3.0 - centre)
            })
            .sum();
        outward < 0.0
    }

    /// The same surface with every triangle's winding reversed (its normals flipped).
    pub fn flipped(&self) -> TriMesh {
        TriMesh {
            positions: self.positions.clone(),
            triangles: self.triangles.iter().map(|&[a, b, c]| [a, c, b]).collect(),
        }
    }

    /// A copy with every position mapped by `s`; triangles are unchanged (a similarity
    /// with positive scale keeps orientation).
    pub fn transformed(&self, s: &Similarity) -> TriMesh {
        TriMesh {
            positions: self.positions.iter().map(|p| s.apply(*p)).collect(),
            triangles: self.triangles.clone(),
        }
    }

    /// Checks that the mesh can be used as a surface: it has vertices and triangles, all
    /// coordinates are finite, all indices are in range, no triangle repeats a vertex,
    /// every edge has at most two triangles and neighbouring triangles wind the same way.
    /// `source` names the mesh in the error (usually its file).
    ///
    /// # Errors
    /// The first problem found, as a [`MeshError`] naming the vertex, triangle or edge.
    pub fn check(&self, source: &Path) -> Result<MeshTopology, MeshError> {
        let path = source.to_path_buf();
        if self.positions.is_empty() {
            return Err(MeshError::Empty { path });
        }
        if self.triangles.is_empty() {
            return Err(MeshError::NoTriangles {
                path,
                vertices: self.positions.len(),
            });
        }
        for (vertex, p) in self.positions.iter().enumerate() {
            if let Some(e) = coordinate_error(*p, &path, None, vertex) {
                return Err(e);
            }
        }
        for (t, tri) in self.triangles.iter().enumerate() {
            if let Some(&i) = tri.iter().find(|&&i| i as usize >= self.positions.len()) {
                return Err(MeshError::IndexOutOfRange {
                    path,
                    triangle: t,
                    index: i as u64,
                    vertices: self.positions.len(),
                });
            }
            let [a, b, c] = *tri;
            if a == b || b == c || a == c {
                return Err(MeshError::DegenerateTriangle {
                    path,
                    triangle: t,
                    a,
                    b,
                    c,
                    hint: String::new(),
                });
            }
        }
        MeshTopology::build(self, source)
    }
}

/// Coordinates beyond this magnitude are refused: a head in any unit (nm to km) is far
/// inside it, and squared distances stay far from overflow in f64 and in the GPU's f32.
pub const MAX_COORDINATE: f64 = 1e12;

/// The error for vertex `vertex` at `p`, if its coordinates are not finite or too large.
pub(crate) fn coordinate_error(
    p: DVec3,
    path: &std::path::Path,
    line: Option<usize>,
    vertex: usize,
) -> Option<MeshError> {
    if !p.is_finite() {
        return Some(MeshError::NonFinite {
            path: path.to_path_buf(),
            line,
            vertex,
            x: p.x,
            y: p.y,
            z: p.z,
        });
    }
    let value = [p.x, p.y, p.z]
        .into_iter()
        .max_by(|a, b| a.abs().total_cmp(&b.abs()))
        .unwrap_or(0.0);
    (value.abs() > MAX_COORDINATE).then(|| MeshError::HugeCoordinate {
        path: path.to_path_buf(),
        line,
        vertex,
        value,
    })
}

/// A closed polyline of `n` points round an ellipse in z = 0, `a` wide (along x) and `b`
/// high, starting at angle `phase` (for the tests' mouths and eyes).
#[cfg(test)]
pub(crate) fn ellipse(n: usize, a: f64, b: f64, phase: f64) -> Vec<DVec3> {
    (0..n)
        .map(|k| {
            let t = phase + std::f64::consts::TAU * k as f64 / n as f64;
            DVec3::new(a * t.cos(), b * t.sin(), 0.0)
        })
        .collect()
}

/// An `n` × `n` grid of cells, two triangles each, its (n + 1)² vertices placed by
/// `place(i, j)` (for the tests' sheets and planes).
#[cfg(test)]
pub(crate) fn grid_mesh(n: u32, place: impl Fn(u32, u32) -> DVec3) -> TriMesh {
    let positions = (0..=n)
        .flat_map(|j| (0..=n).map(move |i| (i, j)))
        .map(|(i, j)| place(i, j))
        .collect();
    let mut triangles = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let a = j * (n + 1) + i;
            triangles.push([a, a + 1, a + n + 2]);
            triangles.push([a, a + n + 2, a + n + 1]);
        }
    }
    TriMesh::new(positions, triangles)
}

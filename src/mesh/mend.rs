//! A target mended into a surface before it is fitted. A scan often has a few triangles
//! that make it no surface: a corner repeated (two vertices welded into one), a third
//! triangle on an edge (a fin, a fold), or a triangle wound against its neighbours (a
//! facet turned over in an STL soup). A target is only matched against, so those
//! triangles are dropped or turned instead of the whole scan being refused; a prototype,
//! whose rig names its vertices and triangles, is still refused with the error that names
//! the fault ([`super::LoadOptions::mend`]).

use serde::Serialize;

use super::TriMesh;
use super::topology::sorted_half_edges;

/// What mending changed in a mesh.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Mended {
    /// Triangles dropped for using one vertex twice (a zero-length edge).
    pub degenerate: usize,
    /// Triangles dropped from edges shared by three or more: each such edge keeps the
    /// two that carry the surface across it (wound opposite ways where two are, and of
    /// those the flattest pair), so that a fin or a fold goes.
    pub non_manifold: usize,
    /// Triangles turned round to run their edges against their neighbours': in each
    /// edge-connected piece the fewer of the two windings.
    pub flipped: usize,
}

impl Mended {
    /// Whether mending changed anything.
    pub fn any(&self) -> bool {
        self.degenerate + self.non_manifold + self.flipped > 0
    }

    /// Triangles dropped: after them, the mesh's triangles are no longer the file's, which
    /// an ICT-style correspondence names by index.
    pub fn dropped(&self) -> usize {
        self.degenerate + self.non_manifold
    }
}

impl std::fmt::Display for Mended {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut parts = Vec::new();
        if self.degenerate > 0 {
            parts.push(format!(
                "dropped {} triangles that use a vertex twice",
                self.degenerate
            ));
        }
        if self.non_manifold > 0 {
            parts.push(format!(
                "dropped {} triangles beyond the two an edge can have",
                self.non_manifold
            ));
        }
        if self.flipped > 0 {
            parts.push(format!(
                "turned {} triangles wound against their neighbours",
                self.flipped
            ));
        }
        write!(f, "{}", parts.join("; "))
    }
}

/// `mesh` with its degenerate triangles and non-manifold edges' extra triangles dropped
/// and its windings made consistent within each piece, and what that took. A piece that
/// no turning makes consistent (a Möbius band) is left as it is, for the surface checks to
/// name.
pub fn mend(mesh: &TriMesh) -> (TriMesh, Mended) {
    let mut mended = Mended::default();
    let mut triangles: Vec<[u32; 3]> = (mesh.triangles.iter())
        .filter(|[a, b, c]| a != b && b != c && a != c)
        .copied()
        .collect();
    mended.degenerate = mesh.triangles.len() - triangles.len();

    let normal = |t: &[u32; 3]| {
        let p = |i: u32| mesh.positions[i as usize];
        (p(t[1]) - p(t[0]))
            .cross(p(t[2]) - p(t[0]))
            .normalize_or_zero()
    };
    let half = sorted_half_edges(&triangles, mesh.positions.len());
    let mut keep = vec![true; triangles.len()];
    for group in half.chunk_by(|x, y| (x.0, x.1) == (y.0, y.1)) {
        if group.len() <= 2 {
            continue;
        }
        // Whether the half-edge's triangle runs the edge from its lower vertex.
        let from_low = |h: &(u32, u32, u32, u8)| triangles[h.2 as usize][h.3 as usize] == h.0;
        // The pair that carries the surface on across the edge: wound the opposite ways
        // if any pair is, and of those the flattest (normals most alike once wound
        // alike); a fin or a fold stands off at an angle.
        let pair_score = |a: &(u32, u32, u32, u8), b: &(u32, u32, u32, u8)| {
            let opposite = from_low(a) != from_low(b);
            let agree = normal(&triangles[a.2 as usize]).dot(normal(&triangles[b.2 as usize]));
            let agree = if opposite { agree } else { -agree };
            (opposite, agree)
        };
        let mut best = (0, 1);
        for i in 0..group.len() {
            for j in i + 1..group.len() {
                let (o, g) = pair_score(&group[i], &group[j]);
                let (bo, bg) = pair_score(&group[best.0], &group[best.1]);
                if (o, g) > (bo, bg) {
                    best = (i, j);
                }
            }
        }
        for (k, h) in group.iter().enumerate() {
            if k != best.0 && k != best.1 {
                keep[h.2 as usize] = false;
            }
        }
    }
    let before = triangles.len();
    triangles = (triangles.iter().zip(&keep))
        .filter(|(_, k)| **k)
        .map(|(t, _)| *t)
        .collect();
    mended.non_manifold = before - triangles.len();

    mended.flipped = orient_pieces(&mut triangles, mesh.positions.len());
    (TriMesh::new(mesh.positions.clone(), triangles), mended)
}

/// Turns triangles so that neighbours run their shared edge in opposite directions, in
/// each edge-connected piece the fewer of the two windings; returns how many turned. The
/// triangles' edges are each shared by at most two of them. A piece with no consistent
/// winding is left unturned.
fn orient_pieces(triangles: &mut [[u32; 3]], vertices: usize) -> usize {
    let half = sorted_half_edges(triangles, vertices);
    // Each triangle's neighbours, with whether they run the shared edge the same way.
    let mut neighbours: Vec<Vec<(u32, bool)>> = vec![Vec::new(); triangles.len()];
    for group in half.chunk_by(|x, y| (x.0, x.1) == (y.0, y.1)) {
        if let [h0, h1] = group {
            let from = |h: &(u32, u32, u32, u8)| triangles[h.2 as usize][h.3 as usize];
            let same = from(h0) == from(h1);
            neighbours[h0.2 as usize].push((h1.2, same));
            neighbours[h1.2 as usize].push((h0.2, same));
        }
    }
    let mut turn: Vec<Option<bool>> = vec![None; triangles.len()];
    let mut turned = 0;
    for seed in 0..triangles.len() {
        if turn[seed].is_some() {
            continue;
        }
        turn[seed] = Some(false);
        let mut piece = vec![seed];
        let mut consistent = true;
        let mut k = 0;
        while k < piece.len() {
            let t = piece[k];
            k += 1;
            let mine = turn[t].expect("set before it is queued");
            for &(u, same) in &neighbours[t] {
                // Running the edge the same way, one of the two must turn.
                let wanted = mine ^ same;
                match turn[u as usize] {
                    None => {
                        turn[u as usize] = Some(wanted);
                        piece.push(u as usize);
                    }
                    Some(w) if w != wanted => consistent = false,
                    Some(_) => {}
                }
            }
        }
        if !consistent {
            continue;
        }
        // Turn whichever winding fewer of the piece's triangles have.
        let flips = piece.iter().filter(|&&t| turn[t] == Some(true)).count();
        let most_turned = flips * 2 > piece.len();
        for &t in &piece {
            if turn[t] == Some(!most_turned) {
                triangles[t].swap(1, 2);
                turned += 1;
            }
        }
    }
    turned
}

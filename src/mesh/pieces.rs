//! A scan's stray pieces: specks of debris and floaters captured apart from the skin.
//! They are not the head, yet they stretch its box and its extents and make the axis
//! cues unsure (a σ = 1 ICT head with 40 specks of 3 mm strewn
//! within 1.6 times its box fitted at 1.31 mm against 1.28, but only after laying the
//! prototype over it 21 ways, 19.5 s against 1.5), so a target is fitted without them.

use std::path::Path;

use super::{MeshError, MeshTopology, PointIndex, TriMesh};

/// An edge-connected piece with under this share of the largest piece's area, apart
/// from the large pieces ([`STRAY_PIECE_APART`]), is stray. An eyeball is about 2% of an
/// ICT head's area (inside its socket it is near the lids, so it stays); a scalp or a
/// face split off by a crack is far more.
pub const STRAY_PIECE_SHARE: f64 = 0.05;

/// A small piece within this share of the mesh's box diagonal of a large piece (8 mm on
/// an ICT head) is part of the head, not debris.
pub const STRAY_PIECE_APART: f64 = 0.02;

/// What [`without_stray_pieces`] dropped.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StrayPieces {
    pub pieces: usize,
    pub triangles: usize,
    /// Their area over the whole mesh's.
    pub area_share: f64,
}

/// `mesh` without its stray pieces and the vertices only they used (the others keep
/// their order), and what went; `None` where none is stray.
///
/// # Errors
/// The topology's, for a mesh that is not an edge-manifold surface.
pub fn without_stray_pieces(
    mesh: &TriMesh,
    source: &Path,
) -> Result<Option<(TriMesh, StrayPieces)>, MeshError> {
    let topology = MeshTopology::build(mesh, source)?;
    if topology.components < 2 {
        return Ok(None);
    }
    let piece = topology.triangle_pieces();
    let area: Vec<f64> = (0..mesh.triangle_count())
        .map(|t| 0.5 * mesh.triangle_normal(t).length())
        .collect();
    let mut piece_area = vec![0.0; mesh.triangle_count()];
    for (t, &p) in piece.iter().enumerate() {
        piece_area[p as usize] += area[t];
    }
    let largest = piece_area.iter().copied().fold(0.0, f64::max);
    let small = |t: usize| piece_area[piece[t] as usize] < STRAY_PIECE_SHARE * largest;
    // A small piece is stray only where it lies apart from the large ones: an island
    // of skin that a scan's holes cut off is the head's surface (the test set's noise
    // head has one of 11 triangles, and left out it fitted 0.011 mm worse).
    let mut on_large = vec![false; mesh.vertex_count()];
    for (t, tri) in mesh.triangles.iter().enumerate() {
        if !small(t) {
            tri.iter().for_each(|&v| on_large[v as usize] = true);
        }
    }
    let apart = STRAY_PIECE_APART * mesh.bbox().diagonal();
    let large = PointIndex::new(
        (mesh.positions.iter().zip(&on_large))
            .filter(|(_, l)| **l)
            .map(|(p, _)| *p)
            .collect(),
        apart.max(f64::MIN_POSITIVE),
    );
    let mut near = vec![false; mesh.triangle_count()];
    for (t, tri) in mesh.triangles.iter().enumerate() {
        if small(t) && !near[piece[t] as usize] {
            let close = tri.iter().any(|&v| {
                large
                    .nearest_index_within(mesh.positions[v as usize], apart)
                    .is_some()
            });
            near[piece[t] as usize] |= close;
        }
    }
    let stray = |t: usize| small(t) && !near[piece[t] as usize];
    let dropped: Vec<usize> = (0..mesh.triangle_count()).filter(|&t| stray(t)).collect();
    if dropped.is_empty() {
        return Ok(None);
    }
    let mut pieces: Vec<u32> = dropped.iter().map(|&t| piece[t]).collect();
    pieces.sort_unstable();
    pieces.dedup();
    let total: f64 = area.iter().sum();
    let kept: Vec<[u32; 3]> = (mesh.triangles.iter().enumerate())
        .filter(|&(t, _)| !stray(t))
        .map(|(_, tri)| *tri)
        .collect();
    // Only the vertices the kept triangles use: a stray piece's vertices would still
    // count where the cues look at every vertex (the mirror test).
    let kept = TriMesh::new(mesh.positions.clone(), kept);
    Ok(Some((
        kept.without_unused_vertices().unwrap_or(kept),
        StrayPieces {
            pieces: pieces.len(),
            triangles: dropped.len(),
            area_share: dropped.iter().map(|&t| area[t]).sum::<f64>()
                / total.max(f64::MIN_POSITIVE),
        },
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::prototype::builtin_head;
    use glam::DVec3;

    #[test]
    fn specks_are_dropped_and_a_piece_of_the_head_is_kept() {
        let head = &builtin_head().mesh;
        assert_eq!(without_stray_pieces(head, Path::new("h")).unwrap(), None);
        // Ten specks of one triangle each, and a copy of the head moved aside (a piece
        // as large as the head is no speck).
        let mut positions = head.positions.clone();
        let mut triangles = head.triangles.clone();
        for k in 0..10 {
            let o = DVec3::new(30.0 + k as f64, 0.0, 0.0);
            let n = positions.len() as u32;
            positions.extend([o, o + DVec3::X * 0.1, o + DVec3::Y * 0.1]);
            triangles.push([n, n + 1, n + 2]);
        }
        let specks = TriMesh::new(positions.clone(), triangles.clone());
        // A speck on the head's surface (an island a hole cut off) is the head's.
        let mut island = specks.clone();
        let o = head.positions[head.triangles[0][0] as usize];
        let n = island.positions.len() as u32;
        island.positions.extend([
            o + DVec3::Z * 0.01,
            o + DVec3::new(0.1, 0.0, 0.01),
            o + DVec3::new(0.0, 0.1, 0.01),
        ]);
        island.triangles.push([n, n + 1, n + 2]);
        let (kept, what) = without_stray_pieces(&island, Path::new("i"))
            .unwrap()
            .unwrap();
        assert_eq!(what.pieces, 10, "the far specks go, the island stays");
        assert_eq!(kept.triangle_count(), head.triangle_count() + 1);
        let (clean, what) = without_stray_pieces(&specks, Path::new("s"))
            .unwrap()
            .unwrap();
        assert_eq!(clean.triangles, head.triangles);
        assert_eq!(
            clean.positions, head.positions,
            "the specks' vertices go too"
        );
        assert_eq!((what.pieces, what.triangles), (10, 10));
        assert!(what.area_share > 0.0 && what.area_share < 1e-3);
        let n = positions.len() as u32;
        positions.extend(head.positions.iter().map(|p| *p + DVec3::Z * 50.0));
        triangles.extend(head.triangles.iter().map(|t| t.map(|v| v + n)));
        let two = TriMesh::new(positions, triangles);
        let (clean, what) = without_stray_pieces(&two, Path::new("t")).unwrap().unwrap();
        assert_eq!(clean.triangle_count(), 2 * head.triangle_count());
        assert_eq!(what.pieces, 10);
    }
}

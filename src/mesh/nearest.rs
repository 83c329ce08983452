//! Point queries against a fixed point set: what ICP-style alignment needs many times
//! per fit, where a search over all triangles per query would dominate. The nearest
//! point comes from kiddo's k-d tree; the points within a small radius from a uniform
//! hash grid, a few cells about the query.

use std::sync::OnceLock;

use glam::DVec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rustc_hash::FxHashMap;

/// Points bucketed in cubic cells of side `cell`, and a k-d tree of them for the
/// nearest. The nearest was once searched in the grid too, shell by shell of cells: a
/// query with nothing near (a head laid over the prototype the wrong way, most of the
/// scan far from it) looked in hundreds to thousands of cells, and a one-sided scan's
/// fit, whose 24 trial ways are mostly wrong, spent 88% of its 25 s there (7.9 s with
/// the tree, the same fit to the bit; an ICT head's fit as fast as before).
#[derive(Debug)]
pub struct PointIndex {
    points: Vec<DVec3>,
    cell: f64,
    /// Cell keys are small integer triples queried millions of times a fit: a fast
    /// non-cryptographic hash (SipHash was 6% of a fit's profile).
    cells: FxHashMap<(i64, i64, i64), Vec<u32>>,
    /// Built at the first nearest query: some sets are only asked for radii.
    tree: OnceLock<Option<ImmutableKdTree<f64, 3>>>,
}

impl Clone for PointIndex {
    /// The copy builds its own tree, if it needs one.
    fn clone(&self) -> PointIndex {
        PointIndex {
            points: self.points.clone(),
            cell: self.cell,
            cells: self.cells.clone(),
            tree: OnceLock::new(),
        }
    }
}

impl PointIndex {
    /// Buckets `points` in cells of side `cell` (> 0).
    pub fn new(points: Vec<DVec3>, cell: f64) -> PointIndex {
        let mut cells: FxHashMap<(i64, i64, i64), Vec<u32>> = FxHashMap::default();
        for (i, p) in points.iter().enumerate() {
            cells.entry(key(*p, cell)).or_default().push(i as u32);
        }
        PointIndex {
            points,
            cell,
            cells,
            tree: OnceLock::new(),
        }
    }

    /// The nearest point to `q`; `None` when there are none.
    pub fn nearest(&self, q: DVec3) -> Option<DVec3> {
        self.nearest_index(q).map(|i| self.points[i])
    }

    /// The index (in the order given to [`PointIndex::new`]) of the nearest point to `q`.
    pub fn nearest_index(&self, q: DVec3) -> Option<usize> {
        self.nearest_index_within(q, f64::INFINITY)
    }

    /// As [`PointIndex::nearest_index`], but `None` unless a point lies within `radius`
    /// of `q`.
    pub fn nearest_index_within(&self, q: DVec3, radius: f64) -> Option<usize> {
        if self.points.is_empty() {
            return None;
        }
        let tree = self.tree.get_or_init(|| {
            let points: Vec<[f64; 3]> = self.points.iter().map(|p| p.to_array()).collect();
            ImmutableKdTree::new_from_slice(&points).ok()
        });
        // Every point looked at where the tree cannot be built.
        let (d2, i) = match tree {
            // A bounded search prunes every branch beyond the radius: a query far from
            // the set (a way of laying the prototype over a scan that is wrong) ends at
            // once instead of descending to its nearest leaf.
            Some(tree) if radius.is_finite() => {
                let n = (tree.query(&q.to_array()))
                    .nearest_n::<SquaredEuclidean<f64>>(std::num::NonZeroUsize::MIN)
                    .within(radius * radius)
                    .execute();
                let first = n.first()?;
                (first.distance, first.item as usize)
            }
            Some(tree) => {
                let n = (tree.query(&q.to_array()))
                    .nearest_one::<SquaredEuclidean<f64>>()
                    .execute();
                (n.distance, n.item as usize)
            }
            None => (self.points.iter().enumerate())
                .map(|(i, p)| (p.distance_squared(q), i))
                .min_by(|a, b| a.0.total_cmp(&b.0))?,
        };
        (d2 <= radius * radius).then_some(i)
    }

    /// The point at `index`, as given to [`PointIndex::new`].
    pub fn point(&self, index: usize) -> DVec3 {
        self.points[index]
    }

    /// Calls `f(index, squared distance)` for every point within `radius` of `q`, in
    /// no particular order. It looks in (2⌈radius / cell⌉ + 1)³ cells: keep the radius
    /// within a cell or two.
    pub fn for_each_within(&self, q: DVec3, radius: f64, mut f: impl FnMut(usize, f64)) {
        let (ci, cj, ck) = key(q, self.cell);
        let r = (radius / self.cell).ceil() as i64;
        let r2 = radius * radius;
        for i in -r..=r {
            for j in -r..=r {
                for k in -r..=r {
                    if let Some(ids) = self.cells.get(&(ci + i, cj + j, ck + k)) {
                        for &id in ids {
                            let d = self.points[id as usize].distance_squared(q);
                            if d <= r2 {
                                f(id as usize, d);
                            }
                        }
                    }
                }
            }
        }
    }
}

fn key(p: DVec3, cell: f64) -> (i64, i64, i64) {
    (
        (p.x / cell).floor() as i64,
        (p.y / cell).floor() as i64,
        (p.z / cell).floor() as i64,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_agrees_with_brute_force() {
        let pts: Vec<DVec3> = (0..500)
            .map(|i| {
                let t = i as f64 * 0.37;
                DVec3::new(t.sin() * 5.0, (t * 1.3).cos() * 3.0, (t * 0.7).sin() * 4.0)
            })
            .collect();
        let grid = PointIndex::new(pts.clone(), 0.5);
        for q in [
            DVec3::ZERO,
            DVec3::new(9.0, -7.0, 2.0),
            DVec3::new(1.1, 0.2, -3.3),
        ] {
            let brute = pts
                .iter()
                .copied()
                .min_by(|a, b| a.distance(q).total_cmp(&b.distance(q)))
                .unwrap();
            assert_eq!(grid.nearest(q).unwrap(), brute);
        }
    }

    #[test]
    fn a_query_far_from_every_point_finds_the_nearest_at_once() {
        // 10⁴ cells away: shell by shell in the grid that was 10¹² cell lookups; the
        // tree answers in microseconds, the same point.
        let pts: Vec<DVec3> = (0..400)
            .map(|i| {
                let t = i as f64 * 0.53;
                DVec3::new(t.cos() * 3.0, (t * 0.8).sin() * 2.0, (t * 1.9).cos() * 1.5)
            })
            .collect();
        let grid = PointIndex::new(pts.clone(), 0.01);
        let start = std::time::Instant::now();
        for q in [DVec3::new(100.0, 0.0, 0.0), DVec3::new(-3.0, 70.0, -55.0)] {
            let brute = (0..pts.len())
                .min_by(|&a, &b| pts[a].distance(q).total_cmp(&pts[b].distance(q)))
                .unwrap();
            assert_eq!(grid.nearest_index(q), Some(brute));
            assert_eq!(grid.nearest_index_within(q, 1.0), None);
        }
        assert!(start.elapsed().as_secs_f64() < 5.0, "{:?}", start.elapsed());
    }

    #[test]
    fn an_empty_set_has_no_nearest() {
        let grid = PointIndex::new(Vec::new(), 1.0);
        assert_eq!(grid.nearest_index(DVec3::ZERO), None);
        assert_eq!(grid.nearest(DVec3::ONE), None);
    }

    #[test]
    fn nearest_within_a_radius_is_the_nearest_or_none() {
        let pts: Vec<DVec3> = (0..300)
            .map(|i| {
                let t = i as f64 * 0.41;
                DVec3::new(t.sin() * 2.0, (t * 1.1).cos() * 2.0, (t * 0.5).sin() * 2.0)
            })
            .collect();
        let grid = PointIndex::new(pts.clone(), 0.3);
        for q in [
            DVec3::ZERO,
            DVec3::new(2.5, 0.0, 0.0),
            DVec3::new(40.0, 3.0, -9.0),
        ] {
            let nearest = grid.nearest_index(q).unwrap();
            let d = pts[nearest].distance(q);
            // Within a radius a little over the nearest distance: that point; a little
            // under: none.
            assert_eq!(grid.nearest_index_within(q, d * 1.01 + 1e-9), Some(nearest));
            assert_eq!(grid.nearest_index_within(q, d * 0.99), None);
        }
    }

    #[test]
    fn the_bounded_search_agrees_with_brute_force_near_and_far() {
        // Queries from inside the set to far outside it, each against radii from under
        // to over its nearest distance: the bounded search (a finite radius) finds the
        // brute-force nearest exactly when it lies within the radius.
        let pts: Vec<DVec3> = (0..2000)
            .map(|i| {
                let t = i as f64 * 0.173;
                DVec3::new(
                    t.sin() * 6.0,
                    (t * 0.61).cos() * 4.0,
                    (t * 1.37).sin() * 3.0,
                )
            })
            .collect();
        let grid = PointIndex::new(pts.clone(), 0.2);
        for k in 0..500 {
            let t = k as f64 * 0.731;
            let q = DVec3::new(t.cos(), (t * 1.9).sin(), (t * 0.3).cos()) * (0.5 + 0.04 * k as f64);
            let (brute, d) = (0..pts.len())
                .map(|i| (i, pts[i].distance(q)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            for radius in [0.05, 0.3, 1.0, 4.0, 15.0] {
                let want = (d <= radius).then_some(brute);
                assert_eq!(
                    grid.nearest_index_within(q, radius),
                    want,
                    "{q} within {radius}"
                );
            }
            assert_eq!(grid.nearest_index(q), Some(brute));
        }
    }

    #[test]
    fn within_finds_exactly_the_points_inside_the_radius() {
        let pts: Vec<DVec3> = (0..800)
            .map(|i| {
                let t = i as f64 * 0.29;
                DVec3::new(t.cos() * 4.0, (t * 0.9).sin() * 3.0, (t * 1.7).cos() * 2.0)
            })
            .collect();
        let grid = PointIndex::new(pts.clone(), 0.4);
        for (q, radius) in [(DVec3::ZERO, 1.3), (DVec3::new(2.0, -1.0, 0.5), 0.35)] {
            let mut found = Vec::new();
            grid.for_each_within(q, radius, |i, d| {
                assert!((d - pts[i].distance_squared(q)).abs() < 1e-12);
                found.push(i);
            });
            found.sort();
            let brute: Vec<usize> = (0..pts.len())
                .filter(|&i| pts[i].distance(q) <= radius)
                .collect();
            assert!(!brute.is_empty());
            assert_eq!(found, brute);
        }
    }
}

//! A smooth displacement field through space from the displacements of a mesh's
//! vertices: how the rig's points that are not vertices (muscle attachments behind the
//! skin, pivots) follow the dense stage's mesh.

use glam::DVec3;

use crate::mesh::PointIndex;

/// Vertex displacements blended by compactly supported weights (1 − r²/h²)⁴.
#[derive(Debug, Clone)]
pub struct DisplacementField {
    grid: PointIndex,
    displacement: Vec<DVec3>,
    radius: f64,
}

impl DisplacementField {
    /// The field that moves each of `rest` to the matching point of `moved`, blending
    /// over `radius` (grown per query until some vertex is inside it).
    pub fn new(rest: &[DVec3], moved: &[DVec3], radius: f64) -> DisplacementField {
        DisplacementField {
            grid: PointIndex::new(rest.to_vec(), radius),
            displacement: moved.iter().zip(rest).map(|(m, r)| *m - *r).collect(),
            radius,
        }
    }

    /// The displacement at `p`.
    pub fn at(&self, p: DVec3) -> DVec3 {
        let mut h = self.radius;
        for _ in 0..12 {
            let (mut sum, mut weight) = (DVec3::ZERO, 0.0);
            let h2 = h * h;
            self.grid.for_each_within(p, h, |i, d2| {
                let w = (1.0 - d2 / h2).max(0.0).powi(4);
                sum += w * self.displacement[i];
                weight += w;
            });
            if weight > 1e-12 {
                return sum / weight;
            }
            h *= 2.0;
        }
        self.grid
            .nearest_index(p)
            .map_or(DVec3::ZERO, |i| self.displacement[i])
    }

    /// `p` moved by the field.
    pub fn apply(&self, p: DVec3) -> DVec3 {
        p + self.at(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproduces_a_translation_and_interpolates_between_vertices() {
        let rest: Vec<DVec3> = (0..20)
            .flat_map(|i| (0..20).map(move |j| DVec3::new(i as f64 * 0.1, j as f64 * 0.1, 0.0)))
            .collect();
        let shift = DVec3::new(0.3, -0.2, 0.5);
        let moved: Vec<DVec3> = rest.iter().map(|p| *p + shift).collect();
        let f = DisplacementField::new(&rest, &moved, 0.25);
        for q in [DVec3::new(0.55, 0.93, 0.1), DVec3::new(5.0, 5.0, 5.0)] {
            assert!((f.at(q) - shift).length() < 1e-12);
        }
        // A displacement that grows with x: the field between vertices is in range.
        let moved: Vec<DVec3> = rest.iter().map(|p| *p + DVec3::Z * p.x).collect();
        let f = DisplacementField::new(&rest, &moved, 0.25);
        let z = f.at(DVec3::new(1.05, 1.0, 0.05)).z;
        assert!((z - 1.05).abs() < 0.02, "{z}");
    }
}

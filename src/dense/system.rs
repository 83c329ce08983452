//! The linear system of one optimal-step NICP iteration (Amberg et al. 2007, eq. 12),
//! as normal equations over the per-vertex affine transforms, solved with faer's sparse
//! Cholesky. The sparsity never changes (vertex blocks and edge blocks of the template),
//! so the symbolic factorisation is made once and each iteration only refactors values.
//!
//! Unknowns: X (4n×3), vertex i's transform X_i (rows 4i..4i+4), so that vertex i goes
//! to [v_i, 1]·X_i. The cost is
//! Σ_i w_i |[v_i,1]X_i − u_i|² + α² Σ_(i,j) |G(X_i − X_j)|² + Σ_l β_l² |[v_l,1]X_l − y_l|²,
//! G = diag(1, 1, 1, γ). Point-to-point terms keep the three columns apart, so one
//! factorisation serves x, y and z.

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{Argsort, Pair, SparseColMat, SymbolicSparseColMat};
use faer::{Mat, Side};
use glam::DVec3;

/// The template's vertices and edges, with the symbolic factorisation of their system.
#[derive(Debug, Clone)]
pub struct StiffnessSystem {
    /// Template vertices (#V), in the units the caller normalised to.
    rest: Vec<DVec3>,
    /// Unique undirected edges (a < b).
    edges: Vec<[u32; 2]>,
    degree: Vec<f64>,
    symbolic: SymbolicSparseColMat<usize>,
    argsort: Argsort<usize>,
    llt: SymbolicLlt<usize>,
}

/// Why a solve failed.
#[derive(Debug, thiserror::Error)]
pub enum SystemError {
    #[error("the dense stage's system could not be set up: {0}")]
    Setup(String),
    #[error(
        "the dense stage's system is singular (no trusted match reaches some part of the prototype)"
    )]
    Singular,
}

/// Entries of vertex i's diagonal block, lower triangle, in a fixed order.
const BLOCK: [(usize, usize); 10] = [
    (0, 0),
    (1, 0),
    (1, 1),
    (2, 0),
    (2, 1),
    (2, 2),
    (3, 0),
    (3, 1),
    (3, 2),
    (3, 3),
];

impl StiffnessSystem {
    /// The system of a template with vertices `rest` and unique undirected `edges`
    /// (a < b; [`crate::mesh::MeshTopology::edges`]).
    ///
    /// # Errors
    /// [`SystemError::Setup`] when faer cannot analyse the pattern (out of memory).
    pub fn new(rest: Vec<DVec3>, edges: &[[u32; 2]]) -> Result<StiffnessSystem, SystemError> {
        let n = rest.len();
        let edges = edges.to_vec();
        let mut degree = vec![0.0; n];
        for &[a, b] in &edges {
            degree[a as usize] += 1.0;
            degree[b as usize] += 1.0;
        }
        let pairs = Self::pattern(n, &edges);
        let (symbolic, argsort) = SymbolicSparseColMat::try_new_from_indices(4 * n, 4 * n, &pairs)
            .map_err(|e| SystemError::Setup(format!("{e:?}")))?;
        let llt = SymbolicLlt::try_new(symbolic.as_ref(), Side::Lower)
            .map_err(|e| SystemError::Setup(format!("{e:?}")))?;
        Ok(StiffnessSystem {
            rest,
            edges,
            degree,
            symbolic,
            argsort,
            llt,
        })
    }

    /// The (row, column) of every value, in the order [`StiffnessSystem::values`] fills.
    fn pattern(n: usize, edges: &[[u32; 2]]) -> Vec<Pair<usize, usize>> {
        let mut pairs = Vec::with_capacity(10 * n + 4 * edges.len());
        for i in 0..n {
            for (r, c) in BLOCK {
                pairs.push(Pair::new(4 * i + r, 4 * i + c));
            }
        }
        for &[a, b] in edges {
            for r in 0..4 {
                pairs.push(Pair::new(4 * b as usize + r, 4 * a as usize + r));
            }
        }
        pairs
    }

    /// Number of template vertices.
    pub fn vertex_count(&self) -> usize {
        self.rest.len()
    }

    /// The template's unique edges.
    pub fn edges(&self) -> &[[u32; 2]] {
        &self.edges
    }

    /// Solves one iteration: data targets `targets[i]` with weights `weights[i]` (0 for
    /// a vertex without a trusted match), stiffness `alpha`, translation weight `gamma`,
    /// and landmarks (vertex, target, weight β). Returns every vertex's new position.
    ///
    /// # Errors
    /// [`SystemError::Singular`] when the system has no unique solution.
    pub fn solve(
        &self,
        targets: &[DVec3],
        weights: &[f64],
        alpha: f64,
        gamma: f64,
        landmarks: &[(usize, DVec3, f64)],
    ) -> Result<Vec<DVec3>, SystemError> {
        let n = self.rest.len();
        let g2 = [1.0, 1.0, 1.0, gamma * gamma];
        let a2 = alpha * alpha;
        // Per vertex: the weight on [v,1][v,1]ᵀ and the right-hand side's weighted target.
        let mut w = weights.to_vec();
        let mut rhs_point: Vec<DVec3> = (0..n).map(|i| weights[i] * targets[i]).collect();
        for &(i, y, beta) in landmarks {
            w[i] += beta * beta;
            rhs_point[i] += beta * beta * y;
        }
        // A tiny ridge keeps a vertex block definite where nothing pulls it.
        let ridge = 1e-9 * (a2 + 1.0);
        let mut values = Vec::with_capacity(10 * n + 4 * self.edges.len());
        for ((rest, wi), degree) in self.rest.iter().zip(&w).zip(&self.degree) {
            let d = rest.extend(1.0).to_array();
            for (r, c) in BLOCK {
                let mut v = wi * d[r] * d[c];
                if r == c {
                    v += a2 * degree * g2[r] + ridge;
                }
                values.push(v);
            }
        }
        for _ in &self.edges {
            for g in g2 {
                values.push(-a2 * g);
            }
        }
        let mat = SparseColMat::new_from_argsort(self.symbolic.clone(), &self.argsort, &values)
            .map_err(|e| SystemError::Setup(format!("{e:?}")))?;
        let llt = Llt::try_new_with_symbolic(self.llt.clone(), mat.as_ref(), Side::Lower)
            .map_err(|_| SystemError::Singular)?;
        let mut rhs = Mat::<f64>::zeros(4 * n, 3);
        for i in 0..n {
            let d = self.rest[i].extend(1.0).to_array();
            let u = rhs_point[i].to_array();
            for r in 0..4 {
                for k in 0..3 {
                    rhs[(4 * i + r, k)] = d[r] * u[k];
                }
            }
        }
        llt.solve_in_place(rhs.as_mut());
        let out: Vec<DVec3> = (0..n)
            .map(|i| {
                let d = self.rest[i].extend(1.0).to_array();
                let col = |k: usize| (0..4).map(|r| d[r] * rhs[(4 * i + r, k)]).sum::<f64>();
                DVec3::new(col(0), col(1), col(2))
            })
            .collect();
        if out.iter().any(|p| !p.is_finite()) {
            return Err(SystemError::Singular);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn edges(v: &[DVec3], t: &[[u32; 3]]) -> Vec<[u32; 2]> {
        let mesh = crate::mesh::TriMesh::new(v.to_vec(), t.to_vec());
        crate::mesh::MeshTopology::build(&mesh, std::path::Path::new("grid"))
            .unwrap()
            .edges
    }

    /// A 3×3 grid of vertices in z = 0, 8 triangles.
    fn grid() -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let mut v = Vec::new();
        for j in 0..3 {
            for i in 0..3 {
                v.push(DVec3::new(i as f64, j as f64, 0.0));
            }
        }
        let mut t = Vec::new();
        for j in 0..2u32 {
            for i in 0..2u32 {
                let a = 3 * j + i;
                t.push([a, a + 1, a + 4]);
                t.push([a, a + 4, a + 3]);
            }
        }
        (v, t)
    }

    #[test]
    fn an_affine_motion_of_every_target_is_reproduced_exactly() {
        // Stiffness costs nothing when every vertex has the same transform, so targets
        // moved by one affine map are met exactly whatever α is.
        let (v, t) = grid();
        let sys = StiffnessSystem::new(v.clone(), &edges(&v, &t)).unwrap();
        let map = |p: DVec3| {
            DVec3::new(
                1.2 * p.x + 0.3 * p.y + 2.0,
                -0.4 * p.x + 0.9 * p.y,
                0.5 * p.x + 1.0,
            )
        };
        let targets: Vec<DVec3> = v.iter().map(|p| map(*p)).collect();
        for alpha in [0.1, 10.0] {
            let out = sys.solve(&targets, &[1.0; 9], alpha, 1.0, &[]).unwrap();
            for (a, b) in out.iter().zip(&targets) {
                assert!(a.distance(*b) < 1e-6, "alpha {alpha}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn stiffness_carries_unmatched_vertices_and_matches_the_dense_solution() {
        // One vertex pulled, the rest held: the stiff solution spreads the pull, the
        // soft one follows the data; both agree with the dense normal equations.
        let (v, t) = grid();
        let sys = StiffnessSystem::new(v.clone(), &edges(&v, &t)).unwrap();
        let mut targets = v.clone();
        targets[4].z = 1.0;
        let mut weights = [1.0; 9];
        weights[0] = 0.0; // vertex 0 unmatched: only stiffness moves it.
        let landmark = [(8usize, DVec3::new(2.0, 2.0, 0.5), 2.0)];
        for alpha in [0.3, 3.0] {
            let out = sys
                .solve(&targets, &weights, alpha, 1.0, &landmark)
                .unwrap();
            // Dense reference with nalgebra.
            let n = 9;
            let mut a = nalgebra::DMatrix::<f64>::zeros(4 * n, 4 * n);
            let mut b = nalgebra::DMatrix::<f64>::zeros(4 * n, 3);
            let mut add_point = |i: usize, y: DVec3, w: f64| {
                let d = v[i].extend(1.0).to_array();
                for r in 0..4 {
                    for c in 0..4 {
                        a[(4 * i + r, 4 * i + c)] += w * d[r] * d[c];
                    }
                    for k in 0..3 {
                        b[(4 * i + r, k)] += w * d[r] * y.to_array()[k];
                    }
                }
            };
            for i in 0..n {
                add_point(i, targets[i], weights[i]);
            }
            add_point(8, landmark[0].1, 4.0);
            for &[p, q] in sys.edges() {
                for r in 0..4 {
                    let (p, q) = (4 * p as usize + r, 4 * q as usize + r);
                    let s = alpha * alpha;
                    a[(p, p)] += s;
                    a[(q, q)] += s;
                    a[(p, q)] -= s;
                    a[(q, p)] -= s;
                }
            }
            // The same ridge as the sparse system: with every vertex in z = 0 the rows
            // of X that multiply z are held by the stiffness alone, up to a constant.
            for d in 0..4 * n {
                a[(d, d)] += 1e-9 * (alpha * alpha + 1.0);
            }
            let x = a.lu().solve(&b).unwrap();
            for i in 0..n {
                let d = v[i].extend(1.0).to_array();
                let p = DVec3::from_array(std::array::from_fn(|k| {
                    (0..4).map(|r| d[r] * x[(4 * i + r, k)]).sum()
                }));
                assert!(
                    p.distance(out[i]) < 1e-6,
                    "alpha {alpha}, vertex {i}: {p} vs {}",
                    out[i]
                );
            }
            // The pulled vertex rises, the unmatched one follows its neighbours upward.
            assert!(out[4].z > 0.05);
        }
    }
}

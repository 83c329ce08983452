//! The linear system of one optimal-step NICP iteration (Amberg et al. 2007, eq. 12),
//! as normal equations over the per-vertex affine transforms, solved with faer's sparse
//! Cholesky (and conjugate gradients for point-to-plane pulls). The sparsity never changes (vertex blocks and edge blocks of the template),
//! so the symbolic factorisation is made once and each iteration only refactors values.
//!
//! Unknowns: X (4n×3), vertex i's transform X_i (rows 4i..4i+4), so that vertex i goes
//! to [v_i, 1]·X_i. The cost is
//! Σ_i w_i |[v_i,1]X_i − u_i|² + α² Σ_(i,j) |G(X_i − X_j)|² + Σ_l β_l² |[v_l,1]X_l − y_l|²,
//! G = diag(1, 1, 1, γ), plus point-to-plane terms Σ_i p_i (n_i·([v_i,1]X_i − u_i))²
//! and a shape prior Σ_i s_i |A_i − I|² on the linear parts A_i (X_i's first 3 rows).
//! Point-to-point terms keep the three columns apart, so one factorisation serves x, y
//! and z; plane terms couple them, and conjugate gradients preconditioned by that
//! factorisation solve the coupled system.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{
    LltRef, SymbolicCholesky, SymmetricOrdering, factorize_symbolic_cholesky,
};
use faer::sparse::{Argsort, Pair, SparseColMat, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};
use glam::DVec3;

/// What pulls one vertex in one iteration: towards a point with `point_weight`, and onto
/// the plane through it with normal `normal` with `plane_weight` (point-to-plane, which
/// leaves the vertex free to slide along the surface).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pull {
    pub target: DVec3,
    pub point_weight: f64,
    pub normal: DVec3,
    pub plane_weight: f64,
}

impl Pull {
    /// A point-to-point pull.
    pub fn point(target: DVec3, weight: f64) -> Pull {
        Pull {
            target,
            point_weight: weight,
            normal: DVec3::ZERO,
            plane_weight: 0.0,
        }
    }

    /// Adds a point pull towards `target` with `weight`: Σ w|x − u|² over several
    /// targets u of one vertex is (Σ w)|x − ū|² plus a constant, ū their weighted mean,
    /// so the point part takes that mean at the summed weight.
    pub fn add_point(&mut self, target: DVec3, weight: f64) {
        let total = self.point_weight + weight;
        self.target = (self.point_weight * self.target + weight * target) / total;
        self.point_weight = total;
    }
}

/// The template's vertices and edges, with the symbolic factorisation of their system.
#[derive(Debug, Clone)]
pub struct StiffnessSystem {
    /// Template vertices (#V), in the units the caller normalised to, in the
    /// system's order.
    rest: Vec<DVec3>,
    /// Unique undirected edges (a < b), in the system's numbering.
    inner_edges: Vec<[u32; 2]>,
    /// The system numbers the vertices in a fill-reducing order (AMD's on the
    /// template's graph), so its factor needs no permutation of its own: faer's solve
    /// would otherwise copy every right-hand side through one before and after, a
    /// tenth of a dense stage. `order[k]` is the caller's vertex at place k, `rank` the
    /// inverse.
    order: Vec<u32>,
    rank: Vec<u32>,
    degree: Vec<f64>,
    symbolic: SymbolicSparseColMat<usize>,
    argsort: Argsort<usize>,
    llt: std::sync::Arc<SymbolicCholesky<usize>>,
    /// Where conjugate gradients stop ([`CG_TOLERANCE`] unless set).
    cg_tolerance: f64,
}

/// What one solve leaves for the next of the same registration
/// ([`StiffnessSystem::solve_from`]).
#[derive(Default)]
pub struct SolveState {
    /// The last solve's transforms (4n×3, column-major); empty before the first.
    transforms: Vec<f64>,
    factor: Option<Factor>,
}

/// A factorisation and what it was made for.
struct Factor {
    values: FactorValues,
    alpha: f64,
    gamma: f64,
    weights: Vec<f64>,
    shape: Vec<f64>,
}

/// The Cholesky factor's values: in f64 where it solves the system itself (point pulls
/// only), in f32 where it only preconditions conjugate gradients (plane pulls), which
/// halves the memory its triangular solves stream through, two thirds of a dense
/// stage's solve; CG, in f64, still meets its tolerance.
enum FactorValues {
    Double(Vec<f64>),
    Single(Vec<f32>),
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

/// Entries (row ≥ column) of vertex i's diagonal block, in a fixed order; the system
/// stores their mirror images, its upper triangle.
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

/// Conjugate-gradient iterations at most for a solve with plane pulls, and the relative
/// residual (in the preconditioner's norm) at which it stops. The preconditioned
/// system's condition number is at most 1 / (1 − plane share): 10 at a share of 0.9,
/// where CG needs about 10 iterations for 1e-5 from the last solve's transforms
/// (the matches it solves for are rougher than that).
const CG_ITERATIONS: usize = 200;
const CG_TOLERANCE: f64 = 1e-5;

/// A solve refactors its preconditioner when the stiffness changed or more than this
/// share of the vertices' weights did (a match trusted or lost); below it the last
/// factorisation serves, CG making up the difference. On an ICT prototype a
/// factorisation costs about eight CG iterations (17 ms against 2).
const REFACTOR_SHARE: f64 = 0.02;

/// A weight counts towards [`REFACTOR_SHARE`] when it moved by more than this share of
/// itself: the Welsch weights ([`super::DenseParams::robust_scale`]) move every matched
/// vertex's a little at every iteration, and refactoring for that would cost a
/// factorisation per solve. On a wide tune head (`tune5/wide_b`, ν from 0.05 to 0.02,
/// medians of three) the dense stage took 3.60 s refactoring for every change, 3.03 at
/// 0.1, 2.65 at 0.25, 2.56 at 0.5 and 3.24 never refactoring within a step.
const WEIGHT_DRIFT: f64 = 0.25;

impl StiffnessSystem {
    /// The system of a template with vertices `rest` and unique undirected `edges`
    /// (a < b; [`crate::mesh::MeshTopology::edges`]).
    ///
    /// # Errors
    /// [`SystemError::Setup`] when faer cannot analyse the pattern (out of memory).
    pub fn new(rest: Vec<DVec3>, edges: &[[u32; 2]]) -> Result<StiffnessSystem, SystemError> {
        let n = rest.len();
        let order = vertex_order(n, edges)?;
        let mut rank = vec![0u32; n];
        for (k, &v) in order.iter().enumerate() {
            rank[v as usize] = k as u32;
        }
        let inner_edges: Vec<[u32; 2]> = edges
            .iter()
            .map(|&[a, b]| {
                let (a, b) = (rank[a as usize], rank[b as usize]);
                [a.min(b), a.max(b)]
            })
            .collect();
        let mut degree = vec![0.0; n];
        for &[a, b] in &inner_edges {
            degree[a as usize] += 1.0;
            degree[b as usize] += 1.0;
        }
        let pairs = Self::pattern(n, &inner_edges);
        let (symbolic, argsort) = SymbolicSparseColMat::try_new_from_indices(4 * n, 4 * n, &pairs)
            .map_err(|e| SystemError::Setup(format!("{e:?}")))?;
        let llt = factorize_symbolic_cholesky(
            symbolic.as_ref(),
            Side::Upper,
            SymmetricOrdering::Identity,
            Default::default(),
        )
        .map(std::sync::Arc::new)
        .map_err(|e| SystemError::Setup(format!("{e:?}")))?;
        Ok(StiffnessSystem {
            rest: order.iter().map(|&v| rest[v as usize]).collect(),
            inner_edges,
            order,
            rank,
            degree,
            symbolic,
            argsort,
            llt,
            cg_tolerance: CG_TOLERANCE,
        })
    }

    /// The same system, its plane pulls solved to relative residual `tolerance`.
    pub fn with_cg_tolerance(mut self, tolerance: f64) -> StiffnessSystem {
        self.cg_tolerance = tolerance;
        self
    }

    /// The (row, column) of every value, in the order [`StiffnessSystem::solve`] fills.
    fn pattern(n: usize, edges: &[[u32; 2]]) -> Vec<Pair<usize, usize>> {
        let mut pairs = Vec::with_capacity(10 * n + 4 * edges.len());
        for i in 0..n {
            for (r, c) in BLOCK {
                pairs.push(Pair::new(4 * i + c, 4 * i + r));
            }
        }
        for &[a, b] in edges {
            for r in 0..4 {
                pairs.push(Pair::new(4 * a as usize + r, 4 * b as usize + r));
            }
        }
        pairs
    }

    /// Number of template vertices.
    pub fn vertex_count(&self) -> usize {
        self.rest.len()
    }

    /// The template's unique edges (a < b), in the caller's numbering.
    pub fn edges(&self) -> Vec<[u32; 2]> {
        (self.inner_edges.iter())
            .map(|&[a, b]| {
                let (a, b) = (self.order[a as usize], self.order[b as usize]);
                [a.min(b), a.max(b)]
            })
            .collect()
    }

    /// Solves one iteration: a pull per vertex (both weights 0 for a vertex without a
    /// trusted match), stiffness `alpha`, translation weight `gamma`, and landmarks
    /// (vertex, target, weight β). Returns every vertex's new position.
    ///
    /// Point pulls keep x, y and z apart, so one factorisation serves the three. Plane
    /// pulls couple them; the system is then solved by conjugate gradients,
    /// preconditioned with the same factorisation of the pulls made isotropic (each
    /// vertex pulled to its point with its two weights' sum), which differs from the
    /// true system only along the planes.
    ///
    /// # Errors
    /// [`SystemError::Singular`] when the system has no unique solution.
    pub fn solve(
        &self,
        pulls: &[Pull],
        alpha: f64,
        gamma: f64,
        landmarks: &[(usize, DVec3, f64)],
    ) -> Result<Vec<DVec3>, SystemError> {
        self.solve_from(pulls, alpha, gamma, landmarks, &mut SolveState::default())
    }

    /// [`StiffnessSystem::solve`], continuing from `state`: the last solve's transforms
    /// (conjugate gradients' start, since an iteration hardly changes them) and its
    /// factorisation, which stays the preconditioner while the stiffness is the same and
    /// few vertices' weights changed (then CG solves the exact system with it, point
    /// pulls too). `state` is left holding this solve's.
    ///
    /// # Errors
    /// As [`StiffnessSystem::solve`].
    pub fn solve_from(
        &self,
        pulls: &[Pull],
        alpha: f64,
        gamma: f64,
        landmarks: &[(usize, DVec3, f64)],
        state: &mut SolveState,
    ) -> Result<Vec<DVec3>, SystemError> {
        self.solve_with_prior(pulls, alpha, gamma, &[], landmarks, state)
    }

    /// [`StiffnessSystem::solve_from`] with a shape prior: vertex i (the caller's
    /// numbering) pays `shape[i]` |A_i − I|², A_i the linear part of its transform, so
    /// that it keeps the template's local shape where nothing else decides it; `shape`
    /// empty: none.
    ///
    /// # Errors
    /// As [`StiffnessSystem::solve`].
    pub fn solve_with_prior(
        &self,
        pulls: &[Pull],
        alpha: f64,
        gamma: f64,
        shape: &[f64],
        landmarks: &[(usize, DVec3, f64)],
        state: &mut SolveState,
    ) -> Result<Vec<DVec3>, SystemError> {
        let n = self.rest.len();
        let shape: Vec<f64> = if shape.is_empty() {
            vec![0.0; n]
        } else {
            self.order.iter().map(|&v| shape[v as usize]).collect()
        };
        let (a2, g2, ridge) = stiffness_terms(alpha, gamma);
        // Landmarks and the data's point pull add up into one weighted point; the
        // plane keeps its own point.
        let mut pulls: Vec<Pull> = self.order.iter().map(|&v| pulls[v as usize]).collect();
        let planes: Vec<f64> = pulls.iter().map(|p| p.normal.dot(p.target)).collect();
        for &(i, y, beta) in landmarks {
            let p = &mut pulls[self.rank[i] as usize];
            let w = p.point_weight + beta * beta;
            if w > 0.0 {
                p.target = (p.point_weight * p.target + beta * beta * y) / w;
                p.point_weight = w;
            }
        }
        // Each vertex's pull made isotropic: the preconditioner's weights.
        let weights: Vec<f64> = pulls
            .iter()
            .map(|p| p.point_weight + p.plane_weight)
            .collect();
        // How many weights changed since the factorisation: at all (then it is no
        // longer exact), and by more than WEIGHT_DRIFT of themselves (then it counts
        // towards a refactorisation).
        let far = |a: f64, b: f64| (a - b).abs() > WEIGHT_DRIFT * a.abs().max(b.abs());
        let changed = match &state.factor {
            Some(f) if f.alpha == alpha && f.gamma == gamma => Some(
                (f.weights.iter().zip(&weights))
                    .zip(f.shape.iter().zip(&shape))
                    .fold((0, 0), |(any, many), ((a, b), (c, d))| {
                        (
                            any + usize::from(a != b || c != d),
                            many + usize::from(far(*a, *b) || far(*c, *d)),
                        )
                    }),
            ),
            _ => None,
        };
        let planes_pull = pulls.iter().any(|p| p.plane_weight != 0.0);
        let exact = match changed {
            Some((any, many)) if many as f64 <= REFACTOR_SHARE * n as f64 => any == 0,
            _ => {
                state.factor = Some(self.factorise(&weights, &shape, alpha, gamma, planes_pull)?);
                true
            }
        };
        let factor = &state.factor.as_ref().expect("factorised above").values;
        // Column-major 4n×3: column k holds every transform's column k.
        let m = 4 * n;
        let mut b = vec![0.0; 3 * m];
        for (i, (((rest, pull), plane), shape)) in
            (self.rest.iter().zip(&pulls).zip(&planes).zip(&shape)).enumerate()
        {
            let d = rest.extend(1.0).to_array();
            let u = (pull.point_weight * pull.target + pull.plane_weight * plane * pull.normal)
                .to_array();
            for r in 0..4 {
                for k in 0..3 {
                    // The prior's reference, the identity: row r of column r.
                    let reference = if r == k { *shape } else { 0.0 };
                    b[k * m + 4 * i + r] = d[r] * u[k] + reference;
                }
            }
        }
        let scratch = std::cell::RefCell::new(MemBuffer::new(
            self.llt.solve_in_place_scratch::<f64>(3, Par::Seq),
        ));
        let single = std::cell::RefCell::new(Vec::<f32>::new());
        let precondition = |v: &mut [f64]| {
            let mut scratch = scratch.borrow_mut();
            let stack = MemStack::new(&mut scratch);
            match factor {
                FactorValues::Double(values) => LltRef::new(&self.llt, values)
                    .solve_in_place_with_conj(
                        Conj::No,
                        MatMut::from_column_major_slice_mut(v, m, 3),
                        Par::Seq,
                        stack,
                    ),
                FactorValues::Single(values) => {
                    let mut w = single.borrow_mut();
                    w.clear();
                    w.extend(v.iter().map(|&x| x as f32));
                    LltRef::new(&self.llt, values).solve_in_place_with_conj(
                        Conj::No,
                        MatMut::from_column_major_slice_mut(&mut w, m, 3),
                        Par::Seq,
                        stack,
                    );
                    for (x, y) in v.iter_mut().zip(w.iter()) {
                        *x = f64::from(*y);
                    }
                }
            }
        };
        let iterate = !exact || planes_pull || matches!(factor, FactorValues::Single(_));
        let mut x = if iterate && state.transforms.len() == b.len() {
            std::mem::take(&mut state.transforms)
        } else {
            let mut x = b.clone();
            precondition(&mut x);
            x
        };
        if iterate {
            let apply =
                |x: &[f64], out: &mut [f64]| self.apply(x, out, &pulls, &shape, a2, g2, ridge);
            conjugate_gradients(apply, precondition, &b, &mut x, self.cg_tolerance);
        }

        let out: Vec<DVec3> = (self.rank.iter())
            .map(|&i| {
                let i = i as usize;
                let d = self.rest[i].extend(1.0).to_array();
                let col = |k: usize| (0..4).map(|r| d[r] * x[k * m + 4 * i + r]).sum::<f64>();
                DVec3::new(col(0), col(1), col(2))
            })
            .collect();
        if out.iter().any(|p| !p.is_finite()) {
            return Err(SystemError::Singular);
        }
        state.transforms = x;
        Ok(out)
    }

    /// The Cholesky factorisation of the system with every vertex pulled isotropically
    /// with `weights` (the exact system of point pulls), in f32 when it will only
    /// precondition (`single`).
    fn factorise(
        &self,
        weights: &[f64],
        shape: &[f64],
        alpha: f64,
        gamma: f64,
        single: bool,
    ) -> Result<Factor, SystemError> {
        let (a2, g2, ridge) = stiffness_terms(alpha, gamma);
        let mut values = Vec::with_capacity(10 * weights.len() + 4 * self.inner_edges.len());
        for (((rest, w), degree), shape) in
            (self.rest.iter().zip(weights).zip(&self.degree)).zip(shape)
        {
            let d = rest.extend(1.0).to_array();
            for (r, c) in BLOCK {
                let mut v = w * d[r] * d[c];
                if r == c {
                    v += a2 * degree * g2[r] + ridge + if r < 3 { *shape } else { 0.0 };
                }
                values.push(v);
            }
        }
        for _ in &self.inner_edges {
            for g in g2 {
                values.push(-a2 * g);
            }
        }
        let values = if single {
            FactorValues::Single(self.factor_values(values.iter().map(|&v| v as f32).collect())?)
        } else {
            FactorValues::Double(self.factor_values(values)?)
        };
        Ok(Factor {
            values,
            alpha,
            gamma,
            weights: weights.to_vec(),
            shape: shape.to_vec(),
        })
    }

    /// The Cholesky factor's values of the system whose values (in the pattern's order)
    /// are `values`.
    fn factor_values<T: faer::traits::ComplexField + Copy + Default>(
        &self,
        values: Vec<T>,
    ) -> Result<Vec<T>, SystemError> {
        let mat = SparseColMat::new_from_argsort(self.symbolic.clone(), &self.argsort, &values)
            .map_err(|e| SystemError::Setup(format!("{e:?}")))?;
        let mut factor = vec![T::default(); self.llt.len_val()];
        let mut scratch = MemBuffer::new(
            self.llt
                .factorize_numeric_llt_scratch::<T>(Par::Seq, Default::default()),
        );
        self.llt
            .factorize_numeric_llt(
                &mut factor,
                mat.as_ref(),
                Side::Upper,
                Default::default(),
                Par::Seq,
                MemStack::new(&mut scratch),
                Default::default(),
            )
            .map_err(|_| SystemError::Singular)?;
        Ok(factor)
    }

    /// `out` = the system's matrix (plane pulls included) times `x`, both 4n×3 column-major.
    #[allow(clippy::too_many_arguments)]
    fn apply(
        &self,
        x: &[f64],
        out: &mut [f64],
        pulls: &[Pull],
        shape: &[f64],
        a2: f64,
        g2: [f64; 4],
        ridge: f64,
    ) {
        let m = 4 * self.rest.len();
        for (i, (rest, pull)) in self.rest.iter().zip(pulls).enumerate() {
            let d = rest.extend(1.0).to_array();
            let p = DVec3::from_array(std::array::from_fn(|k| {
                let c = &x[k * m + 4 * i..k * m + 4 * i + 4];
                d[0] * c[0] + d[1] * c[1] + d[2] * c[2] + d[3] * c[3]
            }));
            let data = (pull.point_weight * p
                + pull.plane_weight * pull.normal.dot(p) * pull.normal)
                .to_array();
            let stiff = a2 * self.degree[i];
            for (k, data) in data.iter().enumerate() {
                for r in 0..4 {
                    let j = k * m + 4 * i + r;
                    let prior = if r < 3 { shape[i] } else { 0.0 };
                    out[j] = d[r] * data + (stiff * g2[r] + ridge + prior) * x[j];
                }
            }
        }
        for &[a, b] in &self.inner_edges {
            let (a, b) = (4 * a as usize, 4 * b as usize);
            for k in 0..3 {
                for (r, g) in g2.iter().enumerate() {
                    let s = a2 * g;
                    let (ja, jb) = (k * m + a + r, k * m + b + r);
                    out[ja] -= s * x[jb];
                    out[jb] -= s * x[ja];
                }
            }
        }
    }
}

/// α², the stiffness weights G² = diag(1, 1, 1, γ²), and the tiny ridge that keeps a
/// vertex block definite where nothing pulls it.
fn stiffness_terms(alpha: f64, gamma: f64) -> (f64, [f64; 4], f64) {
    let a2 = alpha * alpha;
    (a2, [1.0, 1.0, 1.0, gamma * gamma], 1e-9 * (a2 + 1.0))
}

/// A fill-reducing order of the `n` vertices of a mesh with `edges` (AMD's, on the
/// vertex graph: each vertex's four unknowns stay together).
fn vertex_order(n: usize, edges: &[[u32; 2]]) -> Result<Vec<u32>, SystemError> {
    use faer::sparse::linalg::amd;
    let setup = |e: &dyn std::fmt::Debug| SystemError::Setup(format!("{e:?}"));
    let pairs: Vec<Pair<usize, usize>> = (0..n)
        .map(|i| Pair::new(i, i))
        .chain(
            edges
                .iter()
                .map(|&[a, b]| Pair::new(a as usize, b as usize)),
        )
        .collect();
    let (graph, _) =
        SymbolicSparseColMat::try_new_from_indices(n, n, &pairs).map_err(|e| setup(&e))?;
    let (mut perm, mut perm_inv) = (vec![0usize; n], vec![0usize; n]);
    let mut scratch = MemBuffer::new(amd::order_scratch::<usize>(n, pairs.len()));
    amd::order(
        &mut perm,
        &mut perm_inv,
        graph.as_ref(),
        Default::default(),
        MemStack::new(&mut scratch),
    )
    .map_err(|e| setup(&e))?;
    Ok(perm.into_iter().map(|v| v as u32).collect())
}

/// Preconditioned conjugate gradients for `apply(x) = b`, from `x`, with the
/// preconditioner's inverse applied in place by `precondition`.
fn conjugate_gradients(
    apply: impl Fn(&[f64], &mut [f64]),
    precondition: impl Fn(&mut [f64]),
    b: &[f64],
    x: &mut [f64],
    tolerance: f64,
) {
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(p, q)| p * q).sum::<f64>();
    let mut q = vec![0.0; b.len()];
    apply(x, &mut q);
    let mut r: Vec<f64> = b.iter().zip(&q).map(|(b, q)| b - q).collect();
    let mut z = r.clone();
    precondition(&mut z);
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    let mut mb = b.to_vec();
    precondition(&mut mb);
    let stop = tolerance * tolerance * dot(b, &mb).max(f64::MIN_POSITIVE);
    for _ in 0..CG_ITERATIONS {
        if rz <= stop {
            break;
        }
        apply(&p, &mut q);
        let step = rz / dot(&p, &q);
        if !step.is_finite() {
            break;
        }
        for j in 0..x.len() {
            x[j] += step * p[j];
            r[j] -= step * q[j];
        }
        z.copy_from_slice(&r);
        precondition(&mut z);
        let next = dot(&r, &z);
        let beta = next / rz;
        for (p, z) in p.iter_mut().zip(&z) {
            *p = z + beta * *p;
        }
        rz = next;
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

    /// A k×k grid of vertices at (i, j, height(i, j)), 2(k − 1)² triangles.
    fn bent_grid(k: u32, height: impl Fn(f64, f64) -> f64) -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let mut v = Vec::new();
        for j in 0..k {
            for i in 0..k {
                let (x, y) = (i as f64, j as f64);
                v.push(DVec3::new(x, y, height(x, y)));
            }
        }
        let mut t = Vec::new();
        for j in 0..k - 1 {
            for i in 0..k - 1 {
                let a = k * j + i;
                t.push([a, a + 1, a + k + 1]);
                t.push([a, a + k + 1, a + k]);
            }
        }
        (v, t)
    }

    /// Adds the stiffness (γ = 1) of `sys`'s edges and the sparse system's ridge to the
    /// dense 4n×4n matrix `a` of one column's normal equations. The ridge matters: with
    /// every vertex in z = 0 the rows of X that multiply z are held by the stiffness
    /// alone, up to a constant.
    fn add_dense_stiffness(a: &mut nalgebra::DMatrix<f64>, sys: &StiffnessSystem, alpha: f64) {
        let s = alpha * alpha;
        for [p, q] in sys.edges() {
            for r in 0..4 {
                let (p, q) = (4 * p as usize + r, 4 * q as usize + r);
                a[(p, p)] += s;
                a[(q, q)] += s;
                a[(p, q)] -= s;
                a[(q, p)] -= s;
            }
        }
        for d in 0..a.nrows() {
            a[(d, d)] += 1e-9 * (s + 1.0);
        }
    }

    #[test]
    fn the_answer_does_not_depend_on_how_the_vertices_are_numbered() {
        // The system renumbers the vertices in its own fill-reducing order; a template
        // given in another numbering must get the same positions, vertex for vertex,
        // with point pulls (solved exactly) and with plane pulls (CG).
        let (v, t) = bent_grid(8, |x, y| 0.1 * (x - 3.5).powi(2) - 0.05 * y * y);
        let pull = |i: usize, plane: bool| {
            let p = v[i];
            let target = p + DVec3::new((p.y * 0.7).sin(), 0.2 * p.x, 0.3 * (p.x * p.y).cos());
            Pull {
                target,
                point_weight: if i.is_multiple_of(5) { 0.0 } else { 0.1 },
                normal: DVec3::new(0.2, -0.1, 1.0).normalize(),
                plane_weight: if plane && !i.is_multiple_of(5) {
                    0.9
                } else {
                    0.0
                },
            }
        };
        // The numbering reversed and interleaved: vertex i is given as `shuffled[i]`.
        let n = v.len();
        let shuffled: Vec<usize> = (0..n).map(|i| (i * 37 + 11) % n).collect();
        let mut place = vec![0usize; n];
        for (new, &old) in shuffled.iter().enumerate() {
            place[old] = new;
        }
        let v2: Vec<DVec3> = shuffled.iter().map(|&old| v[old]).collect();
        let t2: Vec<[u32; 3]> = t
            .iter()
            .map(|tri| tri.map(|x| place[x as usize] as u32))
            .collect();
        // CG solved well past the default tolerance, so both reach the exact answer
        // rather than two answers within 1e-5 of it.
        let sys = StiffnessSystem::new(v.clone(), &edges(&v, &t))
            .unwrap()
            .with_cg_tolerance(1e-12);
        let sys2 = StiffnessSystem::new(v2.clone(), &edges(&v2, &t2))
            .unwrap()
            .with_cg_tolerance(1e-12);
        assert!(
            sys.order.iter().enumerate().any(|(k, &o)| k != o as usize),
            "the system keeps the given order: the test proves nothing"
        );
        for (plane, tolerance) in [(false, 1e-9), (true, 1e-8)] {
            let pulls: Vec<Pull> = (0..n).map(|i| pull(i, plane)).collect();
            let pulls2: Vec<Pull> = shuffled.iter().map(|&old| pulls[old]).collect();
            let landmark = [(9usize, DVec3::new(1.0, 1.0, 0.5), 1.0)];
            let landmark2 = [(place[9], landmark[0].1, 1.0)];
            let a = sys.solve(&pulls, 0.5, 1.0, &landmark).unwrap();
            let b = sys2.solve(&pulls2, 0.5, 1.0, &landmark2).unwrap();
            for i in 0..n {
                let d = a[i].distance(b[place[i]]);
                assert!(d < tolerance, "plane {plane}, vertex {i}: {d}");
            }
            // And the pulls did move the template.
            assert!(a.iter().zip(&v).any(|(p, q)| p.distance(*q) > 0.1));
        }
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
            let pulls: Vec<Pull> = targets.iter().map(|t| Pull::point(*t, 1.0)).collect();
            let out = sys.solve(&pulls, alpha, 1.0, &[]).unwrap();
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
            let pulls: Vec<Pull> = (targets.iter().zip(weights))
                .map(|(t, w)| Pull::point(*t, w))
                .collect();
            let out = sys.solve(&pulls, alpha, 1.0, &landmark).unwrap();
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
            add_dense_stiffness(&mut a, &sys, alpha);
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

    #[test]
    fn plane_pulls_match_the_dense_point_to_plane_solution() {
        // Point-to-plane couples x, y and z: the CG solve must agree with the dense
        // normal equations over all 12 unknowns of every vertex. The grid is bent so
        // that no row of the transforms is left to the ridge alone.
        let (mut v, t) = grid();
        for (i, p) in v.iter_mut().enumerate() {
            p.z = 0.3 * ((i % 3) as f64 - 1.0).powi(2) + 0.2 * (i / 3) as f64;
        }
        let sys = StiffnessSystem::new(v.clone(), &edges(&v, &t))
            .unwrap()
            .with_cg_tolerance(1e-12);
        let n = 9;
        let pulls: Vec<Pull> = (0..n)
            .map(|i| {
                let f = i as f64;
                let normal = DVec3::new(0.3 * (f * 0.7).sin(), 0.2 * f.cos(), 1.0).normalize();
                Pull {
                    target: v[i] + DVec3::new(0.1 * f.sin(), 0.05 * f, 0.4 + 0.1 * (f * 1.3).cos()),
                    point_weight: if i == 3 { 1.0 } else { 0.1 },
                    normal,
                    plane_weight: if i == 3 { 0.0 } else { 0.9 },
                }
            })
            .collect();
        let landmark = [(8usize, DVec3::new(2.0, 2.0, 0.5), 1.5)];
        for alpha in [0.2, 2.0] {
            let out = sys.solve(&pulls, alpha, 1.0, &landmark).unwrap();
            // Unknown (vertex i, row r, column k) at 12i + 4k + r.
            let u = |i: usize, r: usize, k: usize| 12 * i + 4 * k + r;
            let mut a = nalgebra::DMatrix::<f64>::zeros(12 * n, 12 * n);
            let mut b = nalgebra::DVector::<f64>::zeros(12 * n);
            let mut point = |i: usize, y: DVec3, w: f64, a: &mut nalgebra::DMatrix<f64>| {
                let d = v[i].extend(1.0).to_array();
                for k in 0..3 {
                    for r in 0..4 {
                        for c in 0..4 {
                            a[(u(i, r, k), u(i, c, k))] += w * d[r] * d[c];
                        }
                        b[u(i, r, k)] += w * d[r] * y.to_array()[k];
                    }
                }
            };
            for (i, p) in pulls.iter().enumerate() {
                point(i, p.target, p.point_weight, &mut a);
            }
            point(8, landmark[0].1, 1.5 * 1.5, &mut a);
            for (i, p) in pulls.iter().enumerate() {
                // w (n·(Xᵀd) − n·c)²: the coefficient of unknown (r, k) is n_k d_r.
                let d = v[i].extend(1.0).to_array();
                let nrm = p.normal.to_array();
                let c = p.normal.dot(p.target);
                for (k1, r1) in (0..3).flat_map(|k| (0..4).map(move |r| (k, r))) {
                    let e1 = nrm[k1] * d[r1];
                    b[u(i, r1, k1)] += p.plane_weight * e1 * c;
                    for (k2, r2) in (0..3).flat_map(|k| (0..4).map(move |r| (k, r))) {
                        a[(u(i, r1, k1), u(i, r2, k2))] += p.plane_weight * e1 * nrm[k2] * d[r2];
                    }
                }
            }
            for [p, q] in sys.edges() {
                for k in 0..3 {
                    for r in 0..4 {
                        let (p, q) = (u(p as usize, r, k), u(q as usize, r, k));
                        let s = alpha * alpha;
                        a[(p, p)] += s;
                        a[(q, q)] += s;
                        a[(p, q)] -= s;
                        a[(q, p)] -= s;
                    }
                }
            }
            for d in 0..12 * n {
                a[(d, d)] += 1e-9 * (alpha * alpha + 1.0);
            }
            let x = a.lu().solve(&b).unwrap();
            for i in 0..n {
                let d = v[i].extend(1.0).to_array();
                let p = DVec3::from_array(std::array::from_fn(|k| {
                    (0..4).map(|r| d[r] * x[u(i, r, k)]).sum()
                }));
                assert!(
                    p.distance(out[i]) < 1e-6,
                    "alpha {alpha}, vertex {i}: {p} vs {}",
                    out[i]
                );
            }
            // The plane pulls differ from isotropic point pulls of the same weights.
            let isotropic: Vec<Pull> = pulls
                .iter()
                .map(|p| Pull::point(p.target, p.point_weight + p.plane_weight))
                .collect();
            let iso = sys.solve(&isotropic, alpha, 1.0, &landmark).unwrap();
            let apart = iso
                .iter()
                .zip(&out)
                .map(|(a, b)| a.distance(*b))
                .fold(0.0, f64::max);
            assert!(apart > 1e-2, "plane and point solutions agree to {apart}");
        }
    }

    #[test]
    fn a_kept_factorisation_still_solves_the_changed_system_exactly() {
        // Between two solves of one stiffness a few matches are trusted or lost; the
        // last factorisation then only preconditions, and CG must reach the exact
        // solution of the changed system, point pulls included.
        let (v, t) = bent_grid(10, |x, y| 0.05 * (x - 4.5).powi(2) + 0.03 * y * y);
        let sys = StiffnessSystem::new(v.clone(), &edges(&v, &t))
            .unwrap()
            .with_cg_tolerance(1e-12);
        let pulls = |lost: usize| -> Vec<Pull> {
            (0..v.len())
                .map(|i| {
                    let f = i as f64;
                    let target = v[i] + DVec3::new(0.2 * f.sin(), 0.1 * (0.3 * f).cos(), 0.5);
                    Pull::point(target, if i == lost { 0.0 } else { 1.0 })
                })
                .collect()
        };
        let alpha = 1.5;
        let mut state = SolveState::default();
        sys.solve_from(&pulls(usize::MAX), alpha, 1.0, &[], &mut state)
            .unwrap();
        let kept = state.factor.as_ref().map(|f| f.weights.clone());
        let changed = sys
            .solve_from(&pulls(37), alpha, 1.0, &[], &mut state)
            .unwrap();
        // The factorisation was kept (one weight of 100 changed)...
        assert_eq!(state.factor.as_ref().map(|f| f.weights.clone()), kept);
        // ...and the answer is the fresh factorisation's.
        let fresh = sys.solve(&pulls(37), alpha, 1.0, &[]).unwrap();
        let apart = (fresh.iter().zip(&changed))
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f64::max);
        assert!(
            apart < 1e-8,
            "kept and fresh factorisations differ by {apart}"
        );
        // And the change mattered: the old system's answer is elsewhere.
        let old = sys.solve(&pulls(usize::MAX), alpha, 1.0, &[]).unwrap();
        assert!(old[37].distance(changed[37]) > 1e-3);
    }

    #[test]
    fn the_shape_prior_matches_the_dense_solution_and_resists_a_stretch() {
        // Targets stretched 1.5× along x: without the prior one affine map meets them
        // exactly; with it each vertex also pays s_i |A_i − I|², which the dense normal
        // equations (built here apart from the system) solve too. Then one vertex's
        // prior changes: the kept factorisation only preconditions and CG, through the
        // system's product, must reach the changed system's answer.
        // 64 vertices, so that one changed prior (under 2%) keeps the factorisation.
        let (v, t) = bent_grid(8, |x, y| 0.06 * (x - 3.5).powi(2) + 0.04 * y * y);
        let n = v.len();
        let sys = StiffnessSystem::new(v.clone(), &edges(&v, &t))
            .unwrap()
            .with_cg_tolerance(1e-12);
        let targets: Vec<DVec3> = v.iter().map(|p| DVec3::new(1.5 * p.x, p.y, p.z)).collect();
        let pulls: Vec<Pull> = (targets.iter().enumerate())
            .map(|(i, t)| Pull::point(*t, if i == 0 { 0.0 } else { 1.0 }))
            .collect();
        let shape_of = |changed: usize| -> Vec<f64> {
            (0..n)
                .map(|i| {
                    if i == changed {
                        2.0
                    } else {
                        0.2 + 0.1 * (i % 3) as f64
                    }
                })
                .collect()
        };
        let alpha = 0.7;
        let dense = |shape: &[f64]| -> Vec<DVec3> {
            let mut a = nalgebra::DMatrix::<f64>::zeros(4 * n, 4 * n);
            let mut b = nalgebra::DMatrix::<f64>::zeros(4 * n, 3);
            for i in 0..n {
                let d = v[i].extend(1.0).to_array();
                let w = pulls[i].point_weight;
                for r in 0..4 {
                    for c in 0..4 {
                        a[(4 * i + r, 4 * i + c)] += w * d[r] * d[c];
                    }
                    for k in 0..3 {
                        b[(4 * i + r, k)] += w * d[r] * targets[i].to_array()[k];
                    }
                }
                for r in 0..3 {
                    a[(4 * i + r, 4 * i + r)] += shape[i];
                    b[(4 * i + r, r)] += shape[i];
                }
            }
            add_dense_stiffness(&mut a, &sys, alpha);
            let x = a.lu().solve(&b).unwrap();
            (0..n)
                .map(|i| {
                    let d = v[i].extend(1.0).to_array();
                    DVec3::from_array(std::array::from_fn(|k| {
                        (0..4).map(|r| d[r] * x[(4 * i + r, k)]).sum()
                    }))
                })
                .collect()
        };
        let apart = |a: &[DVec3], b: &[DVec3]| {
            (a.iter().zip(b))
                .map(|(a, b)| a.distance(*b))
                .fold(0.0, f64::max)
        };
        let mut state = SolveState::default();
        let first = sys
            .solve_with_prior(&pulls, alpha, 1.0, &shape_of(usize::MAX), &[], &mut state)
            .unwrap();
        let gap = apart(&first, &dense(&shape_of(usize::MAX)));
        assert!(gap < 1e-7, "sparse and dense solutions differ by {gap}");
        // The prior resists the stretch: the fit is narrower than the targets.
        let width = |p: &[DVec3]| p[7].x - p[0].x;
        assert!(width(&first) < width(&targets) - 0.05);
        let kept = state.factor.as_ref().map(|f| f.shape.clone());
        let changed = sys
            .solve_with_prior(&pulls, alpha, 1.0, &shape_of(20), &[], &mut state)
            .unwrap();
        assert_eq!(state.factor.as_ref().map(|f| f.shape.clone()), kept);
        let gap = apart(&changed, &dense(&shape_of(20)));
        assert!(
            gap < 1e-7,
            "the kept factorisation's answer is off by {gap}"
        );
        assert!(
            apart(&changed, &first) > 1e-4,
            "the changed prior moved nothing"
        );
    }
}

//! The paper's RBF networks (§3) and the linear morph operator built from them (DESIGN
//! §3): one network per coordinate, multiquadric basis h_j(v) = sqrt(|v − μ_j|² + s_j²)
//! with s_j the distance from centre μ_j to its nearest other centre, weights by
//! ridge-regularised least squares. Centres and widths belong to the prototype, so the
//! morph from target feature points Y (#K×3) to morphed vertices is linear:
//! `morphed = M · Y + B`, with M (#V×#K) computed once per prototype and λ, in f64.
//!
//! Variants, as options: an affine term (the network then reproduces any affine map
//! exactly), and interpolating displacements Y − X instead of positions (the morph of the
//! prototype's own feature points is then the prototype itself).

use glam::DVec3;
use nalgebra::DMatrix;

/// Options of the RBF morph.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RbfOptions {
    /// Ridge weight relative to the mean squared basis value (so it does not depend on
    /// units): λ = `lambda` · tr(HᵀH)/K.
    pub lambda: f64,
    /// Add an affine term (1, x, y, z) to each network.
    pub affine: bool,
    /// Interpolate displacements from the prototype instead of positions.
    pub displacement: bool,
}

impl Default for RbfOptions {
    /// The paper's network: positions, no affine term, a light ridge.
    fn default() -> Self {
        RbfOptions {
            lambda: 1e-6,
            affine: false,
            displacement: false,
        }
    }
}

/// Why the RBF system could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum RbfError {
    #[error(
        "feature points {a} and {b} of the prototype are at the same place; every centre needs its own position"
    )]
    CoincidentCentres { a: usize, b: usize },
    #[error("an RBF morph needs at least {need} feature points, got {got}")]
    TooFewCentres { need: usize, got: usize },
    #[error("the RBF system is singular (centres nearly coplanar for the affine term?)")]
    Singular,
}

/// The fitted networks' fixed part: centres, widths and the solve matrix S with
/// weights = S · Y (for displacements, S · (Y − X)).
#[derive(Debug, Clone)]
pub struct RbfNetwork {
    pub centers: Vec<DVec3>,
    pub widths: Vec<f64>,
    pub options: RbfOptions,
    /// (#K [+4]) × #K.
    solve: DMatrix<f64>,
}

impl RbfNetwork {
    /// Sets up the networks for `centers` (#K, prototype frame).
    ///
    /// # Errors
    /// [`RbfError`] for fewer than 4 centres, coincident centres, or a singular system.
    pub fn new(centers: &[DVec3], options: RbfOptions) -> Result<RbfNetwork, RbfError> {
        let k = centers.len();
        if k < 4 {
            return Err(RbfError::TooFewCentres { need: 4, got: k });
        }
        let mut widths = vec![f64::INFINITY; k];
        for a in 0..k {
            for b in 0..k {
                if a != b {
                    let d = centers[a].distance(centers[b]);
                    if d == 0.0 {
                        return Err(RbfError::CoincidentCentres {
                            a: a.min(b),
                            b: a.max(b),
                        });
                    }
                    widths[a] = widths[a].min(d);
                }
            }
        }
        let h = DMatrix::from_fn(k, k, |j, c| basis(centers[j], centers[c], widths[c]));
        let mean_sq = h.iter().map(|x| x * x).sum::<f64>() / k as f64;
        let lambda = options.lambda * mean_sq;
        let solve = if options.affine {
            // Smoothing-spline form: [H + λI, P; Pᵀ, 0] [W; A] = [Y; 0].
            let n = k + 4;
            let mut a = DMatrix::zeros(n, n);
            for j in 0..k {
                for c in 0..k {
                    a[(j, c)] = h[(j, c)] + if j == c { lambda.sqrt() } else { 0.0 };
                }
                let p = [1.0, centers[j].x, centers[j].y, centers[j].z];
                for (q, &pv) in p.iter().enumerate() {
                    a[(j, k + q)] = pv;
                    a[(k + q, j)] = pv;
                }
            }
            let inv = a.full_piv_lu().try_inverse().ok_or(RbfError::Singular)?;
            inv.columns(0, k).into_owned()
        } else {
            // Ridge least squares: W = (HᵀH + λI)⁻¹ Hᵀ Y.
            let hth = h.transpose() * &h + DMatrix::identity(k, k) * lambda;
            let chol = hth.cholesky().ok_or(RbfError::Singular)?;
            chol.solve(&h.transpose())
        };
        Ok(RbfNetwork {
            centers: centers.to_vec(),
            widths,
            options,
            solve,
        })
    }

    pub fn len(&self) -> usize {
        self.centers.len()
    }

    pub fn is_empty(&self) -> bool {
        self.centers.is_empty()
    }

    /// The basis row of point `p`: h_1(p)..h_K(p), then 1, x, y, z with the affine term.
    pub fn basis_row(&self, p: DVec3) -> Vec<f64> {
        let mut row: Vec<f64> = self
            .centers
            .iter()
            .zip(&self.widths)
            .map(|(c, &s)| basis(p, *c, s))
            .collect();
        if self.options.affine {
            row.extend([1.0, p.x, p.y, p.z]);
        }
        row
    }

    /// Where the networks trained on target points `y` (#K) send prototype point `p`.
    pub fn map_point(&self, p: DVec3, y: &[DVec3]) -> DVec3 {
        let row = self.basis_row(p);
        let mut out = if self.options.displacement {
            p
        } else {
            DVec3::ZERO
        };
        for (k, yk) in y.iter().enumerate() {
            let target = if self.options.displacement {
                *yk - self.centers[k]
            } else {
                *yk
            };
            let coef: f64 = (0..row.len()).map(|r| row[r] * self.solve[(r, k)]).sum();
            out += coef * target;
        }
        out
    }
}

/// The multiquadric h(p) = sqrt(|p − c|² + s²).
fn basis(p: DVec3, c: DVec3, s: f64) -> f64 {
    (p.distance_squared(c) + s * s).sqrt()
}

/// `morphed_v = Σ_k M[v][k] · Y_k + B_v` for every prototype vertex: the linear morph
/// operator, built once per prototype and options.
#[derive(Debug, Clone)]
pub struct MorphOperator {
    /// #V × #K, row-major.
    pub m: Vec<f64>,
    /// #V offsets (zero unless interpolating displacements).
    pub offset: Vec<DVec3>,
    pub vertices: usize,
    pub centers: usize,
}

impl MorphOperator {
    /// M = Φ S for the prototype's `vertices` (#V, prototype frame); for displacements
    /// B = X − M·X_c.
    pub fn new(network: &RbfNetwork, vertices: &[DVec3]) -> MorphOperator {
        let k = network.len();
        let mut m = vec![0.0; vertices.len() * k];
        let s = &network.solve;
        for (v, p) in vertices.iter().enumerate() {
            let row = network.basis_row(*p);
            for c in 0..k {
                m[v * k + c] = (0..row.len()).map(|r| row[r] * s[(r, c)]).sum();
            }
        }
        let offset = if network.options.displacement {
            vertices
                .iter()
                .enumerate()
                .map(|(v, p)| {
                    *p - (0..k)
                        .map(|c| m[v * k + c] * network.centers[c])
                        .sum::<DVec3>()
                })
                .collect()
        } else {
            vec![DVec3::ZERO; vertices.len()]
        };
        MorphOperator {
            m,
            offset,
            vertices: vertices.len(),
            centers: k,
        }
    }

    /// The morphed vertices for target feature points `y` (#K).
    pub fn apply(&self, y: &[DVec3]) -> Vec<DVec3> {
        assert_eq!(y.len(), self.centers, "one target point per feature point");
        (0..self.vertices)
            .map(|v| {
                let row = &self.m[v * self.centers..(v + 1) * self.centers];
                self.offset[v] + row.iter().zip(y).map(|(c, p)| *c * *p).sum::<DVec3>()
            })
            .collect()
    }

    /// Splits off the columns of `fixed` feature points with their values, leaving the
    /// operator of the free ones: what the GA evaluates per candidate.
    pub fn reduce(&self, fixed: &[(usize, DVec3)]) -> ReducedMorph {
        let free: Vec<usize> = (0..self.centers)
            .filter(|c| !fixed.iter().any(|f| f.0 == *c))
            .collect();
        let kf = free.len();
        let mut m = vec![0.0; self.vertices * kf];
        let mut base = self.offset.clone();
        for v in 0..self.vertices {
            let row = &self.m[v * self.centers..(v + 1) * self.centers];
            for (j, &c) in free.iter().enumerate() {
                m[v * kf + j] = row[c];
            }
            for &(c, y) in fixed {
                base[v] += row[c] * y;
            }
        }
        ReducedMorph {
            m,
            base,
            free,
            vertices: self.vertices,
        }
    }
}

/// The morph as a function of the free feature points only:
/// `morphed_v = base_v + Σ_j m[v][j] · Y_free_j`.
#[derive(Debug, Clone)]
pub struct ReducedMorph {
    /// #V × #free, row-major.
    pub m: Vec<f64>,
    pub base: Vec<DVec3>,
    /// Feature point index of each free column.
    pub free: Vec<usize>,
    pub vertices: usize,
}

impl ReducedMorph {
    /// Morphed vertices into `out` (#V) for free points `y` (#free).
    pub fn apply_into(&self, y: &[DVec3], out: &mut [DVec3]) {
        let kf = self.free.len();
        for (v, o) in out.iter_mut().enumerate() {
            let row = &self.m[v * kf..(v + 1) * kf];
            let mut acc = self.base[v];
            for (c, p) in row.iter().zip(y) {
                acc += *c * *p;
            }
            *o = acc;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube_centers() -> Vec<DVec3> {
        let mut c = Vec::new();
        for i in 0..3 {
            for j in 0..3 {
                for k in 0..2 {
                    c.push(DVec3::new(
                        i as f64 * 2.0 - 2.0,
                        j as f64 * 1.5,
                        k as f64 * 3.0 + 0.3 * i as f64,
                    ));
                }
            }
        }
        c
    }

    #[test]
    fn widths_are_nearest_neighbour_distances() {
        let c = vec![
            DVec3::ZERO,
            DVec3::X,
            DVec3::new(3.0, 0.0, 0.0),
            DVec3::new(0.0, 5.0, 0.0),
        ];
        let n = RbfNetwork::new(&c, RbfOptions::default()).unwrap();
        assert_eq!(n.widths, vec![1.0, 1.0, 2.0, 5.0]);
    }

    #[test]
    fn with_a_tiny_ridge_the_network_interpolates_its_training_pairs() {
        let c = cube_centers();
        let y: Vec<DVec3> = c
            .iter()
            .map(|p| DVec3::new(p.x * 1.1 + 0.3 * p.y.sin(), p.y - 0.2 * p.z, p.z + 1.0))
            .collect();
        for options in [
            RbfOptions {
                lambda: 1e-12,
                ..Default::default()
            },
            RbfOptions {
                lambda: 1e-12,
                affine: true,
                displacement: false,
            },
            RbfOptions {
                lambda: 1e-12,
                affine: false,
                displacement: true,
            },
        ] {
            let n = RbfNetwork::new(&c, options).unwrap();
            let op = MorphOperator::new(&n, &c);
            let out = op.apply(&y);
            for (a, b) in out.iter().zip(&y) {
                assert!(a.distance(*b) < 1e-5, "{options:?}: {a} vs {b}");
            }
            // The operator and the network agree anywhere.
            let p = DVec3::new(0.7, 0.4, 1.9);
            let via_op = MorphOperator::new(&n, &[p]).apply(&y)[0];
            assert!(via_op.distance(n.map_point(p, &y)) < 1e-9);
        }
    }

    #[test]
    fn the_affine_and_displacement_variants_reproduce_what_they_promise() {
        let c = cube_centers();
        let probe = [DVec3::new(5.0, -3.0, 8.0), DVec3::new(-1.0, 0.7, 1.2)];
        // An affine map of the centres is reproduced everywhere with the affine term.
        let affine = |p: DVec3| {
            DVec3::new(
                1.2 * p.x + 0.1 * p.y + 2.0,
                0.9 * p.y - 1.0,
                p.z + 0.05 * p.x,
            )
        };
        let n = RbfNetwork::new(
            &c,
            RbfOptions {
                lambda: 1e-12,
                affine: true,
                displacement: false,
            },
        )
        .unwrap();
        let y: Vec<DVec3> = c.iter().map(|p| affine(*p)).collect();
        for p in probe {
            assert!(n.map_point(p, &y).distance(affine(p)) < 1e-6);
        }
        // The identity is reproduced everywhere when interpolating displacements, and
        // only at the centres without.
        let n = RbfNetwork::new(
            &c,
            RbfOptions {
                displacement: true,
                ..Default::default()
            },
        )
        .unwrap();
        for p in probe {
            assert!(n.map_point(p, &c).distance(p) < 1e-9);
        }
        let n = RbfNetwork::new(&c, RbfOptions::default()).unwrap();
        assert!(n.map_point(probe[0], &c).distance(probe[0]) > 1e-3);
    }

    #[test]
    fn reduced_operator_equals_the_full_one() {
        let c = cube_centers();
        let n = RbfNetwork::new(&c, RbfOptions::default()).unwrap();
        let verts: Vec<DVec3> = (0..20)
            .map(|i| DVec3::new(i as f64 * 0.2 - 2.0, (i as f64).sin(), 1.0))
            .collect();
        let op = MorphOperator::new(&n, &verts);
        let y: Vec<DVec3> = c.iter().map(|p| *p * 1.3 + DVec3::Y).collect();
        let fixed = vec![(0, y[0]), (5, y[5]), (17, y[17])];
        let red = op.reduce(&fixed);
        let free_y: Vec<DVec3> = red.free.iter().map(|&i| y[i]).collect();
        let mut out = vec![DVec3::ZERO; verts.len()];
        red.apply_into(&free_y, &mut out);
        for (a, b) in out.iter().zip(op.apply(&y)) {
            assert!(a.distance(b) < 1e-9);
        }
    }

    #[test]
    fn coincident_centres_are_refused() {
        let c = vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::X];
        assert!(matches!(
            RbfNetwork::new(&c, RbfOptions::default()),
            Err(RbfError::CoincidentCentres { a: 1, b: 3 })
        ));
    }
}

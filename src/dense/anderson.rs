//! Anderson acceleration of the dense stage's fixed-point iteration (Yao et al. 2020
//! accelerate non-rigid ICP the same way): each iteration maps the template's positions
//! to the solve's answer for their matches, x → G(x); instead of taking G(x) as the next
//! positions, take the combination of the last few answers whose residuals G(x) − x
//! cancel best, so a step reaches its fixed point in fewer matches and solves.

use glam::DVec3;
use nalgebra::{DMatrix, DVector};

/// The last `depth` iterates' answers and residuals, and what the next iterate is.
pub(super) struct Anderson {
    depth: usize,
    /// G(x_i) and f_i = G(x_i) − x_i of the iterations kept, oldest first.
    answers: Vec<Vec<DVec3>>,
    residuals: Vec<Vec<DVec3>>,
    /// The last residual's norm: an accelerated iterate whose residual comes out larger
    /// is not trusted, and the history starts again from the plain answer.
    last_norm: f64,
}

impl Anderson {
    /// No history; `depth` 0 takes every answer as it is.
    pub(super) fn new(depth: usize) -> Anderson {
        Anderson {
            depth,
            answers: Vec::new(),
            residuals: Vec::new(),
            last_norm: f64::INFINITY,
        }
    }

    /// The next positions after the solve answered `answer` for the positions
    /// `current`.
    pub(super) fn next(&mut self, current: &[DVec3], answer: Vec<DVec3>) -> Vec<DVec3> {
        if self.depth == 0 {
            return answer;
        }
        let residual: Vec<DVec3> = answer.iter().zip(current).map(|(g, x)| *g - *x).collect();
        let norm = residual
            .iter()
            .map(|r| r.length_squared())
            .sum::<f64>()
            .sqrt();
        if norm > self.last_norm {
            // The combination overshot: start again from the plain answer.
            self.answers.clear();
            self.residuals.clear();
        }
        self.last_norm = norm;
        self.answers.push(answer);
        self.residuals.push(residual);
        if self.answers.len() > self.depth + 1 {
            self.answers.remove(0);
            self.residuals.remove(0);
        }
        let k = self.answers.len() - 1;
        let latest = self.answers[k].clone();
        if k == 0 {
            return latest;
        }
        // Least squares over the differences of consecutive residuals: γ minimising
        // |f_k − ΔF γ|, then x = G_k − ΔG γ.
        let n = latest.len();
        let mut df = DMatrix::<f64>::zeros(3 * n, k);
        for j in 0..k {
            for (i, (a, b)) in self.residuals[j + 1]
                .iter()
                .zip(&self.residuals[j])
                .enumerate()
            {
                let d = *a - *b;
                df[(3 * i, j)] = d.x;
                df[(3 * i + 1, j)] = d.y;
                df[(3 * i + 2, j)] = d.z;
            }
        }
        let f = &self.residuals[k];
        let fk = DVector::<f64>::from_iterator(3 * n, f.iter().flat_map(|r| r.to_array()));
        let mut normal = df.transpose() * &df;
        // A small ridge keeps nearly equal differences from blowing γ up.
        let scale = normal.diagonal().max().max(f64::MIN_POSITIVE);
        for j in 0..k {
            normal[(j, j)] += 1e-10 * scale;
        }
        let Some(gamma) = normal.cholesky().map(|c| c.solve(&(df.transpose() * fk))) else {
            return latest;
        };
        let mut x = latest;
        for j in 0..k {
            let g = gamma[j];
            for (xi, (a, b)) in x
                .iter_mut()
                .zip(self.answers[j + 1].iter().zip(&self.answers[j]))
            {
                *xi -= g * (*a - *b);
            }
        }
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A linear contraction with 41 rates from 0.5 to 0.95: the plain iteration needs
    /// hundreds of steps to come within 1e-9 of the fixed point, the accelerated one a
    /// fraction of them, and both reach the same point.
    #[test]
    fn reaches_a_contractions_fixed_point_in_far_fewer_iterations() {
        let n = 40;
        let map = |x: &[DVec3]| -> Vec<DVec3> {
            (x.iter().enumerate())
                .map(|(i, p)| {
                    let rate = 0.5 + 0.45 * i as f64 / (n - 1) as f64;
                    let c = DVec3::new(i as f64, 1.0, -0.5 * i as f64);
                    DVec3::new(rate * p.x, 0.7 * p.y + 0.2 * p.z, rate * p.z) + c
                })
                .collect()
        };
        let solve = |depth: usize| -> (usize, Vec<DVec3>) {
            let mut x = vec![DVec3::ZERO; n];
            let mut aa = Anderson::new(depth);
            for k in 1..=2000 {
                let g = map(&x);
                let moved = g
                    .iter()
                    .zip(&x)
                    .map(|(a, b)| a.distance(*b))
                    .fold(0.0, f64::max);
                if moved < 1e-9 {
                    return (k, g);
                }
                x = aa.next(&x, g);
            }
            (usize::MAX, x)
        };
        let (plain, at) = solve(0);
        let (fast, fast_at) = solve(4);
        assert!(plain > 300, "plain iteration took {plain}");
        assert!(3 * fast < plain, "accelerated took {fast} against {plain}");
        let gap = at
            .iter()
            .zip(&fast_at)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f64::max);
        assert!(gap < 1e-6, "fixed points {gap} apart");
    }
}

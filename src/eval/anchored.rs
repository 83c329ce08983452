//! E plus a pull towards the initial guess (beyond the paper). E measures the gap
//! between the surfaces along rays, so a feature point can slide along the target
//! surface at almost no cost in E while the correspondence it carries drifts; a small
//! quadratic pull to where the detected pairs put each point makes a slide pay for
//! itself in E.

use glam::DVec3;

use super::{EvalError, Evaluator};

/// `inner`'s E + `weight` · Σ |y − anchor|².
pub struct Anchored {
    pub inner: Box<dyn Evaluator>,
    pub anchor: Vec<DVec3>,
    /// Frame units⁻² × E units.
    pub weight: f64,
}

impl Evaluator for Anchored {
    fn evaluate(&mut self, population: &[Vec<DVec3>]) -> Result<Vec<f64>, EvalError> {
        let mut e = self.inner.evaluate(population)?;
        if self.weight > 0.0 {
            for (err, cand) in e.iter_mut().zip(population) {
                *err += self.weight
                    * cand
                        .iter()
                        .zip(&self.anchor)
                        .map(|(p, a)| p.distance_squared(*a))
                        .sum::<f64>();
            }
        }
        Ok(e)
    }

    fn describe(&self) -> String {
        self.inner.describe()
    }
}

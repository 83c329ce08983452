//! Evaluating a whole population at once: the [`Evaluator`] trait the GA calls (a
//! population of feature-point sets in, one error E per candidate out), and its
//! multi-threaded CPU implementation. The GPU one implements the same trait.

mod anchored;
mod backend;
mod cpu;
mod race;

pub use anchored::Anchored;
pub use backend::{Backend, BackendChoice, RACE_MIN_GENERATIONS};
pub(crate) use cpu::CHUNK;
pub use cpu::CpuEvaluator;
pub use race::Race;

use glam::DVec3;

/// Why a population could not be evaluated.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("candidate {candidate} has {got} points, the evaluator expects {expected}")]
    WrongSize {
        candidate: usize,
        got: usize,
        expected: usize,
    },
    #[error("candidate {candidate} has a non-finite coordinate")]
    NonFinite { candidate: usize },
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
}

/// Computes E for every candidate of a population. Each candidate is the set of free
/// (non-detected) feature points, in the target's frame, in the order the evaluator was
/// built with.
pub trait Evaluator {
    /// E per candidate, in order.
    ///
    /// # Errors
    /// [`EvalError`] for a malformed candidate or a device failure.
    fn evaluate(&mut self, population: &[Vec<DVec3>]) -> Result<Vec<f64>, EvalError>;

    /// What runs the evaluation, for reports (e.g. "cpu, 2 threads").
    fn describe(&self) -> String;
}

/// Checks sizes and finiteness before any work.
pub(crate) fn check_population(
    population: &[Vec<DVec3>],
    expected: usize,
) -> Result<(), EvalError> {
    for (c, cand) in population.iter().enumerate() {
        if cand.len() != expected {
            return Err(EvalError::WrongSize {
                candidate: c,
                got: cand.len(),
                expected,
            });
        }
        if !cand.iter().all(|p| p.is_finite()) {
            return Err(EvalError::NonFinite { candidate: c });
        }
    }
    Ok(())
}

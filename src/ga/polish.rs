//! A deterministic local search after the GA (beyond the paper): compass search from
//! the GA's best, every point tried a step each way along each axis in one population,
//! so it runs on the same evaluator as the GA.
//!
//! The GA stops somewhere in the basin it found, not at its floor. Walking down to the
//! floor lowers the objective by 0.4–11% on the ICT targets and removes the worst fits
//! (`identity_04` 2.65 → 2.39 mm face error); it does not take out the spread between
//! seeds, which lands the GA in different basins.

use glam::DVec3;

use super::GaProblem;
use crate::eval::{EvalError, Evaluator};

/// How far the polish may go.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolishParams {
    /// Most rounds (populations evaluated); 0 turns the polish off.
    pub rounds: usize,
    /// First step, frame units; halved whenever no move helps.
    pub step: f64,
    /// Smallest step tried, frame units.
    pub min_step: f64,
    /// Keep every point inside the cube of this side around its initial position, as
    /// the GA does.
    pub cube_side: f64,
    /// Project every tried point onto the target (the GA's `evaluate` and `replace`
    /// modes evaluate projected points).
    pub project: bool,
    /// Stop starting rounds after this many seconds.
    pub time_limit: Option<f64>,
}

/// What the polish did.
#[derive(Debug, Clone, PartialEq)]
pub struct PolishResult {
    pub best: Vec<DVec3>,
    pub best_error: f64,
    pub rounds: usize,
    pub evaluations: usize,
}

/// Compass search from `start` (error `start_error`): each round evaluates, for every
/// point, a step of `step` along ±x, ±y, ±z; then the combination of every point's best
/// improving move. It keeps the better of that combination and the best single move,
/// and halves the step when nothing improves, until the step is below `min_step` or the
/// rounds run out. The error never rises.
///
/// # Errors
/// The evaluator's errors.
pub fn polish(
    problem: &GaProblem,
    params: &PolishParams,
    start: Vec<DVec3>,
    start_error: f64,
    evaluator: &mut dyn Evaluator,
) -> Result<PolishResult, EvalError> {
    let half = 0.5 * params.cube_side;
    let place = |j: usize, p: DVec3| -> DVec3 {
        let c = problem.initial[j];
        let p = c + (p - c).clamp(DVec3::splat(-half), DVec3::splat(half));
        if params.project {
            (problem.project)(p)
        } else {
            p
        }
    };
    let dirs = [
        DVec3::X,
        DVec3::NEG_X,
        DVec3::Y,
        DVec3::NEG_Y,
        DVec3::Z,
        DVec3::NEG_Z,
    ];
    let mut best = start;
    let mut best_error = start_error;
    let mut step = params.step;
    let mut rounds = 0;
    let mut evaluations = 0;
    let started = std::time::Instant::now();
    let out_of_time = || {
        params
            .time_limit
            .is_some_and(|t| started.elapsed().as_secs_f64() >= t)
    };
    while rounds < params.rounds && step >= params.min_step && !best.is_empty() && !out_of_time() {
        rounds += 1;
        let mut moves: Vec<(usize, DVec3)> = Vec::with_capacity(best.len() * dirs.len());
        let mut population: Vec<Vec<DVec3>> = Vec::with_capacity(best.len() * dirs.len() + 1);
        for j in 0..best.len() {
            for d in dirs {
                let p = place(j, best[j] + step * d);
                if p == best[j] {
                    continue;
                }
                let mut cand = best.clone();
                cand[j] = p;
                moves.push((j, p));
                population.push(cand);
            }
        }
        // Every point's best improving move, combined.
        let errors = evaluator.evaluate(&population)?;
        evaluations += population.len();
        let mut per_point: Vec<Option<(f64, DVec3)>> = vec![None; best.len()];
        for (&(j, p), &e) in moves.iter().zip(&errors) {
            if e < best_error && per_point[j].is_none_or(|(pe, _)| e < pe) {
                per_point[j] = Some((e, p));
            }
        }
        let Some(single) = (0..errors.len()).min_by(|&a, &b| errors[a].total_cmp(&errors[b]))
        else {
            break;
        };
        if errors[single] >= best_error {
            step *= 0.5;
            continue;
        }
        let mut combined = best.clone();
        for (j, m) in per_point.iter().enumerate() {
            if let Some((_, p)) = m {
                combined[j] = *p;
            }
        }
        let combined_error = evaluator.evaluate(std::slice::from_ref(&combined))?[0];
        evaluations += 1;
        if combined_error < errors[single] {
            best = combined;
            best_error = combined_error;
        } else {
            best = population.swap_remove(single);
            best_error = errors[single];
        }
    }
    Ok(PolishResult {
        best,
        best_error,
        rounds,
        evaluations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A separable bowl with its floor at `floor`.
    struct Bowl {
        floor: Vec<DVec3>,
    }

    impl Evaluator for Bowl {
        fn evaluate(&mut self, population: &[Vec<DVec3>]) -> Result<Vec<f64>, EvalError> {
            Ok(population
                .iter()
                .map(|c| {
                    c.iter()
                        .zip(&self.floor)
                        .map(|(p, f)| p.distance_squared(*f))
                        .sum()
                })
                .collect())
        }

        fn describe(&self) -> String {
            "bowl".into()
        }
    }

    fn identity(p: DVec3) -> DVec3 {
        p
    }

    #[test]
    fn walks_down_to_the_floor_and_never_rises() {
        let floor = vec![DVec3::new(0.3, -0.2, 0.1), DVec3::new(-0.4, 0.25, 0.0)];
        let problem = GaProblem {
            initial: vec![DVec3::ZERO; 2],
            cube_side: 2.0,
            project: &identity,
        };
        let params = PolishParams {
            rounds: 500,
            step: 0.25,
            min_step: 1e-4,
            cube_side: 2.0,
            project: false,
            time_limit: None,
        };
        let mut bowl = Bowl {
            floor: floor.clone(),
        };
        let start = vec![DVec3::ZERO; 2];
        let e0 = bowl.evaluate(std::slice::from_ref(&start)).unwrap()[0];
        let r = polish(&problem, &params, start, e0, &mut bowl).unwrap();
        for (p, f) in r.best.iter().zip(&floor) {
            assert!(p.distance(*f) < 2e-4, "{p} vs {f}");
        }
        assert!(r.best_error < 1e-7 && r.best_error <= e0);
        // Restarted from its own answer it does not get worse.
        let again = polish(&problem, &params, r.best.clone(), r.best_error, &mut bowl).unwrap();
        assert!(again.best_error <= r.best_error);
    }

    #[test]
    fn stays_inside_the_cube() {
        let floor = vec![DVec3::new(5.0, 0.0, 0.0)];
        let problem = GaProblem {
            initial: vec![DVec3::ZERO],
            cube_side: 1.0,
            project: &identity,
        };
        let params = PolishParams {
            rounds: 100,
            step: 0.3,
            min_step: 1e-3,
            cube_side: 1.0,
            project: false,
            time_limit: None,
        };
        let mut bowl = Bowl { floor };
        let r = polish(&problem, &params, vec![DVec3::ZERO], 25.0, &mut bowl).unwrap();
        assert!((r.best[0].x - 0.5).abs() < 1e-12, "{}", r.best[0]);
        assert!(r.best[0].y == 0.0 && r.best[0].z == 0.0);
    }
}

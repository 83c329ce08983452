//! The generation loop.

use std::time::Instant;

use glam::DVec3;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use super::{Codec, crossover, mutate, select};
use crate::eval::{EvalError, Evaluator};

/// How parents are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Selection {
    /// Fitness-proportional (the paper).
    Roulette,
    /// Best of three drawn at random.
    Tournament,
}

/// The paper's projection operator (§5 "Additional Operation").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Projection {
    /// Solutions are replaced by their projections onto the target: fast, gets stuck.
    Replace,
    /// Projections are used only to compute E and for the final answer: slower, better.
    Evaluate,
    /// No projection.
    None,
}

/// GA parameters; `Default` gives the paper's choices where it makes them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GaParams {
    pub population: usize,
    pub generations: usize,
    /// Bits per coordinate (paper: 5–10 work best).
    pub bits: usize,
    /// Cube side around each initial point, in skull breadths.
    pub cube: f64,
    pub selection: Selection,
    /// Cut points of the multi-point crossover.
    pub crossover_points: usize,
    /// Probability that a pair of parents is crossed.
    pub crossover_rate: f64,
    /// The mutation rate (probability that an offspring is mutated) starts at
    /// `mutation_min` and moves by `mutation_step` within [min, max].
    pub mutation_min: f64,
    pub mutation_max: f64,
    pub mutation_step: f64,
    /// Expected bit flips in a mutated offspring.
    pub flips_per_mutation: f64,
    /// Keep the best solution unchanged into the next generation.
    pub elitism: bool,
    pub projection: Projection,
    /// Stop after this many generations without improvement of the best E.
    pub stagnation: usize,
    /// Stop after this many seconds.
    pub time_limit: Option<f64>,
    pub seed: u64,
}

impl Default for GaParams {
    fn default() -> Self {
        GaParams {
            population: 128,
            // Chosen on the held-out tune set (docs/ga-stage.md, "The fit's budget"):
            // from 200 generations and 40 polish rounds (42.6k evaluations) down to 25
            // and 5 (5.4k) the GA's morph stayed within 0.04 mm and the fit to the
            // digit; 50 keeps a margin.
            generations: 50,
            bits: 8,
            cube: 0.05,
            selection: Selection::Tournament,
            crossover_points: 4,
            crossover_rate: 0.9,
            mutation_min: 0.3,
            mutation_max: 0.5,
            mutation_step: 0.02,
            flips_per_mutation: 4.0,
            elitism: true,
            projection: Projection::Evaluate,
            stagnation: 40,
            time_limit: None,
            seed: 1,
        }
    }
}

/// What the GA searches: the free points' initial positions and cube side, and the
/// projection onto the target.
pub struct GaProblem<'a> {
    pub initial: Vec<DVec3>,
    /// Cube side L in frame units.
    pub cube_side: f64,
    pub project: &'a (dyn Fn(DVec3) -> DVec3 + Sync),
}

/// One generation's numbers (convergence.csv rows).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GenerationStats {
    pub generation: usize,
    pub best: f64,
    pub mean: f64,
    pub mutation_rate: f64,
    pub evaluations: usize,
    pub elapsed_s: f64,
}

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    Generations,
    Stagnation,
    TimeLimit,
}

/// The GA's answer.
#[derive(Debug, Clone)]
pub struct GaResult {
    /// The best free points, projected if the mode projects.
    pub best: Vec<DVec3>,
    pub best_error: f64,
    /// E of the initial guess.
    pub initial_error: f64,
    pub history: Vec<GenerationStats>,
    pub stop: StopReason,
    pub evaluations: usize,
}

/// Runs the GA; `on_generation` sees each generation's statistics as it ends.
///
/// # Errors
/// The evaluator's errors.
pub fn run_ga(
    problem: &GaProblem,
    params: &GaParams,
    evaluator: &mut dyn Evaluator,
    on_generation: &mut dyn FnMut(&GenerationStats),
) -> Result<GaResult, EvalError> {
    let start = Instant::now();
    let mut rng = rand::rngs::StdRng::seed_from_u64(params.seed);
    let codec = Codec {
        centers: problem.initial.clone(),
        side: problem.cube_side,
        bits: params.bits,
    };
    let len = codec.len();
    let pop_size = params.population.max(2);
    let project_all =
        |pts: Vec<DVec3>| -> Vec<DVec3> { pts.into_iter().map(|p| (problem.project)(p)).collect() };
    // What gets evaluated for a chromosome, and (replace mode) the chromosome itself.
    let express = |bits: &mut Vec<u8>| -> Vec<DVec3> {
        let pts = codec.decode(bits);
        match params.projection {
            Projection::None => pts,
            Projection::Evaluate => project_all(pts),
            Projection::Replace => {
                let projected = project_all(pts);
                *bits = codec.encode(&projected);
                codec.decode(bits)
            }
        }
    };

    // The initial guess itself, then random chromosomes.
    let mut population: Vec<Vec<u8>> = Vec::with_capacity(pop_size);
    population.push(codec.encode(&problem.initial));
    while population.len() < pop_size {
        population.push((0..len).map(|_| rng.random_range(0..2u8)).collect());
    }
    let mut points: Vec<Vec<DVec3>> = population.iter_mut().map(&express).collect();
    let mut errors = evaluator.evaluate(&points)?;
    let mut evaluations = pop_size;
    let initial_error = errors[0];

    let mut best_i = argmin(&errors);
    let mut best = (
        population[best_i].clone(),
        points[best_i].clone(),
        errors[best_i],
    );
    let mut rate = params.mutation_min;
    let mut since_improvement = 0;
    let mut history = Vec::new();
    let per_bit = (params.flips_per_mutation / len.max(1) as f64).min(1.0);
    let tournament = match params.selection {
        Selection::Roulette => 0,
        Selection::Tournament => 3,
    };
    let mut record = |g: usize,
                      errors: &[f64],
                      rate: f64,
                      evaluations: usize,
                      best_e: f64,
                      history: &mut Vec<GenerationStats>| {
        let s = GenerationStats {
            generation: g,
            best: best_e,
            mean: errors.iter().sum::<f64>() / errors.len() as f64,
            mutation_rate: rate,
            evaluations,
            elapsed_s: start.elapsed().as_secs_f64(),
        };
        on_generation(&s);
        history.push(s);
    };
    record(0, &errors, rate, evaluations, best.2, &mut history);

    let mut stop = StopReason::Generations;
    for g in 1..=params.generations {
        if params
            .time_limit
            .is_some_and(|t| start.elapsed().as_secs_f64() >= t)
        {
            stop = StopReason::TimeLimit;
            break;
        }
        let fitness: Vec<f64> = errors.iter().map(|&e| 1.0 / e.max(1e-300)).collect();
        let mut next: Vec<Vec<u8>> = Vec::with_capacity(pop_size);
        if params.elitism {
            next.push(best.0.clone());
        }
        while next.len() < pop_size {
            let mut a = population[select(&fitness, tournament, &mut rng)].clone();
            let mut b = population[select(&fitness, tournament, &mut rng)].clone();
            if rng.random::<f64>() < params.crossover_rate {
                crossover(&mut a, &mut b, params.crossover_points, &mut rng);
            }
            for child in [a, b] {
                if next.len() == pop_size {
                    break;
                }
                let mut child = child;
                if rng.random::<f64>() < rate {
                    mutate(&mut child, per_bit, &mut rng);
                }
                next.push(child);
            }
        }
        population = next;
        points = population.iter_mut().map(&express).collect();
        errors = evaluator.evaluate(&points)?;
        evaluations += pop_size;
        best_i = argmin(&errors);
        let improved = errors[best_i] < best.2 * (1.0 - 1e-12);
        if improved {
            best = (
                population[best_i].clone(),
                points[best_i].clone(),
                errors[best_i],
            );
            since_improvement = 0;
            rate = (rate - params.mutation_step).max(params.mutation_min);
        } else {
            since_improvement += 1;
            rate = (rate + params.mutation_step).min(params.mutation_max);
        }
        record(g, &errors, rate, evaluations, best.2, &mut history);
        if since_improvement >= params.stagnation {
            stop = StopReason::Stagnation;
            break;
        }
    }
    Ok(GaResult {
        best: best.1,
        best_error: best.2,
        initial_error,
        history,
        stop,
        evaluations,
    })
}

fn argmin(v: &[f64]) -> usize {
    (0..v.len())
        .min_by(|&a, &b| v[a].total_cmp(&v[b]))
        .expect("non-empty population")
}

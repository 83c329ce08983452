//! The genetic algorithm of paper §5 (DESIGN §3 "GA"): binary chromosomes of the free
//! feature points inside cubes around their initial positions, roulette or tournament
//! selection on fitness 1/E, multi-point crossover, a mutation rate adapted between 0.3
//! and 0.5 (the probability that an offspring is mutated), elitism, the two projection
//! modes, and stopping on generations, stagnation or time. One seed drives every random
//! choice. The loop is generic over [`crate::eval::Evaluator`] and never names a device.

mod chromosome;
mod operators;
mod polish;
mod run;

pub use chromosome::Codec;
pub use operators::{crossover, mutate, select};
pub use polish::{PolishParams, PolishResult, polish};
pub use run::{
    GaParams, GaProblem, GaResult, GenerationStats, Projection, Selection, StopReason, run_ga,
};

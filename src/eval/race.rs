//! `--backend auto` on a software adapter (lavapipe, running on the same cores as the
//! CPU evaluator): which of the two is faster depends on the head and the machine, so
//! the first generations are evaluated by both, and the faster evaluates the rest.
//! The CPU's answers are returned while racing (f64, the reference), so a race never
//! changes a fit's result.

use std::time::Instant;

use glam::DVec3;

use super::{EvalError, Evaluator};

/// Evaluations both evaluators make: the first warms each up (threads, pipelines, first
/// submits) and is not timed; the rest are.
pub const RACE_ROUNDS: usize = 3;

/// Two evaluators of one fit, raced on its first generations.
pub struct Race {
    cpu: Box<dyn Evaluator>,
    gpu: Box<dyn Evaluator>,
    round: usize,
    /// Seconds and candidates timed on each (after the warm-up round).
    cpu_time: f64,
    gpu_time: f64,
    candidates: usize,
    /// Set after the race: whether the CPU won.
    cpu_won: Option<bool>,
}

impl Race {
    pub fn new(cpu: Box<dyn Evaluator>, gpu: Box<dyn Evaluator>) -> Race {
        Race {
            cpu,
            gpu,
            round: 0,
            cpu_time: 0.0,
            gpu_time: 0.0,
            candidates: 0,
            cpu_won: None,
        }
    }

    /// Candidates per second each measured, (CPU, GPU), once timed rounds ran.
    pub fn rates(&self) -> Option<(f64, f64)> {
        (self.candidates > 0 && self.cpu_time > 0.0 && self.gpu_time > 0.0).then(|| {
            let n = self.candidates as f64;
            (n / self.cpu_time, n / self.gpu_time)
        })
    }
}

impl Evaluator for Race {
    fn evaluate(&mut self, population: &[Vec<DVec3>]) -> Result<Vec<f64>, EvalError> {
        match self.cpu_won {
            Some(true) => return self.cpu.evaluate(population),
            Some(false) => return self.gpu.evaluate(population),
            None => {}
        }
        let start = Instant::now();
        let errors = self.cpu.evaluate(population)?;
        let cpu = start.elapsed().as_secs_f64();
        let start = Instant::now();
        self.gpu.evaluate(population)?;
        let gpu = start.elapsed().as_secs_f64();
        if self.round > 0 {
            self.cpu_time += cpu;
            self.gpu_time += gpu;
            self.candidates += population.len();
        }
        self.round += 1;
        if self.round == RACE_ROUNDS {
            self.cpu_won = Some(self.cpu_time <= self.gpu_time);
        }
        Ok(errors)
    }

    fn describe(&self) -> String {
        // Undecided counts as the CPU's: it answers while racing.
        let cpu_won = self.cpu_won != Some(false);
        let (winner, loser) = if cpu_won {
            (&self.cpu, &self.gpu)
        } else {
            (&self.gpu, &self.cpu)
        };
        match self.rates() {
            Some((c, g)) => {
                let (w, l) = if cpu_won { (c, g) } else { (g, c) };
                format!(
                    "{} (auto: {w:.0} candidates/s against {l:.0} on {}, timed on generations 2-{RACE_ROUNDS})",
                    winner.describe(),
                    loser.describe()
                )
            }
            None => format!(
                "{} (auto: raced against {}; too few generations to time)",
                winner.describe(),
                loser.describe()
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An evaluator that sleeps `delay` per call and answers `value` per candidate.
    struct Fake {
        delay: std::time::Duration,
        value: f64,
        calls: usize,
    }

    impl Evaluator for Fake {
        fn evaluate(&mut self, population: &[Vec<DVec3>]) -> Result<Vec<f64>, EvalError> {
            std::thread::sleep(self.delay);
            self.calls += 1;
            Ok(vec![self.value; population.len()])
        }
        fn describe(&self) -> String {
            format!("fake {}", self.value)
        }
    }

    fn fake(ms: u64, value: f64) -> Box<dyn Evaluator> {
        Box::new(Fake {
            delay: std::time::Duration::from_millis(ms),
            value,
            calls: 0,
        })
    }

    #[test]
    fn the_faster_evaluator_wins_and_the_cpu_answers_while_racing() {
        let population = vec![vec![DVec3::ZERO]; 4];
        for (cpu_ms, gpu_ms, cpu_wins) in [(1, 30, true), (30, 1, false)] {
            let mut race = Race::new(fake(cpu_ms, 1.0), fake(gpu_ms, 2.0));
            for round in 0..RACE_ROUNDS {
                assert_eq!(
                    race.evaluate(&population).unwrap(),
                    vec![1.0; 4],
                    "round {round}"
                );
            }
            let after = race.evaluate(&population).unwrap()[0];
            assert_eq!(after, if cpu_wins { 1.0 } else { 2.0 });
            let d = race.describe();
            let winner = if cpu_wins {
                "fake 1 (auto"
            } else {
                "fake 2 (auto"
            };
            assert!(d.starts_with(winner), "{d}");
            let (c, g) = race.rates().unwrap();
            assert_eq!(c > g, cpu_wins, "{c} vs {g}");
        }
    }
}

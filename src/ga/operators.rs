//! Selection, multi-point crossover and mutation.

use rand::Rng;
use rand::seq::index::sample;

/// Index of a parent chosen by roulette on `fitness` (positive), or by a tournament of
/// `tournament` candidates when that is > 0.
pub fn select(fitness: &[f64], tournament: usize, rng: &mut impl Rng) -> usize {
    if tournament > 0 {
        let mut best = rng.random_range(0..fitness.len());
        for _ in 1..tournament {
            let c = rng.random_range(0..fitness.len());
            if fitness[c] > fitness[best] {
                best = c;
            }
        }
        return best;
    }
    let total: f64 = fitness.iter().sum();
    let mut x = rng.random::<f64>() * total;
    for (i, f) in fitness.iter().enumerate() {
        if x < *f {
            return i;
        }
        x -= f;
    }
    fitness.len() - 1
}

/// Multi-point crossover (paper Fig. 6): `points` distinct cut positions in 1..len,
/// sorted; the segments between successive cuts are exchanged alternately, the first
/// segment (before the first cut) is not.
pub fn crossover(a: &mut [u8], b: &mut [u8], points: usize, rng: &mut impl Rng) {
    let len = a.len();
    if len < 2 || points == 0 {
        return;
    }
    let k = points.min(len - 1);
    let mut cuts: Vec<usize> = sample(rng, len - 1, k).into_iter().map(|c| c + 1).collect();
    cuts.sort_unstable();
    cuts.push(len);
    for (s, w) in cuts.windows(2).enumerate() {
        if s % 2 == 0 {
            for i in w[0]..w[1] {
                std::mem::swap(&mut a[i], &mut b[i]);
            }
        }
    }
}

/// Flips each bit with probability `per_bit`; returns how many flipped.
pub fn mutate(bits: &mut [u8], per_bit: f64, rng: &mut impl Rng) -> usize {
    let mut flipped = 0;
    for b in bits.iter_mut() {
        if rng.random::<f64>() < per_bit {
            *b ^= 1;
            flipped += 1;
        }
    }
    flipped
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn crossover_keeps_the_first_segment_and_alternates() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        for points in 1..6 {
            let mut a = vec![0u8; 40];
            let mut b = vec![1u8; 40];
            crossover(&mut a, &mut b, points, &mut rng);
            // Complementary children, first bit kept, exactly `points` switches.
            assert!(a.iter().zip(&b).all(|(x, y)| x + y == 1));
            assert_eq!(a[0], 0);
            let switches = a.windows(2).filter(|w| w[0] != w[1]).count();
            assert_eq!(switches, points);
        }
    }

    #[test]
    fn roulette_follows_fitness_and_tournaments_prefer_the_fit() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let f = [1.0, 3.0, 0.0, 6.0];
        let mut counts = [0usize; 4];
        for _ in 0..100_000 {
            counts[select(&f, 0, &mut rng)] += 1;
        }
        assert_eq!(counts[2], 0);
        assert!(
            (counts[3] as f64 / 100_000.0 - 0.6).abs() < 0.01,
            "{counts:?}"
        );
        assert!((counts[0] as f64 / 100_000.0 - 0.1).abs() < 0.01);
        let mut t = [0usize; 4];
        for _ in 0..10_000 {
            t[select(&f, 3, &mut rng)] += 1;
        }
        assert!(t[3] > t[1] && t[1] > t[0] && t[0] > t[2]);
    }

    #[test]
    fn mutation_flips_about_the_expected_number() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let mut bits = vec![0u8; 10_000];
        let n = mutate(&mut bits, 0.01, &mut rng);
        assert_eq!(bits.iter().filter(|&&b| b == 1).count(), n);
        assert!((80..120).contains(&n), "{n}");
    }
}

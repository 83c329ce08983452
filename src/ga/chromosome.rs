//! Chromosomes (paper §5 "The Chromosome"): each coordinate of each free feature point
//! is an n-bit integer c, p = c / (2ⁿ − 1) in [0, 1], v = Rmin + p (Rmax − Rmin), with
//! [Rmin, Rmax] the cube of side L centred on the initial point.

use glam::DVec3;

/// Encodes and decodes the free feature points of one fit.
#[derive(Debug, Clone)]
pub struct Codec {
    /// Cube centres (the initial points), #free.
    pub centers: Vec<DVec3>,
    /// Cube side L (frame units).
    pub side: f64,
    /// Bits per coordinate n.
    pub bits: usize,
}

impl Codec {
    /// Chromosome length: #free × 3 × n bits.
    pub fn len(&self) -> usize {
        self.centers.len() * 3 * self.bits
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn max_code(&self) -> f64 {
        ((1u64 << self.bits) - 1) as f64
    }

    /// The lattice step of a coordinate: the cube side over the largest code.
    pub fn quantum(&self) -> f64 {
        self.side / self.max_code()
    }

    /// The points a chromosome stands for.
    pub fn decode(&self, bits: &[u8]) -> Vec<DVec3> {
        let n = self.bits;
        self.centers
            .iter()
            .enumerate()
            .map(|(k, c)| {
                let coord = |a: usize| {
                    let start = (k * 3 + a) * n;
                    let code = bits[start..start + n]
                        .iter()
                        .fold(0u64, |acc, &b| (acc << 1) | b as u64);
                    code as f64 / self.max_code()
                };
                *c + (DVec3::new(coord(0), coord(1), coord(2)) - DVec3::splat(0.5)) * self.side
            })
            .collect()
    }

    /// The chromosome nearest to `points`, clamped to the cubes.
    pub fn encode(&self, points: &[DVec3]) -> Vec<u8> {
        let n = self.bits;
        let mut out = vec![0u8; self.len()];
        for (k, (p, c)) in points.iter().zip(&self.centers).enumerate() {
            let rel = ((*p - *c) / self.side + DVec3::splat(0.5)).clamp(DVec3::ZERO, DVec3::ONE);
            for a in 0..3 {
                let code = (rel[a] * self.max_code()).round() as u64;
                for b in 0..n {
                    out[(k * 3 + a) * n + b] = ((code >> (n - 1 - b)) & 1) as u8;
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decode_spans_the_cube_and_encode_inverts_it_to_the_bit_resolution() {
        let codec = Codec {
            centers: vec![DVec3::new(1.0, 2.0, 3.0), DVec3::ZERO],
            side: 2.0,
            bits: 8,
        };
        let zeros = vec![0u8; codec.len()];
        let ones = vec![1u8; codec.len()];
        assert_eq!(codec.decode(&zeros)[0], DVec3::new(0.0, 1.0, 2.0));
        assert_eq!(codec.decode(&ones)[0], DVec3::new(2.0, 3.0, 4.0));
        let p = vec![DVec3::new(1.3, 1.6, 3.9), DVec3::new(-0.2, 0.7, 5.0)];
        let back = codec.decode(&codec.encode(&p));
        let step = codec.side / 255.0;
        assert!(back[0].distance(p[0]) <= step);
        // Outside the cube: clamped to its face.
        assert_eq!(back[1].z, 1.0);
    }
}

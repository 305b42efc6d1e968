//! The camera's sensor noise: seeded Gaussian noise on every channel of every pixel, added on the
//! CPU as a frame is read back (a hash per pixel in the fragment shader cost more than the rest
//! of the frame on a software rasterizer).
//!
//! One table of 2²⁰ draws of standard deviation σ = `noise_std` × 255 grey levels, rounded to
//! whole levels, is drawn once from the renderer's seed; each row of each frame adds a window of
//! it that starts at an offset drawn from the frame's seed and the row. Rows and frames thus see
//! independent stretches of white noise, and the same seed gives the same bytes. Each draw is
//! approximately normal as the shader's was: the sum of four uniform bytes, rescaled (Irwin–Hall:
//! within ±2√3 σ).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::math::{splitmix64, GOLDEN_GAMMA};

/// Stream constant mixed into the seed of the sensor noise.
const NOISE_STREAM: u64 = 0x4E4F_4953_4553_454E; // "NOISESEN"
/// Draws in the table.
const TABLE_LEN: usize = 1 << 20;

/// The noise table of one renderer.
pub(super) struct SensorNoise {
    /// Noise in grey levels, per channel value.
    table: Vec<i8>,
    seed: u64,
}

/// The noise of one frame: where each row's window starts.
#[derive(Clone, Copy)]
pub(super) struct FrameNoise<'a> {
    noise: &'a SensorNoise,
    frame_seed: u64,
}

impl SensorNoise {
    /// The noise of a renderer seeded with `seed`, of standard deviation `std` (a fraction of
    /// full scale); `None` when `std` is 0.
    pub fn seeded(seed: u64, std: f64) -> Option<Self> {
        if std <= 0.0 {
            return None;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ NOISE_STREAM);
        let levels = std * 255.0;
        let table = (0..TABLE_LEN)
            .map(|_| {
                let bytes: u32 = rng.random();
                let sum: f64 = bytes
                    .to_le_bytes()
                    .iter()
                    .map(|&b| f64::from(b) / 255.0)
                    .sum();
                // Mean 2, variance 4/12: rescaled to zero mean, unit variance.
                let n = (sum - 2.0) * 3f64.sqrt();
                (n * levels).round().clamp(-127.0, 127.0) as i8
            })
            .collect();
        Some(Self { table, seed })
    }

    /// The noise of frame `frame_index`.
    pub fn frame(&self, frame_index: u64) -> FrameNoise<'_> {
        FrameNoise {
            noise: self,
            frame_seed: splitmix64(
                splitmix64(self.seed ^ NOISE_STREAM) ^ frame_index.wrapping_mul(GOLDEN_GAMMA),
            ),
        }
    }
}

impl FrameNoise<'_> {
    /// Adds row `y`'s noise to its channel values `row` (saturating at 0 and 255).
    pub fn add_to_row(&self, y: u32, row: &mut [u8]) {
        let table = &self.noise.table;
        let span = table.len().saturating_sub(row.len()) + 1;
        let mixed = splitmix64(self.frame_seed ^ u64::from(y).wrapping_mul(GOLDEN_GAMMA));
        let start = (mixed % span as u64) as usize;
        for (v, n) in row.iter_mut().zip(&table[start..]) {
            *v = v.saturating_add_signed(*n);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_has_the_configured_spread_and_follows_the_seed() {
        let noise = SensorNoise::seeded(3, 0.012).unwrap();
        let sigma = 0.012 * 255.0;
        let n = noise.table.len() as f64;
        let mean = noise.table.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let var = noise
            .table
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / n;
        assert!(mean.abs() < 0.02, "mean {mean}");
        // Rounding to whole levels adds 1/12 level² of variance.
        assert!(
            (var - sigma * sigma - 1.0 / 12.0).abs() < 0.1,
            "variance {var}"
        );
        let grey = |frame: u64, y: u32| {
            let mut row = vec![128u8; 300];
            noise.frame(frame).add_to_row(y, &mut row);
            row
        };
        assert_eq!(grey(5, 7), grey(5, 7));
        assert_ne!(grey(5, 7), grey(6, 7), "frames differ");
        assert_ne!(grey(5, 7), grey(5, 8), "rows differ");
        let other = SensorNoise::seeded(4, 0.012).unwrap();
        let mut row = vec![128u8; 300];
        other.frame(5).add_to_row(7, &mut row);
        assert_ne!(row, grey(5, 7), "seeds differ");
        assert!(SensorNoise::seeded(3, 0.0).is_none());
        // Saturates instead of wrapping.
        let mut bright = vec![255u8; 300];
        noise.frame(1).add_to_row(0, &mut bright);
        assert!(bright.iter().all(|&v| v >= 240));
    }
}

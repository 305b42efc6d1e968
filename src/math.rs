//! Small numeric helpers shared across the crate: the SplitMix64 mixer, angle wrapping and the
//! rotation about +z.
//!
//! A leaf module: it imports nothing from the crate, so every module (`scenario` included) may
//! use it.

use nalgebra::Vector3;

/// SplitMix64's increment γ = ⌊2⁶⁴/φ⌋ (odd), also used here to spread a stream or frame number
/// over the 64 bits before mixing.
pub const GOLDEN_GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// SplitMix64's output function (Stafford's "Mix13" finaliser): a bijection of `u64` whose
/// every output bit depends on every input bit.
///
/// The crate's seed derivations compose it with their own inputs:
/// [`crate::scenario::Scenario::derived_seed`] mixes the scenario seed, a stream and an index;
/// the RS-AMPC controller mixes its seed with a stream (`control::mpc`).
pub fn splitmix64_mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One SplitMix64 step from state `z`: [`splitmix64_mix`] of `z + GOLDEN_GAMMA` (the
/// generator's first output when seeded with `z`). Used to decorrelate seeds that differ in a
/// few bits (obstacle speed draws, the renderer's sensor noise).
pub fn splitmix64(z: u64) -> u64 {
    splitmix64_mix(z.wrapping_add(GOLDEN_GAMMA))
}

/// Wrap an angle to (−π, π], rad, through the truncated remainder `a % 2π` (exact): an angle
/// already in (−π, π] comes back unchanged, bit for bit. The controllers' yaw errors use it.
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = a % TAU;
    if w > PI {
        w - TAU
    } else if w <= -PI {
        w + TAU
    } else {
        w
    }
}

/// Wrap an angle to (−π, π], rad, through the Euclidean remainder in [0, 2π) shifted down by 2π
/// when above π. The same range as [`wrap_angle`], but a negative angle passes through
/// `a + 2π` and so is rounded to the spacing of floats near 2π (`wrap_angle_euclid(-1e-20)` is
/// 0). The sensing stage (the Kalman filters' heading, the noisy yaw) has always wrapped this
/// way; switching it to [`wrap_angle`] would change the low bits of every estimate and so of
/// every camera and noisy run's outputs.
pub fn wrap_angle_euclid(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = a.rem_euclid(TAU);
    if w > PI {
        w - TAU
    } else {
        w
    }
}

/// Rotate `v` by `yaw_rad` about +z (world ↔ body frame of a yawed robot; z unchanged).
pub fn rotate_z(v: &Vector3<f64>, yaw_rad: f64) -> Vector3<f64> {
    let (s, c) = yaw_rad.sin_cos();
    Vector3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{PI, TAU};

    #[test]
    fn splitmix64_matches_the_reference_sequence() {
        // The first outputs of Vigna's splitmix64.c seeded with 0 and with 1234567.
        assert_eq!(splitmix64(0), 0xE220_A839_7B1D_CDAF);
        let mut state = 1_234_567u64;
        let mut next = || {
            let out = splitmix64(state);
            state = state.wrapping_add(GOLDEN_GAMMA);
            out
        };
        assert_eq!(next(), 6_457_827_717_110_365_317);
        assert_eq!(next(), 3_203_168_211_198_807_973);
    }

    #[test]
    fn both_wraps_land_in_minus_pi_pi() {
        for a in [-10.0, -PI, -1.0, 0.0, 3.0, PI, 7.0, 100.0, -100.0] {
            for w in [wrap_angle(a), wrap_angle_euclid(a)] {
                assert!(w > -PI && w <= PI, "{a} -> {w}");
                let turns = (a - w) / TAU;
                assert!((turns - turns.round()).abs() < 1e-9, "{a} -> {w}");
            }
        }
        assert_eq!(wrap_angle(-PI), PI);
        assert_eq!(wrap_angle_euclid(-PI), PI);
    }

    #[test]
    fn the_wraps_differ_only_in_rounding_of_negative_angles() {
        // The truncated remainder keeps an angle inside the range exactly...
        for a in [-1e-20, -0.3, 0.3, 2.5, -2.5] {
            assert_eq!(wrap_angle(a), a);
        }
        // ...the Euclidean one rounds a negative angle through a + 2π.
        assert_eq!(wrap_angle_euclid(-1e-20), 0.0);
        assert_eq!(wrap_angle_euclid(0.3), 0.3);
        assert!((wrap_angle_euclid(-0.3) + 0.3).abs() < 1e-15);
    }

    #[test]
    fn rotate_z_turns_x_into_y() {
        let v = rotate_z(&Vector3::new(1.0, 0.0, 0.5), std::f64::consts::FRAC_PI_2);
        assert!((v - Vector3::new(0.0, 1.0, 0.5)).norm() < 1e-15);
    }
}

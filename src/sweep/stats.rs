//! The statistics of a sweep: sample moments, percentiles, the t-based confidence interval of a
//! mean and the Wilson score interval of a proportion. Pure functions of their inputs, summed in
//! input order, so the same values in the same order give the same bits.

/// The two-sided 95 % normal quantile, z₀.₉₇₅.
pub const Z_95: f64 = 1.959_963_984_540_054;

/// Mean of `v` (None when empty).
pub fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Sample standard deviation of `v` (n − 1 in the denominator; None below two values).
pub fn sd(v: &[f64]) -> Option<f64> {
    if v.len() < 2 {
        return None;
    }
    let m = mean(v)?;
    let ss: f64 = v.iter().map(|x| (x - m) * (x - m)).sum();
    Some((ss / (v.len() - 1) as f64).sqrt())
}

/// The `q`-quantile (0…1) of the sorted values `sorted`, interpolated linearly between order
/// statistics (Hyndman & Fan type 7, numpy's and R's default): h = (n − 1) q.
pub fn quantile_sorted(sorted: &[f64], q: f64) -> Option<f64> {
    let n = sorted.len();
    if n == 0 {
        return None;
    }
    let h = (n - 1) as f64 * q.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(n - 1);
    Some(sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo]))
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7, n = 9: ~15 significant digits).
fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x) Γ(1 − x) = π / sin(πx).
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The continued fraction of the regularized incomplete beta function (modified Lentz).
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..=300 {
        let m = f64::from(m);
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 + aa * d;
        d = if d.abs() < TINY { TINY } else { d };
        c = 1.0 + aa / c;
        c = if c.abs() < TINY { TINY } else { c };
        d = 1.0 / d;
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 + aa * d;
        d = if d.abs() < TINY { TINY } else { d };
        c = 1.0 + aa / c;
        c = if c.abs() < TINY { TINY } else { c };
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

/// The regularized incomplete beta function I_x(a, b), 0 ≤ x ≤ 1.
fn inc_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    let front = ln_front.exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_cf(a, b, x) / a
    } else {
        1.0 - front * beta_cf(b, a, 1.0 - x) / b
    }
}

/// P(T ≤ t) of Student's t distribution with `df` degrees of freedom.
fn t_cdf(t: f64, df: f64) -> f64 {
    let tail = 0.5 * inc_beta(0.5 * df, 0.5, df / (df + t * t));
    if t >= 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

/// The `p`-quantile (0.5 ≤ p < 1) of Student's t distribution with `df` ≥ 1 degrees of freedom,
/// by bisection of its CDF (to ~1e-12).
pub fn t_quantile(p: f64, df: f64) -> f64 {
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    while t_cdf(hi, df) < p && hi < 1e12 {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if t_cdf(mid, df) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-13 * hi.max(1.0) {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// The 95 % confidence interval of the mean of `v`: mean ± t₀.₉₇₅,ₙ₋₁ · sd / √n (None below two
/// values).
pub fn mean_ci95(v: &[f64]) -> Option<[f64; 2]> {
    let (m, s) = (mean(v)?, sd(v)?);
    let half = t_quantile(0.975, (v.len() - 1) as f64) * s / (v.len() as f64).sqrt();
    Some([m - half, m + half])
}

/// The Wilson score 95 % interval of `successes` out of `trials` (None without trials).
pub fn wilson95(successes: u64, trials: u64) -> Option<[f64; 2]> {
    if trials == 0 {
        return None;
    }
    let n = trials as f64;
    let p = successes as f64 / n;
    let z2 = Z_95 * Z_95;
    let denom = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denom;
    let half = Z_95 / denom * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    // At p = 0 (p = 1) the lower (upper) end is exactly 0 (1); rounding would miss it by an ulp.
    let lo = if successes == 0 {
        0.0
    } else {
        (centre - half).max(0.0)
    };
    let hi = if successes == trials {
        1.0
    } else {
        (centre + half).min(1.0)
    };
    Some([lo, hi])
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn t_quantiles_match_the_tables() {
        // Two-sided 95 % critical values (NIST/SEMATECH e-Handbook, table 1.3.6.7.2).
        for (df, t) in [
            (1.0, 12.706_204_736),
            (2.0, 4.302_652_730),
            (5.0, 2.570_581_836),
            (9.0, 2.262_157_163),
            (30.0, 2.042_272_456),
            (100.0, 1.983_971_519),
        ] {
            assert_relative_eq!(t_quantile(0.975, df), t, max_relative = 1e-8);
        }
        assert_relative_eq!(t_quantile(0.975, 1e7), Z_95, max_relative = 1e-6);
        assert_relative_eq!(t_quantile(0.5, 4.0), 0.0, epsilon = 1e-10);
    }

    #[test]
    fn moments_percentiles_and_intervals() {
        let v = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        assert_eq!(mean(&v), Some(5.0));
        assert_relative_eq!(sd(&v).unwrap(), (32.0_f64 / 7.0).sqrt());
        assert_eq!(quantile_sorted(&v, 0.5), Some(4.5));
        assert_eq!(quantile_sorted(&v, 0.0), Some(2.0));
        assert_eq!(quantile_sorted(&v, 1.0), Some(9.0));
        // numpy.percentile([2,4,4,4,5,5,7,9], 95) = 8.3
        assert_relative_eq!(quantile_sorted(&v, 0.95).unwrap(), 8.3, epsilon = 1e-12);
        let [lo, hi] = mean_ci95(&v).unwrap();
        let half = 2.364_624_252 * (32.0_f64 / 7.0).sqrt() / 8.0_f64.sqrt();
        assert_relative_eq!(lo, 5.0 - half, max_relative = 1e-8);
        assert_relative_eq!(hi, 5.0 + half, max_relative = 1e-8);
        assert_eq!(sd(&[1.0]), None);
        assert_eq!(mean_ci95(&[1.0]), None);
        assert_eq!(mean(&[]), None);
    }

    #[test]
    fn wilson_intervals_stay_inside_0_1() {
        // 8 of 10: (0.4902, 0.9433) (Wilson 1927; Newcombe 1998, method 3).
        let [lo, hi] = wilson95(8, 10).unwrap();
        assert_relative_eq!(lo, 0.490_162, epsilon = 1e-5);
        assert_relative_eq!(hi, 0.943_318, epsilon = 1e-5);
        let [lo, hi] = wilson95(10, 10).unwrap();
        assert!(lo > 0.69 && lo < 0.73 && hi == 1.0, "{lo} {hi}");
        let [lo, hi] = wilson95(0, 10).unwrap();
        assert!(lo == 0.0 && hi > 0.27 && hi < 0.31, "{lo} {hi}");
        assert_eq!(wilson95(0, 0), None);
    }
}

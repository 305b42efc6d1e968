//! The `[currents]` block (SPEC §3): the disturbance-current field, term by term.
//!
//! Every term is off unless its table is present; `scale` multiplies the whole field and each
//! term has its own `scale` as well. The model of each term is described in [`crate::currents`].
//!
//! ```toml
//! [currents]
//! scale = 1.0
//! [currents.steady]
//! velocity_mps = [0.02, 0.0, 0.0]
//! [currents.gauss_markov]
//! sigma_mps = [0.02, 0.02, 0.0]
//! tau_s = 20.0
//! [currents.circulation]
//! amplitude_mps = 0.02
//! [currents.wakes]
//! gain = 0.3
//! [currents.gusts]
//! rate_hz = 0.05
//! ```

use serde::{Deserialize, Serialize};

use super::FieldIssue;
/// Largest accepted `circulation.max_mode` (the cost of a sample grows as its square).
pub const MAX_CIRCULATION_MODE: u32 = 16;

fn one() -> f64 {
    1.0
}

/// All disturbance-current terms; each is off unless its table is present.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurrentsConfig {
    /// Scale on the whole field, dimensionless, ≥ 0 (default 1).
    #[serde(default = "one")]
    pub scale: f64,
    /// Steady uniform current (off unless present).
    #[serde(default)]
    pub steady: Option<SteadyConfig>,
    /// First-order Gauss–Markov current per axis (off unless present).
    #[serde(default)]
    pub gauss_markov: Option<GaussMarkovConfig>,
    /// Divergence-free pool circulation modes (off unless present).
    #[serde(default)]
    pub circulation: Option<CirculationConfig>,
    /// Robot wakes and their wall reflections (off unless present).
    #[serde(default)]
    pub wakes: Option<WakesConfig>,
    /// Poisson-timed gusts (off unless present).
    #[serde(default)]
    pub gusts: Option<GustsConfig>,
}

impl Default for CurrentsConfig {
    fn default() -> Self {
        Self {
            scale: 1.0,
            steady: None,
            gauss_markov: None,
            circulation: None,
            wakes: None,
            gusts: None,
        }
    }
}

/// Steady uniform current.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SteadyConfig {
    /// Current velocity in the world frame, m/s (default 0, 0, 0).
    #[serde(default)]
    pub velocity_mps: [f64; 3],
    /// Scale on this term, dimensionless, ≥ 0 (default 1).
    #[serde(default = "one")]
    pub scale: f64,
}

impl Default for SteadyConfig {
    fn default() -> Self {
        Self {
            velocity_mps: [0.0; 3],
            scale: 1.0,
        }
    }
}

/// First-order Gauss–Markov current per world axis (Fossen's model), spatially uniform.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaussMarkovConfig {
    /// Mean current per world axis, m/s (default 0, 0, 0).
    #[serde(default)]
    pub mean_mps: [f64; 3],
    /// Stationary standard deviation per world axis, m/s, ≥ 0 (default 0.02, 0.02, 0.005).
    #[serde(default = "default_gm_sigma_mps")]
    pub sigma_mps: [f64; 3],
    /// Correlation time constant, s, > 0 (default 20).
    #[serde(default = "default_gm_tau_s")]
    pub tau_s: f64,
    /// Bound on |current| per world axis, m/s, > |mean| (default: |mean| + 4 σ per axis).
    #[serde(default)]
    pub clamp_mps: Option<[f64; 3]>,
    /// Scale on this term, dimensionless, ≥ 0 (default 1).
    #[serde(default = "one")]
    pub scale: f64,
}

fn default_gm_sigma_mps() -> [f64; 3] {
    [0.02, 0.02, 0.005]
}
fn default_gm_tau_s() -> f64 {
    20.0
}

impl Default for GaussMarkovConfig {
    fn default() -> Self {
        Self {
            mean_mps: [0.0; 3],
            sigma_mps: default_gm_sigma_mps(),
            tau_s: default_gm_tau_s(),
            clamp_mps: None,
            scale: 1.0,
        }
    }
}

impl GaussMarkovConfig {
    /// The clamp actually used per axis, m/s: `clamp_mps` or |mean| + 4 σ.
    pub fn effective_clamp_mps(&self) -> [f64; 3] {
        self.clamp_mps.unwrap_or_else(|| {
            let mut c = [0.0; 3];
            for (i, ci) in c.iter_mut().enumerate() {
                *ci = self.mean_mps[i].abs() + 4.0 * self.sigma_mps[i];
            }
            c
        })
    }
}

/// Pool circulation: a stream function of sin(nπx/L)·sin(mπy/W) modes with slowly varying amplitudes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CirculationConfig {
    /// Speed amplitude, m/s, ≥ 0 (default 0.02): the RMS horizontal speed over the pool and over
    /// time is this / √2, as for a sinusoid; the largest local speeds of a long run are about
    /// 1.7 × it with max_mode 1 and about 3 × it with max_mode 3…5.
    #[serde(default = "default_circ_amplitude_mps")]
    pub amplitude_mps: f64,
    /// Highest mode index n (along x) and m (along y), ≥ 1, ≤ 16 (default 3).
    #[serde(default = "default_circ_max_mode")]
    pub max_mode: u32,
    /// Nominal period of each mode's amplitude oscillation, s, > 0 (default 60; each mode draws
    /// its own period within ±30 % of it).
    #[serde(default = "default_circ_period_s")]
    pub period_s: f64,
    /// Open water only: side of the square tile [0, domain]² the modes are built on, m, > 0
    /// (default 10; the field repeats by odd reflection outside it).
    #[serde(default = "default_domain_m")]
    pub domain_m: f64,
    /// Scale on this term, dimensionless, ≥ 0 (default 1).
    #[serde(default = "one")]
    pub scale: f64,
}

fn default_circ_amplitude_mps() -> f64 {
    0.02
}
fn default_circ_max_mode() -> u32 {
    3
}
fn default_circ_period_s() -> f64 {
    60.0
}
fn default_domain_m() -> f64 {
    10.0
}

impl Default for CirculationConfig {
    fn default() -> Self {
        Self {
            amplitude_mps: default_circ_amplitude_mps(),
            max_mode: default_circ_max_mode(),
            period_s: default_circ_period_s(),
            domain_m: default_domain_m(),
            scale: 1.0,
        }
    }
}

/// Robot wakes (a Gaussian kernel along each robot's velocity) and their delayed wall images.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WakesConfig {
    /// Wake speed at the robot's centre per unit robot speed, dimensionless, ≥ 0 (default 0.3).
    #[serde(default = "default_wake_gain")]
    pub gain: f64,
    /// Radius of the Gaussian kernel exp(−d²/r²), m, > 0 (default 0.3: the robot's size).
    #[serde(default = "default_wake_radius_m")]
    pub radius_m: f64,
    /// Speed at which a reflection travels from the image to the probe, m/s, > 0 (default 1.0:
    /// the phase speed of deep-water gravity waves about twice the robot's size long).
    #[serde(default = "default_wave_speed_mps")]
    pub wave_speed_mps: f64,
    /// Amplitude factor per wall reflection, dimensionless, in [0, 1] (default 0.5).
    #[serde(default = "default_wake_attenuation")]
    pub attenuation: f64,
    /// Also add the second-order images (two reflections) (default false).
    #[serde(default)]
    pub second_order: bool,
    /// Scale on this term, dimensionless, ≥ 0 (default 1).
    #[serde(default = "one")]
    pub scale: f64,
}

fn default_wake_gain() -> f64 {
    0.3
}
fn default_wake_radius_m() -> f64 {
    0.3
}
fn default_wave_speed_mps() -> f64 {
    1.0
}
fn default_wake_attenuation() -> f64 {
    0.5
}

impl Default for WakesConfig {
    fn default() -> Self {
        Self {
            gain: default_wake_gain(),
            radius_m: default_wake_radius_m(),
            wave_speed_mps: default_wave_speed_mps(),
            attenuation: default_wake_attenuation(),
            second_order: false,
            scale: 1.0,
        }
    }
}

/// Poisson-timed horizontal gusts with a smooth (raised-cosine) time profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GustsConfig {
    /// Mean number of gust onsets per second, Hz, ≥ 0 (default 0.05).
    #[serde(default = "default_gust_rate_hz")]
    pub rate_hz: f64,
    /// Duration of one gust, s, > 0 (default 4).
    #[serde(default = "default_gust_duration_s")]
    pub duration_s: f64,
    /// Peak speed of the strongest gust, m/s, ≥ 0 (default 0.05; each gust draws its peak
    /// uniformly in [0.5, 1] × this).
    #[serde(default = "default_gust_magnitude_mps")]
    pub magnitude_mps: f64,
    /// Horizontal radius of a gust's Gaussian footprint, m, > 0 (default: none, spatially uniform).
    #[serde(default)]
    pub radius_m: Option<f64>,
    /// Open water with `radius_m`: side of the square [0, domain]² gust centres are drawn in, m, > 0
    /// (default 10).
    #[serde(default = "default_domain_m")]
    pub domain_m: f64,
    /// Scale on this term, dimensionless, ≥ 0 (default 1).
    #[serde(default = "one")]
    pub scale: f64,
}

fn default_gust_rate_hz() -> f64 {
    0.05
}
fn default_gust_duration_s() -> f64 {
    4.0
}
fn default_gust_magnitude_mps() -> f64 {
    0.05
}

impl Default for GustsConfig {
    fn default() -> Self {
        Self {
            rate_hz: default_gust_rate_hz(),
            duration_s: default_gust_duration_s(),
            magnitude_mps: default_gust_magnitude_mps(),
            radius_m: None,
            domain_m: default_domain_m(),
            scale: 1.0,
        }
    }
}

/// Collects issues under a path prefix.
pub(super) struct Checker<'a> {
    pub(super) prefix: &'a str,
    pub(super) out: &'a mut Vec<FieldIssue>,
}

impl Checker<'_> {
    pub(super) fn push(&mut self, field: &str, message: String) {
        self.out.push(FieldIssue {
            path: format!("{}.{}", self.prefix, field),
            message,
        });
    }
    pub(super) fn finite(&mut self, field: &str, v: f64) -> bool {
        if v.is_finite() {
            true
        } else {
            self.push(field, format!("must be finite, found {v}"));
            false
        }
    }
    pub(super) fn positive(&mut self, field: &str, v: f64) {
        if !(v.is_finite() && v > 0.0) {
            self.push(field, format!("must be positive, found {v}"));
        }
    }
    pub(super) fn non_negative(&mut self, field: &str, v: f64) {
        if !(v.is_finite() && v >= 0.0) {
            self.push(field, format!("must be non-negative, found {v}"));
        }
    }
    pub(super) fn finite3(&mut self, field: &str, v: &[f64; 3]) {
        for (i, x) in v.iter().enumerate() {
            self.finite(&format!("{field}[{i}]"), *x);
        }
    }
}

impl CurrentsConfig {
    /// Push a [`FieldIssue`] (path `currents.<term>.<field>`) for every invalid field.
    pub fn validate(&self, out: &mut Vec<FieldIssue>) {
        let mut c = Checker {
            prefix: "currents",
            out,
        };
        c.non_negative("scale", self.scale);
        if let Some(s) = &self.steady {
            let mut c = Checker {
                prefix: "currents.steady",
                out: c.out,
            };
            c.finite3("velocity_mps", &s.velocity_mps);
            c.non_negative("scale", s.scale);
        }
        if let Some(g) = &self.gauss_markov {
            let mut c = Checker {
                prefix: "currents.gauss_markov",
                out: c.out,
            };
            c.finite3("mean_mps", &g.mean_mps);
            for i in 0..3 {
                c.non_negative(&format!("sigma_mps[{i}]"), g.sigma_mps[i]);
            }
            c.positive("tau_s", g.tau_s);
            if let Some(clamp) = &g.clamp_mps {
                for (i, (&v, &m)) in clamp.iter().zip(&g.mean_mps).enumerate() {
                    let field = format!("clamp_mps[{i}]");
                    if !(v.is_finite() && v > 0.0) {
                        c.push(&field, format!("must be positive, found {v}"));
                    } else if m.is_finite() && v <= m.abs() {
                        c.push(
                            &field,
                            format!("must exceed |mean_mps[{i}]| = {}, found {v}", m.abs()),
                        );
                    }
                }
            }
            c.non_negative("scale", g.scale);
        }
        if let Some(k) = &self.circulation {
            let mut c = Checker {
                prefix: "currents.circulation",
                out: c.out,
            };
            c.non_negative("amplitude_mps", k.amplitude_mps);
            if k.max_mode < 1 || k.max_mode > MAX_CIRCULATION_MODE {
                c.push(
                    "max_mode",
                    format!(
                        "must be in 1..={MAX_CIRCULATION_MODE}, found {}",
                        k.max_mode
                    ),
                );
            }
            c.positive("period_s", k.period_s);
            c.positive("domain_m", k.domain_m);
            c.non_negative("scale", k.scale);
        }
        if let Some(w) = &self.wakes {
            let mut c = Checker {
                prefix: "currents.wakes",
                out: c.out,
            };
            c.non_negative("gain", w.gain);
            c.positive("radius_m", w.radius_m);
            c.positive("wave_speed_mps", w.wave_speed_mps);
            if !(w.attenuation.is_finite() && (0.0..=1.0).contains(&w.attenuation)) {
                c.push(
                    "attenuation",
                    format!("must be in [0, 1], found {}", w.attenuation),
                );
            }
            c.non_negative("scale", w.scale);
        }
        if let Some(g) = &self.gusts {
            let mut c = Checker {
                prefix: "currents.gusts",
                out: c.out,
            };
            c.non_negative("rate_hz", g.rate_hz);
            c.positive("duration_s", g.duration_s);
            c.non_negative("magnitude_mps", g.magnitude_mps);
            if let Some(r) = g.radius_m {
                c.positive("radius_m", r);
            }
            c.positive("domain_m", g.domain_m);
            c.non_negative("scale", g.scale);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_table_is_all_off_with_unit_scale() {
        let c: CurrentsConfig = toml::from_str("").unwrap();
        assert_eq!(c, CurrentsConfig::default());
        assert_eq!(c.scale, 1.0);
        assert!(c.steady.is_none() && c.gauss_markov.is_none() && c.circulation.is_none());
        assert!(c.wakes.is_none() && c.gusts.is_none());
    }

    #[test]
    fn present_tables_take_defaults() {
        let c: CurrentsConfig =
            toml::from_str("[gauss_markov]\n[circulation]\n[wakes]\n[gusts]\n[steady]\n").unwrap();
        assert_eq!(c.gauss_markov, Some(GaussMarkovConfig::default()));
        assert_eq!(c.circulation, Some(CirculationConfig::default()));
        assert_eq!(c.wakes, Some(WakesConfig::default()));
        assert_eq!(c.gusts, Some(GustsConfig::default()));
        assert_eq!(c.steady, Some(SteadyConfig::default()));
        let mut issues = Vec::new();
        c.validate(&mut issues);
        assert!(issues.is_empty(), "{issues:?}");
    }

    #[test]
    fn unknown_fields_are_rejected() {
        assert!(toml::from_str::<CurrentsConfig>("[gauss_markov]\ntau = 3.0\n").is_err());
        assert!(toml::from_str::<CurrentsConfig>("bogus = 1\n").is_err());
    }

    #[test]
    fn validate_names_each_bad_field() {
        let c: CurrentsConfig = toml::from_str(
            "scale = -2.0\n\
             [gauss_markov]\ntau_s = -1.0\nsigma_mps = [0.1, -0.1, 0.0]\nmean_mps = [0.2, 0, 0]\n\
             clamp_mps = [0.1, 1.0, 1.0]\n\
             [circulation]\nmax_mode = 0\nperiod_s = 0.0\n\
             [wakes]\nattenuation = 1.5\nwave_speed_mps = 0.0\n\
             [gusts]\nduration_s = -3.0\nradius_m = 0.0\n",
        )
        .unwrap();
        let mut issues = Vec::new();
        c.validate(&mut issues);
        let paths: Vec<&str> = issues.iter().map(|i| i.path.as_str()).collect();
        assert_eq!(
            paths,
            [
                "currents.scale",
                "currents.gauss_markov.sigma_mps[1]",
                "currents.gauss_markov.tau_s",
                "currents.gauss_markov.clamp_mps[0]",
                "currents.circulation.max_mode",
                "currents.circulation.period_s",
                "currents.wakes.wave_speed_mps",
                "currents.wakes.attenuation",
                "currents.gusts.duration_s",
                "currents.gusts.radius_m",
            ]
        );
        assert_eq!(issues[2].message, "must be positive, found -1");
    }

    #[test]
    fn default_clamp_is_mean_plus_four_sigma() {
        let g = GaussMarkovConfig {
            mean_mps: [-0.1, 0.0, 0.05],
            sigma_mps: [0.01, 0.02, 0.0],
            ..Default::default()
        };
        let c = g.effective_clamp_mps();
        assert!((c[0] - 0.14).abs() < 1e-12 && (c[1] - 0.08).abs() < 1e-12);
        assert!((c[2] - 0.05).abs() < 1e-12);
    }
}

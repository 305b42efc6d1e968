//! The `[currents]` block (SPEC §3). Placeholder: the currents work fills in every term.

use serde::{Deserialize, Serialize};

/// All disturbance-current terms; each is off unless its table is present.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CurrentsConfig {
    /// Global scale on the whole field (default 1).
    #[serde(default)]
    pub scale: Option<f64>,
    /// Steady uniform current.
    #[serde(default)]
    pub steady: Option<SteadyConfig>,
    /// Gauss–Markov current.
    #[serde(default)]
    pub gauss_markov: Option<GaussMarkovConfig>,
    /// Pool circulation modes.
    #[serde(default)]
    pub circulation: Option<CirculationConfig>,
    /// Robot wakes and wall reflections.
    #[serde(default)]
    pub wakes: Option<WakesConfig>,
    /// Random gusts.
    #[serde(default)]
    pub gusts: Option<GustsConfig>,
}

/// Steady uniform current.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SteadyConfig {
    /// Velocity, m/s.
    pub velocity_mps: [f64; 3],
}
/// Gauss–Markov current.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct GaussMarkovConfig {}
/// Circulation modes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CirculationConfig {}
/// Wakes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct WakesConfig {}
/// Gusts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct GustsConfig {}

// PLACEHOLDER (scenario work): the currents work replaces this impl block with the real checks.
impl CurrentsConfig {
    /// Push every semantic problem of `[currents]` onto `issues` (placeholder: checks nothing).
    pub fn validate(&self, _issues: &mut Vec<super::FieldIssue>) {}
}

//! The `[controller]` block.

use serde::{Deserialize, Serialize};

/// Which controller every robot runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// PD tracker of the reference with damping feed-forward (a baseline).
    #[default]
    Pd,
}

/// Controller parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// `pd` (default).
    pub kind: ControllerKind,
    /// PD: proportional gain per world axis, N/m (4, 4, 6).
    pub kp_npm: [f64; 3],
    /// PD: derivative gain per world axis, N s/m (6, 6, 8).
    pub kd_nspm: [f64; 3],
    /// PD: yaw proportional gain, N m/rad (0.2).
    pub yaw_kp_nmprad: f64,
    /// PD: yaw derivative gain, N m s/rad (0.1).
    pub yaw_kd_nmsprad: f64,
    /// PD: add the model's damping at the reference velocity as feed-forward (true).
    pub feedforward: bool,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            kind: ControllerKind::Pd,
            kp_npm: [4.0, 4.0, 6.0],
            kd_nspm: [6.0, 6.0, 8.0],
            yaw_kp_nmprad: 0.2,
            yaw_kd_nmsprad: 0.1,
            feedforward: true,
        }
    }
}

// PLACEHOLDER (scenario work): the controller work replaces this impl block with the real checks.
impl ControllerConfig {
    /// Push every semantic problem of `[controller]` onto `issues` (placeholder: checks nothing).
    pub fn validate(&self, _issues: &mut Vec<super::FieldIssue>) {}
}

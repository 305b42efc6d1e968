//! The `[assert]` block: limits that `shoal check` holds a run to (a CI's pass/fail), with
//! per-variant overrides in `[assert.variants.<name>]`. `shoal run` ignores it.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::validate::{check_non_negative, check_positive, FieldIssue};
use super::VariantConfig;

/// Limits a run must meet; every limit but `collision_free` is off by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AssertConfig {
    /// No physical contact of any robot–robot or robot–obstacle pair, checked at every
    /// physics step (default true).
    pub collision_free: bool,
    /// Lower bound on every pair's minimum clearance (centre distance minus both avoidance
    /// radii, robot–robot pairs included), m (none).
    pub min_clearance_m: Option<f64>,
    /// Upper bound on every robot's tracking RMSE, m (none).
    pub max_tracking_rmse_m: Option<f64>,
    /// Every robot reaches its goal within this time, s (none).
    pub goal_reached_within_s: Option<f64>,
    /// Upper bound on each robot's control steps with an active avoidance slack (none).
    pub max_slack_active_steps: Option<u64>,
    /// Upper bound on each robot's QP failures (none).
    pub max_qp_failures: Option<u64>,
    /// Upper bound on the camera tracker's localisation RMSE, m (none; skipped, with a note,
    /// when the run has no tracker).
    pub max_tracker_rmse_m: Option<f64>,
    /// Per-variant overrides, keyed by variant name (none).
    pub variants: BTreeMap<String, AssertOverride>,
}

impl Default for AssertConfig {
    fn default() -> Self {
        Self {
            collision_free: true,
            min_clearance_m: None,
            max_tracking_rmse_m: None,
            goal_reached_within_s: None,
            max_slack_active_steps: None,
            max_qp_failures: None,
            max_tracker_rmse_m: None,
            variants: BTreeMap::new(),
        }
    }
}

/// `[assert.variants.<name>]`: the limits one variant changes; an absent field keeps `[assert]`'s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct AssertOverride {
    /// Replaces `collision_free`.
    pub collision_free: Option<bool>,
    /// Replaces `min_clearance_m`, m.
    pub min_clearance_m: Option<f64>,
    /// Replaces `max_tracking_rmse_m`, m.
    pub max_tracking_rmse_m: Option<f64>,
    /// Replaces `goal_reached_within_s`, s.
    pub goal_reached_within_s: Option<f64>,
    /// Replaces `max_slack_active_steps`.
    pub max_slack_active_steps: Option<u64>,
    /// Replaces `max_qp_failures`.
    pub max_qp_failures: Option<u64>,
    /// Replaces `max_tracker_rmse_m`, m.
    pub max_tracker_rmse_m: Option<f64>,
}

impl AssertConfig {
    /// The limits that hold for `variant` (None: the base scenario), without per-variant tables.
    pub fn resolve(&self, variant: Option<&str>) -> AssertConfig {
        let mut out = AssertConfig {
            variants: BTreeMap::new(),
            ..self.clone()
        };
        if let Some(o) = variant.and_then(|v| self.variants.get(v)) {
            if let Some(v) = o.collision_free {
                out.collision_free = v;
            }
            out.min_clearance_m = o.min_clearance_m.or(out.min_clearance_m);
            out.max_tracking_rmse_m = o.max_tracking_rmse_m.or(out.max_tracking_rmse_m);
            out.goal_reached_within_s = o.goal_reached_within_s.or(out.goal_reached_within_s);
            out.max_slack_active_steps = o.max_slack_active_steps.or(out.max_slack_active_steps);
            out.max_qp_failures = o.max_qp_failures.or(out.max_qp_failures);
            out.max_tracker_rmse_m = o.max_tracker_rmse_m.or(out.max_tracker_rmse_m);
        }
        out
    }

    /// Push the problems of this block. Per-variant keys must name a `[[variants]]` entry when
    /// the scenario has variants (a variant's own scenario has none and keeps the table).
    pub fn validate(&self, variants: &[VariantConfig], issues: &mut Vec<FieldIssue>) {
        check_limits(
            "assert",
            self.max_tracking_rmse_m,
            self.goal_reached_within_s,
            self.max_tracker_rmse_m,
            issues,
        );
        for (name, o) in &self.variants {
            let path = format!("assert.variants.{name}");
            if !variants.is_empty() && !variants.iter().any(|v| &v.name == name) {
                let names: Vec<String> = variants.iter().map(|v| format!("`{}`", v.name)).collect();
                issues.push(FieldIssue::new(
                    &path,
                    format!(
                        "no variant is named `{name}` (the variants are {})",
                        names.join(", ")
                    ),
                ));
            }
            check_limits(
                &path,
                o.max_tracking_rmse_m,
                o.goal_reached_within_s,
                o.max_tracker_rmse_m,
                issues,
            );
        }
    }
}

fn check_limits(
    table: &str,
    max_tracking_rmse_m: Option<f64>,
    goal_reached_within_s: Option<f64>,
    max_tracker_rmse_m: Option<f64>,
    issues: &mut Vec<FieldIssue>,
) {
    // `min_clearance_m` may be negative (avoidance radii may overlap, shells may not): any finite
    // value is accepted, and non-finite values are reported by the generic check.
    if let Some(v) = max_tracking_rmse_m {
        check_non_negative(issues, &format!("{table}.max_tracking_rmse_m"), v);
    }
    if let Some(v) = goal_reached_within_s {
        check_positive(issues, &format!("{table}.goal_reached_within_s"), v);
    }
    if let Some(v) = max_tracker_rmse_m {
        check_non_negative(issues, &format!("{table}.max_tracker_rmse_m"), v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variant_overrides_replace_only_what_they_name() {
        let a: AssertConfig = toml::from_str(
            "min_clearance_m = 0.1\nmax_tracking_rmse_m = 0.2\n\
             [variants.rs]\nmin_clearance_m = 0.05\ncollision_free = false\n",
        )
        .unwrap();
        let base = a.resolve(None);
        assert!(base.collision_free);
        assert_eq!(base.min_clearance_m, Some(0.1));
        assert!(base.variants.is_empty());
        let rs = a.resolve(Some("rs"));
        assert!(!rs.collision_free);
        assert_eq!(rs.min_clearance_m, Some(0.05));
        assert_eq!(rs.max_tracking_rmse_m, Some(0.2));
        assert_eq!(a.resolve(Some("other")), base);
    }

    #[test]
    fn validation_names_the_field() {
        let a: AssertConfig = toml::from_str(
            "goal_reached_within_s = 0.0\nmax_tracking_rmse_m = -1.0\nmin_clearance_m = -0.2\n\
             [variants.nope]\nmax_tracker_rmse_m = -0.1\n",
        )
        .unwrap();
        let variants = vec![VariantConfig {
            name: "yes".into(),
            set: Default::default(),
        }];
        let mut issues = Vec::new();
        a.validate(&variants, &mut issues);
        let paths: Vec<&str> = issues.iter().map(|i| i.path.as_str()).collect();
        assert_eq!(
            paths,
            [
                "assert.max_tracking_rmse_m",
                "assert.goal_reached_within_s",
                "assert.variants.nope",
                "assert.variants.nope.max_tracker_rmse_m"
            ]
        );
        // Without variants (a variant's own scenario) the per-variant table is kept silently.
        let mut issues = Vec::new();
        a.validate(&[], &mut issues);
        assert!(!issues.iter().any(|i| i.path == "assert.variants.nope"));
    }
}

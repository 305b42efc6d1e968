//! Evaluating a run's summary against its `[assert]` limits: each limit gives one
//! [`AssertionResult`] with the measured value, the limit, and where and when the worst case was.

use serde::{Deserialize, Serialize};

use crate::metrics::{PairSummary, RobotSummary};
use crate::scenario::AssertConfig;
use crate::summary::{RunStatus, Summary};

/// Outcome of one assertion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The limit holds.
    Pass,
    /// The limit is broken.
    Fail,
    /// The run does not report the metric (see the note).
    Skip,
}

impl Outcome {
    /// `pass`, `FAIL` or `skip`, as the table shows it.
    pub fn label(self) -> &'static str {
        match self {
            Outcome::Pass => "pass",
            Outcome::Fail => "FAIL",
            Outcome::Skip => "skip",
        }
    }
}

/// Where and when the worst case of a metric happened.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Worst {
    /// The robot, or the pair's first body (always a robot).
    pub a: String,
    /// The pair's second body (a robot or an obstacle); none for a per-robot metric.
    pub b: Option<String>,
    /// Time, s; none for a whole-run metric (an RMSE).
    pub t_s: Option<f64>,
    /// Position of `a` at `t_s`, m.
    pub a_position_m: Option<[f64; 3]>,
    /// Position of `b` at `t_s`, m.
    pub b_position_m: Option<[f64; 3]>,
}

impl Worst {
    /// `robot-1~obstacle-1` for a pair, `robot-1` for a robot.
    pub fn subject(&self) -> String {
        match &self.b {
            Some(b) => format!("{}~{}", self.a, b),
            None => self.a.clone(),
        }
    }

    /// `robot-1~obstacle-1 at t = 12.345 s`.
    pub fn short(&self) -> String {
        match self.t_s {
            Some(t) => format!("{} at t = {} s", self.subject(), num(t)),
            None => self.subject(),
        }
    }

    /// [`Worst::short`] with the positions of both bodies.
    pub fn long(&self) -> String {
        let mut s = self.short();
        if let Some(p) = self.a_position_m {
            s.push_str(&format!(", {} at {}", self.a, position(&p)));
        }
        if let (Some(b), Some(p)) = (&self.b, self.b_position_m) {
            s.push_str(&format!(", {} at {}", b, position(&p)));
        }
        s
    }
}

/// The result of one assertion.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AssertionResult {
    /// The `[assert]` field (`collision_free`, `min_clearance_m`, …; `complete` for a run that
    /// stopped early).
    pub metric: String,
    /// Pass, fail or skip.
    pub outcome: Outcome,
    /// The measured value (contacts, m, s, steps); none when it does not exist (a goal never
    /// reached, a metric not reported).
    pub value: Option<f64>,
    /// The limit, in the unit of `value`.
    pub limit: f64,
    /// `>=` (a lower bound) or `<=` (an upper bound).
    pub bound: &'static str,
    /// Unit of `value` and `limit` (`m`, `s`, `contacts`, `steps`, `failures`).
    pub unit: &'static str,
    /// Where and when the worst case happened.
    pub worst: Option<Worst>,
    /// Why it was skipped, or what else to know.
    pub note: Option<String>,
}

impl AssertionResult {
    /// The measured value with its unit (`never` / `-` when there is none).
    pub fn value_text(&self) -> String {
        match self.value {
            Some(v) => with_unit(v, self.unit),
            None if self.metric == "goal_reached_within_s" && self.outcome == Outcome::Fail => {
                "never".to_string()
            }
            None => "-".to_string(),
        }
    }

    /// The limit as `<= 0.1 m`.
    pub fn limit_text(&self) -> String {
        format!("{} {}", self.bound, with_unit(self.limit, self.unit))
    }

    /// One line naming the metric, value, limit, pair or robot, time and positions.
    pub fn message(&self) -> String {
        let mut s = format!(
            "{}: {} {} (limit {})",
            self.metric,
            self.outcome.label(),
            self.value_text(),
            self.limit_text()
        );
        if let Some(w) = &self.worst {
            s.push_str(&format!(": {}", w.long()));
        }
        if let Some(n) = &self.note {
            s.push_str(&format!(" [{n}]"));
        }
        s
    }
}

/// A number as the reports print it: at most four decimals, trailing zeros dropped.
pub fn num(v: f64) -> String {
    let s = format!("{v:.4}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    if s == "-0" {
        "0".to_string()
    } else {
        s
    }
}

fn with_unit(v: f64, unit: &str) -> String {
    format!("{} {unit}", num(v))
}

fn position(p: &[f64; 3]) -> String {
    format!("({}, {}, {}) m", num(p[0]), num(p[1]), num(p[2]))
}

fn upper(
    metric: &str,
    value: Option<f64>,
    limit: f64,
    unit: &'static str,
    worst: Option<Worst>,
) -> AssertionResult {
    let outcome = match value {
        Some(v) if v <= limit => Outcome::Pass,
        _ => Outcome::Fail,
    };
    AssertionResult {
        metric: metric.to_string(),
        outcome,
        value,
        limit,
        bound: "<=",
        unit,
        worst,
        note: None,
    }
}

fn skipped(
    metric: &str,
    limit: f64,
    bound: &'static str,
    unit: &'static str,
    note: &str,
) -> AssertionResult {
    AssertionResult {
        metric: metric.to_string(),
        outcome: Outcome::Skip,
        value: None,
        limit,
        bound,
        unit,
        worst: None,
        note: Some(note.to_string()),
    }
}

fn robot_worst(id: &str, t_s: Option<f64>) -> Worst {
    Worst {
        a: id.to_string(),
        b: None,
        t_s,
        a_position_m: None,
        b_position_m: None,
    }
}

/// The robot with the largest `value`, if there are robots.
fn worst_robot(summary: &Summary, value: impl Fn(&RobotSummary) -> u64) -> Option<(u64, String)> {
    summary
        .robots
        .iter()
        .map(|r| (value(r), r.id.clone()))
        .reduce(|a, b| if b.0 > a.0 { b } else { a })
}

fn pair_at_min(p: &PairSummary) -> Worst {
    Worst {
        a: p.a.clone(),
        b: Some(p.b.clone()),
        t_s: Some(p.t_min_s),
        a_position_m: p.a_at_min_m,
        b_position_m: p.b_at_min_m,
    }
}

/// Every assertion of `limits` on `summary`, in the order of the `[assert]` fields; a run that
/// stopped before `duration_s` adds a failing `complete` first.
pub fn evaluate(limits: &AssertConfig, summary: &Summary, duration_s: f64) -> Vec<AssertionResult> {
    let mut out = Vec::new();

    if summary.status != RunStatus::Complete {
        out.push(AssertionResult {
            metric: "complete".to_string(),
            outcome: Outcome::Fail,
            value: Some(summary.sim_time_s),
            limit: duration_s,
            bound: ">=",
            unit: "s",
            worst: None,
            note: Some(format!(
                "the run stopped early ({:?}): {}",
                summary.status,
                summary.stop_reason.as_deref().unwrap_or("no reason given")
            )),
        });
    }

    if limits.collision_free {
        // The earliest contact of any pair (ties: the first pair in summary order).
        let first = summary
            .pairs
            .iter()
            .filter_map(|p| p.first_contact_s.map(|t| (t, p)))
            .reduce(|a, b| if b.0 < a.0 { b } else { a });
        let contacts = summary.contacts;
        out.push(AssertionResult {
            metric: "collision_free".to_string(),
            outcome: if contacts == 0 {
                Outcome::Pass
            } else {
                Outcome::Fail
            },
            value: Some(contacts as f64),
            limit: 0.0,
            bound: "<=",
            unit: "contacts",
            worst: first.map(|(t, p)| Worst {
                a: p.a.clone(),
                b: Some(p.b.clone()),
                t_s: Some(t),
                a_position_m: p.a_at_first_contact_m,
                b_position_m: p.b_at_first_contact_m,
            }),
            note: None,
        });
    }

    if let Some(limit) = limits.min_clearance_m {
        let worst = summary.pairs.iter().reduce(|a, b| {
            if b.min_clearance_m < a.min_clearance_m {
                b
            } else {
                a
            }
        });
        out.push(match worst {
            None => skipped(
                "min_clearance_m",
                limit,
                ">=",
                "m",
                "the run has no pairs (one robot, no obstacles)",
            ),
            Some(p) => AssertionResult {
                metric: "min_clearance_m".to_string(),
                outcome: if p.min_clearance_m >= limit {
                    Outcome::Pass
                } else {
                    Outcome::Fail
                },
                value: Some(p.min_clearance_m),
                limit,
                bound: ">=",
                unit: "m",
                worst: Some(pair_at_min(p)),
                note: None,
            },
        });
    }

    if let Some(limit) = limits.max_tracking_rmse_m {
        let worst = summary.robots.iter().reduce(|a, b| {
            if b.tracking_rmse_m > a.tracking_rmse_m {
                b
            } else {
                a
            }
        });
        out.push(upper(
            "max_tracking_rmse_m",
            worst.map(|r| r.tracking_rmse_m),
            limit,
            "m",
            worst.map(|r| robot_worst(&r.id, None)),
        ));
    }

    if let Some(limit) = limits.goal_reached_within_s {
        // A robot that never reaches its goal is the worst; else the latest.
        let worst =
            summary
                .robots
                .iter()
                .reduce(|a, b| match (a.time_to_goal_s, b.time_to_goal_s) {
                    (None, _) => a,
                    (Some(_), None) => b,
                    (Some(ta), Some(tb)) => {
                        if tb > ta {
                            b
                        } else {
                            a
                        }
                    }
                });
        let mut r = upper(
            "goal_reached_within_s",
            worst.and_then(|r| r.time_to_goal_s),
            limit,
            "s",
            worst.map(|r| robot_worst(&r.id, r.time_to_goal_s)),
        );
        if r.outcome == Outcome::Fail && r.value.is_none() {
            r.note = Some("the robot did not settle within its goal tolerance".to_string());
        }
        out.push(r);
    }

    type Count = fn(&RobotSummary) -> u64;
    let counts: [(&str, Option<u64>, &'static str, Count); 2] = [
        (
            "max_slack_active_steps",
            limits.max_slack_active_steps,
            "steps",
            |r| r.slack_active_steps,
        ),
        ("max_qp_failures", limits.max_qp_failures, "failures", |r| {
            r.qp.failures
        }),
    ];
    for (metric, limit, unit, value) in counts {
        let Some(limit) = limit else { continue };
        out.push(match worst_robot(summary, value) {
            None => skipped(metric, limit as f64, "<=", unit, "the run has no robots"),
            Some((v, id)) => upper(
                metric,
                Some(v as f64),
                limit as f64,
                unit,
                Some(robot_worst(&id, None)),
            ),
        });
    }

    if let Some(limit) = limits.max_tracker_rmse_m {
        out.push(match &summary.tracker {
            None => skipped(
                "max_tracker_rmse_m",
                limit,
                "<=",
                "m",
                "the summary has no tracker (sensing is not `camera`)",
            ),
            Some(t) => upper("max_tracker_rmse_m", Some(t.rmse_m), limit, "m", None),
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_print_short_and_stable() {
        assert_eq!(num(0.25), "0.25");
        assert_eq!(num(3.0), "3");
        assert_eq!(num(-0.00001), "0");
        assert_eq!(num(12.34567), "12.3457");
        assert_eq!(num(-1.5), "-1.5");
    }
}

//! `summary.json`: the one type a run's summary is written from and read back through
//! ([`Summary`]), and the combined summary of a scenario with variants ([`VariantsSummary`]).

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::metrics::{BodyTracking, PairSummary, RobotSummary, TrackerStats};
use crate::model::Model;

/// Pairs the terminal summary prints (the closest, when there are more: a swarm's).
const TERMINAL_PAIRS: usize = 12;

/// `value` with `decimals` decimals, or "-" when there is none (a table cell).
fn fixed_or_dash(value: Option<f64>, decimals: usize) -> String {
    value.map_or_else(|| "-".to_string(), |x| format!("{x:.decimals$}"))
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Still running (a summary left by a run that died, or read before the end).
    Running,
    /// The whole duration was simulated.
    Complete,
    /// Stopped early by an interrupt (Ctrl-C).
    Interrupted,
    /// Stopped early by an error.
    Failed,
}

impl RunStatus {
    /// The status as `summary.json` writes it (`complete`, `interrupted`, …).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Running => "running",
            Self::Complete => "complete",
            Self::Interrupted => "interrupted",
            Self::Failed => "failed",
        }
    }
}

/// What produced a run: the program and the exact scenario.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Provenance {
    /// shoal's version.
    pub shoal_version: String,
    /// The git commit shoal was built from, when built from a checkout (`-dirty` if it had
    /// uncommitted changes).
    pub git_commit: Option<String>,
    /// SHA-256 of the resolved scenario (`scenario.toml`), hex.
    pub scenario_sha256: String,
}

impl Provenance {
    /// The provenance of a run of `model` by this build.
    pub fn of(model: &Model) -> Self {
        Self {
            shoal_version: env!("CARGO_PKG_VERSION").to_string(),
            git_commit: option_env!("SHOAL_GIT_COMMIT")
                .filter(|c| !c.is_empty())
                .map(str::to_string),
            scenario_sha256: model.hash().to_string(),
        }
    }
}

/// `summary.json` of one run (SPEC §9).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Seed used.
    pub seed: u64,
    /// How the run ended.
    pub status: RunStatus,
    /// True only when the whole duration was simulated: always `status == Complete`, kept as a
    /// boolean for shell checks (`jq -e .complete summary.json`).
    pub complete: bool,
    /// Why the run stopped early, if it did.
    pub stop_reason: Option<String>,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Control steps simulated.
    pub control_steps: u64,
    /// Physics steps simulated.
    pub physics_steps: u64,
    /// Wall-clock time of the run, s (not deterministic).
    pub wall_time_s: f64,
    /// Simulated seconds per wall-clock second (not deterministic).
    pub real_time_factor: f64,
    /// Physical contacts over all robot–robot and robot–obstacle pairs.
    pub contacts: u64,
    /// Robot contacts with the pool's walls or floor.
    pub wall_contacts: u64,
    /// Minimum clearance over all pairs, m.
    pub min_clearance_m: Option<f64>,
    /// Per robot.
    pub robots: Vec<RobotSummary>,
    /// Per pair: all of them, or in a swarm the near and the worst ones
    /// ([`crate::metrics::Metrics::pair_summaries`]).
    pub pairs: Vec<PairSummary>,
    /// The vision tracker against ground truth (camera runs only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracker: Option<TrackerStats>,
    /// The tracker per body, with the time each spent outside the camera's view (camera runs).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tracker_bodies: Vec<BodyTracking>,
    /// What drew the camera frames (`wgpu: <adapter>` or `raycast (CPU)`), if any were drawn.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_renderer: Option<String>,
    /// Camera frames written to `frames/` (`--frames-every`), if asked for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames_written: Option<usize>,
    /// What produced the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<Provenance>,
}

impl Summary {
    /// Read a `summary.json`.
    pub fn from_json(text: &str) -> Result<Self, serde_json::Error> {
        serde_json::from_str(text)
    }
}

/// One variant's summary in the combined `summary.json` of a scenario with variants.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VariantSummary {
    /// Variant name.
    pub name: String,
    /// Its run's summary.
    #[serde(flatten)]
    pub summary: Summary,
}

/// The combined `summary.json` of a scenario with `[[variants]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VariantsSummary {
    /// Scenario name.
    pub scenario: String,
    /// Seed used.
    pub seed: u64,
    /// True when every variant completed.
    pub complete: bool,
    /// Each variant, in file order.
    pub variants: Vec<VariantSummary>,
}

/// A `summary.json` of either kind, as read back from a run folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum AnySummary {
    /// A scenario with variants.
    Variants(VariantsSummary),
    /// A single run.
    Run(Box<Summary>),
}

impl Summary {
    /// The summary as `shoal run` prints it.
    pub fn text(&self, out_dir: &Path) -> String {
        let s = self;
        let mut out = String::new();
        let _ = writeln!(
            out,
            "{}: {}, {:.1} s simulated in {:.2} s ({:.0}x real time), seed {}",
            s.scenario,
            s.status.as_str(),
            s.sim_time_s,
            s.wall_time_s,
            s.real_time_factor,
            s.seed
        );
        let _ = writeln!(
            out,
            "  contacts {}  wall contacts {}  min clearance {}",
            s.contacts,
            s.wall_contacts,
            s.min_clearance_m
                .map(|c| format!("{c:.3} m"))
                .unwrap_or_else(|| "-".to_string())
        );
        for r in &s.robots {
            let _ = writeln!(
                out,
                "  {:<12} rmse {:.3} m  path {:.2} m  goal {}  final error {:.3} m  effort {:.1} N s",
                r.id,
                r.tracking_rmse_m,
                r.path_length_m,
                r.time_to_goal_s
                    .map(|t| format!("{t:.1} s"))
                    .unwrap_or_else(|| "not settled".to_string()),
                r.final_error_m,
                r.control_effort_ns
            );
            if r.qp.solves > 0 {
                let _ = writeln!(
                    out,
                    "  {:<12} qp {} solves, {} failures, {} fallbacks, p50 {:.0} us, p99 {:.0} us, \
                     slack active {} steps",
                "",
                r.qp.solves,
                r.qp.failures,
                r.qp.fallbacks,
                r.qp.p50_us.unwrap_or(0.0),
                r.qp.p99_us.unwrap_or(0.0),
                r.slack_active_steps
            );
            }
        }
        if let Some(t) = &s.tracker {
            let _ = writeln!(
                out,
                "  camera       {} frames, tracker recall {:.1} %, rmse {:.1} mm, {} id switches",
                t.frames,
                100.0 * t.recall,
                1000.0 * t.rmse_m,
                t.id_switches
            );
        }
        for b in s.tracker_bodies.iter().filter(|b| b.frames_out_of_view > 0) {
            let _ = writeln!(
                out,
                "  warning: {} was outside the camera's view for {:.1} s ({} frames, the first \
                 at t = {:.1} s); its recall {:.1} %",
                b.id,
                b.out_of_view_s,
                b.frames_out_of_view,
                b.first_out_of_view_t_s.unwrap_or(0.0),
                100.0 * b.recall
            );
        }
        if let Some(r) = &s.camera_renderer {
            let _ = writeln!(out, "  frames by    {r}");
        }
        if let Some(n) = s.frames_written {
            let _ = writeln!(
                out,
                "  frames       {n} written to {}",
                out_dir.join("frames").display()
            );
        }
        // A swarm's pairs: the closest few here, all of them in summary.json.
        let mut shown: Vec<&PairSummary> = s.pairs.iter().collect();
        if shown.len() > TERMINAL_PAIRS {
            shown.sort_by(|a, b| a.min_clearance_m.total_cmp(&b.min_clearance_m));
            shown.truncate(TERMINAL_PAIRS);
        }
        for p in &shown {
            let _ = writeln!(
                out,
                "  {:<12} {:<12} min distance {:.3} m at {:.1} s, clearance {:.3} m, contacts {}",
                p.a, p.b, p.min_distance_m, p.t_min_s, p.min_clearance_m, p.contacts
            );
        }
        if s.pairs.len() > shown.len() {
            let _ = writeln!(
                out,
                "  ... {} more pairs in summary.json",
                s.pairs.len() - shown.len()
            );
        }
        let _ = writeln!(out, "  outputs in {}", out_dir.display());
        out
    }
}

impl VariantsSummary {
    /// The variants side by side, as `shoal run` prints them: one column per variant, one row
    /// per key metric.
    pub fn text(&self, out_dir: &Path) -> String {
        let c = self;
        let mut out = String::new();
        let _ = writeln!(
            out,
            "{} (seed {}): {} variants",
            c.scenario,
            c.seed,
            c.variants.len()
        );
        let mut rows: Vec<(String, Vec<String>)> = vec![
            (
                "status".into(),
                c.variants
                    .iter()
                    .map(|v| v.summary.status.as_str().to_string())
                    .collect(),
            ),
            (
                "contacts".into(),
                c.variants
                    .iter()
                    .map(|v| v.summary.contacts.to_string())
                    .collect(),
            ),
            (
                "min clearance m".into(),
                c.variants
                    .iter()
                    .map(|v| fixed_or_dash(v.summary.min_clearance_m, 3))
                    .collect(),
            ),
        ];
        let n_robots = c
            .variants
            .first()
            .map(|v| v.summary.robots.len())
            .unwrap_or(0);
        for i in 0..n_robots {
            let id = c.variants[0].summary.robots[i].id.clone();
            let col = |f: &dyn Fn(&RobotSummary) -> String| -> Vec<String> {
                c.variants
                    .iter()
                    .map(|v| v.summary.robots.get(i).map(f).unwrap_or_default())
                    .collect()
            };
            rows.push((
                format!("{id} rmse m"),
                col(&|r| format!("{:.4}", r.tracking_rmse_m)),
            ));
            rows.push((
                format!("{id} mse x m2"),
                col(&|r| format!("{:.5}", r.tracking_mse_m2.x)),
            ));
            rows.push((
                format!("{id} mse y m2"),
                col(&|r| format!("{:.5}", r.tracking_mse_m2.y)),
            ));
            rows.push((
                format!("{id} path m"),
                col(&|r| format!("{:.3}", r.path_length_m)),
            ));
            rows.push((
                format!("{id} final err m"),
                col(&|r| format!("{:.3}", r.final_error_m)),
            ));
            rows.push((
                format!("{id} hold path m"),
                col(&|r| format!("{:.3}", r.hold_path_m)),
            ));
            rows.push((
                format!("{id} hold err m"),
                col(&|r| fixed_or_dash(r.hold_error_clear_m, 3)),
            ));
            rows.push((
                format!("{id} goal s"),
                col(&|r| fixed_or_dash(r.time_to_goal_s, 1)),
            ));
        }
        let n_pairs = c
            .variants
            .first()
            .map(|v| v.summary.pairs.len())
            .unwrap_or(0);
        for k in 0..n_pairs {
            let p = &c.variants[0].summary.pairs[k];
            let label = format!("{}~{} min d m", p.a, p.b);
            rows.push((
                label,
                c.variants
                    .iter()
                    .map(|v| {
                        // A swarm lists its near pairs only: match them by their bodies.
                        v.summary
                            .pairs
                            .iter()
                            .find(|q| q.a == p.a && q.b == p.b)
                            .map(|p| format!("{:.3}", p.min_distance_m))
                            .unwrap_or_default()
                    })
                    .collect(),
            ));
        }
        let w0 = rows.iter().map(|r| r.0.len()).max().unwrap_or(0);
        let widths: Vec<usize> = c
            .variants
            .iter()
            .enumerate()
            .map(|(j, v)| {
                rows.iter()
                    .map(|r| r.1[j].len())
                    .max()
                    .unwrap_or(0)
                    .max(v.name.len())
            })
            .collect();
        let mut line = format!("  {:<w0$}", "");
        for (v, w) in c.variants.iter().zip(&widths) {
            line.push_str(&format!("  {:>w$}", v.name));
        }
        let _ = writeln!(out, "{line}");
        for (label, cells) in &rows {
            let mut line = format!("  {label:<w0$}");
            for (cell, w) in cells.iter().zip(&widths) {
                line.push_str(&format!("  {cell:>w$}"));
            }
            let _ = writeln!(out, "{line}");
        }
        let _ = writeln!(out, "  outputs in {}", out_dir.display());
        out
    }
}

//! The statistics of a sweep, per group (scenario file × grid point × variant): `sweep.json`
//! ([`SweepReport`]) and `sweep.csv` ([`StatsRow`]) from the deterministic metrics of each case's
//! summary, `timing.json` ([`TimingReport`]) and `timing.csv` from its wall-clock ones, and the
//! table printed at the end of a sweep.
//!
//! Everything here is a function of the sweep's plan and its finished cases taken in index
//! order, so the same cases give the same bytes however they were run, sharded and merged.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::stats::{mean, mean_ci95, quantile_sorted, sd, wilson95};
use super::{CaseLine, GroupId, Plan, SweepSpec};
use crate::output::{self, OutputError};
use crate::summary::{RunStatus, Summary};

/// Which way a metric gets worse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Worse {
    /// Larger values are worse (an RMSE, a time, an effort).
    Higher,
    /// Smaller values are worse (a clearance, a recall).
    Lower,
}

/// A case that is the worst of a metric in its group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorstCase {
    /// Its value (None: the metric has no value in that run, e.g. a goal never reached).
    pub value: Option<f64>,
    /// The case's index.
    pub index: u64,
    /// The case's key.
    pub key: String,
    /// Its seed.
    pub seed: u64,
    /// The command that replays it, run in the sweep folder (None for wall-clock metrics).
    pub replay: Option<String>,
}

/// The distribution of one per-run metric over a group's cases.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricStats {
    /// The metric (`tracking_rmse_m`, `robots.robot-1.time_to_goal_s`, …; see the README).
    pub metric: String,
    /// Which way it gets worse.
    pub worse: Worse,
    /// Runs with a value.
    pub n: u64,
    /// Runs that report the metric without a value (a goal never reached).
    pub missing: u64,
    /// Mean.
    pub mean: Option<f64>,
    /// Sample standard deviation (n − 1).
    pub sd: Option<f64>,
    /// Median.
    pub median: Option<f64>,
    /// 5th percentile (linear interpolation, type 7).
    pub p5: Option<f64>,
    /// 95th percentile.
    pub p95: Option<f64>,
    /// Smallest value.
    pub min: Option<f64>,
    /// Largest value.
    pub max: Option<f64>,
    /// 95 % confidence interval of the mean, t-based (n ≥ 2).
    pub ci95: Option<[f64; 2]>,
    /// The worst case (a run without a value is the worst; ties: the lowest index).
    pub worst: Option<WorstCase>,
}

/// A proportion of a group's runs, with its Wilson 95 % interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RateStats {
    /// `complete`, `collision_free`, `assert_pass` or `goal_reached`.
    pub rate: String,
    /// Runs for which it holds.
    pub successes: u64,
    /// Runs.
    pub trials: u64,
    /// successes / trials.
    pub value: Option<f64>,
    /// Wilson score 95 % interval.
    pub ci95: Option<[f64; 2]>,
    /// The first case (lowest index) for which it does not hold.
    pub first_failure: Option<WorstCase>,
}

/// The statistics of one group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupStats {
    /// The group.
    #[serde(flatten)]
    pub id: GroupId,
    /// Cases planned in the group.
    pub cases: u64,
    /// Cases finished.
    pub done: u64,
    /// The rates.
    pub rates: Vec<RateStats>,
    /// Every per-run metric the runs report.
    pub metrics: Vec<MetricStats>,
}

impl GroupStats {
    /// The metric called `name`, if the group's runs report it.
    pub fn metric(&self, name: &str) -> Option<&MetricStats> {
        self.metrics.iter().find(|m| m.metric == name)
    }

    /// The rate called `name`.
    pub fn rate(&self, name: &str) -> Option<&RateStats> {
        self.rates.iter().find(|r| r.rate == name)
    }
}

/// `sweep.json`: the statistics of a sweep, with nothing that depends on wall-clock time, the
/// number of jobs or how the cases were sharded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepReport {
    /// The sweep.
    pub spec: SweepSpec,
    /// Cases in the sweep.
    pub cases: u64,
    /// Cases finished (in this folder).
    pub done: u64,
    /// Indices of the cases not finished (in this folder).
    pub missing: Vec<u64>,
    /// Per scenario file × grid point × variant, in plan order.
    pub groups: Vec<GroupStats>,
}

/// The wall-clock statistics of one group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupTiming {
    /// The group.
    #[serde(flatten)]
    pub id: GroupId,
    /// `wall_time_s`, `real_time_factor`, `qp_p50_us`, `qp_p99_us` (when the runs solve QPs).
    pub metrics: Vec<MetricStats>,
}

/// `timing.json`: the wall-clock statistics, apart from [`SweepReport`] because they differ
/// between two runs of the same sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingReport {
    /// Sum of the cases' wall-clock times, s (CPU-seconds of work, about).
    pub case_time_s: f64,
    /// Per group, in plan order.
    pub groups: Vec<GroupTiming>,
}

/// One value of a metric in one run: None when reported without a value.
struct Sample {
    metric: String,
    worse: Worse,
    value: Option<f64>,
}

fn sample(metric: impl Into<String>, worse: Worse, value: Option<f64>) -> Sample {
    Sample {
        metric: metric.into(),
        worse,
        value,
    }
}

fn max_of(v: impl Iterator<Item = f64>) -> Option<f64> {
    v.reduce(f64::max)
}

/// The deterministic per-run metrics of a summary (see the README for each one's definition).
fn run_metrics(s: &Summary) -> Vec<Sample> {
    use Worse::{Higher, Lower};
    let mut out = vec![sample("contacts", Higher, Some(s.contacts as f64))];
    if !s.pairs.is_empty() {
        out.push(sample("min_clearance_m", Lower, s.min_clearance_m));
        let d = s.pairs.iter().map(|p| p.min_distance_m).reduce(f64::min);
        out.push(sample("min_distance_m", Lower, d));
    }
    let robots = &s.robots;
    if !robots.is_empty() {
        let rmse = max_of(robots.iter().map(|r| r.tracking_rmse_m));
        out.push(sample("tracking_rmse_m", Higher, rmse));
        // The last robot to reach its goal; none when one never does.
        let goal = robots
            .iter()
            .map(|r| r.time_to_goal_s)
            .collect::<Option<Vec<f64>>>()
            .and_then(|t| max_of(t.into_iter()));
        out.push(sample("time_to_goal_s", Higher, goal));
        let effort: f64 = robots.iter().map(|r| r.control_effort_ns).sum();
        out.push(sample("control_effort_ns", Higher, Some(effort)));
        let excess = max_of(robots.iter().filter_map(|r| r.path_excess_ratio));
        if excess.is_some() {
            out.push(sample("path_excess_ratio", Higher, excess));
        }
        // Station keeping clear of obstacles, the worst robot (runs whose references stop).
        let hold = max_of(robots.iter().filter_map(|r| r.hold_error_clear_m));
        if hold.is_some() {
            out.push(sample("hold_error_clear_m", Higher, hold));
        }
        if robots.iter().any(|r| r.qp.solves > 0) {
            let slack: u64 = robots.iter().map(|r| r.slack_active_steps).sum();
            out.push(sample("slack_active_steps", Higher, Some(slack as f64)));
            let failures: u64 = robots.iter().map(|r| r.qp.failures).sum();
            out.push(sample("qp_failures", Higher, Some(failures as f64)));
        }
    }
    if let Some(t) = &s.tracker {
        out.push(sample("tracker_recall", Lower, Some(t.recall)));
        out.push(sample("tracker_rmse_m", Higher, Some(t.rmse_m)));
    }
    if robots.len() > 1 {
        for r in robots {
            let name = |m: &str| format!("robots.{}.{m}", r.id);
            out.push(sample(
                name("tracking_rmse_m"),
                Higher,
                Some(r.tracking_rmse_m),
            ));
            out.push(sample(name("time_to_goal_s"), Higher, r.time_to_goal_s));
            out.push(sample(
                name("control_effort_ns"),
                Higher,
                Some(r.control_effort_ns),
            ));
        }
    }
    out
}

/// The wall-clock per-run metrics of a case.
fn timing_metrics(line: &CaseLine) -> Vec<Sample> {
    use Worse::{Higher, Lower};
    let s = &line.summary;
    let mut out = vec![
        sample("wall_time_s", Higher, Some(line.wall_time_s)),
        sample("real_time_factor", Lower, Some(s.real_time_factor)),
    ];
    if s.robots.iter().any(|r| r.qp.solves > 0) {
        let p50 = max_of(s.robots.iter().filter_map(|r| r.qp.p50_us));
        let p99 = max_of(s.robots.iter().filter_map(|r| r.qp.p99_us));
        out.push(sample("qp_p50_us", Higher, p50));
        out.push(sample("qp_p99_us", Higher, p99));
    }
    out
}

/// A case's per-run values by metric name: the deterministic ones, or (`wall`) the wall-clock
/// ones.
pub(super) fn metric_values(line: &CaseLine, wall: bool) -> Vec<(String, Option<f64>)> {
    let samples = match wall {
        true => timing_metrics(line),
        false => run_metrics(&line.summary),
    };
    samples.into_iter().map(|s| (s.metric, s.value)).collect()
}

/// The replay command of a case's `worst/` folder, run in the sweep folder.
fn replay(key: &str) -> String {
    format!("sh worst/{}/replay.sh", crate::check::case_dir_name(key))
}

fn worst_case(line: &CaseLine, value: Option<f64>, replayable: bool) -> WorstCase {
    WorstCase {
        value,
        index: line.index,
        key: line.key.clone(),
        seed: line.seed,
        replay: replayable.then(|| replay(&line.key)),
    }
}

/// The statistics of each metric over `cases` (index order), metrics in order of first report.
fn metric_stats(
    cases: &[&CaseLine],
    metrics: fn(&CaseLine) -> Vec<Sample>,
    replayable: bool,
) -> Vec<MetricStats> {
    // (metric, worse, [(case, value)]) in order of first appearance.
    type Column<'a> = (String, Worse, Vec<(&'a CaseLine, Option<f64>)>);
    let mut table: Vec<Column> = Vec::new();
    for line in cases {
        for s in metrics(line) {
            match table.iter_mut().find(|t| t.0 == s.metric) {
                Some(t) => t.2.push((line, s.value)),
                None => table.push((s.metric, s.worse, vec![(line, s.value)])),
            }
        }
    }
    table
        .into_iter()
        .map(|(metric, worse, samples)| {
            let values: Vec<f64> = samples.iter().filter_map(|s| s.1).collect();
            let mut sorted = values.clone();
            sorted.sort_by(f64::total_cmp);
            let worse_than = |a: f64, b: f64| match worse {
                Worse::Higher => a > b,
                Worse::Lower => a < b,
            };
            // A run without a value is the worst; else the most extreme value, first index.
            let worst = samples
                .iter()
                .find(|s| s.1.is_none())
                .or_else(|| {
                    samples.iter().reduce(|a, b| match (a.1, b.1) {
                        (Some(x), Some(y)) if worse_than(y, x) => b,
                        _ => a,
                    })
                })
                .map(|(line, v)| worst_case(line, *v, replayable));
            MetricStats {
                metric,
                worse,
                n: values.len() as u64,
                missing: (samples.len() - values.len()) as u64,
                mean: mean(&values),
                sd: sd(&values),
                median: quantile_sorted(&sorted, 0.5),
                p5: quantile_sorted(&sorted, 0.05),
                p95: quantile_sorted(&sorted, 0.95),
                min: sorted.first().copied(),
                max: sorted.last().copied(),
                ci95: mean_ci95(&values),
                worst,
            }
        })
        .collect()
}

fn rate(name: &str, cases: &[&CaseLine], holds: impl Fn(&CaseLine) -> bool) -> RateStats {
    let trials = cases.len() as u64;
    let successes = cases.iter().filter(|c| holds(c)).count() as u64;
    RateStats {
        rate: name.to_string(),
        successes,
        trials,
        value: (trials > 0).then(|| successes as f64 / trials as f64),
        ci95: wilson95(successes, trials),
        first_failure: cases
            .iter()
            .find(|c| !holds(c))
            .map(|c| worst_case(c, None, true)),
    }
}

fn rates(cases: &[&CaseLine]) -> Vec<RateStats> {
    vec![
        rate("complete", cases, |c| {
            c.summary.status == RunStatus::Complete
        }),
        rate("collision_free", cases, |c| c.summary.contacts == 0),
        rate("assert_pass", cases, |c| c.passed),
        rate("goal_reached", cases, |c| {
            c.summary.robots.iter().all(|r| r.time_to_goal_s.is_some())
        }),
    ]
}

/// The statistics of the finished cases `lines` (sorted by index, each once) of `plan`.
pub fn compute(plan: &Plan, lines: &[CaseLine]) -> (SweepReport, TimingReport) {
    let mut planned = vec![0u64; plan.groups.len()];
    for c in &plan.cases {
        planned[c.group] += 1;
    }
    let group_of = |l: &CaseLine| plan.cases.get(l.index as usize).map(|c| c.group);
    let mut groups = Vec::new();
    let mut timing = Vec::new();
    for (g, id) in plan.groups.iter().enumerate() {
        let cases: Vec<&CaseLine> = lines.iter().filter(|l| group_of(l) == Some(g)).collect();
        groups.push(GroupStats {
            id: id.clone(),
            cases: planned[g],
            done: cases.len() as u64,
            rates: rates(&cases),
            metrics: metric_stats(&cases, |l| run_metrics(&l.summary), true),
        });
        timing.push(GroupTiming {
            id: id.clone(),
            metrics: metric_stats(&cases, timing_metrics, false),
        });
    }
    let done: std::collections::BTreeSet<u64> = lines.iter().map(|l| l.index).collect();
    let sweep = SweepReport {
        spec: plan.spec.clone(),
        cases: plan.cases.len() as u64,
        done: done.len() as u64,
        missing: (0..plan.cases.len() as u64)
            .filter(|k| !done.contains(k))
            .collect(),
        groups,
    };
    let timing = TimingReport {
        case_time_s: lines.iter().map(|l| l.wall_time_s).sum(),
        groups: timing,
    };
    (sweep, timing)
}

/// One row of `sweep.csv` (and `timing.csv`): one statistic of one group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StatsRow {
    /// The scenario file.
    pub file: String,
    /// Its scenario name.
    pub scenario: String,
    /// The variant (empty: none).
    pub variant: Option<String>,
    /// The grid point's index.
    pub grid_point: usize,
    /// The grid point's values, `path=value` joined by `;`.
    pub grid: String,
    /// `metric` or `rate`.
    pub kind: String,
    /// The metric's or rate's name.
    pub name: String,
    /// Runs with a value (a rate: trials).
    pub n: u64,
    /// Runs without a value (a rate: empty).
    pub missing: Option<u64>,
    /// A rate's successes (a metric: empty).
    pub successes: Option<u64>,
    /// Mean (a rate: the rate).
    pub mean: Option<f64>,
    /// Sample standard deviation.
    pub sd: Option<f64>,
    /// Median.
    pub median: Option<f64>,
    /// 5th percentile.
    pub p5: Option<f64>,
    /// 95th percentile.
    pub p95: Option<f64>,
    /// Smallest value.
    pub min: Option<f64>,
    /// Largest value.
    pub max: Option<f64>,
    /// Lower end of the 95 % interval (t for a mean, Wilson for a rate).
    pub ci95_low: Option<f64>,
    /// Upper end.
    pub ci95_high: Option<f64>,
    /// The worst value (a rate: empty).
    pub worst: Option<f64>,
    /// The worst case's key (a rate: its first failure).
    pub worst_case: Option<String>,
    /// The worst case's seed.
    pub worst_seed: Option<u64>,
}

fn base_row(id: &GroupId, kind: &str, name: &str, n: u64) -> StatsRow {
    StatsRow {
        file: id.file.clone(),
        scenario: id.scenario.clone(),
        variant: id.variant.clone(),
        grid_point: id.grid_point,
        grid: id
            .grid
            .iter()
            .map(|g| format!("{}={}", g.path, g.value))
            .collect::<Vec<_>>()
            .join(";"),
        kind: kind.to_string(),
        name: name.to_string(),
        n,
        missing: None,
        successes: None,
        mean: None,
        sd: None,
        median: None,
        p5: None,
        p95: None,
        min: None,
        max: None,
        ci95_low: None,
        ci95_high: None,
        worst: None,
        worst_case: None,
        worst_seed: None,
    }
}

fn metric_row(id: &GroupId, m: &MetricStats) -> StatsRow {
    StatsRow {
        missing: Some(m.missing),
        mean: m.mean,
        sd: m.sd,
        median: m.median,
        p5: m.p5,
        p95: m.p95,
        min: m.min,
        max: m.max,
        ci95_low: m.ci95.map(|c| c[0]),
        ci95_high: m.ci95.map(|c| c[1]),
        worst: m.worst.as_ref().and_then(|w| w.value),
        worst_case: m.worst.as_ref().map(|w| w.key.clone()),
        worst_seed: m.worst.as_ref().map(|w| w.seed),
        ..base_row(id, "metric", &m.metric, m.n)
    }
}

impl SweepReport {
    /// The rows of `sweep.csv`: per group, its rates, then its metrics.
    pub fn rows(&self) -> Vec<StatsRow> {
        let mut rows = Vec::new();
        for g in &self.groups {
            for r in &g.rates {
                rows.push(StatsRow {
                    successes: Some(r.successes),
                    mean: r.value,
                    ci95_low: r.ci95.map(|c| c[0]),
                    ci95_high: r.ci95.map(|c| c[1]),
                    worst_case: r.first_failure.as_ref().map(|w| w.key.clone()),
                    worst_seed: r.first_failure.as_ref().map(|w| w.seed),
                    ..base_row(&g.id, "rate", &r.rate, r.trials)
                });
            }
            rows.extend(g.metrics.iter().map(|m| metric_row(&g.id, m)));
        }
        rows
    }

    /// The table printed at the end of a sweep: one row per group with its runs, the
    /// collision-free and `[assert]` pass rates with their intervals, and the mean (95 % CI) of
    /// the tracking RMSE, the worst min clearance and the mean time to goal; `timing` adds the
    /// median of the QP p99 latency.
    pub fn table(&self, timing: &TimingReport) -> String {
        let pct = |r: Option<&RateStats>| match r {
            Some(RateStats {
                value: Some(v),
                ci95: Some([lo, hi]),
                ..
            }) => format!("{:.0}% [{:.0}-{:.0}]", 100.0 * v, 100.0 * lo, 100.0 * hi),
            _ => "-".to_string(),
        };
        let mean_ci = |m: Option<&MetricStats>, scale: f64, decimals: usize| match m {
            Some(MetricStats {
                mean: Some(v),
                ci95,
                ..
            }) => match ci95 {
                Some([lo, hi]) => format!(
                    "{:.d$} [{:.d$}, {:.d$}]",
                    v * scale,
                    lo * scale,
                    hi * scale,
                    d = decimals
                ),
                None => format!("{:.d$}", v * scale, d = decimals),
            },
            _ => "-".to_string(),
        };
        let mut rows: Vec<Vec<String>> = vec![vec![
            "GROUP".into(),
            "RUNS".into(),
            "COLLISION-FREE".into(),
            "ASSERT PASS".into(),
            "RMSE cm (95% CI)".into(),
            "MIN CLEAR. m".into(),
            "GOAL s".into(),
            "QP p99 us".into(),
        ]];
        for (g, t) in self.groups.iter().zip(&timing.groups) {
            let clearance = g.metric("min_clearance_m").and_then(|m| m.worst.as_ref());
            let qp = t.metrics.iter().find(|m| m.metric == "qp_p99_us");
            rows.push(vec![
                g.id.label(),
                format!("{}/{}", g.done, g.cases),
                pct(g.rate("collision_free")),
                pct(g.rate("assert_pass")),
                mean_ci(g.metric("tracking_rmse_m"), 100.0, 2),
                clearance
                    .and_then(|w| w.value)
                    .map_or("-".to_string(), |v| {
                        format!("{v:.3} (s{})", clearance.map_or(0, |w| w.seed))
                    }),
                mean_ci(g.metric("time_to_goal_s"), 1.0, 1),
                qp.and_then(|m| m.median)
                    .map_or("-".to_string(), |v| format!("{v:.0}")),
            ]);
        }
        let mut out = crate::check::aligned(&rows, true);
        let _ = writeln!(
            out,
            "{} of {} cases; rates with Wilson 95% intervals, min clearance: the worst run (its seed)",
            self.done, self.cases
        );
        out
    }
}

impl TimingReport {
    /// The rows of `timing.csv`.
    pub fn rows(&self) -> Vec<StatsRow> {
        self.groups
            .iter()
            .flat_map(|g| g.metrics.iter().map(|m| metric_row(&g.id, m)))
            .collect()
    }
}

/// Write `rows` as CSV (header from [`StatsRow`]'s fields), atomically.
pub fn write_csv(path: &Path, rows: &[StatsRow]) -> Result<(), OutputError> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let err = |message: String| OutputError::Serialize {
        what: path.display().to_string(),
        message,
    };
    for r in rows {
        w.serialize(r).map_err(|e| err(e.to_string()))?;
    }
    let bytes = w.into_inner().map_err(|e| err(e.to_string()))?;
    output::write_atomic(path, &bytes)
}

/// Read `sweep.csv` or `timing.csv` back.
pub fn read_csv(path: &Path) -> Result<Vec<StatsRow>, OutputError> {
    let bad = |line: usize, message: String| OutputError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut r = csv::Reader::from_path(path).map_err(|e| bad(0, e.to_string()))?;
    r.deserialize()
        .enumerate()
        .map(|(k, row)| row.map_err(|e| bad(k + 2, e.to_string())))
        .collect()
}

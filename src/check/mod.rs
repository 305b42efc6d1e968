//! `shoal check`: run scenario files as CI assertions.
//!
//! Every scenario × variant × seed is one *case*. Cases are planned first (every file loaded and
//! validated, every variant built: a bad file stops the check before anything runs), run in
//! parallel on a rayon pool, and reported in plan order, so the table, the JUnit XML and the
//! repro folders do not depend on the number of jobs (only wall-clock times do). Each case's run
//! is held to its scenario's `[assert]` limits (see [`assertions::evaluate`]); each failing case
//! gets a repro folder: the resolved scenario, `violation.json`, `replay.sh` and a picture of
//! the moment of the first violation. Cases run in memory ([`Simulation`] and [`drive`], no
//! files) unless their outputs are asked for. A [`Shard`] (`--shard I/N`) keeps the cases whose
//! plan index `k` has `k % N == I`, so N machines split a check without talking to each other.

pub mod assertions;
pub mod junit;
pub mod picture;

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::driver::drive;
use crate::model::Model;
use crate::output;
use crate::run::{run_model, RunError, RunOptions};
use crate::scenario::{resolved_toml, AssertConfig, Override, Scenario};
use crate::sim::Simulation;
use crate::summary::Summary;
use assertions::{evaluate, AssertionResult, Outcome, Worst};

/// Why a check could not be carried out.
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    /// A path, a scenario file, an override or a seed range is wrong (exit status 2); the
    /// message holds every located problem, one per line.
    #[error("{0}")]
    BadInput(String),
    /// A report or repro file could not be written.
    #[error("cannot write {}: {message}", path.display())]
    Write {
        /// The file or folder.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The worker pool could not be started.
    #[error("cannot start {jobs} worker threads: {message}")]
    Pool {
        /// Threads asked for.
        jobs: usize,
        /// Why not.
        message: String,
    },
}

/// Options of a check.
#[derive(Debug, Clone)]
pub struct CheckOptions {
    /// Seeds each case runs with (None: each scenario's own seed).
    pub seeds: Option<Vec<u64>>,
    /// Worker threads (at least 1).
    pub jobs: usize,
    /// `--set` overrides applied to every scenario file before its variants.
    pub overrides: Vec<Override>,
    /// Keep each case's outputs in `out_dir/<case>/` (None: runs in memory, no files).
    pub out_dir: Option<PathBuf>,
    /// Run only this shard's cases (see [`Shard`]).
    pub shard: Option<Shard>,
    /// Raised from another thread (a signal handler, [`crate::interrupt`]) to stop: running
    /// cases end `interrupted`, cases not started yet are not run; all of them fail.
    pub interrupt: Option<Arc<AtomicBool>>,
}

impl Default for CheckOptions {
    fn default() -> Self {
        Self {
            seeds: None,
            jobs: 1,
            overrides: Vec::new(),
            out_dir: None,
            shard: None,
            interrupt: None,
        }
    }
}

/// Shard `index` of `count` (`--shard I/N`): the cases whose 0-based plan index `k` has
/// `k % count == index` (round robin, so that slow and fast cases spread over the shards). Every
/// shard plans the whole check the same way and keeps its own cases: N shards together run every
/// case exactly once.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard, 0-based (below `count`).
    pub index: u64,
    /// Shards in all (at least 1).
    pub count: u64,
}

impl Shard {
    /// True when the case at plan index `k` belongs to this shard.
    pub fn contains(&self, k: u64) -> bool {
        k % self.count == self.index
    }

    /// The items of this shard, by their position in `items`.
    pub fn select<T>(&self, items: Vec<T>) -> Vec<T> {
        items
            .into_iter()
            .zip(0u64..)
            .filter(|(_, k)| self.contains(*k))
            .map(|(t, _)| t)
            .collect()
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("`{s}`: expected I/N with 0 <= I < N, e.g. 0/4");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: u64 = i.trim().parse().map_err(|_| bad())?;
        let count: u64 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Most worker threads of a check (`--jobs`).
pub const MAX_JOBS: usize = 256;
/// Most seeds one check runs (`--seeds`): every case is planned before anything runs.
pub const MAX_SEEDS: u64 = 100_000;

/// One scenario × variant × seed.
#[derive(Debug, Clone)]
pub struct Case {
    /// Unique name, used as its folder name: `<scenario>[-<variant>]-seed<N>`.
    pub key: String,
    /// The scenario file.
    pub file: PathBuf,
    /// The file's scenario name (without the variant).
    pub scenario_name: String,
    /// The variant, if the scenario has variants.
    pub variant: Option<String>,
    /// Seed of the run.
    pub seed: u64,
    /// The scenario run: overrides, variant and seed applied.
    pub model: Model,
    /// The limits that hold for it (per-variant overrides applied).
    pub limits: AssertConfig,
}

impl Case {
    /// The JUnit test-case name: `seed 3` or `<variant> seed 3`.
    pub fn title(&self) -> String {
        match &self.variant {
            Some(v) => format!("{v} seed {}", self.seed),
            None => format!("seed {}", self.seed),
        }
    }

    /// The scenario written to the repro: the one run, its limits resolved for its variant.
    pub fn resolved_scenario(&self) -> Scenario {
        let mut s = self.model.scenario().clone();
        s.assert = self.limits.clone();
        s
    }
}

/// The outcome of one case.
#[derive(Debug, Clone)]
pub struct CaseResult {
    /// The case.
    pub case: Case,
    /// Its run's summary (none if the run could not be carried out).
    pub summary: Option<Summary>,
    /// Each assertion, in `[assert]` order.
    pub assertions: Vec<AssertionResult>,
    /// Why the run could not be carried out.
    pub error: Option<String>,
    /// Wall-clock time of the case, s (not deterministic).
    pub wall_time_s: f64,
    /// The check was interrupted before this case finished (it failed, and has no repro).
    pub interrupted: bool,
}

impl CaseResult {
    /// True when the run was carried out and no assertion failed (skips pass).
    pub fn passed(&self) -> bool {
        self.error.is_none() && self.assertions.iter().all(|a| a.outcome != Outcome::Fail)
    }

    /// The first violation: the earliest failing assertion with a time, else the first failing.
    pub fn first_violation(&self) -> Option<&AssertionResult> {
        let failing = || {
            self.assertions
                .iter()
                .filter(|a| a.outcome == Outcome::Fail)
        };
        failing()
            .filter_map(|a| a.worst.as_ref().and_then(|w| w.t_s).map(|t| (t, a)))
            .reduce(|x, y| if y.0 < x.0 { y } else { x })
            .map(|(_, a)| a)
            .or_else(|| failing().next())
    }
}

/// Every case's result, in plan order.
#[derive(Debug, Clone)]
pub struct CheckReport {
    /// One per case.
    pub results: Vec<CaseResult>,
}

impl CheckReport {
    /// True when every case passed.
    pub fn passed(&self) -> bool {
        self.results.iter().all(CaseResult::passed)
    }

    /// Failing cases (errors included).
    pub fn failed(&self) -> impl Iterator<Item = &CaseResult> {
        self.results.iter().filter(|r| !r.passed())
    }

    /// The results as a plain-text table, one row per assertion, then a count line. No times:
    /// the text is the same for any number of jobs.
    pub fn table(&self) -> String {
        let mut rows: Vec<[String; 6]> = vec![[
            "CASE".into(),
            "ASSERTION".into(),
            "RESULT".into(),
            "VALUE".into(),
            "LIMIT".into(),
            "WHERE".into(),
        ]];
        for r in &self.results {
            if let Some(e) = &r.error {
                rows.push([
                    r.case.key.clone(),
                    "run".into(),
                    "ERROR".into(),
                    "-".into(),
                    "-".into(),
                    e.replace('\n', " "),
                ]);
                continue;
            }
            if r.assertions.is_empty() {
                rows.push([
                    r.case.key.clone(),
                    "(none)".into(),
                    "pass".into(),
                    "-".into(),
                    "-".into(),
                    "no [assert] limits".into(),
                ]);
            }
            for a in &r.assertions {
                let mut place = a.worst.as_ref().map(Worst::short).unwrap_or_default();
                if let Some(n) = &a.note {
                    if !place.is_empty() {
                        place.push_str("; ");
                    }
                    place.push_str(n);
                }
                rows.push([
                    r.case.key.clone(),
                    a.metric.clone(),
                    a.outcome.label().into(),
                    a.value_text(),
                    a.limit_text(),
                    place,
                ]);
            }
        }
        let mut out = aligned(&rows, false);
        let failed = self.failed().count();
        let unfinished = self.unfinished();
        let note = if unfinished > 0 {
            format!(" ({unfinished} of them interrupted)")
        } else {
            String::new()
        };
        out.push_str(&format!(
            "{} cases: {} passed, {} failed{note}\n",
            self.results.len(),
            self.results.len() - failed,
            failed
        ));
        out.push_str(&self.closing_lines());
        out
    }

    /// The table's last lines: the slowest cases (what to shard or shorten first) and the
    /// tightest margin of any measured assertion (what fails first when something regresses).
    fn closing_lines(&self) -> String {
        let mut out = String::new();
        let mut slow: Vec<&CaseResult> = self.results.iter().collect();
        slow.sort_by(|a, b| {
            b.wall_time_s
                .total_cmp(&a.wall_time_s)
                .then_with(|| a.case.key.cmp(&b.case.key))
        });
        if !slow.is_empty() {
            let names: Vec<String> = slow
                .iter()
                .take(3)
                .map(|r| format!("{} {:.1} s", r.case.key, r.wall_time_s))
                .collect();
            out.push_str(&format!("slowest: {}\n", names.join(", ")));
        }
        if let Some((r, a, _)) = self.tightest_margin() {
            out.push_str(&format!(
                "tightest margin: {} {} {} (limit {})\n",
                r.case.key,
                a.metric,
                a.value_text(),
                a.limit_text()
            ));
        }
        out
    }

    /// The measured assertion (metres or seconds; counts have no margin to speak of) closest
    /// to its limit, relative to the limit (absolute where the limit is 0): its case, the
    /// assertion and the margin (negative: failing).
    pub fn tightest_margin(&self) -> Option<(&CaseResult, &AssertionResult, f64)> {
        self.results
            .iter()
            .flat_map(|r| r.assertions.iter().map(move |a| (r, a)))
            .filter(|(_, a)| matches!(a.unit, "m" | "s") && a.outcome != Outcome::Skip)
            .filter_map(|(r, a)| {
                let v = a.value?;
                let margin = if a.bound == ">=" {
                    v - a.limit
                } else {
                    a.limit - v
                };
                let scale = if a.limit == 0.0 { 1.0 } else { a.limit.abs() };
                Some((r, a, margin / scale))
            })
            .min_by(|x, y| x.2.total_cmp(&y.2))
    }

    /// Cases the check was interrupted before they finished.
    pub fn unfinished(&self) -> usize {
        self.results.iter().filter(|r| r.interrupted).count()
    }
}

/// `rows` as text columns two spaces apart, each as wide as its widest cell: left-aligned, or
/// (`right`) every column but the first right-aligned. Lines end without trailing spaces.
pub fn aligned<R: AsRef<[String]>>(rows: &[R], right: bool) -> String {
    let mut widths: Vec<usize> = Vec::new();
    for row in rows {
        for (k, cell) in row.as_ref().iter().enumerate() {
            let n = cell.chars().count();
            match widths.get_mut(k) {
                Some(w) => *w = (*w).max(n),
                None => widths.push(n),
            }
        }
    }
    let mut out = String::new();
    for row in rows {
        let mut line = String::new();
        for (k, cell) in row.as_ref().iter().enumerate() {
            let pad = " ".repeat(widths[k] - cell.chars().count());
            if k > 0 {
                line.push_str("  ");
            }
            match right && k > 0 {
                true => line.push_str(&format!("{pad}{cell}")),
                false => line.push_str(&format!("{cell}{pad}")),
            }
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
    out
}

/// The scenario files named by `paths`: a file as is, a folder's `*.toml` files recursively,
/// sorted by path within each folder.
pub fn scenario_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, CheckError> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), CheckError> {
        let read = std::fs::read_dir(dir).map_err(|e| {
            CheckError::BadInput(format!("{}: cannot read the folder: {e}", dir.display()))
        })?;
        let mut entries: Vec<PathBuf> = read.filter_map(|e| e.ok().map(|e| e.path())).collect();
        entries.sort();
        for p in entries {
            if p.is_dir() {
                walk(&p, out)?;
            } else if p.extension().is_some_and(|e| e == "toml") {
                out.push(p);
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            walk(p, &mut out)?;
        } else if p.is_file() {
            out.push(p.clone());
        } else {
            return Err(CheckError::BadInput(format!(
                "{}: no such file or folder",
                p.display()
            )));
        }
    }
    if out.is_empty() {
        return Err(CheckError::BadInput(
            "no scenario files (*.toml) found".to_string(),
        ));
    }
    Ok(out)
}

/// Parse `--seeds`: `N`, `A..B` (B excluded), `A..=B`, or a comma list of those.
pub fn parse_seeds(text: &str) -> Result<Vec<u64>, String> {
    // TOML integers are i64: a seed must fit to be written into a scenario file.
    const MAX_SEED: u64 = i64::MAX as u64;
    let number = |s: &str| -> Result<u64, String> {
        let v: u64 = s
            .trim()
            .parse()
            .map_err(|_| format!("`{s}` is not a seed (a whole number ≥ 0)"))?;
        if v > MAX_SEED {
            return Err(format!("seed {v} is above {MAX_SEED}"));
        }
        Ok(v)
    };
    let mut seeds = Vec::new();
    for part in text.split(',') {
        let part = part.trim();
        if let Some((a, b)) = part.split_once("..") {
            let (b, inclusive) = match b.strip_prefix('=') {
                Some(b) => (b, true),
                None => (b, false),
            };
            let (a, b) = (number(a)?, number(b)?);
            let end = if inclusive { b.saturating_add(1) } else { b };
            if end <= a {
                return Err(format!("`{part}` is an empty range"));
            }
            if end - a > MAX_SEEDS || seeds.len() as u64 + (end - a) > MAX_SEEDS {
                return Err(format!(
                    "`{part}` holds {} seeds; a check runs at most {MAX_SEEDS}",
                    end - a
                ));
            }
            seeds.extend(a..end);
        } else {
            seeds.push(number(part)?);
            if seeds.len() as u64 > MAX_SEEDS {
                return Err(format!("more than {MAX_SEEDS} seeds"));
            }
        }
    }
    let mut seen = std::collections::BTreeSet::new();
    seeds.retain(|s| seen.insert(*s));
    Ok(seeds)
}

/// Load, validate and expand every scenario file into cases, in file, variant, seed order.
/// Every problem of every file is reported at once.
pub fn plan(files: &[PathBuf], options: &CheckOptions) -> Result<Vec<Case>, CheckError> {
    let mut problems: Vec<String> = Vec::new();
    let mut cases: Vec<Case> = Vec::new();
    for file in files {
        match plan_file(file, options) {
            Ok(c) => cases.extend(c),
            Err(e) => problems.push(e),
        }
    }
    let mut keys = std::collections::BTreeMap::new();
    for c in &cases {
        if let Some(other) = keys.insert(c.key.clone(), c.file.clone()) {
            problems.push(format!(
                "{}: case `{}` is also a case of {}: scenario names must be unique in a check",
                c.file.display(),
                c.key,
                other.display()
            ));
        }
    }
    if problems.is_empty() {
        Ok(cases)
    } else {
        Err(CheckError::BadInput(problems.join("\n")))
    }
}

fn plan_file(file: &Path, options: &CheckOptions) -> Result<Vec<Case>, String> {
    let base = Model::load_with(file, &options.overrides).map_err(|e| e.to_string())?;
    let seeds = options.seeds.clone().unwrap_or_else(|| vec![base.seed()]);
    let mut out = Vec::new();
    let mut problems = Vec::new();
    for &seed in &seeds {
        let seeded = base.with_seed(seed).map_err(|e| e.to_string())?;
        let assert = &seeded.scenario().assert;
        if base.variants().is_empty() {
            out.push(Case {
                key: format!("{}-seed{seed}", base.name()),
                file: file.to_path_buf(),
                scenario_name: base.name().to_string(),
                variant: None,
                seed,
                limits: assert.resolve(None),
                model: seeded,
            });
            continue;
        }
        for v in base.variants() {
            match seeded.variant(v) {
                Ok(m) => out.push(Case {
                    key: format!("{}-seed{seed}", m.name()),
                    file: file.to_path_buf(),
                    scenario_name: base.name().to_string(),
                    variant: Some(v.name.clone()),
                    seed,
                    limits: m.scenario().assert.resolve(Some(&v.name)),
                    model: m,
                }),
                // The same problem for every seed: report it once.
                Err(e) if seed == seeds[0] => {
                    problems.push(format!("{}: variant `{}`: {e}", file.display(), v.name))
                }
                Err(_) => {}
            }
        }
    }
    if problems.is_empty() {
        Ok(out)
    } else {
        Err(problems.join("\n"))
    }
}

/// Why a case's run could not be carried out.
#[derive(Debug, thiserror::Error)]
enum CaseError {
    #[error(transparent)]
    Scenario(#[from] crate::scenario::ScenarioError),
    #[error(transparent)]
    Run(#[from] RunError),
    #[error(transparent)]
    Setup(#[from] crate::sim::SimError),
}

/// Run `model` to its end: in memory ([`Simulation`] and [`drive`] with no observer), or, with
/// `dir`, into that folder as `shoal run` writes it. The summary is the same either way.
fn run_one(
    model: &Model,
    dir: Option<&Path>,
    interrupt: Option<&Arc<AtomicBool>>,
) -> Result<Summary, CaseError> {
    // A check judges a run; it keeps no camera frames (`outputs.frames_every`).
    let model = model.edited(|s| s.outputs.frames_every = None)?;
    match dir {
        Some(dir) => {
            let options = RunOptions {
                interrupt: interrupt.cloned(),
                ..RunOptions::default()
            };
            Ok(run_model(&model, dir, options)?)
        }
        None => {
            let mut sim = Simulation::new(&model)?;
            // A panic mid-run is a bug in shoal; as in `run_model`, the run ends `failed` with
            // the reason instead of taking the other cases down with it.
            let driven = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                drive(&mut sim, &mut [], interrupt.map(|f| &**f))
            }));
            match driven {
                Ok((summary, _, finished)) => {
                    // Nothing observes the run, so nothing can fail to be written.
                    finished.map_err(RunError::from)?;
                    Ok(summary)
                }
                Err(panic) => Ok(crate::run::panicked_summary(&sim, panic.as_ref())),
            }
        }
    }
}

/// Run one case (in memory, or into `dir` when its outputs are to be kept) and hold it to its
/// limits; `interrupt` stops it early (its summary then says `interrupted`), and a case whose
/// flag is raised before it starts is not run.
pub fn run_case(
    case: &Case,
    dir: Option<&Path>,
    interrupt: Option<&Arc<AtomicBool>>,
) -> CaseResult {
    let started = Instant::now();
    if crate::interrupt::is_raised(interrupt.map(|f| f.as_ref())) {
        return CaseResult {
            case: case.clone(),
            summary: None,
            assertions: Vec::new(),
            error: Some("not run: the check was interrupted".to_string()),
            wall_time_s: 0.0,
            interrupted: true,
        };
    }
    let (summary, assertions, error) = match run_one(&case.model, dir, interrupt) {
        Ok(summary) => {
            let a = evaluate(&case.limits, &summary, case.model.duration_s());
            (Some(summary), a, None)
        }
        Err(e) => (None, Vec::new(), Some(e.to_string())),
    };
    let interrupted = summary
        .as_ref()
        .is_some_and(|s| s.status == crate::summary::RunStatus::Interrupted);
    CaseResult {
        case: case.clone(),
        summary,
        assertions,
        error,
        wall_time_s: started.elapsed().as_secs_f64(),
        interrupted,
    }
}

/// `f` over every item on a pool of `jobs` threads (1 to [`MAX_JOBS`], no more than the items);
/// results in the order of `items`.
pub fn par_map<T: Sync, R: Send>(
    items: &[T],
    jobs: usize,
    f: impl Fn(&T) -> R + Sync + Send,
) -> Result<Vec<R>, CheckError> {
    let jobs = jobs.clamp(1, MAX_JOBS).min(items.len().max(1));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| CheckError::Pool {
            jobs,
            message: e.to_string(),
        })?;
    Ok(pool.install(|| items.par_iter().map(f).collect()))
}

/// Run every case on `options.jobs` threads; `on_done` is called as each case ends (in any
/// order); the report is in plan order.
pub fn run_cases(
    cases: &[Case],
    options: &CheckOptions,
    on_done: &(dyn Fn(&CaseResult) + Sync),
) -> Result<CheckReport, CheckError> {
    let results = par_map(cases, options.jobs, |case| {
        let dir = options
            .out_dir
            .as_ref()
            .map(|root| output::join_inside(root, &case_dir_name(&case.key)));
        let r = match dir.transpose() {
            Ok(dir) => run_case(case, dir.as_deref(), options.interrupt.as_ref()),
            Err(e) => CaseResult {
                case: case.clone(),
                summary: None,
                assertions: Vec::new(),
                error: Some(e.to_string()),
                wall_time_s: 0.0,
                interrupted: false,
            },
        };
        on_done(&r);
        r
    })?;
    Ok(CheckReport { results })
}

/// `violation.json` of a repro folder.
#[derive(Debug, Clone, Serialize)]
pub struct Violation {
    /// The case.
    pub case: String,
    /// Its scenario file, as given to the check.
    pub scenario_file: String,
    /// The file's scenario name.
    pub scenario: String,
    /// The variant, if any.
    pub variant: Option<String>,
    /// Seed of the run.
    pub seed: u64,
    /// The first violation's metric (`collision_free`, `min_clearance_m`, …).
    pub metric: String,
    /// Its one-line description.
    pub message: String,
    /// Its time, s (null for a whole-run metric).
    pub t_s: Option<f64>,
    /// The pair (or robot) and the positions of both bodies at `t_s`.
    pub worst: Option<Worst>,
    /// The command that replays the run, run in the repro folder.
    pub replay: String,
    /// Every failing assertion.
    pub failures: Vec<AssertionResult>,
}

fn write_err(path: &Path) -> impl Fn(String) -> CheckError + '_ {
    move |message| CheckError::Write {
        path: path.to_path_buf(),
        message,
    }
}

/// The shell line that replays a case from inside its repro folder.
pub fn replay_command(case: &Case) -> String {
    format!("shoal run scenario.toml --seed {} --out replay", case.seed)
}

/// Write `dir/scenario.toml` (the case's resolved scenario: seed, overrides, variant and limits in
/// it) and `dir/replay.sh`, which replays the case into `dir/replay/` with [`replay_command`];
/// `comments` head the script, one comment line each. `dir` must exist.
pub fn write_replay(case: &Case, dir: &Path, comments: &[String]) -> Result<(), CheckError> {
    let toml_path = dir.join("scenario.toml");
    let text = resolved_toml(&case.resolved_scenario())
        .map_err(|e| write_err(&toml_path)(e.to_string()))?;
    output::write_atomic(&toml_path, text.as_bytes())
        .map_err(|e| write_err(&toml_path)(e.to_string()))?;
    // Every interpolated value is a comment line with its control characters escaped; the
    // command holds only the seed, a number.
    let mut script = String::from("#!/bin/sh\n");
    for c in comments {
        script.push_str(&format!("# {}\n", comment_text(c)));
    }
    script.push_str(&format!(
        "# Outputs go to replay/ beside this script; set SHOAL to pick a shoal binary.\n\
         cd \"$(dirname \"$0\")\" || exit 2\n\
         exec \"${{SHOAL:-shoal}}\" {command} \"$@\"\n",
        command = replay_command(case).trim_start_matches("shoal "),
    ));
    let script_path = dir.join("replay.sh");
    output::write_atomic(&script_path, script.as_bytes())
        .map_err(|e| write_err(&script_path)(e.to_string()))?;
    make_executable(&script_path).map_err(|e| write_err(&script_path)(e.to_string()))
}

/// The folder of a case (its key made safe for a file name) under `--out` and `--repro`.
pub fn case_dir_name(key: &str) -> String {
    output::safe_file_name(key)
}

/// `text` as one line of a shell comment: every control character (a line break would end the
/// comment and run the rest) written as its escape.
fn comment_text(text: &str) -> String {
    text.chars()
        .flat_map(|c| {
            if c.is_control() {
                c.escape_default().collect::<Vec<_>>()
            } else {
                vec![c]
            }
        })
        .collect()
}

/// Write `repro_dir/<case>/` for every failing case (plan order) that finished:
/// `scenario.toml` (resolved, its seed and limits in it), `violation.json`, `replay.sh` and
/// `violation.png` (the moment of the first violation). Interrupted cases get none, and once
/// `interrupt` is raised no more are written. Returns the folders written.
pub fn write_repros(
    report: &CheckReport,
    repro_dir: &Path,
    interrupt: Option<&AtomicBool>,
) -> Result<Vec<PathBuf>, CheckError> {
    let mut written = Vec::new();
    for r in report.failed().filter(|r| !r.interrupted) {
        if crate::interrupt::is_raised(interrupt) {
            break;
        }
        let dir = output::join_inside(repro_dir, &case_dir_name(&r.case.key))
            .map_err(|e| write_err(repro_dir)(e.to_string()))?;
        if dir.exists() {
            std::fs::remove_dir_all(&dir).map_err(|e| write_err(&dir)(e.to_string()))?;
        }
        output::create_dir(&dir).map_err(|e| write_err(&dir)(e.to_string()))?;
        let first = r.first_violation();
        let violation = Violation {
            case: r.case.key.clone(),
            scenario_file: r.case.file.display().to_string(),
            scenario: r.case.scenario_name.clone(),
            variant: r.case.variant.clone(),
            seed: r.case.seed,
            metric: first.map_or_else(|| "run".to_string(), |a| a.metric.clone()),
            message: first.map_or_else(|| r.error.clone().unwrap_or_default(), |a| a.message()),
            t_s: first.and_then(|a| a.worst.as_ref()).and_then(|w| w.t_s),
            worst: first.and_then(|a| a.worst.clone()),
            replay: replay_command(&r.case),
            failures: r
                .assertions
                .iter()
                .filter(|a| a.outcome == Outcome::Fail)
                .cloned()
                .collect(),
        };
        let json_path = dir.join("violation.json");
        output::write_json(&json_path, &violation)
            .map_err(|e| write_err(&json_path)(e.to_string()))?;

        write_replay(
            &r.case,
            &dir,
            &[
                format!(
                    "Replays the failing case {} of `shoal check` ({}):",
                    r.case.key,
                    r.case.file.display()
                ),
                violation.message.clone(),
            ],
        )?;

        let highlight = violation.worst.as_ref().map(|w| picture::Highlight {
            a: w.a.clone(),
            b: w.b.clone(),
            a_position_m: w.a_position_m,
            b_position_m: w.b_position_m,
        });
        let png = dir.join("violation.png");
        picture::draw_moment(
            &r.case.model,
            violation.t_s,
            highlight.as_ref(),
            &png,
            interrupt,
        )
        .map_err(|e| write_err(&png)(e.to_string()))?;
        written.push(dir);
    }
    Ok(written)
}

#[cfg(unix)]
fn make_executable(path: &Path) -> std::io::Result<()> {
    use std::os::unix::fs::PermissionsExt;
    let mut p = std::fs::metadata(path)?.permissions();
    p.set_mode(0o755);
    std::fs::set_permissions(path, p)
}

#[cfg(not(unix))]
fn make_executable(_path: &Path) -> std::io::Result<()> {
    Ok(())
}

/// Plan and run a whole check (no repro, no JUnit: see [`write_repros`], [`junit::junit_xml`]).
pub fn check(
    paths: &[PathBuf],
    options: &CheckOptions,
    on_done: &(dyn Fn(&CaseResult) + Sync),
) -> Result<CheckReport, CheckError> {
    let files = scenario_files(paths)?;
    let mut cases = plan(&files, options)?;
    if let Some(shard) = options.shard {
        cases = shard.select(cases);
    }
    run_cases(&cases, options, on_done)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_parse_as_ranges_and_lists() {
        assert_eq!(parse_seeds("3").unwrap(), vec![3]);
        assert_eq!(parse_seeds("1..4").unwrap(), vec![1, 2, 3]);
        assert_eq!(parse_seeds("1..=4").unwrap(), vec![1, 2, 3, 4]);
        assert_eq!(parse_seeds("5, 0..2, 5").unwrap(), vec![5, 0, 1]);
        assert!(parse_seeds("4..4").is_err());
        assert!(parse_seeds("a..3").is_err());
        assert!(parse_seeds("-1").is_err());
        assert!(parse_seeds("9223372036854775808").is_err());
    }

    #[test]
    fn shards_split_the_cases_round_robin_and_cover_them_once() {
        let s: Shard = "1/3".parse().unwrap();
        assert_eq!(s.to_string(), "1/3");
        assert_eq!(s.select((0..8).collect()), vec![1, 4, 7]);
        let all: Vec<u64> = (0..3)
            .flat_map(|i| Shard { index: i, count: 3 }.select((0..8).collect::<Vec<u64>>()))
            .collect();
        assert_eq!(all.len(), 8);
        for bad in ["3/3", "0/0", "1", "a/2", "-1/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }
}

//! `shoal sweep` and `shoal merge`: Monte-Carlo sweeps of scenario files over seeds and a
//! parameter grid, with statistics, sharded over machines (a Slurm job array, a CI matrix, a
//! Kubernetes Indexed Job) and merged back.
//!
//! **Cases.** Every scenario file × grid point × seed × variant is one case. Cases are numbered
//! from 0 in that order: files in the order given (folders expanded and sorted as `shoal check`
//! does), grid points in row-major order of the `--grid` axes (the last axis fastest), seeds in
//! `--seeds` order, variants in file order. A grid point's values are `--set` overrides applied
//! after the sweep's own `--set` and before the variants (a variant that sets the same field
//! wins). Planning is `shoal check`'s ([`check::plan`]), so `[assert]` limits, variants and
//! overrides mean what they mean there.
//!
//! **Shards.** `--shard I/N` keeps the cases with `index % N == I` ([`Shard`]); every shard plans
//! the whole sweep and runs its own cases, so N shards need no coordination.
//!
//! **Files** of a sweep folder: `sweep-plan.json` (the sweep's definition, [`SweepPlanFile`]),
//! `cases.jsonl` (one [`CaseLine`] per finished case, appended and synced as each finishes, in
//! completion order), then, when the cases have run, `sweep.json` ([`report::SweepReport`]: the
//! statistics, deterministic), `sweep.csv` (the same, one [`report::StatsRow`] per statistic),
//! `timing.json` and `timing.csv` (the wall-clock statistics, kept apart), `worst/<case>/` (the
//! resolved scenario and `replay.sh` of each worst case), `plots/` and `report.html`. An
//! interrupted sweep keeps `cases.jsonl`; `--resume` runs only the cases it lacks. While a
//! sweep, a merge or the statistics write into the folder they hold its lock (`.shoal.lock`,
//! as a run's folder): a second one into the same folder is refused with the holder's pid.

pub mod report;
pub mod slurm;
pub mod stats;

mod plots;

use std::collections::{BTreeMap, BTreeSet};
use std::fs::{File, OpenOptions};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};

use crate::check::{self, Case, CheckError, CheckOptions, Shard};
use crate::output::{self, OutputError};
use crate::scenario::Override;
use crate::summary::{RunStatus, Summary};

/// Why a sweep (or a merge) could not be carried out.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A scenario file, an override, a grid axis or a seed range is wrong (exit status 2).
    #[error("{0}")]
    BadInput(String),
    /// A file could not be written or read.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// A sweep folder does not hold what it should (another sweep's files, a damaged line).
    #[error("{}: {message}", path.display())]
    Folder {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The worker pool could not be started, or a repro could not be written.
    #[error(transparent)]
    Check(#[from] CheckError),
    /// The plots or the report could not be made.
    #[error("cannot plot the sweep: {0}")]
    Plot(#[from] crate::plot::PlotError),
}

fn folder_err(path: &Path, message: impl Into<String>) -> SweepError {
    SweepError::Folder {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// One `--grid` axis: a field path and the values it takes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct GridAxis {
    /// Dotted field path, as `--set` takes it (`controller.vo.threshold_m`, `robots[0].start_m`).
    pub path: String,
    /// The values, as TOML text (`0.2`, `"mpc"` or a bare word, `[0.4, 1.0, -0.3]`).
    pub values: Vec<String>,
}

/// Split `text` at the commas that are not inside brackets, braces or quotes.
fn split_top_level(text: &str) -> Vec<String> {
    let mut parts = Vec::new();
    let mut depth = 0i32;
    let mut quote: Option<char> = None;
    let mut current = String::new();
    for c in text.chars() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth -= 1,
            (None, ',') if depth == 0 => {
                parts.push(std::mem::take(&mut current));
                continue;
            }
            _ => {}
        }
        current.push(c);
    }
    parts.push(current);
    parts
}

impl std::str::FromStr for GridAxis {
    type Err = String;
    /// `path=v1,v2,...`; commas inside `[...]`, `{...}` and quotes belong to their value.
    fn from_str(s: &str) -> Result<Self, String> {
        let (path, values) = s
            .split_once('=')
            .ok_or_else(|| format!("`{s}`: expected path.to.field=v1,v2,..."))?;
        let path = path.trim().to_string();
        if path == "seed" {
            return Err(format!("`{s}`: sweep seeds with --seeds, not --grid"));
        }
        let values: Vec<String> = split_top_level(values)
            .into_iter()
            .map(|v| v.trim().to_string())
            .collect();
        let mut seen = BTreeSet::new();
        for v in &values {
            if v.is_empty() {
                return Err(format!("`{s}`: an empty value"));
            }
            if !seen.insert(v.as_str()) {
                return Err(format!("`{s}`: the value `{v}` is given twice"));
            }
            Override::new(&path, v).map_err(|e| format!("`{s}`: {e}"))?;
        }
        Ok(Self { path, values })
    }
}

/// One grid value of a case: a field path and the value it was set to.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct GridValue {
    /// The field path.
    pub path: String,
    /// Its value, as given (TOML text).
    pub value: String,
}

/// What a sweep runs: everything of its command line that decides its cases.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SweepSpec {
    /// The scenario files, folders expanded, as given (relative to the working folder).
    pub files: Vec<String>,
    /// The seeds (None: each file's own seed).
    pub seeds: Option<Vec<u64>>,
    /// The grid axes, in `--grid` order.
    pub grid: Vec<GridAxis>,
    /// The `--set` overrides of every case, `path=value`.
    pub set: Vec<String>,
}

impl SweepSpec {
    /// The grid points in row-major order (the last axis fastest); one empty point without a grid.
    pub fn grid_points(&self) -> Vec<Vec<GridValue>> {
        let mut points: Vec<Vec<GridValue>> = vec![Vec::new()];
        for axis in &self.grid {
            points = points
                .into_iter()
                .flat_map(|p| {
                    axis.values.iter().map(move |v| {
                        let mut q = p.clone();
                        q.push(GridValue {
                            path: axis.path.clone(),
                            value: v.clone(),
                        });
                        q
                    })
                })
                .collect();
        }
        points
    }

    /// The `shoal sweep` arguments that give this spec (files, `--seeds`, `--grid`, `--set`).
    pub fn args(&self) -> Vec<String> {
        let mut out = self.files.clone();
        if let Some(seeds) = &self.seeds {
            out.push("--seeds".into());
            out.push(seeds_text(seeds));
        }
        for axis in &self.grid {
            out.push("--grid".into());
            out.push(format!("{}={}", axis.path, axis.values.join(",")));
        }
        for s in &self.set {
            out.push("--set".into());
            out.push(s.clone());
        }
        out
    }
}

/// Seeds as `--seeds` takes them, runs of consecutive seeds as `A..B`: `0..8`, `5,0..2`.
pub fn seeds_text(seeds: &[u64]) -> String {
    let mut parts = Vec::new();
    let mut k = 0;
    while k < seeds.len() {
        let start = seeds[k];
        let mut end = k;
        while end + 1 < seeds.len() && seeds[end + 1] == seeds[end].wrapping_add(1) {
            end += 1;
        }
        parts.push(if end == k {
            start.to_string()
        } else {
            format!("{start}..{}", seeds[end] + 1)
        });
        k = end + 1;
    }
    parts.join(",")
}

/// `sweep-plan.json`: the sweep a folder belongs to, and which of its cases it runs.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SweepPlanFile {
    /// The sweep.
    pub spec: SweepSpec,
    /// Cases in the whole sweep.
    pub cases: u64,
    /// The shard this folder runs (None: every case; a merged folder).
    pub shard: Option<Shard>,
}

/// One grid point × variant of one scenario file: the cases that differ only by seed.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct GroupId {
    /// The scenario file.
    pub file: String,
    /// Its scenario name.
    pub scenario: String,
    /// The variant, if the file has variants.
    pub variant: Option<String>,
    /// The grid point's index (row-major, see [`SweepSpec::grid_points`]).
    pub grid_point: usize,
    /// The grid point's values.
    pub grid: Vec<GridValue>,
}

impl GroupId {
    /// `scenario[-variant]` and the grid values: `fig10-moac · vo.threshold_m=0.2`.
    pub fn label(&self) -> String {
        let mut s = match &self.variant {
            Some(v) => format!("{}-{v}", self.scenario),
            None => self.scenario.clone(),
        };
        for g in &self.grid {
            s.push_str(&format!(" · {}={}", g.path, g.value));
        }
        s
    }
}

/// A planned case of a sweep.
#[derive(Debug, Clone)]
pub struct SweepCase {
    /// Its number in the sweep's order.
    pub index: u64,
    /// Its group in [`Plan::groups`].
    pub group: usize,
    /// The check case (model, limits, seed, variant); its key is the sweep's:
    /// `<scenario>[-<variant>][-g<point>]-seed<N>`.
    pub case: Case,
}

/// Every case of a sweep and its groups.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The sweep.
    pub spec: SweepSpec,
    /// Every case, by index.
    pub cases: Vec<SweepCase>,
    /// The groups, in order of their first case.
    pub groups: Vec<GroupId>,
}

/// Load and validate every file at every grid point and expand the sweep into cases (see the
/// module doc for the order). Every problem of every file is reported at once.
pub fn plan(spec: &SweepSpec) -> Result<Plan, SweepError> {
    let set: Vec<Override> = spec
        .set
        .iter()
        .map(|s| s.parse().map_err(SweepError::BadInput))
        .collect::<Result<_, _>>()?;
    let points = spec.grid_points();
    let mut problems: Vec<String> = Vec::new();
    let mut cases = Vec::new();
    let mut groups: Vec<GroupId> = Vec::new();
    let mut group_of: BTreeMap<(usize, usize, Option<String>), usize> = BTreeMap::new();
    for (fi, file) in spec.files.iter().enumerate() {
        for (gi, point) in points.iter().enumerate() {
            let mut overrides = set.clone();
            for g in point {
                let o = Override::new(&g.path, &g.value).map_err(SweepError::BadInput)?;
                overrides.push(o);
            }
            let options = CheckOptions {
                seeds: spec.seeds.clone(),
                overrides,
                ..CheckOptions::default()
            };
            let planned = match check::plan(&[PathBuf::from(file)], &options) {
                Ok(c) => c,
                Err(e) => {
                    let e = e.to_string();
                    if !problems.contains(&e) {
                        problems.push(e);
                    }
                    continue;
                }
            };
            for mut case in planned {
                let group = *group_of
                    .entry((fi, gi, case.variant.clone()))
                    .or_insert_with(|| {
                        groups.push(GroupId {
                            file: file.clone(),
                            scenario: case.scenario_name.clone(),
                            variant: case.variant.clone(),
                            grid_point: gi,
                            grid: point.clone(),
                        });
                        groups.len() - 1
                    });
                case.key = match spec.grid.is_empty() {
                    true => format!("{}-seed{}", case.model.name(), case.seed),
                    false => format!("{}-g{gi}-seed{}", case.model.name(), case.seed),
                };
                cases.push(SweepCase {
                    index: cases.len() as u64,
                    group,
                    case,
                });
            }
        }
    }
    let mut keys = BTreeMap::new();
    for c in &cases {
        if let Some(other) = keys.insert(c.case.key.clone(), c.case.file.clone()) {
            problems.push(format!(
                "{}: case `{}` is also a case of {}: scenario names must be unique in a sweep",
                c.case.file.display(),
                c.case.key,
                other.display()
            ));
        }
    }
    if !problems.is_empty() {
        return Err(SweepError::BadInput(problems.join("\n")));
    }
    Ok(Plan {
        spec: spec.clone(),
        cases,
        groups,
    })
}

/// One line of `cases.jsonl`: a finished case, its place in the sweep and its run's summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseLine {
    /// The case's number in the sweep's order.
    pub index: u64,
    /// The case's key, `<scenario>[-<variant>][-g<point>]-seed<N>`.
    pub key: String,
    /// Its group.
    #[serde(flatten)]
    pub group: GroupId,
    /// Its seed.
    pub seed: u64,
    /// True when every `[assert]` limit held.
    pub passed: bool,
    /// The failing assertions, one line each (metric, value, limit, where).
    pub failures: Vec<String>,
    /// Wall-clock time of the case, s (not deterministic).
    pub wall_time_s: f64,
    /// The run's summary.
    pub summary: Summary,
}

impl CaseLine {
    /// This line with every wall-clock field zeroed and the build's commit dropped: what two
    /// runs of the same case by the same program have in common.
    pub fn deterministic(&self) -> CaseLine {
        let mut c = self.clone();
        c.wall_time_s = 0.0;
        let s = &mut c.summary;
        s.wall_time_s = 0.0;
        s.real_time_factor = 0.0;
        for r in &mut s.robots {
            r.qp.p50_us = None;
            r.qp.p99_us = None;
        }
        if let Some(p) = &mut s.provenance {
            p.git_commit = None;
        }
        c
    }
}

/// The names of a sweep folder's files.
pub const PLAN_FILE: &str = "sweep-plan.json";
/// See [`PLAN_FILE`].
pub const CASES_FILE: &str = "cases.jsonl";

/// Read a folder's `sweep-plan.json`.
pub fn read_plan_file(dir: &Path) -> Result<SweepPlanFile, SweepError> {
    let path = dir.join(PLAN_FILE);
    let text = std::fs::read_to_string(&path)
        .map_err(|e| folder_err(&path, format!("not a sweep folder: {e}")))?;
    serde_json::from_str(&text).map_err(|e| folder_err(&path, e.to_string()))
}

/// Read a folder's `cases.jsonl` (none yet: no lines). A last line without its newline (a
/// process killed while writing it) is left out; any other bad line is an error.
pub fn read_cases(dir: &Path) -> Result<Vec<CaseLine>, SweepError> {
    let path = dir.join(CASES_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(folder_err(&path, e.to_string())),
    };
    let whole = match text.rfind('\n') {
        Some(k) => &text[..=k],
        None => "",
    };
    whole
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(k, l)| {
            serde_json::from_str(l).map_err(|e| folder_err(&path, format!("line {}: {e}", k + 1)))
        })
        .collect()
}

/// Appends lines to `cases.jsonl`: one `write` of the whole line and its newline, then a sync,
/// so that a line is either there whole or (at worst) a tail without its newline.
struct CaseLog {
    file: Mutex<File>,
    path: PathBuf,
}

impl CaseLog {
    /// Open `path` for appending; a tail without its newline (a killed writer) is cut off first.
    fn open(path: &Path) -> Result<Self, SweepError> {
        let io = |e: std::io::Error| folder_err(path, e.to_string());
        if let Ok(text) = std::fs::read(path) {
            let whole = text.iter().rposition(|&b| b == b'\n').map_or(0, |k| k + 1);
            if whole < text.len() {
                let f = OpenOptions::new().write(true).open(path).map_err(io)?;
                f.set_len(whole as u64).map_err(io)?;
            }
        }
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(io)?;
        Ok(Self {
            file: Mutex::new(file),
            path: path.to_path_buf(),
        })
    }

    fn append(&self, line: &CaseLine) -> Result<(), SweepError> {
        let mut text = serde_json::to_string(line).map_err(|e| OutputError::Serialize {
            what: self.path.display().to_string(),
            message: e.to_string(),
        })?;
        text.push('\n');
        let io = |e: std::io::Error| folder_err(&self.path, e.to_string());
        let mut f = self
            .file
            .lock()
            .map_err(|_| folder_err(&self.path, "a writer panicked"))?;
        f.write_all(text.as_bytes()).map_err(io)?;
        f.sync_data().map_err(io)
    }
}

/// Options of [`run_sweep`].
#[derive(Debug, Clone, Default)]
pub struct SweepOptions {
    /// Cases run in parallel (at least 1).
    pub jobs: usize,
    /// Run only this shard's cases.
    pub shard: Option<Shard>,
    /// Go on with the cases the folder already holds (a folder without any is started afresh).
    pub resume: bool,
    /// Keep each case's full run folder in `out/runs/<case>/`.
    pub keep: bool,
    /// Stops the sweep: no case starts after it is raised, running cases stop early and are not
    /// recorded (a resume runs them again).
    pub interrupt: Option<Arc<AtomicBool>>,
}

/// What [`run_sweep`] did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SweepRun {
    /// Cases of this folder (its shard's, or all).
    pub selected: u64,
    /// Cases already in `cases.jsonl` when it started (`--resume`).
    pub resumed: u64,
    /// Cases run and recorded now.
    pub ran: u64,
    /// Cases that could not be run (their errors, one per line; not recorded).
    pub errors: Vec<String>,
    /// Cases not run or stopped by the interrupt (not recorded).
    pub interrupted: u64,
}

impl SweepRun {
    /// True when every selected case is recorded.
    pub fn complete(&self) -> bool {
        self.resumed + self.ran == self.selected
    }
}

/// The case line of a case's result (None: not a finished case: an error or an interrupt).
fn case_line(c: &SweepCase, group: &GroupId, r: &check::CaseResult) -> Option<CaseLine> {
    let summary = r.summary.as_ref()?;
    if summary.status == RunStatus::Interrupted {
        return None;
    }
    Some(CaseLine {
        index: c.index,
        key: c.case.key.clone(),
        group: group.clone(),
        seed: c.case.seed,
        passed: r.passed(),
        failures: r
            .assertions
            .iter()
            .filter(|a| a.outcome == check::assertions::Outcome::Fail)
            .map(|a| a.message())
            .collect(),
        wall_time_s: r.wall_time_s,
        summary: summary.clone(),
    })
}

/// Start (or, with `options.resume`, go on with) the sweep `plan` in `out`: write
/// `sweep-plan.json`, then run the folder's cases that `cases.jsonl` lacks on `options.jobs`
/// threads, appending each finished case's line as it ends. `on_done` is told of each (in any
/// order). A folder that already holds cases of a sweep is refused without `resume`, and with
/// it unless its plan is this one.
pub fn run_sweep(
    plan: &Plan,
    out: &Path,
    options: &SweepOptions,
    on_done: &(dyn Fn(&CaseLine) + Sync),
) -> Result<SweepRun, SweepError> {
    output::create_dir(out)?;
    // Held while the sweep writes: a second sweep (or run) into the folder is refused.
    let _folder = output::RunFolder::open(out, false)?;
    let plan_file = SweepPlanFile {
        spec: plan.spec.clone(),
        cases: plan.cases.len() as u64,
        shard: options.shard,
    };
    let cases_path = out.join(CASES_FILE);
    let existing = read_cases(out)?;
    if !existing.is_empty() {
        if !options.resume {
            return Err(folder_err(
                out,
                format!(
                    "holds {} finished cases of a sweep already: --resume to go on with it, or \
                     another --out",
                    existing.len()
                ),
            ));
        }
        let there = read_plan_file(out)?;
        if there != plan_file {
            return Err(folder_err(
                &out.join(PLAN_FILE),
                "is another sweep (files, seeds, grid, --set or shard differ): cannot resume it",
            ));
        }
    }
    let mut done = BTreeSet::new();
    for line in &existing {
        let planned = plan.cases.get(line.index as usize);
        if planned.is_none_or(|c| c.case.key != line.key) {
            return Err(folder_err(
                &cases_path,
                format!("case {} `{}` is not in this sweep", line.index, line.key),
            ));
        }
        done.insert(line.index);
    }
    output::write_json(&out.join(PLAN_FILE), &plan_file)?;
    let selected: Vec<&SweepCase> = plan
        .cases
        .iter()
        .filter(|c| options.shard.is_none_or(|s| s.contains(c.index)))
        .collect();
    let todo: Vec<&SweepCase> = selected
        .iter()
        .copied()
        .filter(|c| !done.contains(&c.index))
        .collect();
    let log = CaseLog::open(&cases_path)?;
    let interrupt = options.interrupt.as_ref();
    let stopped = || interrupt.is_some_and(|f| f.load(Ordering::SeqCst));
    let ran = AtomicU64::new(0);
    let outcomes = check::par_map(
        &todo,
        options.jobs,
        |c| -> Result<Option<String>, SweepError> {
            if stopped() {
                return Ok(None);
            }
            let dir = options
                .keep
                .then(|| out.join("runs").join(check::case_dir_name(&c.case.key)));
            let r = check::run_case(&c.case, dir.as_deref(), interrupt);
            if let Some(e) = &r.error {
                return Ok(Some(format!("{}: {e}", c.case.key)));
            }
            match case_line(c, &plan.groups[c.group], &r) {
                Some(line) => {
                    log.append(&line)?;
                    ran.fetch_add(1, Ordering::SeqCst);
                    on_done(&line);
                }
                None => return Ok(None),
            }
            Ok(None)
        },
    )?;
    let mut errors = Vec::new();
    for o in outcomes {
        errors.extend(o?);
    }
    let ran = ran.into_inner();
    let resumed = selected.len() as u64 - todo.len() as u64;
    Ok(SweepRun {
        selected: selected.len() as u64,
        resumed,
        ran,
        interrupted: todo.len() as u64 - ran - errors.len() as u64,
        errors,
    })
}

/// What [`merge`] found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Merged {
    /// Cases in the sweep.
    pub cases: u64,
    /// Cases found (each once).
    pub found: u64,
    /// Cases found in more than one folder (the same results: kept once).
    pub duplicates: u64,
}

/// Combine the sweep folders `dirs` (shards of one sweep, or any folders of it) into `out`:
/// `sweep-plan.json` (no shard), `cases.jsonl` (each case once, by index). Every folder must
/// belong to the same sweep; a case found twice must have the same results (wall-clock fields
/// aside). Then call [`finish`] on `out`.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<(Plan, Merged), SweepError> {
    let Some(first) = dirs.first() else {
        return Err(SweepError::BadInput("no folders to merge".to_string()));
    };
    let spec = read_plan_file(first)?.spec;
    let mut lines: BTreeMap<u64, (CaseLine, &PathBuf)> = BTreeMap::new();
    let mut duplicates = 0;
    for dir in dirs {
        let p = read_plan_file(dir)?;
        if p.spec != spec {
            return Err(folder_err(
                &dir.join(PLAN_FILE),
                format!(
                    "is another sweep than {} (files, seeds, grid or --set differ)",
                    first.display()
                ),
            ));
        }
        for line in read_cases(dir)? {
            match lines.get(&line.index) {
                Some((seen, from)) => {
                    if seen.deterministic() != line.deterministic() {
                        return Err(folder_err(
                            &dir.join(CASES_FILE),
                            format!(
                                "case {} `{}` has other results than in {}",
                                line.index,
                                line.key,
                                from.display()
                            ),
                        ));
                    }
                    duplicates += 1;
                }
                None => {
                    lines.insert(line.index, (line, dir));
                }
            }
        }
    }
    let plan = plan(&spec)?;
    for (line, dir) in lines.values() {
        if plan
            .cases
            .get(line.index as usize)
            .is_none_or(|c| c.case.key != line.key)
        {
            return Err(folder_err(
                &dir.join(CASES_FILE),
                format!(
                    "case {} `{}` is not in the sweep as planned now (did a scenario file change?)",
                    line.index, line.key
                ),
            ));
        }
    }
    output::create_dir(out)?;
    let _folder = output::RunFolder::open(out, false)?;
    let mut text = String::new();
    for (line, _) in lines.values() {
        text.push_str(
            &serde_json::to_string(line).map_err(|e| OutputError::Serialize {
                what: CASES_FILE.to_string(),
                message: e.to_string(),
            })?,
        );
        text.push('\n');
    }
    output::write_atomic(&out.join(CASES_FILE), text.as_bytes())?;
    let plan_file = SweepPlanFile {
        spec,
        cases: plan.cases.len() as u64,
        shard: None,
    };
    output::write_json(&out.join(PLAN_FILE), &plan_file)?;
    let merged = Merged {
        cases: plan.cases.len() as u64,
        found: lines.len() as u64,
        duplicates,
    };
    Ok((plan, merged))
}

/// Compute the statistics of the cases `out` holds and write `sweep.json`, `sweep.csv`,
/// `timing.json`, `timing.csv`, `worst/` and (with `plots`) `plots/` and `report.html`.
/// Returns the report (for [`report::SweepReport::table`]).
pub fn finish(
    plan: &Plan,
    out: &Path,
    plots: bool,
) -> Result<(report::SweepReport, report::TimingReport), SweepError> {
    let _folder = output::RunFolder::open(out, false)?;
    let mut lines = read_cases(out)?;
    lines.sort_by_key(|l| l.index);
    lines.dedup_by_key(|l| l.index);
    let (sweep, timing) = report::compute(plan, &lines);
    output::write_json(&out.join("sweep.json"), &sweep)?;
    output::write_json(&out.join("timing.json"), &timing)?;
    report::write_csv(&out.join("sweep.csv"), &sweep.rows())?;
    report::write_csv(&out.join("timing.csv"), &timing.rows())?;
    write_worst(plan, &sweep, out)?;
    if plots {
        plots::write(out, &sweep, &timing, &lines)?;
    }
    Ok((sweep, timing))
}

/// `worst/<case>/` (resolved scenario and `replay.sh`) for every case that `sweep` names: the
/// worst case of a metric, or the first failure of a rate, in some group.
fn write_worst(plan: &Plan, sweep: &report::SweepReport, out: &Path) -> Result<(), SweepError> {
    let root = out.join("worst");
    if root.exists() {
        std::fs::remove_dir_all(&root).map_err(|e| folder_err(&root, e.to_string()))?;
    }
    let named = sweep.groups.iter().flat_map(|g| {
        let worst = g.metrics.iter().filter_map(|m| m.worst.as_ref());
        let failures = g.rates.iter().filter_map(|r| r.first_failure.as_ref());
        worst.chain(failures).map(move |w| (w.index, g))
    });
    let mut written = BTreeSet::new();
    for (index, g) in named {
        let Some(c) = plan.cases.get(index as usize) else {
            continue;
        };
        if !written.insert(index) {
            continue;
        }
        let dir = root.join(check::case_dir_name(&c.case.key));
        output::create_dir(&dir)?;
        check::write_replay(
            &c.case,
            &dir,
            &[format!(
                "Replays case {} of a sweep ({}; {}), named in sweep.json",
                c.case.key,
                c.case.file.display(),
                g.id.label()
            )],
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_axes_split_at_top_level_commas() {
        let a: GridAxis = "robots[0].start_m=[0.4,1.0,-0.3],[0,0,-0.5]"
            .parse()
            .unwrap();
        assert_eq!(a.path, "robots[0].start_m");
        assert_eq!(a.values, vec!["[0.4,1.0,-0.3]", "[0,0,-0.5]"]);
        let b: GridAxis = "controller.kind=mpc, \"pd\"".parse().unwrap();
        assert_eq!(b.values, vec!["mpc", "\"pd\""]);
        assert!("seed=1,2".parse::<GridAxis>().is_err());
        assert!("duration_s=1,,2".parse::<GridAxis>().is_err());
        assert!("duration_s=1,1".parse::<GridAxis>().is_err());
        assert!("duration_s".parse::<GridAxis>().is_err());
    }

    #[test]
    fn grid_points_are_row_major() {
        let spec = SweepSpec {
            files: vec![],
            seeds: None,
            grid: vec!["a=1,2".parse().unwrap(), "b=x,y,z".parse().unwrap()],
            set: vec![],
        };
        let pts: Vec<String> = spec
            .grid_points()
            .iter()
            .map(|p| {
                p.iter()
                    .map(|g| g.value.clone())
                    .collect::<Vec<_>>()
                    .join("")
            })
            .collect();
        assert_eq!(pts, ["1x", "1y", "1z", "2x", "2y", "2z"]);
    }

    #[test]
    fn seeds_print_as_ranges_and_parse_back() {
        for seeds in [vec![0, 1, 2, 3], vec![5, 0, 1], vec![7], vec![1, 3, 4, 9]] {
            let text = seeds_text(&seeds);
            assert_eq!(check::parse_seeds(&text).unwrap(), seeds, "{text}");
        }
        assert_eq!(seeds_text(&[0, 1, 2, 3]), "0..4");
    }
}

//! Regenerates `docs/REPRODUCTION.md`: runs every paper scenario (every variant) over seeds
//! 0..19, puts the paper's numbers beside the median and range of ours, marks each row, and
//! measures the Fig 17/18 distance ablation. Run with `cargo run --release --example reproduce`.
//!
//! The runs behind the table step the simulation in memory (nothing written); each scenario's
//! own seed is also run into `runs/reproduce/<scenario>/` with its plots and report.html, from
//! which the per-figure notes (`docs/figure-notes.md`, prose written by eye, copied in) were
//! written. Nothing in the table is typed by hand; the prose sections are this file's.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use std::sync::Mutex;

use anyhow::{bail, Context, Result};
use shoal::metrics::PairSummary;
use shoal::plot::plot_run;
use shoal::{run_model, run_variants, Model, RunOptions, Simulation, Summary as RunSummary};

const OUT: &str = "runs/reproduce";
/// The seeds of every spread: 0..20, or 0..N with `REPRODUCE_SEEDS=N` (a quicker pass; the
/// file says how many seeds it used).
fn seeds() -> std::ops::Range<u64> {
    let n = std::env::var("REPRODUCE_SEEDS")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
        .filter(|n| *n > 0)
        .unwrap_or(20);
    0..n
}

/// Per-figure notes from looking at the plots of these runs beside the paper's figures; kept in
/// a markdown file of their own (they are prose, written by eye) and copied in verbatim.
const FIGURE_NOTES: &str = include_str!("../docs/figure-notes.md");

/// One configuration to run over the seeds: a scenario file, a variant (or none) and overrides.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
struct Case {
    file: &'static str,
    variant: Option<&'static str>,
    set: Vec<(&'static str, &'static str)>,
}

impl Case {
    fn new(file: &'static str) -> Self {
        Self {
            file,
            variant: None,
            set: Vec::new(),
        }
    }
    fn variant(mut self, v: &'static str) -> Self {
        self.variant = Some(v);
        self
    }
    fn set(mut self, path: &'static str, value: &'static str) -> Self {
        self.set.push((path, value));
        self
    }
    /// The command that runs this case (with the seed left as `--seed N`).
    fn command(&self) -> String {
        let mut c = format!("`shoal run {}", self.file);
        for (p, v) in &self.set {
            c.push_str(&format!(" --set {p}={v}"));
        }
        c.push_str(" --seed N`");
        if let Some(v) = self.variant {
            c.push_str(&format!(" (variant `{v}`)"));
        }
        c
    }
}

/// What one run left: its summary and the largest jet excursion from the base thrust (x_jets).
#[derive(Debug, Clone)]
struct Outcome {
    summary: RunSummary,
    max_jet_excursion_n: Option<f64>,
}

/// The model of `case` at `seed`.
fn model_of(case: &Case, seed: u64) -> Result<Model> {
    let seed_text = seed.to_string();
    let mut set: Vec<(&str, &str)> = case.set.clone();
    set.push(("seed", &seed_text));
    let base = Model::load(case.file, &set).with_context(|| case.file.to_string())?;
    match case.variant {
        None => Ok(base),
        Some(name) => {
            let v = base
                .variants()
                .iter()
                .find(|v| v.name == name)
                .with_context(|| format!("{}: no variant `{name}`", case.file))?;
            Ok(base.variant(v)?)
        }
    }
}

/// Step `case` at `seed` to the end in memory.
fn run_case(case: &Case, seed: u64) -> Result<Outcome> {
    let model = model_of(case, seed)?;
    let bases: Vec<Option<f64>> = model
        .robots()
        .iter()
        .map(|r| {
            (r.actuation.kind == shoal::scenario::ActuationKind::XJets)
                .then_some(r.actuation.base_thrust_n)
        })
        .collect();
    let mut sim = Simulation::new(&model)?;
    let mut excursion: Option<f64> = None;
    while !sim.finished() {
        sim.step()?;
        if let Some(r) = sim.last_step() {
            for (jets, base) in r.jet_thrusts_n.iter().zip(&bases) {
                if let (Some(jets), Some(base)) = (jets, base) {
                    let e = jets.iter().map(|j| (j - base).abs()).fold(0.0, f64::max);
                    excursion = Some(excursion.map_or(e, |x: f64| x.max(e)));
                }
            }
        }
    }
    let summary = sim.summary();
    if !summary.complete {
        bail!(
            "{case:?} seed {seed} did not complete: {:?}",
            summary.stop_reason
        );
    }
    Ok(Outcome {
        summary,
        max_jet_excursion_n: excursion,
    })
}

/// Every case over [`seeds`], on all CPUs; results by case, in seed order.
fn run_all(cases: &[Case]) -> Result<BTreeMap<Case, Vec<Outcome>>> {
    let jobs: Vec<(Case, u64)> = cases
        .iter()
        .flat_map(|c| seeds().map(move |s| (c.clone(), s)))
        .collect();
    let next = Mutex::new(0usize);
    let done: Mutex<Vec<(usize, Result<Outcome>)>> = Mutex::new(Vec::new());
    let workers = std::thread::available_parallelism().map_or(2, |n| n.get());
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| loop {
                let k = {
                    let Ok(mut n) = next.lock() else { return };
                    let k = *n;
                    *n += 1;
                    k
                };
                let Some((case, seed)) = jobs.get(k) else {
                    return;
                };
                let out = run_case(case, *seed);
                if let Ok(mut d) = done.lock() {
                    d.push((k, out));
                }
                if k % 20 == 19 {
                    eprintln!("  {} / {} runs", k + 1, jobs.len());
                }
            });
        }
    });
    let mut done = done
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a worker panicked"))?;
    done.sort_by_key(|(k, _)| *k);
    let mut by_case: BTreeMap<Case, Vec<Outcome>> = BTreeMap::new();
    for (k, out) in done {
        by_case.entry(jobs[k].0.clone()).or_default().push(out?);
    }
    Ok(by_case)
}

/// A spread over the seeds.
#[derive(Debug, Clone)]
struct Spread(Vec<f64>);

impl Spread {
    fn median(&self) -> f64 {
        let mut v = self.0.clone();
        v.sort_by(f64::total_cmp);
        match v.len() {
            0 => f64::NAN,
            n if n % 2 == 1 => v[n / 2],
            n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
        }
    }
    fn min(&self) -> f64 {
        self.0.iter().copied().fold(f64::INFINITY, f64::min)
    }
    fn max(&self) -> f64 {
        self.0.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    }
    /// `median [min … max]` scaled by `scale` with `decimals`, and `unit`; one number when
    /// every seed gave the same.
    fn show(&self, scale: f64, decimals: usize, unit: &str) -> String {
        let f = |x: f64| format!("{:.*}", decimals, x * scale);
        if f(self.min()) == f(self.max()) {
            format!("{}{unit} (every seed)", f(self.median()))
        } else {
            format!(
                "{}{unit} [{} … {}]",
                f(self.median()),
                f(self.min()),
                f(self.max())
            )
        }
    }
}

/// The spread of `value` over the runs of `case`.
fn spread(
    runs: &BTreeMap<Case, Vec<Outcome>>,
    case: &Case,
    value: impl Fn(&Outcome) -> f64,
) -> Spread {
    Spread(
        runs.get(case)
            .map_or_else(Vec::new, |v| v.iter().map(value).collect()),
    )
}

fn pair<'a>(s: &'a RunSummary, a: &str, b: &str) -> Option<&'a PairSummary> {
    s.pairs.iter().find(|p| p.a == a && p.b == b)
}

fn pair_d(s: &RunSummary, a: &str, b: &str) -> f64 {
    pair(s, a, b).map_or(f64::NAN, |p| p.min_distance_m)
}

/// The worst station-keeping error of a run's robots while clear of moving obstacles, m (NaN
/// when no window opens).
fn worst_hold(s: &RunSummary) -> f64 {
    s.robots
        .iter()
        .map(|r| r.hold_error_clear_m.unwrap_or(f64::NAN))
        .fold(f64::NEG_INFINITY, f64::max)
}

/// The worst station-keeping error of a run's robots over the whole window, dodges included, m.
fn worst_hold_all(s: &RunSummary) -> f64 {
    s.robots
        .iter()
        .map(|r| r.hold_error_m.unwrap_or(f64::NAN))
        .fold(f64::NEG_INFINITY, f64::max)
}

fn min_obstacle_clearance(s: &RunSummary) -> f64 {
    s.pairs
        .iter()
        .filter(|p| p.kind == shoal::metrics::PairKindLabel::RobotObstacle)
        .map(|p| p.min_clearance_m)
        .fold(f64::INFINITY, f64::min)
}

/// ✔ within ±15 % of the paper (or better where the quantity is a cost), ~ right direction, ✘.
#[derive(Debug, Clone, Copy)]
enum Mark {
    Yes,
    Near,
    No,
}

impl Mark {
    fn symbol(self) -> &'static str {
        match self {
            Mark::Yes => "✔",
            Mark::Near => "~",
            Mark::No => "✘",
        }
    }
    /// ✔ when `ours` is within 15 % of `paper`, else ~ when `right_direction`, else ✘.
    fn within(ours: f64, paper: f64, right_direction: bool) -> Mark {
        if (ours - paper).abs() <= 0.15 * paper.abs() {
            Mark::Yes
        } else if right_direction {
            Mark::Near
        } else {
            Mark::No
        }
    }
}

struct Table(String);

impl Table {
    #[allow(clippy::too_many_arguments)]
    fn row(
        &mut self,
        id: &str,
        quantity: &str,
        paper: &str,
        ours: &str,
        mark: Mark,
        why: &str,
        case: &Case,
    ) -> Result<()> {
        writeln!(
            self.0,
            "| {id} | {quantity} | {paper} | {ours} | {} {why} | {} |",
            mark.symbol(),
            case.command()
        )?;
        Ok(())
    }
}

fn pct(x: f64) -> String {
    format!("{:.1} %", 100.0 * x)
}

/// Run `file` at its own seed into `runs/reproduce/<name>/` with its plots (the figures the
/// notes were written from).
fn run_for_figures(file: &str) -> Result<()> {
    let model = Model::load(file, &[]).with_context(|| file.to_string())?;
    let dir = Path::new(OUT).join(model.name());
    if model.variants().is_empty() {
        run_model(&model, &dir, RunOptions::default())?;
    } else {
        run_variants(&model, &dir, |_| RunOptions::default())?;
    }
    plot_run(&dir).with_context(|| format!("plotting {}", dir.display()))?;
    Ok(())
}

const FIG07: &str = "scenarios/paper/fig07_ampc_vs_mpc.toml";
const FIG10: &str = "scenarios/paper/fig10_single_obstacle.toml";
const FIG11: &str = "scenarios/paper/fig11_3d_formation.toml";
const FIG12: &str = "scenarios/paper/fig12_formation.toml";
const FIG12F: &str = "scenarios/paper/fig12f_no_member_avoidance.toml";
const FIG14: &str = "scenarios/paper/fig14_pool_single.toml";
const FIG17: &str = "scenarios/paper/fig17_pool_formation.toml";
const MAIN_JOB: &str = "scenarios/pool_formation.toml";

/// The Fig 17/18 ablation: what each of our choices does to the two robot–obstacle minima.
fn ablation() -> Vec<(&'static str, Case)> {
    let c = || Case::new(FIG17);
    vec![
        ("our defaults", c()),
        ("no avoidance (`ampc`)", c().set("controller.kind", "ampc")),
        (
            "escape authority 1.0 (no cap)",
            c().set("controller.vo_escape_authority", "1.0"),
        ),
        (
            "escape authority 0.5",
            c().set("controller.vo_escape_authority", "0.5"),
        ),
        (
            "threshold as centre distance",
            c().set("controller.vo_threshold_measure", "centre"),
        ),
        ("margin 0", c().set("controller.vo_margin_m", "0.0")),
        ("margin 0.25 m", c().set("controller.vo_margin_m", "0.25")),
        (
            "sensing latency 0.1 s (`noisy`)",
            c().set("sensing.mode", "noisy"),
        ),
        (
            "obstacle stops at its end (no bounce)",
            c().set("obstacles[0].path.at_end", "stop"),
        ),
        (
            "incremental VO rows (eq 28–32)",
            c().set("controller.vo_form", "incremental"),
        ),
        (
            "infinite VO cones (no time horizon)",
            c().set("controller.vo_time_horizon_s", "0"),
        ),
    ]
}

fn main() -> Result<()> {
    let f7 = |v| Case::new(FIG07).variant(v);
    let f10 = |v| Case::new(FIG10).variant(v);
    let shared_y = |v| {
        Case::new(FIG07)
            .variant(v)
            .set("controller.ampc_weight_axes", "shared_y")
    };
    let f10_incremental = Case::new(FIG10)
        .variant("moac-ampc")
        .set("controller.vo_form", "incremental");
    let f17_ampc = Case::new(FIG17).set("controller.kind", "ampc");
    let f14_ampc = Case::new(FIG14).set("controller.kind", "ampc");
    let main_truth = Case::new(MAIN_JOB).set("sensing.mode", "truth");
    let mut cases = vec![
        f7("ampc"),
        f7("mpc-settled"),
        f7("mpc-base"),
        f7("mpc-tuned"),
        shared_y("ampc"),
        f10("moac-ampc"),
        f10("rs-ampc"),
        f10_incremental.clone(),
        Case::new(FIG11),
        Case::new(FIG12),
        Case::new(FIG12F),
        Case::new(FIG14),
        f14_ampc.clone(),
        Case::new(FIG17),
        f17_ampc.clone(),
        Case::new(MAIN_JOB),
        main_truth.clone(),
    ];
    let ablation = ablation();
    cases.extend(ablation.iter().map(|(_, c)| c.clone()));
    cases.sort();
    cases.dedup();
    eprintln!("running {} cases × {} seeds", cases.len(), seeds().count());
    let runs = run_all(&cases)?;
    for file in [FIG07, FIG10, FIG11, FIG12, FIG12F, FIG14, FIG17, MAIN_JOB] {
        eprintln!("running {file} at its own seed, with plots");
        run_for_figures(file)?;
    }

    let mut md = String::new();
    writeln!(
        md,
        "# Reproduction of the MOAC-AMPC paper\n\n\
         Generated by `cargo run --release --example reproduce` (do not edit by hand): it runs every\n\
         scenario in `scenarios/paper/` and the main job over seeds {}..{} (the pool runs are disturbed\n\
         by seeded currents and obstacle speeds; the open-water ones have no randomness and give one\n\
         number), with ground-truth sensing unless a row says otherwise, and writes this file. `ours`\n\
         is the median over the seeds with the range in brackets; each scenario's own seed is also run\n\
         into `{OUT}/` with its plots. SPEC §8 lists the rows; each scenario file's header cites its\n\
         figure and table and says what we had to choose where the paper is silent.\n\n\
         Marks: ✔ within ±15 % of the paper (or better where the quantity is a cost), ~ the right\n\
         direction, ✘ not; the reason follows the mark.\n",
        seeds().start,
        seeds().end - 1
    )?;
    let mut t = Table(String::new());
    writeln!(
        t.0,
        "| row | quantity | paper | ours: median [range] | mark | command |"
    )?;
    writeln!(t.0, "|---|---|---|---|---|---|")?;

    // Fig 7 / Table 1: AMPC against MPC at three fixed weights.
    let mse = |case: &Case, axis: usize| {
        spread(&runs, case, move |o| {
            let m = &o.summary.robots[0].tracking_mse_m2;
            [m.x, m.y][axis]
        })
    };
    for (axis, name, paper) in [(0, "X", 0.122), (1, "Y", 0.302)] {
        let a = mse(&f7("ampc"), axis).median();
        for (variant, weight) in [
            ("mpc-settled", "0.759 (AMPC's weight at zero error)"),
            ("mpc-base", "10 (AMPC's base weight)"),
            ("mpc-tuned", "100 (tuned for this task)"),
        ] {
            let m = mse(&f7(variant), axis).median();
            let reduction = 1.0 - a / m;
            let mark = Mark::within(reduction, paper, reduction > 0.0);
            let why = if reduction > 0.0 {
                "AMPC tracks better"
            } else {
                "AMPC loses: it does not beat this fixed weight"
            };
            t.row(
                "Fig 7 / Table 1",
                &format!("MSE reduction of AMPC vs MPC at Q = {weight}, {name}"),
                &pct(paper),
                &format!("{} (AMPC {a:.2e} m², MPC {m:.2e} m²)", pct(reduction)),
                mark,
                why,
                &f7(variant),
            )?;
        }
    }
    // §3.1's shared X/Y weight driven by the Y error, against the base-weight MPC.
    for (axis, name, paper) in [(0, "X", 0.122), (1, "Y", 0.302)] {
        let a = mse(&shared_y("ampc"), axis).median();
        let m = mse(&f7("mpc-base"), axis).median();
        let reduction = 1.0 - a / m;
        t.row(
            "§3.1 shared weight",
            &format!("AMPC with one X/Y weight from the Y error vs MPC at Q = 10, {name}"),
            &pct(paper),
            &format!("{} (AMPC {a:.2e} m², MPC {m:.2e} m²)", pct(reduction)),
            Mark::within(reduction, paper, reduction > 0.0),
            if reduction > 0.0 {
                "better than per-axis weights here"
            } else {
                "AMPC loses here too"
            },
            &shared_y("ampc"),
        )?;
    }

    // Fig 10.
    let d_mo = spread(&runs, &f10("moac-ampc"), |o| {
        pair_d(&o.summary, "robot-1", "obstacle-1")
    });
    let d_rs = spread(&runs, &f10("rs-ampc"), |o| {
        pair_d(&o.summary, "robot-1", "obstacle-1")
    });
    t.row(
        "Fig 10",
        "min distance, MOAC-AMPC (radius sum 0.40 m)",
        "0.40 m",
        &d_mo.show(1.0, 3, " m"),
        Mark::within(d_mo.median(), 0.40, d_mo.min() >= 0.40),
        "above the radius sum by our 0.05 m VO margin",
        &f10("moac-ampc"),
    )?;
    t.row(
        "Fig 10",
        "min distance, RS-AMPC",
        "0.44 m",
        &d_rs.show(1.0, 3, " m"),
        Mark::within(d_rs.median(), 0.44, d_rs.median() > d_mo.median()),
        "random escapes pass further off, as the paper's",
        &f10("rs-ampc"),
    )?;
    let drop = Spread(
        d_mo.0
            .iter()
            .zip(&d_rs.0)
            .map(|(m, r)| (r - m) / r)
            .collect(),
    );
    t.row(
        "Fig 10",
        "\"9 %\": the drop of the minimum distance from RS-AMPC to MOAC-AMPC, (d_RS − d_MOAC) / d_RS",
        "(0.44 − 0.40) / 0.44 = 9.1 %",
        &drop.show(100.0, 1, " %"),
        Mark::within(drop.median(), 0.091, drop.median() > 0.0),
        "the paper's 9 % is this ratio of its two minima",
        &f10("rs-ampc"),
    )?;
    let excess = |case: &Case| {
        spread(&runs, case, |o| {
            o.summary.robots[0].path_excess_ratio.unwrap_or(f64::NAN)
        })
    };
    t.row(
        "Fig 10",
        "path beyond the 2.4 m reference until the reference stops, MOAC-AMPC / RS-AMPC",
        "not given",
        &format!(
            "{} / {}",
            excess(&f10("moac-ampc")).show(100.0, 1, " %"),
            excess(&f10("rs-ampc")).show(100.0, 1, " %")
        ),
        Mark::Near,
        "MOAC moves less, as the paper says; it gives no number",
        &f10("rs-ampc"),
    )?;
    let d_inc = spread(&runs, &f10_incremental, |o| {
        pair_d(&o.summary, "robot-1", "obstacle-1")
    });
    let slack_inc = spread(&runs, &f10_incremental, |o| {
        o.summary.robots[0].slack_active_steps as f64
    });
    t.row(
        "Fig 10, eq 28–32",
        "min distance with the paper's incremental VO rows (vs our absolute rows above); slack-active steps",
        "0.40 m",
        &format!(
            "{}; slack active {} steps",
            d_inc.show(1.0, 3, " m"),
            slack_inc.show(1.0, 0, "")
        ),
        Mark::within(d_inc.median(), 0.40, d_inc.min() >= 0.40),
        "the incremental form keeps every gain along n: it passes further off and its rows often need the slack",
        &f10_incremental,
    )?;

    // Fig 11.
    let c11 = Case::new(FIG11);
    let contacts11 = spread(&runs, &c11, |o| o.summary.contacts as f64);
    let clear11 = spread(&runs, &c11, |o| min_obstacle_clearance(&o.summary));
    t.row(
        "Fig 11",
        "3-D formation avoids two r 0.9 m obstacles without replanning: contacts; min robot–obstacle clearance",
        "avoids",
        &format!(
            "{} contacts; {}",
            contacts11.show(1.0, 0, ""),
            clear11.show(1.0, 3, " m")
        ),
        if contacts11.max() == 0.0 && clear11.min() >= 0.0 {
            Mark::Yes
        } else {
            Mark::No
        },
        "no contact, clearance ≥ 0",
        &c11,
    )?;

    // Fig 12 and 12(f).
    let c12 = Case::new(FIG12);
    let c12f = Case::new(FIG12F);
    let contacts12 = spread(&runs, &c12, |o| o.summary.contacts as f64);
    let rr12 = spread(&runs, &c12, |o| {
        o.summary
            .pairs
            .iter()
            .filter(|p| p.kind == shoal::metrics::PairKindLabel::RobotRobot)
            .map(|p| p.min_clearance_m)
            .fold(f64::INFINITY, f64::min)
    });
    let end12 = spread(&runs, &c12, |o| {
        o.summary
            .robots
            .iter()
            .map(|r| r.final_error_m)
            .fold(0.0, f64::max)
    });
    t.row(
        "Fig 12 / Table 2",
        "all avoid obstacles and each other, return to the formation: contacts; min robot–robot clearance; largest final error",
        "yes",
        &format!(
            "{} contacts; {}; {}",
            contacts12.show(1.0, 0, ""),
            rr12.show(1.0, 3, " m"),
            end12.show(1.0, 3, " m")
        ),
        if contacts12.max() == 0.0 && rr12.min() >= 0.0 {
            Mark::Yes
        } else {
            Mark::No
        },
        "no contact, members apart, back in formation",
        &c12,
    )?;
    let r12 = spread(&runs, &c12, |o| pair_d(&o.summary, "robot-1", "robot-2"));
    let r12f = spread(&runs, &c12f, |o| pair_d(&o.summary, "robot-1", "robot-2"));
    let contacts12f = spread(&runs, &c12f, |o| {
        pair(&o.summary, "robot-1", "robot-2").map_or(f64::NAN, |p| p.contacts as f64)
    });
    t.row(
        "Fig 12(f)",
        "member avoidance off: robot-1 ~ robot-2 min distance (with it: Fig 12); their contacts",
        "robot-2 not bent (no number)",
        &format!(
            "{} (with: {}); {} contacts",
            r12f.show(1.0, 3, " m"),
            r12.show(1.0, 3, " m"),
            contacts12f.show(1.0, 0, "")
        ),
        if r12f.median() < r12.median() {
            Mark::Yes
        } else {
            Mark::No
        },
        "robot-2 runs straight at its slot and into robot-1, as the unbent path of the paper's (f)",
        &c12f,
    )?;

    // Fig 14–16.
    let c14 = Case::new(FIG14);
    let d14 = spread(&runs, &c14, |o| pair_d(&o.summary, "robot-1", "obstacle-1"));
    t.row(
        "Fig 14–15 / Table 3 (pool)",
        "min robot–obstacle distance (radius sum 0.45 m)",
        "49.4 cm",
        &d14.show(100.0, 1, " cm"),
        Mark::within(d14.median(), 0.494, d14.min() > 0.45),
        "radius sum + our 0.05 m margin",
        &c14,
    )?;
    let jets14 = spread(&runs, &c14, |o| o.max_jet_excursion_n.unwrap_or(f64::NAN));
    t.row(
        "Fig 16",
        "largest jet thrust excursion from the 1.7 N base (bound 0.4 N)",
        "within 0.4 N",
        &jets14.show(1.0, 3, " N"),
        if jets14.max() <= 0.4 + 1e-9 {
            Mark::Yes
        } else {
            Mark::No
        },
        "inside the bound; `plots/jet_thrusts.png` draws them about the base",
        &c14,
    )?;

    // Fig 17–18.
    let c17 = Case::new(FIG17);
    let d17 =
        |c: &Case, r: &'static str| spread(&runs, c, move |o| pair_d(&o.summary, r, "obstacle-1"));
    for (r, paper) in [("robot-1", 0.696), ("robot-2", 0.735)] {
        let d = d17(&c17, r);
        t.row(
            "Fig 17–18 / Table 4 (pool)",
            &format!("min distance {r} to the obstacle (> 45 cm)"),
            &format!("{:.1} cm", 100.0 * paper),
            &d.show(100.0, 1, " cm"),
            Mark::within(d.median(), paper, d.min() > 0.45),
            "above 45 cm, but ~20 cm closer than the paper's: see the ablation below",
            &c17,
        )?;
    }
    // The later robot's settle time per seed; a seed where one never settles has none.
    let settle17 = spread(&runs, &c17, |o| {
        o.summary
            .robots
            .iter()
            .map(|r| r.time_to_goal_s.unwrap_or(f64::INFINITY))
            .fold(f64::NEG_INFINITY, f64::max)
    });
    let t17 = Spread(
        settle17
            .0
            .iter()
            .copied()
            .filter(|t| t.is_finite())
            .collect(),
    );
    let late = t17.median() > 28.0;
    t.row(
        "Fig 17 / Table 4 (pool)",
        "time until both robots stay within 5 cm of their ends (settle and stay), against the 28 s expected",
        "32.66 s (+16.64 %)",
        &format!(
            "{} ({} %); settled on {} of {} seeds",
            t17.show(1.0, 1, " s"),
            format_args!("{:+.1}", 100.0 * (t17.median() / 28.0 - 1.0)),
            t17.0.len(),
            settle17.0.len()
        ),
        Mark::within(t17.median(), 32.66, late),
        if late {
            "later than the schedule, as the paper's"
        } else {
            "on schedule: our pool's currents are milder than the paper's (see below)"
        },
        &c17,
    )?;
    let cm = Case::new(MAIN_JOB);
    let tracker = spread(&runs, &cm, |o| {
        o.summary.tracker.map_or(f64::NAN, |t| t.rmse_m)
    });
    let recall = spread(&runs, &cm, |o| {
        o.summary.tracker.map_or(f64::NAN, |t| t.recall)
    });
    for (r, paper) in [("robot-1", 0.696), ("robot-2", 0.735)] {
        let d = d17(&cm, r);
        t.row(
            "Fig 17–18, camera in the loop (main job)",
            &format!("min distance {r} to the obstacle (> 45 cm)"),
            &format!("{:.1} cm", 100.0 * paper),
            &d.show(100.0, 1, " cm"),
            Mark::within(d.median(), paper, d.min() > 0.45),
            "as with ground truth",
            &cm,
        )?;
    }
    t.row(
        "§2.2 / Appendix A, main job",
        "vision tracker against ground truth: recall; RMSE",
        "not given",
        &format!(
            "{}; {}",
            recall.show(100.0, 1, " %"),
            tracker.show(1000.0, 1, " mm")
        ),
        Mark::Near,
        "the paper gives no tracker numbers",
        &cm,
    )?;

    // Station keeping: the paper's robots stop at their ends.
    for (label, case, tol) in [
        ("Fig 10 (calm)", f10("moac-ampc"), 0.01),
        ("Fig 11 (calm)", c11.clone(), 0.01),
        ("Fig 14 (pool)", c14.clone(), 0.03),
        ("Fig 17 (pool)", c17.clone(), 0.03),
        ("main job, ground truth", main_truth.clone(), 0.03),
        ("main job, camera", cm.clone(), 0.03),
    ] {
        let hold = spread(&runs, &case, |o| worst_hold(&o.summary));
        let path = spread(&runs, &case, |o| {
            o.summary
                .robots
                .iter()
                .map(|r| r.hold_path_m)
                .fold(0.0, f64::max)
        });
        let all = spread(&runs, &case, |o| worst_hold_all(&o.summary));
        let dodged = runs.get(&case).map_or(0, |v| {
            v.iter()
                .filter(|o| o.summary.robots.iter().any(|r| r.hold_dodge_s > 0.0))
                .count()
        });
        let within = Spread(hold.0.iter().filter(|h| **h <= tol).copied().collect());
        t.row(
            label,
            &format!(
                "station keeping: worst robot's largest distance to its end point from 5 s after the reference stops, leaving out each dodge of a moving obstacle and the 5 s after it; its path after the stop (target ≤ {:.0} cm)",
                100.0 * tol
            ),
            "the robots stop",
            &format!(
                "{}, within target on {} of {} seeds; dodges included {} (a dodge in the window on {} seeds); path {}",
                hold.show(100.0, 1, " cm"),
                within.0.len(),
                hold.0.len(),
                all.show(100.0, 1, " cm"),
                dodged,
                path.show(1.0, 3, " m")
            ),
            if within.0.len() == hold.0.len() {
                Mark::Yes
            } else {
                Mark::Near
            },
            if within.0.len() == hold.0.len() {
                "every seed within the target"
            } else if label.contains("camera") {
                "the robots act on the camera loop's estimates, whose noise keeps them moving"
            } else {
                "over the target on some seeds (see Station keeping in the pool)"
            },
            &case,
        )?;
    }

    // Compute time: the paper says MOAC costs about what AMPC does.
    for (moac, ampc, label) in [(&c14, &f14_ampc, "Fig 14"), (&c17, &f17_ampc, "Fig 17")] {
        let p50 = |c: &Case| {
            spread(&runs, c, |o| {
                o.summary
                    .robots
                    .iter()
                    .filter_map(|r| r.qp.p50_us)
                    .fold(0.0, f64::max)
            })
        };
        let p99 = |c: &Case| {
            spread(&runs, c, |o| {
                o.summary
                    .robots
                    .iter()
                    .filter_map(|r| r.qp.p99_us)
                    .fold(0.0, f64::max)
            })
        };
        let (m50, a50) = (p50(moac).median(), p50(ampc).median());
        t.row(
            &format!("§3.2, {label}"),
            "QP solve time per step, MOAC-AMPC vs AMPC on the same runs: p50; p99 (wall clock, this machine)",
            "almost the same",
            &format!(
                "{:.0} vs {:.0} µs; {:.0} vs {:.0} µs",
                m50,
                a50,
                p99(moac).median(),
                p99(ampc).median()
            ),
            Mark::within(m50, a50, m50 < 3.0 * a50),
            "each active VO adds Np rows and interior-point iterations",
            moac,
        )?;
    }
    md.push_str(&t.0);

    // The ablation of Fig 17/18's distances.
    writeln!(
        md,
        "\n## Fig 17/18: why our pool robots pass ~20 cm closer\n\n\
         The minimum robot–obstacle distances of the Fig 17 run over seeds {}..{} (median [range],\n\
         cm) with one of our choices changed at a time (commands: the `--set` shown on\n\
         `scenarios/paper/fig17_pool_formation.toml`). The paper measured 69.6 / 73.5 cm.\n",
        seeds().start,
        seeds().end - 1
    )?;
    writeln!(md, "| change | `--set` | robot-1 | robot-2 | contacts |")?;
    writeln!(md, "|---|---|---|---|---|")?;
    for (label, case) in &ablation {
        let contacts = spread(&runs, case, |o| o.summary.contacts as f64);
        let set = case
            .set
            .iter()
            .map(|(p, v)| format!("`{p}={v}`"))
            .collect::<Vec<_>>()
            .join(" ");
        writeln!(
            md,
            "| {label} | {} | {} | {} | {} |",
            if set.is_empty() {
                "—".to_string()
            } else {
                set
            },
            d17(case, "robot-1").show(100.0, 1, ""),
            d17(case, "robot-2").show(100.0, 1, ""),
            contacts.show(1.0, 0, "")
        )?;
    }
    md.push_str(WHY_DISTANCES);
    md.push_str(WHERE_WE_DIFFER);
    writeln!(md, "{}", FIGURE_NOTES.trim_end())?;
    let path = Path::new("docs/REPRODUCTION.md");
    std::fs::create_dir_all("docs")?;
    std::fs::write(path, md)?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// What the ablation shows (prose: checked against the table above when it was last generated).
const WHY_DISTANCES: &str = "
Without any avoidance the robots and the obstacle already pass 47–48 cm apart (the obstacle's
track runs between them), so MOAC only has to add the 3 cm up to its cone radius r_rob + r_obs +
margin = 0.50 m, where every minimum sits. Neither the escape-authority cap, nor reading the
threshold as a centre distance, nor a 0.1 s sensing latency, nor the obstacle's bounce moves
that: they change when and how the robots dodge, not how close the cone lets them come. Two
changes move it: a 0.25 m margin (70 cm, the paper's robot-1 value, but it would also put Fig 15's
single robot 20 cm further off than the paper's 49.4 cm), and the paper's incremental VO rows,
which keep every gain of speed along the escape normal while a cone is active (robot-1 ~59 cm);
that form however needs the slack for hundreds of steps, leaves Fig 11 and Fig 12 in contact and
stops the Fig 17 robots 30 cm from their ends (the cones of the other robot never let them turn
back), so it is an option, not the default. No default was changed by this ablation: none of the
readings reproduces both Fig 15 and Fig 18. The paper's larger pool distances are most likely
what its real robots added: thruster dead bands, the UAV camera's delay and the wall currents,
which made them dodge earlier and wider than a constraint that holds its radius exactly.
";

/// Where we differ and why (prose).
const WHERE_WE_DIFFER: &str = "
## Where we differ, and why

- **AMPC's weight (eq 21–22).** The paper's K_ada = 10 goes with its errors in centimetres (its
  Table 1 MSEs are in cm²); read per metre it makes the weight fall to Q_base/13.2 once the error
  is below ~5 cm, and the robots orbited their goals at half their cruise speed. We read it per
  centimetre (`k_ada_pm = 1000`): the weight is Q_base above ~5 mm of mean error. A floor on the
  weight (`ampc_weight_floor_pm2`) is the other fix; with a floor of Q_base/2 it held station as
  well in the pool but worse in calm water (Fig 10 4.7 vs 2.5 mm) and tracked Fig 14 worse (RMSE
  0.250 vs 0.233 m, median of seeds 0..5), so the per-cm reading is the default and the floor an
  option.
- **Table 1.** With that reading AMPC *is* MPC at its base weight but for the last few
  millimetres: it beats MPC only at the weight AMPC settles to at zero error (0.759), ties
  the base weight (10) and loses slightly to a weight tuned for the task (100). The paper's
  MPC weight is not given; we report all three rows and do not claim its 12.2 / 30.2 %.
- **Offset-free tracking and damping.** The paper's prediction model has no current and no added
  mass. Every MPC variant now estimates a disturbance force with a Kalman filter on its own model
  (`offset_free = \"observer\"`): a steady 0.1 m/s cross current leaves 1 mm of tracking error on
  a line at 0.1 m/s (6 cm without). Integral action (`\"integral\"`) rejects the current too but
  winds up in every dodge and start-up: over seeds 0..5 the Fig 14 robot ends 4.8 cm from its goal
  (median; every seed above 3 cm, against 1.1 cm with the observer) and under `noisy` sensing its
  commands move 2.4–3.9 times as much as with the truth (1.4–1.6 with the observer), so the
  observer is the default. A velocity weight (`q_velocity_s2pm2 = 15`) and R = 1 damp the stops the
  missing added mass made overshoot; the same filter smooths the estimates (and the neighbours')
  under `noisy` sensing and predicts over its 0.1 s latency, which alone made the commands ring.
- **Truncated VO cones.** The paper's cones reach to infinity, so two robots whose end points lie
  inside each other's threshold (Fig 17's: 0.835 m apart, clearance 0.235 < 0.9 m) may never
  move towards each other and stopped up to 3 cm short of their ends. Our cones count collisions
  within 10 s only (`vo_time_horizon_s`, ORCA's cut-off): a robot may creep towards a neighbour at
  rest at (d − r)/10 s. Minimum distances are unchanged.
- **Fig 10's \"9 %\".** It matches the drop of the minimum distance from RS-AMPC to MOAC-AMPC,
  (0.44 − 0.40)/0.44 = 9.1 %, not a path length; the row above compares that ratio. While any cone
  is active our RS-AMPC steers to a random admissible escape velocity (drawn within 0.05 m/s of
  the current one, kept while it stays admissible); the paper does not say how its draws were made.
- **Fig 10, 14, 17 minimum distances.** Our VO cone radius is r_rob + r_obs + a 0.05 m margin and
  the constraint holds it exactly, so minimum distances sit at radius sum + margin (see the
  ablation). The VO threshold is read as a *clearance* (centre distance minus both radii): Fig 11's
  1.2 m threshold is below its 1.2 m radius sum, which only that reading honours.
- **Station keeping in the pool.** Two causes kept the pool robots over 3 cm on some seeds,
  measured before the fix. Depth: the X drive made no vertical force, and the pool's
  Gauss–Markov flow is uniform with σ_z = 1 mm/s (τ 5 s), so both robots' depth drifted alike,
  by 0.4–5.0 cm over 40 s (Fig 17, seeds 0..19; 0.0 cm on seed 10 with σ_z = 0). The paper's
  legs “freely adjust the angle of the water-jet stream” (§2.2): the `x_jets` drive now tilts its
  four jets together by up to `jet_tilt_max_deg` = 10° (± 1.18 N vertically), and the depth
  hold acts (Fig 14 seed 10: 5.0 → 0.3 cm; with `jet_tilt_max_deg = 0` the old drift is back,
  a regression test). Dodges: robot-2's end point lies about 0.3 m beside the line of the
  obstacle's track, inside the 0.5 m VO radius (r_rob 0.30 + r_obs 0.15 + margin), so when the
  obstacle comes back after its bounce the VO, which predicts it at constant velocity, makes
  robot-2 dodge in the run's last seconds (3.6–12.4 cm off at 39.9 s on seeds 7, 10, 13, 14,
  15, 19). That is avoidance, not station keeping: the rows measure the hold while the
  controller is not dodging (`hold_error_clear_m`: the window leaves out every control step at
  which the robot's reference velocity lies inside a moving obstacle's velocity obstacle, and
  the 5 s after it) and give the distance with the dodges too (`hold_error_m`).
- **Fig 11.** The paper gives only the offsets, radii and threshold; the centre path, depths and
  obstacle tracks are ours (the scenario file says which).
- **Fig 12 / Table 2.** Obstacle speed 0.08 m/s instead of Table 2's \"(−0.80, 0.00)\" (SPEC §8): only
  0.08 fits the 4.8 m paths and the 60 s timeline. The formation offsets are the ones the end
  points imply, fixed in the world frame.
- **Fig 17 time.** Our disturbance currents (wakes reflected by the walls, circulation,
  Gauss–Markov) are milder than the paper's pool, whose strength it does not quantify.

";

//! The `shoal` command line: a thin layer over the library.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Context;
use clap::{Parser, Subcommand};
use shoal::scenario::{Override, ScenarioError};
use shoal::Model;

/// shoal: a simulator for teams of small underwater robots (MOAC-AMPC).
#[derive(Parser)]
#[command(name = "shoal", version, about)]
struct Cli {
    /// Print nothing but errors (not with -v).
    #[arg(long, short, global = true, conflicts_with = "verbose")]
    quiet: bool,
    /// More log output (-v info, -vv debug, -vvv trace).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario and write its outputs.
    Run {
        /// Scenario file (TOML).
        file: PathBuf,
        /// Output folder (default: runs/<scenario name>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Override a field: path.to.field=value (repeatable).
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<Override>,
        /// Write the QP of robot ROBOT (id or 0-based index) at control step STEP as JSON (repeatable).
        #[arg(long = "dump-qp", value_name = "ROBOT:STEP")]
        dump_qp: Vec<shoal::run::QpDumpRequest>,
        /// After the run, also write run.mcap (ROS 2 / Foxglove log) into the output folder.
        #[arg(long)]
        mcap: bool,
        /// Do not write plots/, run.gif and report.html after the run.
        #[arg(long)]
        no_plots: bool,
        /// Also write every K-th camera frame with its labels into frames/ (PNG, COCO, YOLO,
        /// ground truth); runs not in camera mode start the scenario's camera for it.
        #[arg(long, value_name = "K", value_parser = clap::value_parser!(u64).range(1..))]
        frames_every: Option<u64>,
        #[command(flatten)]
        folder: FolderArgs,
    },
    /// Write a synthetic camera dataset: PNG frames with COCO, YOLO and ground-truth labels.
    ///
    /// Simulates the scenario and keeps every K-th frame of its camera (`[sensing.camera]`).
    Frames {
        /// Scenario file (TOML).
        file: PathBuf,
        /// Output folder (images/, labels/, gt/, coco.json).
        #[arg(long)]
        out: PathBuf,
        /// Stop after N frames (default: the whole run).
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
        count: Option<u64>,
        /// Keep every K-th camera frame.
        #[arg(long, value_name = "K", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
        every: u64,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Override a field: path.to.field=value (repeatable).
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<Override>,
        #[command(flatten)]
        folder: FolderArgs,
    },
    /// Plot a run's output folder: plots/ (PNG, SVG), run.gif and report.html.
    Plot {
        /// The run's output folder (holds summary.json).
        dir: PathBuf,
        /// Wait for a shoal that is writing into the folder instead of failing.
        #[arg(long)]
        wait: bool,
    },
    /// Run scenario files and hold them to their `[assert]` limits (for CI).
    ///
    /// Exit status: 0 every assertion holds, 1 one fails, 2 bad input.
    Check(CheckArgs),
    /// Run scenario files over seeds × a parameter grid × variants and write statistics.
    ///
    /// Exit status: 0 every case of the folder (or shard) ran, 1 interrupted or a case could not
    /// run, 2 bad input. `[assert]` failures are counted in the statistics, not in the status.
    Sweep(SweepArgs),
    /// Combine sweep folders (the shards of one sweep) into one and write its statistics.
    ///
    /// Exit status: 0 every case of the sweep is there, 1 some are missing, 2 bad input.
    Merge {
        /// Sweep folders (each with sweep-plan.json and cases.jsonl).
        #[arg(required = true, value_name = "DIR")]
        dirs: Vec<PathBuf>,
        /// The merged folder.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Do not write plots/ and report.html.
        #[arg(long)]
        no_plots: bool,
    },
    /// Check scenario files without running them.
    Validate {
        /// Scenario files (TOML).
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Override a field: path.to.field=value (repeatable).
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<Override>,
    },
}

/// Exit status for bad input (scenario files, overrides, arguments, an unusable --out).
const EXIT_BAD_INPUT: u8 = 2;

/// How a command claims its output folder.
#[derive(clap::Args, Clone, Copy)]
struct FolderArgs {
    /// Wait for another shoal that is writing into the output folder instead of failing.
    #[arg(long)]
    wait: bool,
    /// Write into a non-empty folder that holds no earlier shoal output (shoal's own file
    /// names in it are replaced, everything else is left alone).
    #[arg(long)]
    force: bool,
}

impl FolderArgs {
    fn policy(self) -> shoal::output::FolderPolicy {
        shoal::output::FolderPolicy {
            wait: self.wait,
            force: self.force,
        }
    }
}

/// The exit status for an output-folder error: bad input when the folder cannot be used as
/// given (not empty, not a folder, unsafe), a failed run otherwise (in use, cannot write).
fn folder_exit(e: &shoal::output::OutputError) -> ExitCode {
    use shoal::output::OutputError;
    match e {
        OutputError::NotEmpty { .. } | OutputError::Unsafe { .. } => ExitCode::from(EXIT_BAD_INPUT),
        _ => ExitCode::FAILURE,
    }
}

/// Arguments of `shoal check`.
#[derive(clap::Args)]
struct CheckArgs {
    /// Scenario files, or folders searched recursively for `*.toml` (sorted).
    #[arg(required = true, value_name = "PATH")]
    paths: Vec<PathBuf>,
    /// Seeds to run every case with: N, A..B (B excluded), A..=B, or a comma list
    /// (default: each scenario's own seed).
    #[arg(long, value_name = "A..B")]
    seeds: Option<String>,
    /// Cases run in parallel, 1 to 256 (default: the number of CPUs).
    #[arg(long, short, value_parser = clap::value_parser!(u16).range(1..=256))]
    jobs: Option<u16>,
    /// Write a JUnit XML report here.
    #[arg(long, value_name = "FILE")]
    junit: Option<PathBuf>,
    /// Override a field of every scenario: path.to.field=value (repeatable).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    set: Vec<Override>,
    /// Folder for the repro of each failing case.
    #[arg(long, value_name = "DIR", default_value = "check-repro")]
    repro: PathBuf,
    /// Keep every case's outputs in DIR/<case>/ (default: runs in memory, no files).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Run only shard I of N: the cases whose index k (in plan order) has k % N == I.
    #[arg(long, value_name = "I/N")]
    shard: Option<shoal::check::Shard>,
}

/// Arguments of `shoal sweep`.
#[derive(clap::Args)]
struct SweepArgs {
    /// Scenario files, or folders searched recursively for `*.toml` (sorted).
    #[arg(required = true, value_name = "PATH")]
    paths: Vec<PathBuf>,
    /// Seeds: N, A..B (B excluded), A..=B, or a comma list (default: each scenario's own seed).
    #[arg(long, value_name = "A..B")]
    seeds: Option<String>,
    /// A grid axis: path.to.field=v1,v2,... (repeatable; every combination is a grid point).
    #[arg(long = "grid", value_name = "PATH=V1,V2,...")]
    grid: Vec<shoal::sweep::GridAxis>,
    /// Override a field of every case: path.to.field=value (repeatable).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    set: Vec<Override>,
    /// Cases run in parallel, 1 to 256 (default: the number of CPUs).
    #[arg(long, short, value_parser = clap::value_parser!(u16).range(1..=256))]
    jobs: Option<u16>,
    /// Run only shard I of N: the cases whose index k has k % N == I.
    #[arg(long, value_name = "I/N")]
    shard: Option<shoal::check::Shard>,
    /// The sweep folder (cases.jsonl, sweep.json, sweep.csv, report.html, ...).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Go on with the cases DIR already holds: run only the missing ones.
    #[arg(long)]
    resume: bool,
    /// Keep every case's run folder in DIR/runs/<case>/.
    #[arg(long)]
    keep: bool,
    /// Do not write plots/ and report.html.
    #[arg(long)]
    no_plots: bool,
    /// Run nothing: write Slurm scripts into this folder (a job array of --shards tasks, a merge
    /// job after it, submit.sh).
    #[arg(long, value_name = "DIR")]
    slurm: Option<PathBuf>,
    /// Tasks in the Slurm job array.
    #[arg(long, value_name = "N", default_value_t = 4, value_parser = clap::value_parser!(u64).range(1..))]
    shards: u64,
    /// Slurm partition.
    #[arg(long)]
    partition: Option<String>,
    /// Slurm time limit of each task (e.g. 01:00:00).
    #[arg(long)]
    time: Option<String>,
    /// CPUs of each Slurm task (its --jobs).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=256))]
    cpus_per_task: u32,
    /// More #SBATCH options for every job, e.g. --sbatch-arg=--mem=4G (repeatable).
    #[arg(long = "sbatch-arg", value_name = "OPTION", allow_hyphen_values = true)]
    sbatch_args: Vec<String>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(cli.quiet, cli.verbose);
    match cli.command {
        Command::Validate { files, set } => validate(&files, &set),
        Command::Check(args) => check(args, cli.quiet),
        Command::Sweep(args) => sweep(args, cli.quiet),
        Command::Merge {
            dirs,
            out,
            no_plots,
        } => merge(&dirs, &out, !no_plots, cli.quiet),
        Command::Frames {
            file,
            out,
            count,
            every,
            seed,
            set,
            folder,
        } => {
            let interrupt = shoal::interrupt::install();
            let model = match load_or_report(&file, seed, &set) {
                Ok(s) => s,
                Err(code) => return code,
            };
            let count = count.map(|n| usize::try_from(n).unwrap_or(usize::MAX));
            let written = shoal::run::write_frame_dataset(
                &model,
                &out,
                every,
                count,
                Some(interrupt),
                folder.policy(),
            );
            match written {
                Ok(s) => {
                    let interrupted = s.status == shoal::RunStatus::Interrupted;
                    if !cli.quiet || interrupted {
                        println!(
                            "wrote {} frames (to t = {:.2} s, {}) into {}{}",
                            s.frames,
                            s.sim_time_s,
                            s.renderer,
                            out.display(),
                            if interrupted { "; interrupted" } else { "" }
                        );
                    }
                    if interrupted {
                        ExitCode::FAILURE
                    } else {
                        ExitCode::SUCCESS
                    }
                }
                Err(e) => {
                    report_error(&format!("{}: {e}", file.display()));
                    match &e {
                        shoal::run::RunError::Output(o) => folder_exit(o),
                        _ => ExitCode::FAILURE,
                    }
                }
            }
        }
        Command::Plot { dir, wait } => plot(&dir, wait, cli.quiet),
        Command::Run {
            file,
            out,
            seed,
            set,
            dump_qp,
            mcap,
            no_plots,
            frames_every,
            folder,
        } => {
            let interrupt = shoal::interrupt::install();
            let model = match load_or_report(&file, seed, &set) {
                Ok(s) => s,
                Err(code) => return code,
            };
            if let Some(bad) = dump_qp.iter().find(|d| d.robot_index(&model).is_none()) {
                eprintln!(
                    "error: --dump-qp {}:{}: no robot `{}` in {} (ids: {})",
                    bad.robot,
                    bad.step,
                    bad.robot,
                    file.display(),
                    model
                        .robots()
                        .iter()
                        .map(|r| r.id.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                );
                return ExitCode::from(EXIT_BAD_INPUT);
            }
            let outputs = Outputs {
                dump_qp,
                mcap,
                plots: !no_plots,
                frames_every,
                folder: folder.policy(),
            };
            match run(&model, out, cli.quiet, &outputs, &interrupt) {
                Ok(code) => code,
                Err(e) => {
                    report_error(&format!("{e:#}"));
                    match e.downcast_ref::<shoal::output::OutputError>() {
                        Some(o) => folder_exit(o),
                        None => ExitCode::FAILURE,
                    }
                }
            }
        }
    }
}

/// `shoal plot DIR`: bad input (a missing folder, files a run does not write) exits 2.
fn plot(dir: &std::path::Path, wait: bool, quiet: bool) -> ExitCode {
    let folder = match shoal::output::RunFolder::open(dir, wait) {
        Ok(f) => f,
        Err(e) => {
            report_error(&format!("cannot plot {}: {e}", dir.display()));
            return match e {
                shoal::output::OutputError::InUse { .. } => ExitCode::FAILURE,
                _ => ExitCode::from(EXIT_BAD_INPUT),
            };
        }
    };
    match shoal::plot::plot_run(folder.path()) {
        Ok(files) => {
            if !quiet {
                println!(
                    "wrote {} plot files; report in {}",
                    files.len(),
                    dir.join("report.html").display()
                );
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            report_error(&format!("cannot plot {}: {e}", dir.display()));
            if e.is_bad_input() {
                ExitCode::from(EXIT_BAD_INPUT)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

/// Print `message` to stderr with `error: ` before each of its lines, so that every problem of
/// a multi-problem report reads (and greps) the same.
fn report_error(message: &str) {
    for line in message.lines() {
        eprintln!("error: {line}");
    }
}

fn init_logging(quiet: bool, verbose: u8) {
    let level = match (quiet, verbose) {
        (true, _) => "error",
        (false, 0) => "warn",
        (false, 1) => "info",
        (false, 2) => "debug",
        _ => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_env("SHOAL_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(format!("shoal={level}")));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

fn load(
    file: &std::path::Path,
    seed: Option<u64>,
    set: &[Override],
) -> Result<Model, ScenarioError> {
    let mut overrides = set.to_vec();
    if let Some(seed) = seed {
        overrides.push(Override {
            path: "seed".to_string(),
            value: seed.to_string(),
        });
    }
    Model::load_with(file, &overrides)
}

/// [`load`], with a bad file reported on stderr as the bad-input exit status.
fn load_or_report(
    file: &std::path::Path,
    seed: Option<u64>,
    set: &[Override],
) -> Result<Model, ExitCode> {
    let model = load(file, seed, set).map_err(|e| {
        report_error(&e.to_string());
        ExitCode::from(EXIT_BAD_INPUT)
    })?;
    print_warnings(&model);
    Ok(model)
}

/// The scenario's warnings on stderr, one `warning: FILE:LINE:COL: FIELD: MESSAGE` per line.
fn print_warnings(model: &Model) {
    for w in model.warnings() {
        eprintln!("warning: {w}");
    }
}

fn validate(files: &[PathBuf], set: &[Override]) -> ExitCode {
    let mut bad = false;
    for f in files {
        // Loading validates every variant too.
        match Model::load_with(f, set) {
            Ok(m) => {
                print_warnings(&m);
                println!("{}: ok ({})", f.display(), m.name());
            }
            Err(e) => {
                report_error(&e.to_string());
                bad = true;
            }
        }
    }
    if bad {
        ExitCode::from(EXIT_BAD_INPUT)
    } else {
        ExitCode::SUCCESS
    }
}

fn check(args: CheckArgs, quiet: bool) -> ExitCode {
    use shoal::check::{self, CheckOptions};
    let bad = |e: &dyn std::fmt::Display| {
        report_error(&e.to_string());
        ExitCode::from(EXIT_BAD_INPUT)
    };
    let seeds = match args.seeds.as_deref().map(check::parse_seeds).transpose() {
        Ok(s) => s,
        Err(e) => return bad(&format!("--seeds: {e}")),
    };
    let interrupt = shoal::interrupt::install();
    let options = CheckOptions {
        seeds,
        jobs: args.jobs.map_or_else(
            || std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get),
            usize::from,
        ),
        overrides: args.set,
        out_dir: args.out,
        shard: args.shard,
        interrupt: Some(Arc::clone(&interrupt)),
    };
    let cases = match check::scenario_files(&args.paths).and_then(|f| check::plan(&f, &options)) {
        Ok(c) => match options.shard {
            Some(shard) => shard.select(c),
            None => c,
        },
        Err(e) => return bad(&e),
    };
    let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
        let b = indicatif::ProgressBar::new(cases.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} check [{bar:40}] {pos}/{len} cases ({eta})",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    });
    let started = std::time::Instant::now();
    let report = check::run_cases(&cases, &options, &|r| {
        if let Some(b) = &bar {
            if !r.passed() {
                b.println(format!("FAIL {}", r.case.key));
            }
            b.inc(1);
        }
    });
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let report = match report {
        Ok(r) => r,
        Err(e) => return bad(&e),
    };
    if !quiet {
        print!("{}", report.table());
    }
    let unfinished = report.unfinished();
    if unfinished > 0 {
        eprintln!(
            "interrupted: {unfinished} case(s) did not finish (marked ERROR or FAIL `complete`)"
        );
    }
    // The repros first: the JUnit file names their replay.sh.
    let repros = match check::write_repros(&report, &args.repro, Some(&interrupt)) {
        Ok(dirs) => dirs,
        Err(e) => return bad(&e),
    };
    if !quiet {
        for d in &repros {
            println!(
                "repro: {}/ (replay.sh, violation.json, violation.png)",
                d.display()
            );
        }
    }
    if let Some(path) = &args.junit {
        let xml = check::junit::junit_xml(&report, &options.overrides, &repros);
        if let Err(e) = shoal::output::write_atomic(path, xml.as_bytes()) {
            return bad(&e);
        }
    }
    tracing::info!(wall_time_s = started.elapsed().as_secs_f64(), "check done");
    if report.passed() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

/// A bar of `len` cases on stderr when it is a terminal.
fn cases_bar(quiet: bool, len: u64, what: &str) -> Option<indicatif::ProgressBar> {
    (!quiet && std::io::stderr().is_terminal()).then(|| {
        let b = indicatif::ProgressBar::new(len);
        b.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "{{spinner}} {what} [{{bar:40}}] {{pos}}/{{len}} cases ({{eta}})"
            ))
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    })
}

fn sweep(args: SweepArgs, quiet: bool) -> ExitCode {
    use shoal::sweep::{self, SweepError, SweepOptions, SweepSpec};
    let bad = |e: &dyn std::fmt::Display| {
        eprintln!("error: {e}");
        ExitCode::from(EXIT_BAD_INPUT)
    };
    let seeds = match args
        .seeds
        .as_deref()
        .map(shoal::check::parse_seeds)
        .transpose()
    {
        Ok(s) => s,
        Err(e) => return bad(&format!("--seeds: {e}")),
    };
    let files = match shoal::check::scenario_files(&args.paths) {
        Ok(f) => f,
        Err(e) => return bad(&e),
    };
    let spec = SweepSpec {
        files: files.iter().map(|f| f.display().to_string()).collect(),
        seeds,
        grid: args.grid,
        set: args.set.iter().map(ToString::to_string).collect(),
    };
    let plan = match sweep::plan(&spec) {
        Ok(p) => p,
        Err(e) => return bad(&e),
    };
    if let Some(dir) = args.slurm {
        let options = sweep::slurm::SlurmOptions {
            dir,
            shards: args.shards,
            partition: args.partition,
            time: args.time,
            cpus_per_task: args.cpus_per_task,
            sbatch_args: args.sbatch_args,
            keep: args.keep,
        };
        let shoal_bin = std::env::current_exe().unwrap_or_else(|_| PathBuf::from("shoal"));
        let cwd = std::env::current_dir().unwrap_or_else(|_| PathBuf::from("."));
        return match sweep::slurm::write_scripts(&spec, &args.out, &options, &shoal_bin, &cwd) {
            Ok(files) => {
                if !quiet {
                    println!(
                        "{} cases in {} shards; submit with: sh {}\n  (array: {}, merge: {})",
                        plan.cases.len(),
                        args.shards,
                        files.submit.display(),
                        files.array.display(),
                        files.merge.display()
                    );
                }
                ExitCode::SUCCESS
            }
            Err(e) => bad(&e),
        };
    }
    let interrupt = shoal::interrupt::install();
    let options = SweepOptions {
        jobs: args.jobs.map_or_else(
            || std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get),
            usize::from,
        ),
        shard: args.shard,
        resume: args.resume,
        keep: args.keep,
        interrupt: Some(interrupt),
    };
    let selected = plan
        .cases
        .iter()
        .filter(|c| options.shard.is_none_or(|s| s.contains(c.index)))
        .count();
    let bar = cases_bar(quiet, selected as u64, "sweep");
    let started = std::time::Instant::now();
    let run = sweep::run_sweep(&plan, &args.out, &options, &|_| {
        if let Some(b) = &bar {
            b.inc(1);
        }
    });
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let run = match run {
        Ok(r) => r,
        Err(e @ SweepError::BadInput(_)) | Err(e @ SweepError::Folder { .. }) => return bad(&e),
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let wall_s = started.elapsed().as_secs_f64();
    for e in &run.errors {
        eprintln!("error: {e}");
    }
    match sweep::finish(&plan, &args.out, !args.no_plots) {
        Ok((report, timing)) => {
            if !quiet {
                print!("{}", report.table(&timing));
                println!(
                    "ran {} cases in {wall_s:.1} s with {} jobs ({} already there); results in {}",
                    run.ran,
                    options.jobs,
                    run.resumed,
                    args.out.display()
                );
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    }
    if run.complete() {
        ExitCode::SUCCESS
    } else {
        eprintln!(
            "{} of {} cases not run ({} interrupted, {} errors): run again with --resume",
            run.selected - run.resumed - run.ran,
            run.selected,
            run.interrupted,
            run.errors.len()
        );
        ExitCode::FAILURE
    }
}

fn merge(dirs: &[PathBuf], out: &std::path::Path, plots: bool, quiet: bool) -> ExitCode {
    let (plan, merged) = match shoal::sweep::merge(dirs, out) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    match shoal::sweep::finish(&plan, out, plots) {
        Ok((report, timing)) => {
            if !quiet {
                print!("{}", report.table(&timing));
                println!(
                    "merged {} folders: {} of {} cases ({} found twice); results in {}",
                    dirs.len(),
                    merged.found,
                    merged.cases,
                    merged.duplicates,
                    out.display()
                );
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    }
    if merged.found == merged.cases {
        ExitCode::SUCCESS
    } else {
        eprintln!("{} cases missing", merged.cases - merged.found);
        ExitCode::FAILURE
    }
}

fn progress_bar(quiet: bool, len: u64, name: &str) -> Option<indicatif::ProgressBar> {
    if quiet || !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = indicatif::ProgressBar::new(len);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} {msg} [{bar:40}] {pos}/{len} steps ({eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_message(name.to_string());
    Some(bar)
}

/// What `shoal run` writes besides the summary and the trajectory.
struct Outputs {
    dump_qp: Vec<shoal::run::QpDumpRequest>,
    mcap: bool,
    plots: bool,
    frames_every: Option<u64>,
    folder: shoal::output::FolderPolicy,
}

fn run_options(
    bar: Option<&indicatif::ProgressBar>,
    interrupt: &Arc<AtomicBool>,
    outputs: &Outputs,
) -> shoal::run::RunOptions {
    let progress: Option<Box<dyn FnMut(u64, u64)>> = bar.cloned().map(|b| {
        Box::new(move |done: u64, _total: u64| b.set_position(done)) as Box<dyn FnMut(u64, u64)>
    });
    shoal::run::RunOptions {
        dump_qp: outputs.dump_qp.clone(),
        interrupt: Some(Arc::clone(interrupt)),
        progress,
        frames_every: outputs.frames_every,
        folder: outputs.folder,
    }
}

fn run(
    model: &Model,
    out: Option<PathBuf>,
    quiet: bool,
    outputs: &Outputs,
    interrupt: &Arc<AtomicBool>,
) -> anyhow::Result<ExitCode> {
    let out_dir = out.unwrap_or_else(|| shoal::run::default_out_dir(model));
    // The folder stays locked until the plots and the log are written too.
    let folder =
        shoal::output::RunFolder::create(&out_dir, shoal::output::FolderKind::Run, outputs.folder)?;
    // After a signal, stop: no plots, no log (`shoal plot DIR` makes them later).
    let stopped = || {
        let raised = interrupt.load(Ordering::SeqCst);
        if raised && !quiet {
            println!(
                "  interrupted: no plots or log (shoal plot {})",
                out_dir.display()
            );
        }
        raised
    };
    if !model.variants().is_empty() {
        let mut bars = Vec::new();
        let combined = shoal::run::run_variants_in(model, &folder, |name| {
            if let Some(b) = bars.pop() {
                indicatif::ProgressBar::finish_and_clear(&b);
            }
            let bar = progress_bar(quiet, model.control_steps(), name);
            let options = run_options(bar.as_ref(), interrupt, outputs);
            bars.extend(bar);
            options
        })
        .with_context(|| format!("running the variants of {}", model.name()))?;
        for b in bars {
            b.finish_and_clear();
        }
        if !quiet {
            print!("{}", combined.text(&out_dir));
        }
        let code = if combined.complete {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        };
        if stopped() {
            return Ok(code);
        }
        if outputs.mcap {
            // One log per variant folder (those holding a trajectory).
            let mut dirs: Vec<PathBuf> = std::fs::read_dir(&out_dir)
                .into_iter()
                .flatten()
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.join("trajectory.csv").is_file())
                .collect();
            dirs.sort();
            for d in dirs {
                write_mcap_or_warn(&d, quiet);
            }
        }
        if outputs.plots {
            make_plots(&out_dir, quiet);
        }
        return Ok(code);
    }
    let bar = progress_bar(quiet, model.control_steps(), model.name());
    let summary = shoal::run::run_model_in(
        model,
        &folder,
        run_options(bar.as_ref(), interrupt, outputs),
    )
    .with_context(|| format!("running {}", model.name()))?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if !quiet {
        print!("{}", summary.text(&out_dir));
    }
    let code = if summary.complete {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    };
    if stopped() {
        return Ok(code);
    }
    if outputs.mcap {
        write_mcap_or_warn(&out_dir, quiet);
    }
    if outputs.plots {
        make_plots(&out_dir, quiet);
    }
    Ok(code)
}

/// Write `dir/run.mcap`; a failure is only a warning (the run's outputs stay as they are).
fn write_mcap_or_warn(dir: &std::path::Path, quiet: bool) {
    match shoal::mcap_log::write_mcap(dir) {
        Ok(path) => {
            if !quiet {
                println!("  mcap log: {}", path.display());
            }
        }
        Err(e) => eprintln!("warning: run.mcap not written: {e}"),
    }
}

/// Plot a finished run; a failure is only a warning (the run's outputs stay).
fn make_plots(out_dir: &std::path::Path, quiet: bool) {
    match shoal::plot::plot_run(out_dir) {
        Ok(_) if !quiet => println!("  report in {}", out_dir.join("report.html").display()),
        Ok(_) => {}
        Err(e) => eprintln!("warning: plots not written: {e}"),
    }
}

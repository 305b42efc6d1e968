//! `shoal check` as CI drives it: exit statuses, the table, JUnit XML, repro folders, contacts
//! between control steps, determinism across job counts, and the shipped regression limits.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use quick_xml::events::Event;
use quick_xml::Reader;
use shoal::check::assertions::Outcome;
use shoal::check::{self, CheckOptions};
use shoal::Model;

use crate::repo;
use crate::shoal;

fn check_cmd(args: &[&str], paths: &[PathBuf], repro: &Path) -> Output {
    shoal()
        .arg("check")
        .args(paths)
        .arg("--repro")
        .arg(repro)
        .args(args)
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).to_string()
}

/// A fast obstacle (12 m/s) that grazes a holding robot: rapier's contact solver pushes the pair
/// apart in exactly one physics step (t = 0.165 s), between the control steps at 0.1 and 0.2 s,
/// when the two are 1 m and more apart.
const GRAZE: &str = r#"
name = "graze"
duration_s = 0.5
[pool]
kind = "open"
[[robots]]
id = "robot-1"
start_m = [0.0, 0.0, -0.5]
[[obstacles]]
id = "dart"
radius_m = 0.05
path = { start_m = [-2.0, 0.199, -0.5], end_m = [3.0, 0.199, -0.5], speed_mps = 12.0 }
[controller]
kind = "pd"
"#;

#[test]
fn exit_status_is_0_when_limits_hold_1_when_one_breaks_2_on_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let repro = dir.path().join("repro");

    let ok = check_cmd(&[], &[repo("scenarios/crossing_obstacle.toml")], &repro);
    assert_eq!(ok.status.code(), Some(0), "{}", text(&ok.stderr));
    let table = text(&ok.stdout);
    assert!(table.contains("crossing_obstacle-seed3"), "{table}");
    assert!(table.contains("1 cases: 1 passed, 0 failed"), "{table}");
    assert!(!repro.exists(), "no repro for a passing check");

    let fail = check_cmd(
        &[],
        &[repo("tests/must_fail/crossing_no_avoidance.toml")],
        &repro,
    );
    assert_eq!(fail.status.code(), Some(1), "{}", text(&fail.stderr));

    let bad = check_cmd(&[], &[repo("tests/bad/unknown_field.toml")], &repro);
    assert_eq!(bad.status.code(), Some(2));
    let stderr = text(&bad.stderr);
    assert!(stderr.contains("unknown_field.toml:"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    // A bad file among good ones stops the check before anything runs.
    let mixed = check_cmd(
        &[],
        &[
            repo("scenarios/crossing_obstacle.toml"),
            repo("tests/bad/unknown_field.toml"),
        ],
        &repro,
    );
    assert_eq!(mixed.status.code(), Some(2));
    assert!(text(&mixed.stdout).is_empty());
    // Bad arguments are bad input too.
    let seeds = check_cmd(
        &["--seeds", "5..2"],
        &[repo("scenarios/single_line.toml")],
        &repro,
    );
    assert_eq!(seeds.status.code(), Some(2));
    let missing = check_cmd(&[], &[dir.path().join("nowhere")], &repro);
    assert_eq!(missing.status.code(), Some(2));
}

#[test]
fn an_assert_table_for_an_unknown_variant_is_located() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("v.toml");
    std::fs::write(
        &file,
        "name = \"v\"\nduration_s = 1.0\n[[robots]]\nstart_m = [1.0, 1.0, -0.5]\n\
         [[variants]]\nname = \"a\"\n[assert.variants.b]\nmin_clearance_m = 0.1\n",
    )
    .unwrap();
    let out = check_cmd(&[], &[file], &dir.path().join("repro"));
    assert_eq!(out.status.code(), Some(2));
    let stderr = text(&out.stderr);
    assert!(
        stderr.contains("v.toml:7:") && stderr.contains("assert.variants.b"),
        "{stderr}"
    );
}

/// `(suite name, testcase name, classname, failure message)` for every testcase of a JUnit file.
fn junit_cases(xml: &str) -> Vec<(String, String, String, Option<String>)> {
    let mut reader = Reader::from_str(xml);
    let mut suite = String::new();
    let mut out: Vec<(String, String, String, Option<String>)> = Vec::new();
    let attr = |e: &quick_xml::events::BytesStart, name: &str| -> String {
        e.attributes()
            .map(|a| a.unwrap())
            .find(|a| AsRef::<str>::as_ref(&a.key) == name)
            .map(|a| {
                a.normalized_value(quick_xml::XmlVersion::Implicit1_0)
                    .unwrap()
                    .to_string()
            })
            .unwrap_or_default()
    };
    let is =
        |e: &quick_xml::events::BytesStart, name: &str| AsRef::<str>::as_ref(&e.name()) == name;
    let mut depth_ok = 0;
    loop {
        match reader.read_event().expect("well-formed XML") {
            Event::Start(e) if is(&e, "testsuites") => depth_ok += 1,
            Event::Start(e) if is(&e, "testsuite") => suite = attr(&e, "name"),
            Event::Start(e) if is(&e, "testcase") => {
                assert!(
                    attr(&e, "time").parse::<f64>().is_ok(),
                    "testcase time is a number"
                );
                out.push((suite.clone(), attr(&e, "name"), attr(&e, "classname"), None))
            }
            Event::Start(e) if is(&e, "failure") => {
                out.last_mut().unwrap().3 = Some(attr(&e, "message"));
            }
            Event::Eof => break,
            _ => {}
        }
    }
    assert_eq!(depth_ok, 1, "one <testsuites> root");
    out
}

#[test]
fn must_fail_scenario_fails_naming_the_pair_in_table_junit_and_repro() {
    let dir = tempfile::tempdir().unwrap();
    let repro = dir.path().join("repro");
    let junit = dir.path().join("report.xml");
    let out = check_cmd(
        &["--junit", junit.to_str().unwrap(), "--seeds", "1..3"],
        &[
            repo("scenarios/crossing_obstacle.toml"),
            repo("tests/must_fail/crossing_no_avoidance.toml"),
        ],
        &repro,
    );
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    let table = text(&out.stdout);
    let fail_rows: Vec<&str> = table.lines().filter(|l| l.contains("FAIL")).collect();
    assert!(
        fail_rows
            .iter()
            .any(|l| l.contains("collision_free") && l.contains("robot-1~obstacle-1 at t = ")),
        "{table}"
    );
    assert!(table.contains("4 cases: 2 passed, 2 failed"), "{table}");

    let xml = std::fs::read_to_string(&junit).unwrap();
    let cases = junit_cases(&xml);
    let names: Vec<(&str, &str)> = cases.iter().map(|c| (c.0.as_str(), c.1.as_str())).collect();
    assert_eq!(
        names,
        [
            ("crossing_obstacle", "seed 1"),
            ("crossing_obstacle", "seed 2"),
            ("crossing_no_avoidance", "seed 1"),
            ("crossing_no_avoidance", "seed 2"),
        ]
    );
    assert!(cases[..2].iter().all(|c| c.3.is_none()));
    for c in &cases[2..] {
        assert_eq!(c.2, "crossing_no_avoidance");
        let m = c.3.as_deref().expect("a failure");
        // Metric, value, limit, pair, time and positions; `<=` was escaped and read back.
        assert!(m.starts_with("collision_free: FAIL "), "{m}");
        assert!(m.contains("(limit <= 0 contacts)"), "{m}");
        assert!(m.contains("robot-1~obstacle-1 at t = "), "{m}");
        assert!(
            m.contains("robot-1 at (") && m.contains("obstacle-1 at ("),
            "{m}"
        );
    }
    assert!(xml.contains("&lt;="), "the message is escaped in the file");

    // The repro: resolved scenario, violation.json, replay.sh, a PNG.
    let case = repro.join("crossing_no_avoidance-seed1");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(case.join("violation.json")).unwrap())
            .unwrap();
    assert_eq!(v["metric"], "collision_free");
    assert_eq!(v["seed"], 1);
    assert_eq!(v["worst"]["a"], "robot-1");
    assert_eq!(v["worst"]["b"], "obstacle-1");
    let t = v["t_s"].as_f64().unwrap();
    assert!(t > 0.0 && t < 16.0);
    let (pa, pb) = (&v["worst"]["a_position_m"], &v["worst"]["b_position_m"]);
    let d: f64 = (0..3)
        .map(|k| (pa[k].as_f64().unwrap() - pb[k].as_f64().unwrap()).powi(2))
        .sum::<f64>()
        .sqrt();
    // Touching: the centres are within the two collider radii (0.15 + 0.12) and a margin.
    assert!(d < 0.15 + 0.12 + 0.01, "centre distance {d}");
    let png = std::fs::read(case.join("violation.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let width = u32::from_be_bytes(png[16..20].try_into().unwrap());
    assert!(width > 100, "width {width}");
    // Issue 16: it had no title, time, labels or scale: the band above the pool now holds a
    // title (dark text on white), and red text (the pair's ids) sits beside the red rings.
    let img = image::load_from_memory(&png).unwrap().to_rgb8();
    let dark = (0..img.width())
        .flat_map(|x| (0..30).map(move |y| (x, y)))
        .filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|&c| c < 100))
        .count();
    assert!(dark > 200, "{dark} dark pixels in the title band");
    let red_text = img
        .pixels()
        .filter(|p| p[0] > 150 && p[1] < 90 && p[2] < 90)
        .count();
    assert!(red_text > 100, "{red_text} red pixels");
    assert!(!repro.join("crossing_obstacle-seed1").exists());

    // replay.sh reruns the same run: the same first contact.
    let replay = Command::new("sh")
        .arg(case.join("replay.sh"))
        .arg("--quiet")
        .env("SHOAL", env!("CARGO_BIN_EXE_shoal"))
        .output()
        .unwrap();
    assert_eq!(replay.status.code(), Some(0), "{}", text(&replay.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(case.join("replay/summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["seed"], 1);
    assert_eq!(s["pairs"][0]["first_contact_s"].as_f64(), Some(t));
}

#[test]
fn a_contact_of_one_physics_step_between_control_steps_is_caught() {
    let scenario = Model::from_toml(GRAZE, "graze.toml", &[]).unwrap();
    let period_s = scenario.control_period_s();

    // The library: the pair touches in exactly one physics step, off the control grid, and at
    // every control step the bodies are well apart (control-rate sampling would miss it).
    let dir = tempfile::tempdir().unwrap();
    let summary = shoal::run_model(&scenario, &dir.path().join("run"), Default::default()).unwrap();
    let p = &summary.pairs[0];
    assert_eq!((p.contacts, p.contact_steps), (1, 1), "{p:?}");
    let t = p.first_contact_s.unwrap();
    let phase = (t / period_s).fract();
    assert!(phase > 0.05 && phase < 0.95, "contact at {t} s");
    let mut sim = shoal::Simulation::new(&scenario).unwrap();
    while !sim.finished() {
        sim.step().unwrap();
        let r = sim.last_step().unwrap();
        let d = (r.robots[0].position_m - r.obstacles[0].position_m).norm();
        assert!(d > 0.3, "{d} m apart at {} s", r.t_s);
    }

    // `check` reports it with the pair, the time and the positions at that step.
    let file = dir.path().join("graze.toml");
    std::fs::write(&file, GRAZE).unwrap();
    let report = check::check(
        std::slice::from_ref(&file),
        &CheckOptions::default(),
        &|_| {},
    )
    .unwrap();
    let a = &report.results[0].assertions[0];
    assert_eq!(
        (a.metric.as_str(), a.outcome),
        ("collision_free", Outcome::Fail)
    );
    let w = a.worst.as_ref().unwrap();
    assert_eq!(w.subject(), "robot-1~dart");
    assert_eq!(w.t_s, Some(t));
    let (pa, pb) = (w.a_position_m.unwrap(), w.b_position_m.unwrap());
    assert!((pb[0] - (-2.0 + 12.0 * t)).abs() < 1e-6, "dart at {pb:?}");
    assert!((pa[1] - pb[1]).abs() > 0.19, "robot at {pa:?}");

    let out = check_cmd(&[], &[file], &dir.path().join("repro"));
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stdout).contains(&format!("robot-1~dart at t = {t} s")),
        "{}",
        text(&out.stdout)
    );
}

/// Every file under `dir`, relative, with its bytes (JUnit times removed).
fn tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<(String, Vec<u8>)>) {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        for p in entries {
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                let rel = p.strip_prefix(root).unwrap().display().to_string();
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out
}

fn without_times(xml: &str) -> String {
    xml.split("time=\"")
        .enumerate()
        .map(|(k, part)| {
            if k == 0 {
                part.to_string()
            } else {
                part.split_once('"')
                    .map_or(String::new(), |x| x.1.to_string())
            }
        })
        .collect::<Vec<_>>()
        .join("time=\"")
}

#[test]
fn results_are_identical_with_one_and_two_jobs() {
    let paths = [
        repo("scenarios/paper/fig10_single_obstacle.toml"),
        repo("tests/must_fail/crossing_no_avoidance.toml"),
        repo("scenarios/crossing_obstacle.toml"),
    ];
    let dir = tempfile::tempdir().unwrap();
    let mut seen = Vec::new();
    for jobs in ["1", "2"] {
        let base = dir.path().join(format!("jobs{jobs}"));
        let junit = base.join("report.xml");
        std::fs::create_dir_all(&base).unwrap();
        let out = check_cmd(
            &[
                "--jobs",
                jobs,
                "--seeds",
                "0..2",
                "--set",
                "duration_s=12",
                "--junit",
                junit.to_str().unwrap(),
            ],
            &paths,
            &base.join("repro"),
        );
        assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
        let xml = std::fs::read_to_string(&junit).unwrap();
        assert_eq!(junit_cases(&xml).len(), 8);
        seen.push((
            // All but the wall-clock line (`slowest:`).
            text(&out.stdout)
                .replace(base.to_str().unwrap(), "BASE")
                .lines()
                .filter(|l| !l.starts_with("slowest: "))
                .collect::<Vec<_>>()
                .join("\n"),
            // The replay commands name each run's own repro folder.
            without_times(&xml).replace(base.to_str().unwrap(), "BASE"),
            tree(&base.join("repro")),
        ));
    }
    assert_eq!(seen[0].0, seen[1].0, "stdout differs");
    assert_eq!(seen[0].1, seen[1].1, "JUnit differs beyond times");
    let names = |t: &[(String, Vec<u8>)]| t.iter().map(|f| f.0.clone()).collect::<Vec<_>>();
    assert_eq!(names(&seen[0].2), names(&seen[1].2));
    assert!(seen[0].2.iter().any(|f| f.0.ends_with("violation.png")));
    assert!(seen[0].2 == seen[1].2, "repro folders differ");
}

/// The shipped scenarios but the swarm family (`scenarios/scale/`, minutes per file: its
/// 10-robot files are tested in `swarm.rs`, the whole family is a README command).
fn shipped_scenarios_but_the_swarms() -> Vec<std::path::PathBuf> {
    let mut paths: Vec<std::path::PathBuf> = std::fs::read_dir(repo("scenarios"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().is_some_and(|n| n != "scale"))
        .filter(|p| p.is_dir() || p.extension().is_some_and(|e| e == "toml"))
        .collect();
    paths.sort();
    paths
}

#[test]
fn every_shipped_scenario_meets_its_limits() {
    let dir = tempfile::tempdir().unwrap();
    let junit = dir.path().join("report.xml");
    let out = check_cmd(
        &[
            "--seeds",
            "0..3",
            "--jobs",
            "2",
            "--set",
            "sensing.mode=truth",
            "--junit",
            junit.to_str().unwrap(),
        ],
        &shipped_scenarios_but_the_swarms(),
        &dir.path().join("repro"),
    );
    let table = text(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{table}{}", text(&out.stderr));
    // Every file carries limits beyond the default collision check.
    let files = check::scenario_files(&shipped_scenarios_but_the_swarms()).unwrap();
    assert_eq!(files.len(), 10);
    for f in &files {
        let m = shoal::Model::load(f, &[]).unwrap();
        let s = m.scenario();
        assert!(s.assert.max_tracking_rmse_m.is_some(), "{}", f.display());
        // Fig 12(f) shows the members colliding without member avoidance.
        assert_eq!(
            s.assert.collision_free,
            s.name != "fig12f_no_member_avoidance",
            "{}",
            f.display()
        );
        assert!(
            table.lines().any(|l| {
                let cells: Vec<&str> = l.split_whitespace().collect();
                cells.len() > 2
                    && cells[0].starts_with(&s.name)
                    && cells[1] == "max_tracking_rmse_m"
                    && cells[2] == "pass"
            }),
            "{}: {table}",
            s.name
        );
    }
    let cases = junit_cases(&std::fs::read_to_string(&junit).unwrap());
    // 10 files, Fig 7's with four variants and Fig 10's with two: 14 cases per seed.
    assert_eq!(cases.len(), 14 * 3);
    assert!(cases.iter().all(|c| c.3.is_none()));
}

/// Issue 16: JUnit's `system-out` said ``replay with `shoal run <scenario.toml> --seed 0` ``,
/// which cannot be pasted. Each case now names its real command (the repro's `replay.sh`, or
/// the file, seed and every `--set`), and running it as written replays the case; the table
/// ends with the slowest cases and the tightest margin.
#[test]
fn junit_replay_commands_run_as_written_and_the_table_ends_with_slowest_and_tightest() {
    let dir = tempfile::tempdir().unwrap();
    let repro = dir.path().join("repro");
    let junit = dir.path().join("report.xml");
    let out = check_cmd(
        &["--junit", junit.to_str().unwrap(), "--seeds", "1..2"],
        &[
            repo("scenarios/crossing_obstacle.toml"),
            repo("tests/must_fail/crossing_no_avoidance.toml"),
        ],
        &repro,
    );
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    let table = text(&out.stdout);
    assert!(table.contains("\nslowest: "), "{table}");
    assert!(
        table.contains("\ntightest margin: crossing_no_avoidance-seed1 min_clearance_m"),
        "{table}"
    );
    let xml = std::fs::read_to_string(&junit).unwrap();
    let commands: Vec<String> = xml
        .split("replay with: ")
        .skip(1)
        .map(|rest| {
            rest[..rest.find('\n').unwrap()]
                .replace("&apos;", "'")
                .replace("&quot;", "\"")
                .replace("&amp;", "&")
        })
        .collect();
    assert_eq!(commands.len(), 2, "{xml}");
    assert!(commands[0].starts_with("shoal run "), "{}", commands[0]);
    assert!(commands[0].contains("crossing_obstacle.toml --seed 1"));
    assert!(
        commands[1].starts_with("sh ") && commands[1].ends_with("replay.sh"),
        "{}",
        commands[1]
    );
    let bin = env!("CARGO_BIN_EXE_shoal");
    for (k, c) in commands.iter().enumerate() {
        // As pasted into a shell, with `shoal` on the PATH's place taken by this build.
        let line = match c.strip_prefix("shoal ") {
            Some(rest) => format!("'{bin}' {rest} --quiet --no-plots --out out{k}"),
            None => format!("{c} --quiet --no-plots"),
        };
        let run = std::process::Command::new("sh")
            .args(["-c", &line])
            .current_dir(dir.path())
            .env("SHOAL", bin)
            .output()
            .unwrap();
        assert_eq!(run.status.code(), Some(0), "{line}: {}", text(&run.stderr));
    }
    let s: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("out0/summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(s["seed"], 1);
    let replayed = repro.join("crossing_no_avoidance-seed1/replay/summary.json");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(replayed).unwrap()).unwrap();
    assert!(
        s["contacts"].as_u64().unwrap() > 0,
        "the failing case replays its contacts"
    );
}

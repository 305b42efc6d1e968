//! Loading scenario files: located errors for every file in `tests/bad/`, overrides, the resolved
//! round trip, robustness against random edits, and `scenarios/README.md` checked against the types.

use std::path::{Path, PathBuf};

use proptest::prelude::*;
use serde::de::DeserializeOwned;
use shoal::scenario::{
    load_scenario, load_scenario_str, load_scenario_str_with_warnings, load_scenario_with_warnings,
    resolved_toml, ActuationConfig, ActuationKind, AssertConfig, AssertOverride, CameraConfig,
    CenterConfig, CirculationConfig, ControllerConfig, CurrentsConfig, FilterConfig,
    FormationConfig, GaussMarkovConfig, GustsConfig, IssueOrigin, NoiseConfig, ObstacleConfig,
    OutputsConfig, Override, PathConfig, PathEnd, PlantConfig, PoolConfig, PoolKind,
    ReferenceConfig, ReferenceKind, RobotConfig, Scenario, ScenarioError, ScenarioIssue,
    SensingConfig, Severity, SteadyConfig, TrackerConfig, VariantConfig, WakesConfig,
};

const MINIMAL: &str =
    "name = \"minimal\"\nduration_s = 2.0\n\n[[robots]]\nstart_m = [1.0, 1.0, -0.5]\n";

const RICH: &str = r#"
name = "rich"
description = "every table"
seed = 42
duration_s = 10.0
physics_dt_s = 0.004
control_period_s = 0.1

[pool]
kind = "pool"
length_m = 3.3
width_m = 2.2
depth_m = 1.2

[[robots]]
id = "a"
start_m = [0.5, 0.5, -0.5]
yaw_rad = 0.3
[robots.reference]
kind = "line"
end_m = [2.5, 1.5, -0.5]
speed_mps = 0.1
[robots.actuation]
kind = "x_jets"
jet_bound_n = 0.3

[[robots]]
start_m = [0.5, 1.5, -0.5]
reference = { kind = "waypoints", points_m = [[1, 1, -0.5], [2, 1, -0.4]], speed_mps = 0.05, goal_tolerance_m = 0.1 }
plant = { mass_kg = 7.0, added_mass_kg = [3.0, 3.0, 4.0] }

[[obstacles]]
shape = "cylinder"
radius_m = 0.1
height_m = 0.5
[obstacles.path]
start_m = [2.8, 1.8, -0.5]
end_m = [0.5, 1.8, -0.5]
speed_mps = 0.1
speed_range_mps = [0.06, 0.16]
speed_change_period_s = 3.0
at_end = "bounce"

[outputs]
trajectory_every = 2
"#;

fn bad_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad")
}

/// What a bad file's header says: the substring, and the (line, column, field) of every issue.
struct Expectation {
    substring: String,
    at: Vec<(usize, usize, String)>,
}

fn expectation(path: &Path, text: &str) -> Expectation {
    let mut lines = text.lines();
    let first = lines.next().unwrap_or_default();
    let substring = first
        .strip_prefix("# expect: ")
        .unwrap_or_else(|| panic!("{}: first line must be `# expect: ...`", path.display()))
        .to_string();
    let at = lines
        .map_while(|l| l.strip_prefix("# at: "))
        .map(|l| {
            let (pos, field) = l.split_once(' ').expect("`# at: LINE:COL FIELD`");
            let (line, col) = pos.split_once(':').expect("LINE:COL");
            (
                line.parse().unwrap(),
                col.parse().unwrap(),
                field.to_string(),
            )
        })
        .collect::<Vec<_>>();
    assert!(!at.is_empty(), "{}: no `# at:` line", path.display());
    Expectation { substring, at }
}

fn issues(result: Result<Scenario, ScenarioError>) -> Vec<ScenarioIssue> {
    match result {
        Ok(s) => panic!("loaded: {s:?}"),
        Err(ScenarioError::Invalid { issues }) => issues,
        Err(e) => panic!("not a validation error: {e}"),
    }
}

#[test]
fn every_bad_file_fails_located_with_its_expected_message() {
    let mut files: Vec<PathBuf> = std::fs::read_dir(bad_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 14, "only {} bad files", files.len());
    for path in &files {
        let text = std::fs::read_to_string(path).unwrap();
        let want = expectation(path, &text);
        let err = load_scenario(path, &[]).expect_err(&path.display().to_string());
        let shown = err.to_string();
        let got = err.issues().to_vec();
        let label = path.display().to_string();
        let summary: Vec<String> = got.iter().map(ToString::to_string).collect();
        assert_eq!(
            got.len(),
            want.at.len(),
            "{label}: issue count differs:\n{}",
            summary.join("\n")
        );
        for (k, (line, column, field)) in want.at.iter().enumerate() {
            let origin = IssueOrigin::File {
                file: label.clone(),
                line: *line,
                column: *column,
            };
            let found = got
                .iter()
                .find(|i| &i.field == field && i.origin == origin)
                .unwrap_or_else(|| {
                    panic!(
                        "{label}: no issue at {line}:{column} for `{field}`; got:\n{}",
                        summary.join("\n")
                    )
                });
            // The display format is FILE:LINE:COL: FIELD: MESSAGE, one issue per line.
            let prefix = format!("{label}:{line}:{column}: {field}: ");
            assert!(shown.lines().any(|l| l.starts_with(&prefix)), "{shown}");
            if k == 0 {
                assert!(
                    found.message.contains(&want.substring),
                    "{label}: `{}` lacks `{}`",
                    found.message,
                    want.substring
                );
            }
        }
    }
}

#[test]
fn minimal_scenario_loads_with_documented_defaults() {
    let s = load_scenario_str(MINIMAL, "minimal.toml", &[]).unwrap();
    assert_eq!(s.name, "minimal");
    assert_eq!(s.duration_s, 2.0);
    assert_eq!(s.physics_dt_s, 0.005);
    assert_eq!(s.control_period_s, 0.1);
    assert_eq!(s.physics_steps_per_control(), 20);
    assert_eq!(s.control_steps(), 20);
    assert_eq!(s.pool, PoolConfig::default());
    assert_eq!(s.robots.len(), 1);
    assert_eq!(s.robot_id(0), "robot-1");
    assert_eq!(s.robots[0].plant, PlantConfig::default());
    assert_eq!(s.robots[0].actuation, ActuationConfig::default());
    assert_eq!(s.robots[0].reference.kind, ReferenceKind::Hold);
    assert!(s.obstacles.is_empty());
    assert_eq!(s.outputs, OutputsConfig::default());
}

#[test]
fn rich_scenario_loads() {
    let s = load_scenario_str(RICH, "rich.toml", &[]).unwrap();
    assert_eq!(s.physics_steps_per_control(), 25);
    assert_eq!(s.robots[0].actuation.kind, ActuationKind::XJets);
    assert_eq!(s.robots[1].reference.points_m.len(), 2);
    assert_eq!(s.obstacles[0].path.at_end, PathEnd::Bounce);
    assert_eq!(s.obstacle_id(0), "obstacle-1");
}

fn set(list: &[&str]) -> Vec<Override> {
    list.iter().map(|s| s.parse().unwrap()).collect()
}

#[test]
fn overrides_apply_before_validation() {
    let s = load_scenario_str(
        MINIMAL,
        "minimal.toml",
        &set(&[
            "robots[0].start_m=[1,2,-0.3]",
            "controller.kind=pd",
            "robots[0].plant.mass_kg=7.5",
            "robots[1].start_m=[2.0, 1.0, -0.5]",
            "robots[1].id=second",
            "pool.kind=open",
            "seed=7",
        ]),
    )
    .unwrap();
    assert_eq!(s.robots[0].start_m, [1.0, 2.0, -0.3]);
    assert_eq!(s.robots[0].plant.mass_kg, 7.5);
    assert_eq!(s.robots.len(), 2);
    assert_eq!(s.robot_id(1), "second");
    assert_eq!(s.pool.kind, PoolKind::Open);
    assert_eq!(s.seed, 7);

    // Overriding a field in a table of the file, the later override winning.
    let s = load_scenario_str(
        RICH,
        "rich.toml",
        &set(&["robots[1].plant.mass_kg=8", "robots[1].plant.mass_kg=9"]),
    )
    .unwrap();
    assert_eq!(s.robots[1].plant.mass_kg, 9.0);
    assert_eq!(s.robots[1].plant.added_mass_kg, [3.0, 3.0, 4.0]);
}

fn one_issue(text: &str, overrides: &[&str]) -> ScenarioIssue {
    let got = issues(load_scenario_str(text, "f.toml", &set(overrides)));
    assert_eq!(got.len(), 1, "{got:?}");
    got.into_iter().next().unwrap()
}

#[test]
fn errors_in_overridden_fields_name_the_override() {
    let at = |arg: &str| IssueOrigin::Set {
        arg: arg.to_string(),
    };
    let i = one_issue(MINIMAL, &["robots[0].plant.mass_kg=-1"]);
    assert_eq!(i.origin, at("robots[0].plant.mass_kg=-1"));
    assert_eq!(i.field, "robots[0].plant.mass_kg");
    assert!(i.message.contains("must be positive"));
    assert_eq!(
        i.to_string(),
        "--set robots[0].plant.mass_kg=-1: robots[0].plant.mass_kg: must be positive, found -1"
    );

    let i = one_issue(MINIMAL, &["duration_s=soon"]);
    assert_eq!(i.origin, at("duration_s=soon"));
    assert!(i.message.contains("expected a number, found a string"));

    // An unknown override path is an unknown field, with a suggestion.
    let i = one_issue(MINIMAL, &["robots[0].plant.mas_kg=7"]);
    assert_eq!(i.origin, at("robots[0].plant.mas_kg=7"));
    assert_eq!(i.field, "robots[0].plant.mas_kg");
    assert!(
        i.message.contains("did you mean `mass_kg`?"),
        "{}",
        i.message
    );

    // An appended robot that lacks start_m is the override's fault.
    let i = one_issue(MINIMAL, &["robots[1].id=b"]);
    assert_eq!(i.origin, at("robots[1].id=b"));
    assert_eq!(i.field, "robots[1].start_m");

    // Indices past the end, and paths through a non-table.
    let i = one_issue(MINIMAL, &["robots[3].id=b"]);
    assert!(i.message.contains("out of range"), "{}", i.message);
    let i = one_issue(MINIMAL, &["name.first=b"]);
    assert!(i.message.contains("not a table"), "{}", i.message);

    // A semantic issue made by an override is reported against it ...
    let i = one_issue(MINIMAL, &["robots[0].start_m=[5, 1, -0.5]"]);
    assert_eq!(i.origin, at("robots[0].start_m=[5, 1, -0.5]"));
    assert_eq!(i.field, "robots[0].start_m[0]");
    // ... while one still in the file stays located in the file.
    let bad = std::fs::read_to_string(bad_dir().join("negative_mass.toml")).unwrap();
    let i = one_issue(&bad, &["seed=3"]);
    assert_eq!(
        i.origin,
        IssueOrigin::File {
            file: "f.toml".into(),
            line: 8,
            column: 11
        }
    );
}

#[test]
fn override_syntax_is_checked_when_parsed() {
    for bad in [
        "no-equals",
        "=1",
        "a..b=1",
        "robots[x].id=a",
        "a=[1,2",
        "a=",
    ] {
        assert!(bad.parse::<Override>().is_err(), "{bad} parsed");
    }
    // A hand-built bad override is reported, not a panic.
    let o = Override {
        path: "robots[".into(),
        value: "1".into(),
    };
    let got = issues(load_scenario_str(MINIMAL, "m.toml", &[o]));
    assert!(matches!(got[0].origin, IssueOrigin::Set { .. }));
}

#[test]
fn resolved_toml_loads_back_equal() {
    for text in [MINIMAL, RICH] {
        let s = load_scenario_str(text, "in.toml", &[]).unwrap();
        let resolved = resolved_toml(&s).unwrap();
        let back = load_scenario_str(&resolved, "resolved.toml", &[])
            .unwrap_or_else(|e| panic!("{e}\n{resolved}"));
        assert_eq!(back, s);
        // Through a written file too, as a run writes it.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scenario.resolved.toml");
        std::fs::write(&path, &resolved).unwrap();
        assert_eq!(load_scenario(&path, &[]).unwrap(), s);
    }
    // With overrides, the resolved file holds them.
    let s = load_scenario_str(RICH, "in.toml", &set(&["robots[0].yaw_rad=-1.25"])).unwrap();
    let back = load_scenario_str(&resolved_toml(&s).unwrap(), "r.toml", &[]).unwrap();
    assert_eq!(back.robots[0].yaw_rad, -1.25);
    assert_eq!(back, s);
}

#[test]
fn unreadable_file_is_an_io_error() {
    let err = load_scenario(Path::new("/nonexistent/shoal.toml"), &[]).unwrap_err();
    assert!(matches!(err, ScenarioError::Io { .. }));
    assert!(err
        .to_string()
        .starts_with("/nonexistent/shoal.toml: cannot read"));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Random byte edits of a good file give a scenario or located issues, never a panic.
    #[test]
    fn random_edits_never_panic(
        edits in prop::collection::vec((0usize..10_000, any::<u8>(), 0u8..3), 1..6),
    ) {
        let mut bytes = RICH.as_bytes().to_vec();
        for (pos, byte, op) in edits {
            let pos = pos % (bytes.len() + 1);
            match op {
                0 if pos < bytes.len() => bytes[pos] = byte,
                1 => bytes.insert(pos, byte),
                _ if pos < bytes.len() => { bytes.remove(pos); }
                _ => {}
            }
        }
        let text = String::from_utf8_lossy(&bytes);
        match load_scenario_str(&text, "edited.toml", &[]) {
            Ok(_) => {}
            Err(e) => {
                prop_assert!(!e.issues().is_empty());
                for issue in e.issues() {
                    match &issue.origin {
                        IssueOrigin::File { line, column, .. } => {
                            prop_assert!(*line >= 1 && *column >= 1);
                            prop_assert!(*line <= text.lines().count().max(1) + 1);
                        }
                        IssueOrigin::Set { .. } => prop_assert!(false, "no overrides given"),
                    }
                    prop_assert!(!issue.field.is_empty());
                }
            }
        }
    }

    /// The resolved TOML reloads equal for arbitrary finite values (floats print exactly).
    #[test]
    fn resolved_round_trip_is_exact(
        mass in 1e-9f64..1e9,
        yaw in -100.0f64..100.0,
        x in 0.15f64..3.15,
        buoyancy in -1e3f64..1e3,
        seed in 0u64..(i64::MAX as u64),
    ) {
        let overrides = set(&[
            &format!("robots[0].plant.mass_kg={mass:?}"),
            &format!("robots[0].yaw_rad={yaw:?}"),
            &format!("robots[0].start_m[0]={x:?}"),
            &format!("robots[0].plant.buoyancy_offset_n={buoyancy:?}"),
            &format!("seed={seed}"),
        ]);
        let s = load_scenario_str(MINIMAL, "m.toml", &overrides).unwrap();
        prop_assert_eq!(s.robots[0].plant.mass_kg, mass);
        let back = load_scenario_str(&resolved_toml(&s).unwrap(), "r.toml", &[]).unwrap();
        prop_assert_eq!(back, s);
    }

    /// Random override text never panics either.
    #[test]
    fn random_overrides_never_panic(arg in "[a-z_\\[\\]0-9.]{1,24}=[-a-z0-9.\\[\\], \"{}=]{0,16}") {
        if let Ok(o) = arg.parse::<Override>() {
            let _ = load_scenario_str(RICH, "rich.toml", &[o]);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// scenarios/README.md against the types.

/// The field names serde expects for `T`, from its unknown-field message.
fn serde_fields<T: DeserializeOwned>() -> Vec<String> {
    let err = toml::from_str::<T>("zz_probe = 1")
        .err()
        .expect("probe accepted");
    let message = err.message().to_string();
    let rest = message
        .split_once("expected")
        .unwrap_or_else(|| panic!("{message}"))
        .1;
    rest.split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

/// A README section: its heading, the fields of its type, a minimal text giving exactly the
/// required fields, and that text's value with every default filled in.
struct Section {
    heading: &'static str,
    fields: Vec<String>,
    minimal: &'static str,
    defaults: toml::Table,
}

fn section<T: DeserializeOwned + serde::Serialize>(
    heading: &'static str,
    minimal: &'static str,
) -> Section {
    let value: T = toml::from_str(minimal).unwrap_or_else(|e| panic!("{heading}: {e}"));
    let defaults = toml::Table::try_from(&value).unwrap();
    // Every key of the minimal text is required: without it the type does not deserialize.
    let given: toml::Table = toml::from_str(minimal).unwrap();
    for key in given.keys() {
        let mut less = given.clone();
        less.remove(key);
        let text = toml::to_string(&less).unwrap();
        assert!(
            toml::from_str::<T>(&text).is_err(),
            "{heading}: `{key}` is not required"
        );
    }
    Section {
        heading,
        fields: serde_fields::<T>(),
        minimal,
        defaults,
    }
}

#[test]
fn readme_documents_every_field_with_its_default() {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/README.md"))
            .unwrap();
    let sections = [
        section::<Scenario>("Top level", "name = \"x\"\nduration_s = 1.0\nrobots = []\n"),
        section::<PoolConfig>("`[pool]`", ""),
        section::<RobotConfig>("`[[robots]]`", "start_m = [0.0, 0.0, 0.0]\n"),
        section::<ReferenceConfig>("`[robots.reference]`", ""),
        section::<PlantConfig>("`[robots.plant]`", ""),
        section::<ActuationConfig>("`[robots.actuation]`", ""),
        section::<ObstacleConfig>(
            "`[[obstacles]]`",
            "radius_m = 0.1\npath = { start_m = [0.0, 0.0, 0.0], speed_mps = 0.1 }\n",
        ),
        section::<PathConfig>(
            "`[obstacles.path]`",
            "start_m = [0.0, 0.0, 0.0]\nspeed_mps = 0.1\n",
        ),
        section::<FormationConfig>(
            "`[formation]`",
            "center = { start_m = [0.0, 0.0, 0.0], speed_mps = 0.1 }\n",
        ),
        section::<CenterConfig>(
            "`[formation.center]`",
            "start_m = [0.0, 0.0, 0.0]\nspeed_mps = 0.1\n",
        ),
        section::<VariantConfig>("`[[variants]]`", "name = \"a\"\n"),
        section::<CurrentsConfig>("`[currents]`", ""),
        section::<SteadyConfig>("`[currents.steady]`", ""),
        section::<GaussMarkovConfig>("`[currents.gauss_markov]`", ""),
        section::<CirculationConfig>("`[currents.circulation]`", ""),
        section::<WakesConfig>("`[currents.wakes]`", ""),
        section::<GustsConfig>("`[currents.gusts]`", ""),
        section::<ControllerConfig>("`[controller]`", ""),
        section::<SensingConfig>("`[sensing]`", ""),
        section::<CameraConfig>("`[sensing.camera]`", ""),
        section::<NoiseConfig>("`[sensing.noise]`", ""),
        section::<TrackerConfig>("`[sensing.tracker]`", ""),
        section::<FilterConfig>("`[sensing.filter]`", ""),
        section::<OutputsConfig>("`[outputs]`", ""),
        section::<AssertConfig>("`[assert]`", ""),
        section::<AssertOverride>("`[assert.variants.<name>]`", ""),
    ];
    for heading in ["`[currents]`", "`[controller]`"] {
        assert!(
            readme
                .lines()
                .any(|l| l.starts_with('#') && l.contains(heading)),
            "README has no heading for {heading}"
        );
    }
    for s in &sections {
        // The table rows under `### <heading>`, up to the next heading.
        let rows: Vec<Vec<String>> = readme
            .lines()
            .skip_while(|l| !(l.starts_with("### ") && l[4..].trim() == s.heading))
            .skip(1)
            .take_while(|l| !l.starts_with('#'))
            .filter(|l| l.starts_with("| `"))
            .map(|l| {
                l.trim_matches('|')
                    .split(" | ")
                    .map(|c| c.trim().to_string())
                    .collect()
            })
            .collect();
        let names: Vec<String> = rows
            .iter()
            .map(|r| r[0].trim_matches('`').to_string())
            .collect();
        assert_eq!(
            names, s.fields,
            "README section {} lists other fields",
            s.heading
        );
        let given: toml::Table = toml::from_str(s.minimal).unwrap();
        for row in &rows {
            assert_eq!(
                row.len(),
                4,
                "{}: row {row:?} needs | field | unit | default | meaning |",
                s.heading
            );
            let (name, default) = (&names[rows.iter().position(|r| r == row).unwrap()], &row[2]);
            let context = format!("{} `{name}` default `{default}`", s.heading);
            if default == "required" {
                assert!(given.contains_key(name), "{context}: not required");
                continue;
            }
            assert!(!given.contains_key(name), "{context}: is required");
            if default.starts_with("none") {
                assert!(
                    !s.defaults.contains_key(name),
                    "{context}: has a value by default"
                );
            } else if default.starts_with("see ") {
                assert!(s.defaults.contains_key(name), "{context}");
            } else {
                let literal = default
                    .strip_prefix('`')
                    .and_then(|d| d.strip_suffix('`'))
                    .unwrap_or_else(|| {
                        panic!("{context}: not `literal`, none…, see … or required")
                    });
                let parsed: toml::Table = toml::from_str(&format!("v = {literal}"))
                    .unwrap_or_else(|e| panic!("{context}: {e}"));
                assert_eq!(Some(&parsed["v"]), s.defaults.get(name), "{context}");
            }
        }
    }
}

// ------------------------------------------------------------------------------- warnings

fn warnings_of(text: &str) -> Vec<ScenarioIssue> {
    let (_, warnings) = load_scenario_str_with_warnings(text, "w.toml", &[]).unwrap();
    assert!(warnings.iter().all(|w| w.severity == Severity::Warning));
    warnings
}

#[test]
fn a_camera_that_misses_part_of_the_pool_or_a_path_is_a_located_warning() {
    let text = r#"name = "low-camera"
duration_s = 5.0
[[robots]]
start_m = [0.4, 1.0, -0.3]
reference = { kind = "line", end_m = [3.0, 1.0, -0.3], speed_mps = 0.1 }
[sensing]
mode = "camera"
[sensing.camera]
altitude_m = 1.5
"#;
    let w = warnings_of(text);
    let fields: Vec<&str> = w.iter().map(|w| w.field.as_str()).collect();
    assert_eq!(fields, ["robots[0]", "sensing.camera"], "{w:?}");
    // The pool's ends in x and its sides in y are out of view from 1.5 m.
    assert!(
        w[1].message.contains("x < ") && w[1].message.contains("y > "),
        "{}",
        w[1].message
    );
    assert!(
        w[0].message.contains("(3.00, 1.00, -0.30)"),
        "{}",
        w[0].message
    );
    assert_eq!(
        w[1].origin,
        IssueOrigin::File {
            file: "w.toml".into(),
            line: 8,
            column: 1
        }
    );
    // The same file with the camera at 4 m: nothing to say; and no camera use: nothing either.
    assert!(warnings_of(&text.replace("altitude_m = 1.5", "altitude_m = 4.0")).is_empty());
    assert!(warnings_of(&text.replace("mode = \"camera\"", "mode = \"truth\"")).is_empty());
}

#[test]
fn formation_members_inside_the_vo_threshold_are_a_warning() {
    let text = r#"name = "tight"
duration_s = 5.0
[pool]
kind = "open"
[[robots]]
start_m = [0.0, 0.0, -0.5]
[[robots]]
start_m = [0.0, 1.0, -0.5]
[formation]
shape = "offsets"
offsets_m = [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
rotate_with_heading = false
center = { kind = "line", start_m = [0.0, 0.0, -0.5], end_m = [2.0, 0.0, -0.5], speed_mps = 0.1 }
[controller]
kind = "moac-ampc"
vo_threshold_m = 0.9
"#;
    let w = warnings_of(text);
    assert_eq!(w.len(), 1, "{w:?}");
    assert_eq!(w[0].field, "formation.offsets_m[0]");
    assert!(
        w[0].message.contains("clearance 0.40 m"),
        "{}",
        w[0].message
    );
    // Without member avoidance, or with a threshold below their clearance: no warning.
    assert!(warnings_of(&text.replace("vo_threshold_m = 0.9", "vo_threshold_m = 0.3")).is_empty());
    assert!(warnings_of(&format!("{text}vo_avoid_robots = false\n")).is_empty());
}

#[test]
fn shipped_scenarios_have_no_warnings() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    for dir in [root.clone(), root.join("paper")] {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let (_, w) = load_scenario_with_warnings(&path, &[]).unwrap();
                assert!(w.is_empty(), "{}: {w:?}", path.display());
            }
        }
    }
}

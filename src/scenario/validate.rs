//! Semantic validation of a parsed scenario: every value that deserializes but cannot describe a
//! run (a negative mass, a control period that is no multiple of the physics step, a robot that
//! starts in a wall or inside another robot, …). Each issue names the dotted field path; the loader
//! turns that into a file position.

use std::collections::BTreeMap;

use nalgebra::Vector3;

use super::{
    ActuationKind, CenterKind, FormationShape, ObstacleConfig, ObstacleShape, PathKind, PoolKind,
    ReferenceKind, RobotConfig, Scenario,
};

/// Relative tolerance on `control_period_s / physics_dt_s` being a whole number.
const MULTIPLE_TOLERANCE: f64 = 1e-9;

/// Height of a cylinder obstacle whose `height_m` is not given, m (documented on the field).
const DEFAULT_CYLINDER_HEIGHT_M: f64 = 0.3;

/// One semantic problem: the dotted field path (`robots[1].plant.mass_kg`) and what was expected.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldIssue {
    /// Dotted path with 0-based array indices, as in `--set`.
    pub path: String,
    /// What is wrong and what was expected.
    pub message: String,
}

impl FieldIssue {
    /// An issue at `path`.
    pub fn new(path: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            path: path.into(),
            message: message.into(),
        }
    }
}

/// Push an issue when finite `value` is not > 0 (non-finite values are reported once, elsewhere).
pub fn check_positive(issues: &mut Vec<FieldIssue>, path: &str, value: f64) {
    if value.is_finite() && value <= 0.0 {
        issues.push(FieldIssue::new(
            path,
            format!("must be positive, found {value}"),
        ));
    }
}

/// Push an issue when finite `value` is < 0.
pub fn check_non_negative(issues: &mut Vec<FieldIssue>, path: &str, value: f64) {
    if value.is_finite() && value < 0.0 {
        issues.push(FieldIssue::new(
            path,
            format!("must not be negative, found {value}"),
        ));
    }
}

/// Every semantic problem of `scenario`, in schema order (the loader sorts them by position).
pub fn validate(scenario: &Scenario) -> Vec<FieldIssue> {
    let mut issues = Vec::new();
    let non_finite = non_finite_issues(scenario);
    issues.extend(non_finite.iter().cloned());
    // Bounds on what sizes the work first; with too many bodies the per-body checks (the
    // overlaps are quadratic) are skipped: the count alone is the problem.
    super::bounds::check_bounds(scenario, &mut issues);
    let crowded = super::bounds::too_many_bodies(scenario);

    check_run(scenario, &mut issues);
    check_pool(scenario, &mut issues);
    if scenario.robots.is_empty() {
        issues.push(FieldIssue::new(
            "robots",
            "at least one robot is required (add a [[robots]] table with start_m)",
        ));
    }
    if !crowded {
        for (i, robot) in scenario.robots.iter().enumerate() {
            check_robot(scenario, i, robot, &mut issues);
        }
        for (j, obstacle) in scenario.obstacles.iter().enumerate() {
            check_obstacle(j, obstacle, &mut issues);
        }
        check_ids(scenario, &mut issues);
        check_overlaps(scenario, &mut issues);
        super::reach::check_paths_in_pool(scenario, &mut issues);
    }
    if scenario.outputs.trajectory_every == 0 {
        issues.push(FieldIssue::new(
            "outputs.trajectory_every",
            "must be at least 1 (a row every this many control steps)",
        ));
    }
    if scenario.outputs.frames_every == Some(0) {
        issues.push(FieldIssue::new(
            "outputs.frames_every",
            "must be at least 1 (every this many camera frames)",
        ));
    }
    scenario.sensing.camera.validate(&mut issues);
    scenario
        .sensing
        .noise
        .validate("sensing.noise", &mut issues);
    scenario
        .sensing
        .tracker
        .validate("sensing.tracker", &mut issues);
    scenario
        .sensing
        .filter
        .validate("sensing.filter", &mut issues);
    check_formation(scenario, &mut issues);
    check_variants(scenario, &mut issues);
    scenario.currents.validate(&mut issues);
    scenario.controller.validate(&mut issues);
    scenario.assert.validate(&scenario.variants, &mut issues);

    distinct_issues(issues, &non_finite)
}

/// `issues` without repeats, and without what other checks said about a non-finite value or
/// its container (a non-finite value is reported once). Linear in the number of issues up to a
/// log factor, however many there are.
fn distinct_issues(issues: Vec<FieldIssue>, non_finite: &[FieldIssue]) -> Vec<FieldIssue> {
    use std::collections::BTreeSet;
    let nf_paths: BTreeSet<&str> = non_finite.iter().map(|i| i.path.as_str()).collect();
    let nf_issues: BTreeSet<(&str, &str)> = non_finite
        .iter()
        .map(|i| (i.path.as_str(), i.message.as_str()))
        .collect();
    // `path` is a non-finite value, inside one, or contains one.
    let related = |path: &str| {
        let inside = path
            .char_indices()
            .filter(|(_, c)| matches!(c, '.' | '['))
            .any(|(k, _)| nf_paths.contains(&path[..k]));
        let contains = |sep: char| {
            let prefix = format!("{path}{sep}");
            nf_paths
                .range::<str, _>((
                    std::ops::Bound::Included(prefix.as_str()),
                    std::ops::Bound::Unbounded,
                ))
                .next()
                .is_some_and(|p| p.starts_with(&prefix))
        };
        nf_paths.contains(path) || inside || contains('.') || contains('[')
    };
    let mut seen: BTreeSet<(String, String)> = BTreeSet::new();
    let mut kept = Vec::new();
    for issue in issues {
        let is_nf = nf_issues.contains(&(issue.path.as_str(), issue.message.as_str()));
        if !is_nf && related(&issue.path) {
            continue;
        }
        if seen.insert((issue.path.clone(), issue.message.clone())) {
            kept.push(issue);
        }
    }
    kept
}

/// Every NaN or infinite number in the scenario, found generically so that every table
/// (`[currents]` and `[controller]` included) is covered.
fn non_finite_issues(scenario: &Scenario) -> Vec<FieldIssue> {
    fn walk(value: &toml::Value, path: &str, out: &mut Vec<FieldIssue>) {
        match value {
            toml::Value::Float(f) if !f.is_finite() => out.push(FieldIssue::new(
                path,
                format!("must be a finite number, found {f}"),
            )),
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let child = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    walk(v, &child, out);
                }
            }
            toml::Value::Array(a) => {
                for (i, v) in a.iter().enumerate() {
                    walk(v, &format!("{path}[{i}]"), out);
                }
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    if let Ok(value) = toml::Value::try_from(scenario) {
        walk(&value, "", &mut out);
    }
    out
}

fn check_run(s: &Scenario, issues: &mut Vec<FieldIssue>) {
    let name = s.name.trim();
    if name.is_empty() {
        issues.push(FieldIssue::new(
            "name",
            "must not be empty (it names the output folder runs/<name>/)",
        ));
    } else if name == "." || name == ".." || s.name.contains(['/', '\\']) {
        issues.push(FieldIssue::new(
            "name",
            format!(
                "`{}` cannot name a folder runs/<name>/: no `/`, `\\`, `.` or `..`",
                s.name
            ),
        ));
    }
    check_positive(issues, "duration_s", s.duration_s);
    check_positive(issues, "physics_dt_s", s.physics_dt_s);
    check_positive(issues, "control_period_s", s.control_period_s);
    let (dt, period) = (s.physics_dt_s, s.control_period_s);
    if !(dt.is_finite() && period.is_finite() && dt > 0.0 && period > 0.0) {
        return;
    }
    if dt > period {
        issues.push(FieldIssue::new(
            "physics_dt_s",
            format!("must not exceed control_period_s = {period} s, found {dt} s"),
        ));
    } else {
        let ratio = period / dt;
        if (ratio - ratio.round()).abs() > MULTIPLE_TOLERANCE * ratio {
            issues.push(FieldIssue::new(
                "control_period_s",
                format!(
                    "must be a whole multiple of physics_dt_s = {dt} s, found {period} s \
                     ({ratio:.6} steps); try {} s",
                    ratio.round().max(1.0) * dt
                ),
            ));
        }
    }
    let duration = s.duration_s;
    if duration.is_finite() && duration > 0.0 && duration < period * (1.0 - MULTIPLE_TOLERANCE) {
        issues.push(FieldIssue::new(
            "duration_s",
            format!("must be at least one control period ({period} s), found {duration} s"),
        ));
    }
}

fn check_pool(s: &Scenario, issues: &mut Vec<FieldIssue>) {
    if s.pool.kind == PoolKind::Pool {
        check_positive(issues, "pool.length_m", s.pool.length_m);
        check_positive(issues, "pool.width_m", s.pool.width_m);
        check_positive(issues, "pool.depth_m", s.pool.depth_m);
    }
}

fn check_robot(s: &Scenario, i: usize, robot: &RobotConfig, issues: &mut Vec<FieldIssue>) {
    let at = format!("robots[{i}]");
    let p = &robot.plant;
    let pp = format!("{at}.plant");
    check_positive(issues, &format!("{pp}.mass_kg"), p.mass_kg);
    for (k, m) in p.added_mass_kg.iter().enumerate() {
        check_non_negative(issues, &format!("{pp}.added_mass_kg[{k}]"), *m);
    }
    let [ax, ay, _] = p.added_mass_kg;
    if ax.is_finite() && ay.is_finite() && ax != ay {
        issues.push(FieldIssue::new(
            format!("{pp}.added_mass_kg"),
            format!("x and y added mass must be equal (the shell is axisymmetric), found {ax} and {ay} kg"),
        ));
    }
    check_positive(
        issues,
        &format!("{pp}.yaw_inertia_kgm2"),
        p.yaw_inertia_kgm2,
    );
    for (k, d) in p.linear_damping_nspm.iter().enumerate() {
        check_non_negative(issues, &format!("{pp}.linear_damping_nspm[{k}]"), *d);
    }
    check_non_negative(
        issues,
        &format!("{pp}.yaw_linear_damping_nms"),
        p.yaw_linear_damping_nms,
    );
    for (k, d) in p.quadratic_damping_ns2pm2.iter().enumerate() {
        check_non_negative(issues, &format!("{pp}.quadratic_damping_ns2pm2[{k}]"), *d);
    }
    check_non_negative(
        issues,
        &format!("{pp}.yaw_quadratic_damping_nms2"),
        p.yaw_quadratic_damping_nms2,
    );
    check_positive(
        issues,
        &format!("{pp}.collision_radius_m"),
        p.collision_radius_m,
    );
    check_positive(
        issues,
        &format!("{pp}.avoidance_radius_m"),
        p.avoidance_radius_m,
    );

    let a = &robot.actuation;
    let ap = format!("{at}.actuation");
    check_non_negative(issues, &format!("{ap}.lag_s"), a.lag_s);
    match a.kind {
        ActuationKind::Direct => {
            for k in 0..3 {
                let (lo, hi) = (a.force_min_n[k], a.force_max_n[k]);
                if lo.is_finite() && hi.is_finite() && lo > hi {
                    issues.push(FieldIssue::new(
                        format!("{ap}.force_min_n[{k}]"),
                        format!("must not exceed force_max_n[{k}] = {hi} N, found {lo} N"),
                    ));
                }
            }
            check_non_negative(issues, &format!("{ap}.torque_max_nm"), a.torque_max_nm);
        }
        ActuationKind::XJets => {
            check_positive(issues, &format!("{ap}.base_thrust_n"), a.base_thrust_n);
            check_non_negative(issues, &format!("{ap}.jet_bound_n"), a.jet_bound_n);
            if a.jet_bound_n.is_finite()
                && a.base_thrust_n.is_finite()
                && a.jet_bound_n > a.base_thrust_n
            {
                issues.push(FieldIssue::new(
                    format!("{ap}.jet_bound_n"),
                    format!(
                        "must not exceed base_thrust_n = {} N (a jet cannot pull), found {} N",
                        a.base_thrust_n, a.jet_bound_n
                    ),
                ));
            }
            check_positive(issues, &format!("{ap}.jet_arm_m"), a.jet_arm_m);
            let cant = a.jet_cant_deg;
            if cant.is_finite() && !(0.0..=90.0).contains(&cant) {
                issues.push(FieldIssue::new(
                    format!("{ap}.jet_cant_deg"),
                    format!("must be within [0, 90] deg, found {cant}"),
                ));
            }
            let tilt = a.jet_tilt_max_deg;
            if tilt.is_finite() && !(0.0..90.0).contains(&tilt) {
                issues.push(FieldIssue::new(
                    format!("{ap}.jet_tilt_max_deg"),
                    format!("must be within [0, 90) deg, found {tilt}"),
                ));
            }
        }
    }

    let r = &robot.reference;
    let rp = format!("{at}.reference");
    if let Some(v) = r.speed_mps {
        check_positive(issues, &format!("{rp}.speed_mps"), v);
    }
    if let Some(tol) = r.goal_tolerance_m {
        check_positive(issues, &format!("{rp}.goal_tolerance_m"), tol);
    }
    let needs_speed = match r.kind {
        ReferenceKind::Hold => false,
        ReferenceKind::Line => {
            if r.end_m.is_none() {
                issues.push(FieldIssue::new(
                    format!("{rp}.end_m"),
                    "reference kind `line` needs `end_m` = [x, y, z], m",
                ));
            }
            true
        }
        ReferenceKind::Waypoints => {
            if r.points_m.is_empty() {
                issues.push(FieldIssue::new(
                    format!("{rp}.points_m"),
                    "reference kind `waypoints` needs at least one point in `points_m`",
                ));
            }
            true
        }
    };
    if needs_speed && r.speed_mps.is_none() {
        let kind = if r.kind == ReferenceKind::Line {
            "line"
        } else {
            "waypoints"
        };
        issues.push(FieldIssue::new(
            format!("{rp}.speed_mps"),
            format!("reference kind `{kind}` needs `speed_mps` (> 0, m/s)"),
        ));
    }

    if let Some(bounds) = s.pool.bounds() {
        let radius = p.collision_radius_m;
        let dims_ok = [bounds.length_m, bounds.width_m, bounds.depth_m]
            .iter()
            .all(|d| d.is_finite() && *d > 0.0);
        if dims_ok && radius.is_finite() && radius > 0.0 {
            let ranges = [
                ("x", 0.0, bounds.length_m),
                ("y", 0.0, bounds.width_m),
                ("z", -bounds.depth_m, 0.0),
            ];
            for (k, (axis, lo, hi)) in ranges.iter().enumerate() {
                let v = robot.start_m[k];
                let (lo, hi) = (lo + radius, hi - radius);
                if v.is_finite() && (v < lo || v > hi) {
                    let message = if lo > hi {
                        format!(
                            "the pool is too small along {axis} for the robot's collision ball \
                             (radius {radius} m)"
                        )
                    } else {
                        format!(
                            "the robot's collision ball (radius {radius} m) must be inside the pool \
                             (walls, floor and surface): {axis} must be within [{lo}, {hi}] m, found {v}"
                        )
                    };
                    issues.push(FieldIssue::new(format!("{at}.start_m[{k}]"), message));
                }
            }
        }
    }
}

fn check_obstacle(j: usize, o: &ObstacleConfig, issues: &mut Vec<FieldIssue>) {
    let at = format!("obstacles[{j}]");
    check_positive(issues, &format!("{at}.radius_m"), o.radius_m);
    if let Some(h) = o.height_m {
        check_positive(issues, &format!("{at}.height_m"), h);
    }
    if let Some(r) = o.avoidance_radius_m {
        check_positive(issues, &format!("{at}.avoidance_radius_m"), r);
    }
    let p = &o.path;
    let pp = format!("{at}.path");
    match p.kind {
        PathKind::Line if p.end_m.is_none() => issues.push(FieldIssue::new(
            format!("{pp}.end_m"),
            "path kind `line` needs `end_m` = [x, y, z], m",
        )),
        PathKind::Waypoints if p.points_m.is_empty() => issues.push(FieldIssue::new(
            format!("{pp}.points_m"),
            "path kind `waypoints` needs at least one point in `points_m`",
        )),
        _ => {}
    }
    check_non_negative(issues, &format!("{pp}.speed_mps"), p.speed_mps);
    if let Some([lo, hi]) = p.speed_range_mps {
        check_non_negative(issues, &format!("{pp}.speed_range_mps[0]"), lo);
        if lo.is_finite() && hi.is_finite() && lo > hi {
            issues.push(FieldIssue::new(
                format!("{pp}.speed_range_mps"),
                format!("is [min, max]: min {lo} must not exceed max {hi} m/s"),
            ));
        }
    }
    if let Some(period) = p.speed_change_period_s {
        check_positive(issues, &format!("{pp}.speed_change_period_s"), period);
    }
    check_non_negative(issues, &format!("{pp}.start_delay_s"), p.start_delay_s);
}

/// Ids (given or default) must be unique across robots and obstacles: every output is keyed by them.
fn check_ids(s: &Scenario, issues: &mut Vec<FieldIssue>) {
    let mut seen: BTreeMap<String, String> = BTreeMap::new();
    let robots = (0..s.robots.len()).map(|i| {
        (
            s.robot_id(i),
            s.robots[i].id.is_some(),
            format!("robots[{i}]"),
        )
    });
    let obstacles = (0..s.obstacles.len()).map(|j| {
        (
            s.obstacle_id(j),
            s.obstacles[j].id.is_some(),
            format!("obstacles[{j}]"),
        )
    });
    for (id, given, owner) in robots.chain(obstacles) {
        let path = format!("{owner}.id");
        if given && id.trim().is_empty() {
            issues.push(FieldIssue::new(path, "must not be empty"));
            continue;
        }
        match seen.get(&id) {
            Some(first) => {
                let how = if given { "" } else { " (its default id)" };
                issues.push(FieldIssue::new(
                    path,
                    format!("duplicate id `{id}`{how}: already used by {first}"),
                ));
            }
            None => {
                seen.insert(id, owner);
            }
        }
    }
}

fn check_formation(s: &Scenario, issues: &mut Vec<FieldIssue>) {
    let Some(f) = &s.formation else {
        return;
    };
    let c = &f.center;
    check_positive(issues, "formation.center.speed_mps", c.speed_mps);
    match c.kind {
        CenterKind::Sine => {
            if let Some(d) = c.duration_s {
                check_positive(issues, "formation.center.duration_s", d);
            }
        }
        CenterKind::Line => {
            if c.end_m.is_none() {
                issues.push(FieldIssue::new(
                    "formation.center.end_m",
                    "a `line` centre needs `end_m` ([x, y, z], m)",
                ));
            }
        }
        CenterKind::Waypoints => {
            if c.points_m.is_empty() {
                issues.push(FieldIssue::new(
                    "formation.center.points_m",
                    "a `waypoints` centre needs at least one point",
                ));
            }
        }
    }
    if let Some(side) = f.side_m {
        check_positive(issues, "formation.side_m", side);
    }
    let members: Vec<usize> = match &f.members {
        Some(m) => {
            for (k, &i) in m.iter().enumerate() {
                if i >= s.robots.len() {
                    issues.push(FieldIssue::new(
                        format!("formation.members[{k}]"),
                        format!(
                            "robot index {i} does not exist (there are {} robots, 0-based)",
                            s.robots.len()
                        ),
                    ));
                }
                if m[..k].contains(&i) {
                    issues.push(FieldIssue::new(
                        format!("formation.members[{k}]"),
                        format!("robot index {i} is listed twice"),
                    ));
                }
            }
            m.clone()
        }
        None => (0..s.robots.len()).collect(),
    };
    match f.shape {
        FormationShape::Offsets if f.offsets_m.len() != members.len() => {
            issues.push(FieldIssue::new(
                "formation.offsets_m",
                format!(
                    "expected one offset per member ({}), found {}",
                    members.len(),
                    f.offsets_m.len()
                ),
            ));
        }
        FormationShape::Triangle if members.len() > 3 => {
            issues.push(FieldIssue::new(
                "formation.shape",
                format!(
                    "a triangle holds at most 3 members, found {} (use `offsets`)",
                    members.len()
                ),
            ));
        }
        _ => {}
    }
}

fn check_variants(s: &Scenario, issues: &mut Vec<FieldIssue>) {
    for (k, v) in s.variants.iter().enumerate() {
        let path = format!("variants[{k}].name");
        if v.name.is_empty() || v.name == "." || v.name == ".." || v.name.contains(['/', '\\']) {
            issues.push(FieldIssue::new(
                &path,
                format!("`{}` cannot name an output folder", v.name),
            ));
        }
        if s.variants[..k].iter().any(|w| w.name == v.name) {
            issues.push(FieldIssue::new(
                &path,
                format!("variant `{}` is defined twice", v.name),
            ));
        }
    }
}

/// Distance from `point` to the obstacle's collider placed at its path start (where it is at t = 0).
fn distance_to_obstacle(o: &ObstacleConfig, point: &Vector3<f64>) -> f64 {
    let centre = Vector3::from(o.path.start_m);
    let d = point - centre;
    match o.shape {
        ObstacleShape::Ball => d.norm() - o.radius_m,
        ObstacleShape::Cylinder => {
            let half = 0.5 * o.height_m.unwrap_or(DEFAULT_CYLINDER_HEIGHT_M);
            let radial = (d.x * d.x + d.y * d.y).sqrt() - o.radius_m;
            let vertical = d.z.abs() - half;
            if radial <= 0.0 && vertical <= 0.0 {
                radial.max(vertical)
            } else {
                (radial.max(0.0).powi(2) + vertical.max(0.0).powi(2)).sqrt()
            }
        }
    }
}

fn check_overlaps(s: &Scenario, issues: &mut Vec<FieldIssue>) {
    for (j, b) in s.robots.iter().enumerate() {
        let pb = Vector3::from(b.start_m);
        let rb = b.plant.collision_radius_m;
        for (i, a) in s.robots.iter().enumerate().take(j) {
            let ra = a.plant.collision_radius_m;
            let gap = (Vector3::from(a.start_m) - pb).norm();
            if gap < ra + rb {
                issues.push(FieldIssue::new(
                    format!("robots[{j}].start_m"),
                    format!(
                        "robot overlaps robots[{i}] at t = 0: centres {gap:.3} m apart, \
                         collision radii sum to {:.3} m",
                        ra + rb
                    ),
                ));
            }
        }
    }
    for (k, o) in s.obstacles.iter().enumerate() {
        for (i, robot) in s.robots.iter().enumerate() {
            let r = robot.plant.collision_radius_m;
            let clearance = distance_to_obstacle(o, &Vector3::from(robot.start_m));
            if clearance < r {
                issues.push(FieldIssue::new(
                    format!("obstacles[{k}].path.start_m"),
                    format!(
                        "obstacle overlaps robots[{i}] at t = 0 (it starts at its path's start_m): \
                         {clearance:.3} m from its collider to the robot's centre, \
                         robot collision radius {r:.3} m"
                    ),
                ));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn minimal() -> Scenario {
        toml::from_str(
            "name = \"t\"\nduration_s = 1.0\n[[robots]]\nstart_m = [1.0, 1.0, -0.5]\n\
             [[robots]]\nstart_m = [2.0, 1.0, -0.5]\n",
        )
        .unwrap()
    }

    fn paths(s: &Scenario) -> Vec<String> {
        validate(s).into_iter().map(|i| i.path).collect()
    }

    #[test]
    fn minimal_is_valid() {
        assert_eq!(validate(&minimal()), vec![]);
    }

    #[test]
    fn control_period_multiple_tolerance() {
        let mut s = minimal();
        s.physics_dt_s = 0.01;
        s.control_period_s = 0.1; // 9.999999999999998 steps in floating point: accepted
        assert_eq!(paths(&s), Vec::<String>::new());
        s.control_period_s = 0.105;
        assert_eq!(paths(&s), vec!["control_period_s"]);
        s.physics_dt_s = 0.2;
        assert_eq!(paths(&s), vec!["physics_dt_s"]);
    }

    #[test]
    fn non_finite_is_reported_once() {
        let mut s = minimal();
        s.robots[0].plant.mass_kg = f64::NAN;
        s.robots[1].start_m[2] = f64::INFINITY;
        assert_eq!(
            paths(&s),
            vec!["robots[0].plant.mass_kg", "robots[1].start_m[2]"]
        );
    }

    #[test]
    fn containment_uses_the_collision_ball() {
        let mut s = minimal();
        s.robots[0].start_m = [0.15, 1.0, -0.15]; // touching the wall and the surface: inside
        assert_eq!(paths(&s), Vec::<String>::new());
        s.robots[0].start_m = [0.149, 1.0, -0.1];
        assert_eq!(
            paths(&s),
            vec!["robots[0].start_m[0]", "robots[0].start_m[2]"]
        );
        s.pool.kind = PoolKind::Open;
        assert_eq!(paths(&s), Vec::<String>::new());
    }

    #[test]
    fn overlaps_use_collision_radii_and_cylinder_extent() {
        let mut s = minimal();
        s.robots[1].start_m = [1.29, 1.0, -0.5];
        assert_eq!(paths(&s), vec!["robots[1].start_m"]);
        s.robots[1].start_m = [1.31, 1.0, -0.5];
        assert_eq!(paths(&s), Vec::<String>::new());
        let mut obstacle: ObstacleConfig = toml::from_str(
            "shape = \"cylinder\"\nradius_m = 0.1\nheight_m = 0.4\n\
             [path]\nstart_m = [1.0, 1.0, -0.2]\nend_m = [3.0, 1.0, -0.2]\nspeed_mps = 0.1\n",
        )
        .unwrap();
        // Cylinder spans z in [-0.4, 0.0]: the robot centre at z = -0.5 is 0.1 m below it (< 0.15).
        s.obstacles.push(obstacle.clone());
        assert_eq!(paths(&s), vec!["obstacles[0].path.start_m"]);
        obstacle.path.start_m = [1.0, 1.0, -0.1]; // bottom at -0.3: 0.2 m above the robot centre
        s.obstacles[0] = obstacle;
        assert_eq!(paths(&s), Vec::<String>::new());
    }

    #[test]
    fn default_ids_clash_with_given_ones() {
        let mut s = minimal();
        s.robots[0].id = Some("robot-2".into());
        assert_eq!(paths(&s), vec!["robots[1].id"]);
    }
}

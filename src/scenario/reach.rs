//! Where the bodies go, checked before a run: every reference and formation path must keep its
//! robot inside the pool (an error), and — warnings, the run is still valid — the overhead
//! camera should see the pool and every body's path, and formation members should not sit
//! closer than the VO threshold (their cones would be active all the time).

use nalgebra::{Rotation3, Vector3};

use super::validate::FieldIssue;
use super::{
    CenterConfig, CenterKind, ControllerKind, FormationConfig, FormationShape, PoolBounds,
    ReferenceKind, Scenario, SensingMode, VoThresholdMeasure,
};

/// Time step at which a sine formation centre is sampled for the pool check, s.
const SINE_SAMPLE_S: f64 = 0.1;

impl FormationConfig {
    /// The offsets P_Fi of `members` members in the formation frame, m (eq 7–8): the explicit
    /// `offsets_m`, or an equilateral triangle of side `side_m` (default 1 m) about the centre,
    /// apex ahead on +Y_F.
    pub fn member_offsets_m(&self, members: usize) -> Vec<Vector3<f64>> {
        match self.shape {
            FormationShape::Offsets => self.offsets_m.iter().copied().map(Vector3::from).collect(),
            FormationShape::Triangle => {
                let d = self.side_m.unwrap_or(1.0);
                let tri = [
                    Vector3::new(0.0, d / 3f64.sqrt(), 0.0),
                    Vector3::new(-d / 2.0, -d / (2.0 * 3f64.sqrt()), 0.0),
                    Vector3::new(d / 2.0, -d / (2.0 * 3f64.sqrt()), 0.0),
                ];
                (0..members).map(|i| tri[i % 3]).collect()
            }
        }
    }

    /// The robot indices of the members, in offset order.
    pub fn member_indices(&self, robots: usize) -> Vec<usize> {
        self.members
            .clone()
            .unwrap_or_else(|| (0..robots).collect())
    }
}

/// Samples (centre position, heading) of a formation centre over its motion: the vertices of a
/// line or waypoints (with each segment's heading at both of its ends), the sine (eq 34) every
/// [`SINE_SAMPLE_S`] until `end_s`.
fn centre_samples(c: &CenterConfig, end_s: f64) -> Vec<(Vector3<f64>, f64)> {
    let start = Vector3::from(c.start_m);
    match c.kind {
        CenterKind::Sine => {
            let steps = (end_s / SINE_SAMPLE_S).ceil().clamp(1.0, 1e6) as usize;
            (0..=steps)
                .map(|k| {
                    let t = (k as f64 * SINE_SAMPLE_S).min(end_s);
                    let w = c.angular_rate_radps;
                    let p =
                        start + Vector3::new(c.speed_mps * t, c.amplitude_m * (w * t).sin(), 0.0);
                    let heading = (c.amplitude_m * w * (w * t).cos()).atan2(c.speed_mps);
                    (p, heading)
                })
                .collect()
        }
        CenterKind::Line | CenterKind::Waypoints => {
            let mut pts = vec![start];
            match c.kind {
                CenterKind::Line => pts.extend(c.end_m.map(Vector3::from)),
                _ => pts.extend(c.points_m.iter().copied().map(Vector3::from)),
            }
            let mut out = Vec::with_capacity(2 * pts.len());
            for w in pts.windows(2) {
                let d = w[1] - w[0];
                if d.xy().norm() > 1e-12 {
                    let heading = d.y.atan2(d.x);
                    out.push((w[0], heading));
                    out.push((w[1], heading));
                }
            }
            if out.is_empty() {
                out.push((start, 0.0));
            }
            out
        }
    }
}

/// Why `p` puts a ball of `radius_m` outside `pool`, if it does: the first axis out of range.
fn outside_pool(pool: &PoolBounds, radius_m: f64, p: &Vector3<f64>) -> Option<String> {
    let ranges = [
        ("x", radius_m, pool.length_m - radius_m),
        ("y", radius_m, pool.width_m - radius_m),
        ("z", -pool.depth_m + radius_m, -radius_m),
    ];
    ranges
        .iter()
        .enumerate()
        .find(|(k, (_, lo, hi))| p[*k].is_finite() && (p[*k] < *lo || p[*k] > *hi))
        .map(|(k, (axis, lo, hi))| {
            format!(
                "{axis} must be within [{lo:.3}, {hi:.3}] m for the robot's collision ball (radius \
                 {radius_m} m) to stay in the pool, found {:.3} m",
                p[k]
            )
        })
}

/// Errors: a robot's own reference (when it follows one) or its slot in the formation takes its
/// collision ball out of the pool. (The start is checked with the robot itself.)
pub(super) fn check_paths_in_pool(s: &Scenario, issues: &mut Vec<FieldIssue>) {
    let Some(pool) = s.pool.bounds() else {
        return;
    };
    let dims_ok = [pool.length_m, pool.width_m, pool.depth_m]
        .iter()
        .all(|d| d.is_finite() && *d > 0.0);
    if !dims_ok {
        return;
    }
    let members = s
        .formation
        .as_ref()
        .map(|f| f.member_indices(s.robots.len()))
        .unwrap_or_default();
    for (i, robot) in s.robots.iter().enumerate() {
        let radius = robot.plant.collision_radius_m;
        if members.contains(&i) || !(radius.is_finite() && radius > 0.0) {
            continue;
        }
        let r = &robot.reference;
        let points: Vec<(String, [f64; 3])> = match r.kind {
            ReferenceKind::Hold => Vec::new(),
            ReferenceKind::Line => r
                .end_m
                .map(|p| vec![(format!("robots[{i}].reference.end_m"), p)])
                .unwrap_or_default(),
            ReferenceKind::Waypoints => r
                .points_m
                .iter()
                .enumerate()
                .map(|(k, p)| (format!("robots[{i}].reference.points_m[{k}]"), *p))
                .collect(),
        };
        // The pool is convex: a path whose vertices are inside stays inside.
        for (path, p) in points {
            if let Some(why) = outside_pool(&pool, radius, &Vector3::from(p)) {
                issues.push(FieldIssue::new(
                    path,
                    format!("the reference leaves the pool: {why}"),
                ));
            }
        }
    }
    let Some(f) = &s.formation else {
        return;
    };
    let end_s = f.center.duration_s.unwrap_or(s.duration_s);
    if !(end_s.is_finite() && f.center.speed_mps.is_finite()) {
        return;
    }
    let offsets = f.member_offsets_m(members.len());
    let samples = centre_samples(&f.center, end_s.max(0.0));
    for (slot, (&i, offset)) in members.iter().zip(&offsets).enumerate() {
        let Some(robot) = s.robots.get(i) else {
            continue;
        };
        let radius = robot.plant.collision_radius_m;
        if !(radius.is_finite() && radius > 0.0) {
            continue;
        }
        // Planning's reading of eq 7: Y_F along the motion, θ = heading − π/2.
        let out = samples.iter().find_map(|(c, heading)| {
            let off = if f.rotate_with_heading {
                Rotation3::from_axis_angle(
                    &Vector3::z_axis(),
                    heading - std::f64::consts::FRAC_PI_2,
                ) * offset
            } else {
                *offset
            };
            outside_pool(&pool, radius, &(c + off))
        });
        if let Some(why) = out {
            let path = match f.shape {
                FormationShape::Offsets => format!("formation.offsets_m[{slot}]"),
                FormationShape::Triangle => "formation.center".to_string(),
            };
            issues.push(FieldIssue::new(
                path,
                format!("robots[{i}]'s place in the formation leaves the pool: {why}"),
            ));
        }
    }
}

/// What the camera sees at depth `depth_m` below the surface: (x0, x1, y0, y1), m, through the
/// refracting surface (straight down, the image's axes along x and y; lens distortion ignored).
fn camera_footprint(s: &Scenario, depth_m: f64) -> (f64, f64, f64, f64) {
    let cam = &s.sensing.camera;
    let centre = cam.position_xy_m.unwrap_or(match s.pool.bounds() {
        Some(p) => [p.length_m / 2.0, p.width_m / 2.0],
        None => [0.0, 0.0],
    });
    let tan_x = (cam.fov_deg.to_radians() / 2.0).tan();
    let tan_y = tan_x * f64::from(cam.height_px) / f64::from(cam.width_px.max(1));
    let n = cam.refractive_index.max(1.0);
    // A ray leaving the camera at tan θ_air reaches the surface h tan θ_air out, then bends to
    // sin θ_water = sin θ_air / n.
    let reach = |tan_air: f64| {
        let sin_air = tan_air / (1.0 + tan_air * tan_air).sqrt();
        let sin_w = sin_air / n;
        let tan_w = sin_w / (1.0 - sin_w * sin_w).max(1e-12).sqrt();
        cam.altitude_m * tan_air + depth_m.max(0.0) * tan_w
    };
    let (hx, hy) = (reach(tan_x), reach(tan_y));
    (
        centre[0] - hx,
        centre[0] + hx,
        centre[1] - hy,
        centre[1] + hy,
    )
}

/// The part of [a, b] (along `axis`) outside [lo, hi], as text, if any.
fn unseen_part(axis: &str, (a, b): (f64, f64), (lo, hi): (f64, f64)) -> Option<String> {
    let mut parts = Vec::new();
    if a < lo {
        parts.push(format!("{axis} < {lo:.2} m"));
    }
    if b > hi {
        parts.push(format!("{axis} > {hi:.2} m"));
    }
    (!parts.is_empty()).then(|| parts.join(" and "))
}

/// Warnings of `s`: a camera (in `camera` mode, or filming) that does not see the whole pool or a
/// body's path, and formation members closer than the VO threshold.
pub fn warnings(s: &Scenario) -> Vec<FieldIssue> {
    let mut out = Vec::new();
    camera_coverage(s, &mut out);
    formation_spacing(s, &mut out);
    out
}

fn camera_coverage(s: &Scenario, out: &mut Vec<FieldIssue>) {
    let cam = &s.sensing.camera;
    if s.sensing.mode != SensingMode::Camera && s.outputs.frames_every.is_none() {
        return;
    }
    if !(cam.altitude_m.is_finite() && cam.altitude_m > 0.0 && cam.fov_deg.is_finite()) {
        return;
    }
    if let Some(pool) = s.pool.bounds() {
        let (x0, x1, y0, y1) = camera_footprint(s, 0.0);
        let unseen: Vec<String> = [
            unseen_part("x", (0.0, pool.length_m), (x0, x1)),
            unseen_part("y", (0.0, pool.width_m), (y0, y1)),
        ]
        .into_iter()
        .flatten()
        .collect();
        if !unseen.is_empty() {
            out.push(FieldIssue::new(
                "sensing.camera",
                format!(
                    "the camera does not see the whole pool: at the surface it sees x {x0:.2}…{x1:.2} m, \
                     y {y0:.2}…{y1:.2} m, so the pool's {} is not seen",
                    unseen.join(", ")
                ),
            ));
        }
    }
    // Every body's path: start, ends and waypoints (paths between them are straight and the
    // footprint at a depth is a rectangle).
    let mut bodies: Vec<(String, Vec<[f64; 3]>)> = Vec::new();
    for (i, r) in s.robots.iter().enumerate() {
        let mut pts = vec![r.start_m];
        pts.extend(r.reference.end_m);
        pts.extend(r.reference.points_m.iter().copied());
        bodies.push((format!("robots[{i}]"), pts));
    }
    for (j, o) in s.obstacles.iter().enumerate() {
        let mut pts = vec![o.path.start_m];
        pts.extend(o.path.end_m);
        pts.extend(o.path.points_m.iter().copied());
        bodies.push((format!("obstacles[{j}].path"), pts));
    }
    for (path, pts) in bodies {
        let unseen: Vec<String> = pts
            .iter()
            .filter(|p| p.iter().all(|v| v.is_finite()))
            .filter_map(|p| {
                let (x0, x1, y0, y1) = camera_footprint(s, -p[2]);
                let out_x = !(x0..=x1).contains(&p[0]);
                let out_y = !(y0..=y1).contains(&p[1]);
                (out_x || out_y).then(|| {
                    format!(
                        "({:.2}, {:.2}, {:.2}) m (the camera sees x {x0:.2}…{x1:.2}, y {y0:.2}…{y1:.2} m at that depth)",
                        p[0], p[1], p[2]
                    )
                })
            })
            .collect();
        if !unseen.is_empty() {
            out.push(FieldIssue::new(
                path,
                format!(
                    "the camera does not see this body's path at {}",
                    unseen.join(", ")
                ),
            ));
        }
    }
}

fn formation_spacing(s: &Scenario, out: &mut Vec<FieldIssue>) {
    let c = &s.controller;
    let avoids = matches!(c.kind, ControllerKind::MoacAmpc | ControllerKind::RsAmpc);
    let Some(f) = s.formation.as_ref().filter(|_| avoids && c.vo_avoid_robots) else {
        return;
    };
    let members = f.member_indices(s.robots.len());
    let offsets = f.member_offsets_m(members.len());
    for (a, (&i, oa)) in members.iter().zip(&offsets).enumerate() {
        for (&j, ob) in members.iter().zip(&offsets).skip(a + 1) {
            let (Some(ri), Some(rj)) = (s.robots.get(i), s.robots.get(j)) else {
                continue;
            };
            let mut d = ob - oa;
            if c.planar {
                d.z = 0.0;
            }
            let centre_m = d.norm();
            let radii_m = ri.plant.avoidance_radius_m + rj.plant.avoidance_radius_m;
            let measured = match c.vo_threshold_measure {
                VoThresholdMeasure::Clearance => centre_m - radii_m,
                VoThresholdMeasure::Centre => centre_m,
            };
            if measured.is_finite() && measured < c.vo_threshold_m {
                let path = match f.shape {
                    FormationShape::Offsets => format!("formation.offsets_m[{a}]"),
                    FormationShape::Triangle => "formation.side_m".to_string(),
                };
                out.push(FieldIssue::new(
                    path,
                    format!(
                        "robots[{i}] and robots[{j}] sit {centre_m:.2} m apart in the formation \
                         (clearance {:.2} m), under controller.vo_threshold_m = {} m: their VO \
                         cones are active all the time and they push each other off their places",
                        centre_m - radii_m,
                        c.vo_threshold_m
                    ),
                ));
            }
        }
    }
}

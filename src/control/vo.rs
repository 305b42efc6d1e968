//! Velocity obstacles (VO, eq 23–32): the cone geometry and the soft half-planes MOAC and
//! RS-AMPC put on the predicted velocities.
//!
//! For a neighbour at distance d (centre to centre) with combined radius
//! r = r_rob + r_obs + margin, the VO is the cone, apex at the robot, axis towards the
//! neighbour, half-angle α = asin(r/d), in *relative* velocity space v_rel = v − v_obs
//! (Fig 8): a relative velocity inside it collides if both velocities stay constant.
//!
//! The boundary nearest v_rel (Fig 9) is the generator b in the plane of the axis and v_rel,
//! on v_rel's side; its outward normal n (⊥ b, away from the axis) gives the half-plane
//! n·(v − v_obs) ≥ 0, which excludes the whole cone (α < 90°) and which every relative velocity
//! outside the cone on that side satisfies. From inside, the escape increment is the move to
//! the projection of v_rel on b, u = −(n·v_rel) n, so the bound "n·(v − v_obs) ≥ n·v_rel + |u|"
//! of eq 23 is the same boundary half-plane. In 2-D the plane is the plane; in 3-D the cone is
//! circular and n is the normal of its tangent plane along b. When v_rel lies on the axis the
//! side is starboard (to the right of the axis seen from above, as COLREGs' head-on rule).
//! When d ≤ r the robot is already inside: the half-plane demands a relative speed
//! `inside_escape_mps` straight away from the neighbour (or, with a ramp, the depth r − d over
//! the ramp's time, up to that: [`VoGeometry::inside_escape_mps`]).
//!
//! The bound is demanded on every predicted velocity v_{k+j}, j = 1..=Np (eq 30–32; with
//! `controller.vo_row_stride` > 1 on the steps [`super::qp::vo_steps`] picks), but never
//! more than a fraction of what the Δτ and τ bounds can reach by step j ([`to_row`]): with one
//! slack ε for all rows (eq 13) an unreachable first row would otherwise set ε and loosen every
//! later row by as much, and the constraint would stop pushing.
//!
//! That is the `absolute` form. The paper writes the constraint incrementally (eq 23, 28–32,
//! `vo_form = "incremental"`): (v_{k+1} − (v_k + δv_k))·n < 0, each predicted velocity against
//! the one before it. With our outward normal the first row is n·v_{k+1} ≥ n·(v_k + u) (u the
//! escape increment: zero outside the cone, so the robot may not lose what it has along n; from
//! inside, n·(v_k + u) = n·v_obs, the boundary) and every later row n·v_{k+j} ≥ n·v_{k+j−1}
//! (δv = 0 after the first step: the paper does not say, and any other choice would keep
//! accelerating along n). The first row is capped by reachability as above.

use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::model::Prediction;
use super::qp::{vo_steps, QpBounds, VoRow};
use super::BodyEstimate;
pub use crate::scenario::{VoForm, VoThresholdMeasure};

/// Where the robot stands with respect to one neighbour's VO.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VoGeometry {
    /// d > r: a cone.
    Cone(VoCone),
    /// d ≤ r: already within the combined radius.
    Inside {
        /// Unit vector from the neighbour to the robot.
        away: Vector3<f64>,
        /// Centre distance, m.
        distance_m: f64,
        /// Combined radius r, m.
        radius_m: f64,
    },
}

/// A velocity-obstacle cone (apex at the origin of relative velocity space).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VoCone {
    /// Unit axis, from the robot towards the neighbour.
    pub axis: Vector3<f64>,
    /// Half-angle α = asin(r/d), rad.
    pub half_angle_rad: f64,
    /// Centre distance d, m.
    pub distance_m: f64,
    /// Combined radius r, m.
    pub radius_m: f64,
    /// Truncation: only collisions within this time count (`None`: the paper's infinite
    /// cone), s. The truncated cone is cut at the ball of radius r/τ about p/τ (ORCA's cap):
    /// relative velocities slower than (d − r)/τ towards the neighbour are allowed.
    pub time_horizon_s: Option<f64>,
}

/// The cone boundary nearest a relative velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Boundary {
    /// Unit generator b of the cone.
    pub direction: Vector3<f64>,
    /// Unit outward normal n (⊥ b, n·axis < 0).
    pub normal: Vector3<f64>,
    /// The point of the ray {t b, t ≥ 0} nearest v_rel, m/s.
    pub projection: Vector3<f64>,
    /// The escape increment u (projection − v_rel inside the cone, zero outside), m/s.
    pub escape_increment: Vector3<f64>,
}

/// One neighbour's active VO.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActiveVo {
    /// Index of the neighbour in the input slice.
    pub neighbour: usize,
    /// Its geometry.
    pub geometry: VoGeometry,
    /// Its velocity (constant over the horizon), m/s.
    pub velocity_mps: Vector3<f64>,
}

/// A velocity half-plane n·v ≥ bound in absolute velocity space.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalfPlane {
    /// Unit normal.
    pub normal: Vector3<f64>,
    /// Bound, m/s.
    pub bound_mps: f64,
}

/// Drop z when planning in the plane.
pub fn flatten(v: Vector3<f64>, planar: bool) -> Vector3<f64> {
    if planar {
        Vector3::new(v.x, v.y, 0.0)
    } else {
        v
    }
}

/// The starboard unit perpendicular of a unit `axis`: axis × ẑ (x̂ × ẑ = −ŷ, right of +x);
/// for a vertical axis, axis × x̂.
pub fn starboard(axis: &Vector3<f64>) -> Vector3<f64> {
    let s = axis.cross(&Vector3::z());
    if s.norm() > 1e-9 {
        s.normalize()
    } else {
        axis.cross(&Vector3::x()).normalize()
    }
}

/// The VO geometry of a neighbour at `relative_position_m` (neighbour − robot) with combined
/// radius `radius_m`.
pub fn geometry(relative_position_m: &Vector3<f64>, radius_m: f64) -> VoGeometry {
    truncated_geometry(relative_position_m, radius_m, None)
}

/// [`geometry`] with the cone truncated at `time_horizon_s` (see [`VoCone::time_horizon_s`]).
pub fn truncated_geometry(
    relative_position_m: &Vector3<f64>,
    radius_m: f64,
    time_horizon_s: Option<f64>,
) -> VoGeometry {
    let d = relative_position_m.norm();
    if d <= radius_m || d < 1e-12 {
        let away = if d > 1e-12 {
            -relative_position_m / d
        } else {
            // Coincident centres: any direction is as good; pick −x deterministically.
            -Vector3::x()
        };
        VoGeometry::Inside {
            away,
            distance_m: d,
            radius_m,
        }
    } else {
        VoGeometry::Cone(VoCone {
            axis: relative_position_m / d,
            half_angle_rad: (radius_m / d).asin(),
            distance_m: d,
            radius_m,
            time_horizon_s: time_horizon_s.filter(|t| t.is_finite() && *t > 0.0),
        })
    }
}

impl VoCone {
    /// True when `v_rel` is strictly inside the cone (the zero vector is not), or, truncated,
    /// inside it and not short of the cap.
    pub fn contains(&self, v_rel: &Vector3<f64>) -> bool {
        let n = v_rel.norm();
        let in_cone = n > 1e-12 && v_rel.dot(&self.axis) > n * self.half_angle_rad.cos();
        match self.cap(v_rel) {
            Some((w, _)) => in_cone && w.norm() < self.radius_m / self.horizon(),
            None => in_cone,
        }
    }

    fn horizon(&self) -> f64 {
        self.time_horizon_s.unwrap_or(f64::INFINITY)
    }

    /// For a truncated cone, when the boundary nearest `v_rel` is the cap: w = v_rel − p/τ
    /// and the cap's outward unit normal at the nearest point (RVO2's test:
    /// w·p < 0 and (w·p)² > r² |w|²).
    fn cap(&self, v_rel: &Vector3<f64>) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let tau = self.time_horizon_s?;
        let p = self.axis * self.distance_m;
        let w = v_rel - p / tau;
        let wp = w.dot(&p);
        if wp < 0.0 && wp * wp > self.radius_m.powi(2) * w.norm_squared() {
            let n = if w.norm() > 1e-12 {
                w.normalize()
            } else {
                -self.axis
            };
            Some((w, n))
        } else {
            None
        }
    }

    /// The half-plane n·v_rel ≥ bound that keeps `v_rel` out of the cone: the nearest leg's
    /// (through the apex, bound 0) or, truncated, the cap's tangent (bound n·p/τ + r/τ).
    pub fn escape_half_plane(&self, v_rel: &Vector3<f64>) -> (Vector3<f64>, f64) {
        match self.cap(v_rel) {
            Some((_, n)) => {
                let tau = self.horizon();
                let p = self.axis * self.distance_m;
                (n, n.dot(&p) / tau + self.radius_m / tau)
            }
            None => (self.nearest_boundary(v_rel).normal, 0.0),
        }
    }

    /// The boundary nearest `v_rel`, in the plane of the axis and `v_rel`.
    pub fn nearest_boundary(&self, v_rel: &Vector3<f64>) -> Boundary {
        let along = v_rel.dot(&self.axis);
        let perp = v_rel - along * self.axis;
        let side = if perp.norm() > 1e-9 * (1.0 + v_rel.norm()) {
            perp.normalize()
        } else {
            starboard(&self.axis)
        };
        let (s, c) = self.half_angle_rad.sin_cos();
        let direction = c * self.axis + s * side;
        let normal = -s * self.axis + c * side;
        let t = v_rel.dot(&direction).max(0.0);
        let projection = t * direction;
        let escape_increment = if self.contains(v_rel) {
            projection - v_rel
        } else {
            Vector3::zeros()
        };
        Boundary {
            direction,
            normal,
            projection,
            escape_increment,
        }
    }
}

impl VoGeometry {
    /// The escape speed demanded from inside: `inside_escape_mps`, or with `ramp_s` > 0 the
    /// depth within r over `ramp_s`, (r − d)/ramp_s, up to it (a robot just inside two
    /// neighbours' radii on opposite sides then is not asked to leave both at full speed); for a
    /// cone `inside_escape_mps` (which a cone's half-plane does not read).
    pub fn inside_escape_mps(&self, inside_escape_mps: f64, ramp_s: f64) -> f64 {
        match self {
            VoGeometry::Inside {
                distance_m,
                radius_m,
                ..
            } if ramp_s > 0.0 => inside_escape_mps.min((radius_m - distance_m) / ramp_s),
            _ => inside_escape_mps,
        }
    }

    /// True when the relative velocity `v_rel` is not acceptable: inside the cone, or (when
    /// already within r) moving away slower than `inside_escape_mps`.
    pub fn is_violated_by(&self, v_rel: &Vector3<f64>, inside_escape_mps: f64) -> bool {
        match self {
            VoGeometry::Cone(c) => c.contains(v_rel),
            VoGeometry::Inside { away, .. } => v_rel.dot(away) < inside_escape_mps,
        }
    }

    /// MOAC's half-plane (absolute velocity) for current relative velocity `v_rel` and
    /// neighbour velocity `v_obs`: the nearest boundary's, or straight away when inside.
    pub fn nearest_half_plane(
        &self,
        v_rel: &Vector3<f64>,
        v_obs: &Vector3<f64>,
        inside_escape_mps: f64,
    ) -> HalfPlane {
        match self {
            VoGeometry::Cone(c) => {
                let (n, rel_bound) = c.escape_half_plane(v_rel);
                HalfPlane {
                    normal: n,
                    bound_mps: n.dot(v_obs) + rel_bound,
                }
            }
            VoGeometry::Inside { away, .. } => HalfPlane {
                normal: *away,
                bound_mps: away.dot(v_obs) + inside_escape_mps,
            },
        }
    }
}

/// Which neighbours have an active VO.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Selection {
    /// Distance under which a neighbour's VO is active, m.
    pub threshold_m: f64,
    /// What the distance is: the clearance (default) or the centre distance.
    pub measure: VoThresholdMeasure,
    /// Margin added to the combined radius, m.
    pub margin_m: f64,
    /// Ignore z (plan in the plane).
    pub planar: bool,
    /// Include the other robots (member avoidance); false: obstacles only.
    pub robots: bool,
    /// Truncate the cones at this time horizon, s (`None`: the paper's infinite cones).
    pub time_horizon_s: Option<f64>,
    /// Keep only this many of the neighbours within the threshold, the nearest (0: all).
    pub max_neighbours: usize,
    /// Keep only the neighbours that can reach the robot soon: (the robot's velocity, m/s;
    /// a time, s). A neighbour within the threshold is kept when its clearance is at most
    /// `margin_m` + its closing speed × that time (`None`: every neighbour within the threshold).
    pub reach: Option<(Vector3<f64>, f64)>,
}

/// The active VOs: every neighbour within `selection.threshold_m` of the robot, the distance
/// measured as `selection.measure` says (by default the clearance: centre distance minus both
/// avoidance radii), each with its cone of radius r = `robot_radius_m` + its radius + margin.
/// In the plane z is ignored; other robots are skipped unless `selection.robots`. With
/// `selection.max_neighbours` = K > 0 only the K nearest of them (by that distance, ties by
/// index) are kept, in index order: in a crowd the nearest cones are the ones a robot can hit
/// within its horizon, and every further cone adds Np rows to its QP.
pub fn active_vos(
    robot_position_m: &Vector3<f64>,
    robot_radius_m: f64,
    neighbours: &[BodyEstimate],
    selection: &Selection,
) -> Vec<ActiveVo> {
    let mut near: Vec<(f64, ActiveVo)> =
        within_threshold(robot_position_m, robot_radius_m, neighbours, selection);
    let k = selection.max_neighbours;
    if k > 0 && near.len() > k {
        near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.neighbour.cmp(&b.1.neighbour)));
        near.truncate(k);
        near.sort_by_key(|a| a.1.neighbour);
    }
    near.into_iter().map(|(_, a)| a).collect()
}

/// Every neighbour within the threshold with its distance (as measured), in index order.
fn within_threshold(
    robot_position_m: &Vector3<f64>,
    robot_radius_m: f64,
    neighbours: &[BodyEstimate],
    selection: &Selection,
) -> Vec<(f64, ActiveVo)> {
    let planar = selection.planar;
    neighbours
        .iter()
        .enumerate()
        .filter(|(_, nb)| selection.robots || !nb.is_robot)
        .filter_map(|(i, nb)| {
            let rel = flatten(nb.position_m - robot_position_m, planar);
            // Far beyond the threshold (most of a crowd's neighbours): out without the root,
            // by a margin far above the rounding of the exact test below.
            let reach_m = match selection.measure {
                VoThresholdMeasure::Centre => selection.threshold_m,
                VoThresholdMeasure::Clearance => {
                    selection.threshold_m + robot_radius_m + nb.avoidance_radius_m
                }
            };
            if reach_m > 0.0 && rel.norm_squared() > reach_m * reach_m * (1.0 + 1e-6) {
                return None;
            }
            let ok = rel.iter().all(|v| v.is_finite())
                && nb.velocity_mps.iter().all(|v| v.is_finite())
                && nb.avoidance_radius_m.is_finite();
            let distance_m = match selection.measure {
                VoThresholdMeasure::Centre => rel.norm(),
                VoThresholdMeasure::Clearance => {
                    rel.norm() - robot_radius_m - nb.avoidance_radius_m
                }
            };
            if !ok || distance_m >= selection.threshold_m {
                return None;
            }
            if let Some((robot_velocity_mps, reach_s)) = selection.reach {
                // Closing speed: how fast the centre distance shrinks at constant velocities.
                let v_rel = flatten(nb.velocity_mps - robot_velocity_mps, planar);
                let closing_mps = (-v_rel.dot(&rel) / rel.norm().max(1e-12)).max(0.0);
                let clearance_m = rel.norm() - robot_radius_m - nb.avoidance_radius_m;
                if clearance_m > selection.margin_m + closing_mps * reach_s {
                    return None;
                }
            }
            let r = robot_radius_m + nb.avoidance_radius_m + selection.margin_m;
            Some((
                distance_m,
                ActiveVo {
                    neighbour: i,
                    geometry: truncated_geometry(&rel, r, selection.time_horizon_s),
                    velocity_mps: flatten(nb.velocity_mps, planar),
                },
            ))
        })
        .collect()
}

/// True when absolute velocity `v` violates none of `active`.
pub fn outside_all(v: &Vector3<f64>, active: &[ActiveVo], inside_escape_mps: f64) -> bool {
    active.iter().all(|a| {
        !a.geometry
            .is_violated_by(&(v - a.velocity_mps), inside_escape_mps)
    })
}

/// RS-AMPC's draw: a velocity uniform in the ball (disk when `planar`) of `radius_mps` about
/// `v_now` that violates none of `active`, or `None` after `max_draws` rejections.
pub fn draw_escape(
    rng: &mut ChaCha8Rng,
    v_now: &Vector3<f64>,
    active: &[ActiveVo],
    radius_mps: f64,
    max_draws: u32,
    inside_escape_mps: f64,
    planar: bool,
) -> Option<Vector3<f64>> {
    for _ in 0..max_draws {
        // Rejection from the cube keeps the draw uniform in the ball.
        let mut d;
        loop {
            d = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                if planar {
                    0.0
                } else {
                    rng.random_range(-1.0..1.0)
                },
            );
            if d.norm_squared() <= 1.0 {
                break;
            }
        }
        let v = v_now + radius_mps * d;
        if outside_all(&v, active, inside_escape_mps) {
            return Some(v);
        }
    }
    None
}

/// The QP row of `plane` over the horizon in `form`, posed on the steps [`vo_steps`] picks
/// for `stride` (every step for 1).
///
/// `absolute`: β_j = min(bound, n·v_free,j + authority · (max reachable n·v_j − n·v_free,j)),
/// never below the free response's own n·v_free,j when that already satisfies the bound
/// (eq 30–32 with reachable demands, see the module doc). `incremental` (eq 28–32): row 1 is
/// n·v_{k+1} ≥ max(bound, n·v_k) with the same cap, each later row n·(v_{k+j} − v_{k+j'}) ≥ 0
/// (j' the posed step before j).
///
/// An absolute row that every input within the Δτ and τ bounds satisfies (β_j at or below the
/// lowest reachable n·v_j) is left out of `steps`: it changes neither the feasible set nor the
/// optimum and would cost the solver a row (in a 100-robot crossing about 15 % of the rows).
pub fn to_row(
    plane: &HalfPlane,
    prediction: &Prediction,
    bounds: &QpBounds,
    authority: f64,
    form: VoForm,
    stride: usize,
) -> VoRow {
    let mut row = blank_row();
    RobotReach::new(prediction, bounds, stride).row_into(
        plane,
        prediction,
        authority,
        form,
        &mut Vec::new(),
        &mut row,
    );
    row
}

/// A row with empty buffers, for [`RobotReach::row_into`] to fill.
fn blank_row() -> VoRow {
    VoRow {
        normal: Vector3::zeros(),
        bound_mps: Vec::new(),
        incremental: false,
        steps: Vec::new(),
        slack_weight: 1.0,
    }
}

/// [`to_row`] for each of `planes`, in order: the reachable velocities and the posed steps,
/// which depend on the robot and not on the plane, are computed once.
pub fn to_rows(
    planes: &[HalfPlane],
    prediction: &Prediction,
    bounds: &QpBounds,
    authority: f64,
    form: VoForm,
    stride: usize,
) -> Vec<VoRow> {
    let mut rows = Vec::new();
    to_rows_into(
        planes, prediction, bounds, authority, form, stride, &mut rows,
    );
    rows
}

/// [`to_rows`] into `rows`, reusing the buffers of the rows it holds (a controller hands back
/// its last step's rows: a crowded robot's ~10 rows a step then allocate nothing).
pub fn to_rows_into(
    planes: &[HalfPlane],
    prediction: &Prediction,
    bounds: &QpBounds,
    authority: f64,
    form: VoForm,
    stride: usize,
    rows: &mut Vec<VoRow>,
) {
    rows.truncate(planes.len());
    if planes.is_empty() {
        return;
    }
    let reach = RobotReach::new(prediction, bounds, stride);
    let mut scratch = Vec::new();
    for (k, plane) in planes.iter().enumerate() {
        if k == rows.len() {
            rows.push(blank_row());
        }
        reach.row_into(
            plane,
            prediction,
            authority,
            form,
            &mut scratch,
            &mut rows[k],
        );
    }
}

/// What [`to_row`] needs of the robot, whatever the plane: each axis's lowest and highest
/// velocity within the bounds over the horizon, and the posed steps.
struct RobotReach {
    /// (lowest, highest) v_{k+j} per planned axis, m/s.
    velocity_mps: Vec<(Vec<f64>, Vec<f64>)>,
    /// The posed steps before pruning ([`vo_steps`]).
    steps: Vec<usize>,
}

impl RobotReach {
    fn new(prediction: &Prediction, bounds: &QpBounds, stride: usize) -> Self {
        let velocity_mps = prediction
            .axes
            .iter()
            .enumerate()
            .map(|(a, ax)| {
                ax.reachable_velocity(
                    bounds.dtau_min_n[a],
                    bounds.dtau_max_n[a],
                    bounds.tau_min_n[a],
                    bounds.tau_max_n[a],
                )
            })
            .collect();
        Self {
            velocity_mps,
            steps: vo_steps(prediction.np(), prediction.nc(), stride),
        }
    }

    /// The soft row of `plane` (see [`to_row`]) into `row`, over its buffers.
    fn row_into(
        &self,
        plane: &HalfPlane,
        prediction: &Prediction,
        authority: f64,
        form: VoForm,
        scratch: &mut Vec<f64>,
        row: &mut VoRow,
    ) {
        let np = prediction.np();
        // n·v_free,j, the highest and (`floor`) the lowest n·v_{k+j} any input within the
        // bounds reaches, in one buffer reused over the planes.
        scratch.clear();
        scratch.resize(3 * np, 0.0);
        let (free, rest) = scratch.split_at_mut(np);
        let (reach, floor) = rest.split_at_mut(np);
        let mut now = 0.0;
        for (a, (ax, (lo, hi))) in prediction.axes.iter().zip(&self.velocity_mps).enumerate() {
            let n_a = plane.normal[a];
            now += n_a * ax.initial.velocity_mps;
            for j in 0..np {
                free[j] += n_a * ax.free_velocity_mps[j];
                reach[j] += n_a * if n_a >= 0.0 { hi[j] } else { lo[j] };
                floor[j] += n_a * if n_a >= 0.0 { lo[j] } else { hi[j] };
            }
        }
        let capped = |j: usize, bound: f64| {
            let demand = free[j] + authority * (reach[j] - free[j]).max(0.0);
            bound.min(demand)
        };
        row.normal = plane.normal;
        row.slack_weight = 1.0;
        row.bound_mps.clear();
        row.steps.clear();
        match form {
            VoForm::Absolute => {
                row.incremental = false;
                row.bound_mps
                    .extend((0..np).map(|j| capped(j, plane.bound_mps)));
                // A row every input within the bounds satisfies is redundant: leaving it out
                // changes neither the feasible set nor the optimum, and saves the solver a row.
                let bound_mps = &row.bound_mps;
                row.steps.extend(
                    self.steps
                        .iter()
                        .copied()
                        .filter(|&j| floor[j] < bound_mps[j]),
                );
            }
            VoForm::Incremental => {
                row.incremental = true;
                row.bound_mps.extend((0..np).map(|j| {
                    if j == 0 {
                        capped(0, plane.bound_mps.max(now))
                    } else {
                        0.0
                    }
                }));
                row.steps.extend_from_slice(&self.steps);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default selection: robots too, clearance under 1.2 m, in the plane.
    fn clearance_selection() -> Selection {
        Selection {
            threshold_m: 1.2,
            measure: VoThresholdMeasure::Clearance,
            margin_m: 0.05,
            planar: true,
            robots: true,
            time_horizon_s: None,
            max_neighbours: 0,
            reach: None,
        }
    }

    #[test]
    fn the_inside_escape_grows_with_the_depth_over_the_ramp() {
        let g = geometry(&Vector3::new(0.6, 0.0, 0.0), 0.65);
        assert!(matches!(g, VoGeometry::Inside { .. }));
        // 0.05 m deep over 4 s: 0.0125 m/s; without a ramp the whole 0.05 m/s.
        assert!((g.inside_escape_mps(0.05, 4.0) - 0.0125).abs() < 1e-12);
        assert_eq!(g.inside_escape_mps(0.05, 0.0), 0.05);
        // Deep inside the ramp is capped at the escape speed.
        let deep = geometry(&Vector3::new(0.3, 0.0, 0.0), 0.65);
        assert_eq!(deep.inside_escape_mps(0.05, 4.0), 0.05);
        // A cone is not inside anything.
        let cone = geometry(&Vector3::new(2.0, 0.0, 0.0), 0.65);
        assert_eq!(cone.inside_escape_mps(0.05, 4.0), 0.05);
    }

    #[test]
    fn head_on_goes_starboard() {
        let g = geometry(&Vector3::new(1.0, 0.0, 0.0), 0.5);
        let VoGeometry::Cone(c) = g else {
            panic!("expected a cone")
        };
        assert!((c.half_angle_rad - std::f64::consts::FRAC_PI_6).abs() < 1e-12);
        let v = Vector3::new(0.1, 0.0, 0.0);
        assert!(c.contains(&v));
        let b = c.nearest_boundary(&v);
        // Starboard of +x is −y; the normal points further to −y and back.
        assert!(b.direction.y < 0.0 && b.normal.y < 0.0 && b.normal.x < 0.0);
        assert!((b.escape_increment - (b.projection - v)).norm() < 1e-15);
        assert!(b.escape_increment.dot(&b.normal) > 0.0);
    }

    #[test]
    fn a_truncated_cone_lets_a_robot_creep_towards_a_neighbour_at_rest() {
        // Both at rest 0.86 m apart, r = 0.65: the infinite cone forbids any approach, the
        // one truncated at 10 s allows up to (d − r)/τ = 0.021 m/s along the axis.
        let rel = Vector3::new(0.86, 0.0, 0.0);
        let VoGeometry::Cone(inf) = geometry(&rel, 0.65) else {
            panic!("expected a cone")
        };
        let VoGeometry::Cone(cut) = truncated_geometry(&rel, 0.65, Some(10.0)) else {
            panic!("expected a cone")
        };
        let slow = Vector3::new(0.015, 0.0, 0.0);
        assert!(inf.contains(&slow) && !cut.contains(&slow));
        assert!(cut.contains(&Vector3::new(0.05, 0.0, 0.0)));
        let g = VoGeometry::Cone(cut);
        let hp = g.nearest_half_plane(&Vector3::zeros(), &Vector3::zeros(), 0.05);
        // −x̂·v ≥ −0.021: the approach speed is capped, not forbidden.
        assert!((hp.normal + Vector3::x()).norm() < 1e-12);
        assert!((hp.bound_mps + 0.021).abs() < 1e-12);
    }

    #[test]
    fn inside_pushes_away() {
        let g = geometry(&Vector3::new(0.3, 0.4, 0.0), 0.6);
        let VoGeometry::Inside { away, .. } = g else {
            panic!("expected inside")
        };
        assert!((away - Vector3::new(-0.6, -0.8, 0.0)).norm() < 1e-12);
        let hp = g.nearest_half_plane(&Vector3::zeros(), &Vector3::new(0.1, 0.0, 0.0), 0.05);
        assert!((hp.bound_mps - (-0.06 + 0.05)).abs() < 1e-12);
    }

    #[test]
    fn threshold_selects_neighbours() {
        let nb = |x: f64| BodyEstimate {
            position_m: Vector3::new(x, 0.0, 3.0),
            velocity_mps: Vector3::zeros(),
            avoidance_radius_m: 0.1,
            is_robot: false,
        };
        let list = [nb(1.0), nb(1.3), nb(0.5)];
        let mut sel = Selection {
            measure: VoThresholdMeasure::Centre,
            ..clearance_selection()
        };
        let act = active_vos(&Vector3::zeros(), 0.3, &list, &sel);
        assert_eq!(
            act.iter().map(|a| a.neighbour).collect::<Vec<_>>(),
            vec![0, 2]
        );
        // In 3-D the 3 m depth difference puts them all beyond the threshold.
        sel.planar = false;
        assert!(active_vos(&Vector3::zeros(), 0.3, &list, &sel).is_empty());
    }

    #[test]
    fn max_neighbours_keeps_the_nearest_in_index_order() {
        let nb = |x: f64| BodyEstimate {
            position_m: Vector3::new(x, 0.0, 0.0),
            velocity_mps: Vector3::zeros(),
            avoidance_radius_m: 0.1,
            is_robot: true,
        };
        let list = [nb(1.1), nb(0.6), nb(-0.7), nb(0.9), nb(-0.6)];
        let mut sel = Selection {
            threshold_m: 2.0,
            measure: VoThresholdMeasure::Centre,
            max_neighbours: 3,
            ..clearance_selection()
        };
        let ids = |sel: &Selection| {
            active_vos(&Vector3::zeros(), 0.3, &list, sel)
                .iter()
                .map(|a| a.neighbour)
                .collect::<Vec<_>>()
        };
        // 0.6 (index 1) and 0.6 (index 4) tie: both kept, then 0.7 (index 2).
        assert_eq!(ids(&sel), vec![1, 2, 4]);
        sel.max_neighbours = 0;
        assert_eq!(ids(&sel), vec![0, 1, 2, 3, 4]);
    }

    #[test]
    fn reach_drops_the_neighbours_that_cannot_close_in_time() {
        let nb = |x: f64, vx: f64| BodyEstimate {
            position_m: Vector3::new(x, 0.0, 0.0),
            velocity_mps: Vector3::new(vx, 0.0, 0.0),
            avoidance_radius_m: 0.3,
            is_robot: true,
        };
        // Clearances 0.4 m: keeping pace, closing at 0.1 m/s, closing at 0.3 m/s.
        let list = [nb(1.0, 0.1), nb(1.0, 0.0), nb(-1.0, 0.4)];
        let sel = Selection {
            reach: Some((Vector3::new(0.1, 0.0, 0.0), 2.0)),
            ..clearance_selection()
        };
        let act = active_vos(&Vector3::zeros(), 0.3, &list, &sel);
        // 0.05 + 0.1 × 2 = 0.25 < 0.4: dropped; 0.05 + 0.3 × 2 = 0.65 ≥ 0.4: kept.
        assert_eq!(act.iter().map(|a| a.neighbour).collect::<Vec<_>>(), vec![2]);
    }

    #[test]
    fn member_avoidance_can_be_switched_off() {
        let nb = |x: f64, is_robot: bool| BodyEstimate {
            position_m: Vector3::new(x, 0.0, 0.0),
            velocity_mps: Vector3::zeros(),
            avoidance_radius_m: 0.3,
            is_robot,
        };
        let list = [nb(1.0, true), nb(-1.0, false)];
        let mut sel = clearance_selection();
        assert_eq!(active_vos(&Vector3::zeros(), 0.3, &list, &sel).len(), 2);
        sel.robots = false;
        let act = active_vos(&Vector3::zeros(), 0.3, &list, &sel);
        assert_eq!(act.iter().map(|a| a.neighbour).collect::<Vec<_>>(), vec![1]);
    }

    #[test]
    fn rows_every_input_satisfies_are_left_out() {
        use crate::control::model::ModelParams;
        let pred = Prediction::new(
            &ModelParams::default_controller(),
            2,
            &Vector3::zeros(),
            &Vector3::new(0.1, 0.0, 0.0),
            &Vector3::zeros(),
            &Vector3::zeros(),
            0.1,
            20,
            5,
        );
        let bounds = QpBounds {
            dtau_min_n: [-0.3; 3],
            dtau_max_n: [0.3; 3],
            tau_min_n: [-1.5; 3],
            tau_max_n: [1.5; 3],
        };
        let plane = |bound_mps: f64| HalfPlane {
            normal: Vector3::new(1.0, 0.0, 0.0),
            bound_mps,
        };
        let row = |b: f64| to_row(&plane(b), &pred, &bounds, 0.8, VoForm::Absolute, 1);
        // v_x ≥ −1 m/s: no input within the bounds brakes that hard in 2 s.
        assert!(row(-1.0).steps.is_empty());
        // v_x ≥ 0.12 m/s: reachable and binding at every step.
        assert_eq!(row(0.12).steps.len(), 20);
        // v_x ≥ 0.05 m/s: only the late steps can fall below it (full braking).
        let late = row(0.05).steps;
        assert!(
            !late.is_empty() && late.len() < 20 && late[0] > 0,
            "{late:?}"
        );
        // Incremental rows are all kept.
        let inc = to_row(&plane(-1.0), &pred, &bounds, 0.8, VoForm::Incremental, 1);
        assert_eq!(inc.steps.len(), 20);
    }
}

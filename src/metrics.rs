//! Metrics every run reports (SPEC §9): per robot tracking, path and effort; per pair
//! distances, clearances and physical contacts, fed at every physics step.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::control::{ControlOutput, ControlStatus};
use crate::model::Model;
use crate::planning::Reference;
use crate::scenario::SensingMode;
use crate::sensing::{FrameReport, ObservationStatus};
use crate::world::{ALL_PAIRS_MAX, PAIR_RANGE_M};

/// Pairs of smallest minimum clearance a swarm's summary lists besides its near ones.
pub const WORST_PAIRS: usize = 16;

/// Kind of a monitored pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PairKindLabel {
    /// Two robots.
    RobotRobot,
    /// A robot and an obstacle.
    RobotObstacle,
}

impl PairKindLabel {
    /// `robot-robot` or `robot-obstacle`, as written.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::RobotRobot => "robot-robot",
            Self::RobotObstacle => "robot-obstacle",
        }
    }
}

/// Per-axis values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Axes {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
    /// z component.
    pub z: f64,
}

impl From<Vector3<f64>> for Axes {
    fn from(v: Vector3<f64>) -> Self {
        Self {
            x: v.x,
            y: v.y,
            z: v.z,
        }
    }
}

/// How long after its reference stops a robot is given to settle before [`RobotSummary`]'s
/// `hold_error_m` window opens, s; also how long after a dodge ends `hold_error_clear_m` waits.
pub const HOLD_SETTLE_S: f64 = 5.0;

/// Summary of one robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotSummary {
    /// Robot id.
    pub id: String,
    /// RMSE of the position against the reference over all control steps, m.
    pub tracking_rmse_m: f64,
    /// Mean squared tracking error per world axis, m².
    pub tracking_mse_m2: Axes,
    /// Length of the path actually travelled, m (the whole run: `hold_path_m` included).
    pub path_length_m: f64,
    /// Length of the reference path, m.
    pub reference_length_m: f64,
    /// Time the reference stops at its end point, s (null: it runs to the end of the run).
    pub reference_end_s: Option<f64>,
    /// Settle-and-stay time: the first control step from which the robot stays within the goal
    /// tolerance of the reference's end point to the end of the run, s (null: it is outside at
    /// the end).
    pub time_to_goal_s: Option<f64>,
    /// The first control step within the goal tolerance of the end point, s (null: never); a
    /// robot that overshoots and leaves again keeps this time but not `time_to_goal_s`.
    pub first_goal_entry_s: Option<f64>,
    /// Distance to the reference at the last control step, m (to the end point once the
    /// reference has stopped).
    pub final_error_m: f64,
    /// Path travelled after the reference stopped, m: station-keeping motion (0 when it never
    /// stops within the run).
    pub hold_path_m: f64,
    /// Largest distance to the end point from [`HOLD_SETTLE_S`] after the reference stops to
    /// the end of the run, m (null when the run ends before that window opens).
    pub hold_error_m: Option<f64>,
    /// Station keeping while clear of moving obstacles: `hold_error_m`'s largest distance
    /// over the same window, leaving out each control step at which the controller was
    /// dodging ([`crate::control::ControlOutput::avoiding`]) and the [`HOLD_SETTLE_S`] after
    /// it, m (null when nothing of the window is left).
    #[serde(default)]
    pub hold_error_clear_m: Option<f64>,
    /// Time of the hold window left out of `hold_error_clear_m` (dodging and returning), s.
    #[serde(default)]
    pub hold_dodge_s: f64,
    /// ∫|τ| dt of the applied force, N s.
    pub control_effort_ns: f64,
    /// Largest |component| of the applied force, N.
    pub max_abs_tau_n: f64,
    /// Physics steps in which the actuators saturated.
    pub saturated_steps: u64,
    /// Largest |component| of the change of commanded force between control steps (Δτ), N.
    pub max_abs_dtau_n: f64,
    /// RMS over control steps of |τ_k − τ_{k−1}| of the commanded force, N: how much the
    /// command moves per step (chatter shows here).
    pub rms_dtau_n: f64,
    /// Path travelled until the reference stops over the reference's length, minus 1 (null
    /// for a zero-length reference); motion after the stop is `hold_path_m`.
    pub path_excess_ratio: Option<f64>,
    /// Control steps whose soft (slack) constraint was active.
    pub slack_active_steps: u64,
    /// The controller's QP solves.
    pub qp: QpSummary,
}

/// A robot's QP statistics. Latencies are wall-clock: they differ between runs of one seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct QpSummary {
    /// QPs solved (whatever the outcome).
    pub solves: u64,
    /// QPs whose answer could not be used (status other than solved / almost solved, or non-finite).
    pub failures: u64,
    /// Control steps whose command was a safe fallback (QP failures and bad inputs).
    pub fallbacks: u64,
    /// Median solve time, µs (null without solves).
    pub p50_us: Option<f64>,
    /// 99th-percentile solve time, µs (null without solves).
    pub p99_us: Option<f64>,
}

/// The `q`-quantile (0…1) of `values` by nearest rank (None when empty).
pub fn quantile(values: &[f64], q: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = (q.clamp(0.0, 1.0) * v.len() as f64).ceil().max(1.0) as usize;
    v.get(rank - 1).copied()
}

/// Summary of one monitored pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairSummary {
    /// First body id.
    pub a: String,
    /// Second body id.
    pub b: String,
    /// `robot-robot` or `robot-obstacle`.
    pub kind: PairKindLabel,
    /// Minimum centre distance, m.
    pub min_distance_m: f64,
    /// Minimum clearance: centre distance minus both avoidance radii, m.
    pub min_clearance_m: f64,
    /// Time of the minimum distance, s.
    pub t_min_s: f64,
    /// Physical contacts (onsets of touching, checked every physics step).
    pub contacts: u64,
    /// Physics steps spent touching.
    pub contact_steps: u64,
    /// Position of `a` at the minimum distance, m (null if not recorded).
    pub a_at_min_m: Option<[f64; 3]>,
    /// Position of `b` at the minimum distance, m (null if not recorded).
    pub b_at_min_m: Option<[f64; 3]>,
    /// Time of the first physical contact, s (null: none).
    pub first_contact_s: Option<f64>,
    /// Position of `a` at the first contact, m.
    pub a_at_first_contact_m: Option<[f64; 3]>,
    /// Position of `b` at the first contact, m.
    pub b_at_first_contact_m: Option<[f64; 3]>,
}

/// How the vision tracker did against ground truth over a run (camera mode).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TrackerStats {
    /// Camera frames processed.
    pub frames: u64,
    /// Fraction of body sightings (bodies × frames) the tracker fixed and the filter accepted.
    pub recall: f64,
    /// RMSE of the accepted fixes against the true positions (horizontal), m.
    pub rmse_m: f64,
    /// Fixes closer to another body's true position than to their own track's body.
    pub id_switches: u64,
}

/// How the vision tracker did on one body (camera mode): its recall and how long it was outside
/// the camera's view (its centre projecting outside the image of the camera that took the frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BodyTracking {
    /// Body id.
    pub id: String,
    /// Fraction of frames in which the body was fixed and the fix accepted.
    pub recall: f64,
    /// Frames in which the body was outside the camera's view.
    pub frames_out_of_view: u64,
    /// Time the body spent outside the camera's view (frames × frame period), s.
    pub out_of_view_s: f64,
    /// Time of the first frame that did not see it, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_out_of_view_t_s: Option<f64>,
}

/// Running sums behind [`TrackerStats`].
#[derive(Debug, Clone, Default)]
struct TrackerAcc {
    frames: u64,
    sightings: u64,
    accepted: u64,
    sq_err_m2: f64,
    id_switches: u64,
    /// Per body (robots, then obstacles): accepted fixes, frames out of view, first such time.
    bodies: Vec<(u64, u64, Option<f64>)>,
}

/// What the metrics need of a robot's reference.
#[derive(Debug, Clone, Copy)]
struct ReferenceFacts {
    length_m: f64,
    end_s: f64,
    goal_m: Vector3<f64>,
    goal_tolerance_m: f64,
}

#[derive(Debug, Clone)]
struct RobotAcc {
    reference: ReferenceFacts,
    sq_err: Vector3<f64>,
    samples: u64,
    path_length_m: f64,
    hold_path_m: f64,
    last_position_m: Vector3<f64>,
    first_goal_entry_s: Option<f64>,
    /// Since when the robot has been within the goal tolerance without leaving it.
    settled_since_s: Option<f64>,
    final_error_m: f64,
    hold_error_m: Option<f64>,
    hold_error_clear_m: Option<f64>,
    hold_dodge_s: f64,
    /// The last control step at which the controller was dodging, s.
    last_avoiding_s: Option<f64>,
    /// The last station-keeping sample, s.
    last_hold_sample_s: Option<f64>,
    sum_sq_dtau_n2: f64,
    dtau_samples: u64,
    effort_ns: f64,
    max_abs_tau_n: f64,
    saturated_steps: u64,
    fallbacks: u64,
    qp_failures: u64,
    qp_solves: u64,
    slack_active_steps: u64,
    solve_us: Vec<f64>,
    max_abs_dtau_n: f64,
    last_command_n: Option<Vector3<f64>>,
}

/// Positions of a pair's bodies (a, b), m.
type PairPositions = ([f64; 3], [f64; 3]);

#[derive(Debug, Clone)]
struct PairAcc {
    a: usize,
    b: usize,
    kind: PairKindLabel,
    radius_sum_m: f64,
    min_distance_m: f64,
    t_min_s: f64,
    touching: bool,
    contacts: u64,
    contact_steps: u64,
    /// Positions of a and b at the minimum distance.
    at_min_m: Option<PairPositions>,
    /// Time and positions of a and b at the first contact.
    first_contact: Option<(f64, Option<PairPositions>)>,
}

/// Accumulates a run's metrics.
#[derive(Debug, Clone)]
pub struct Metrics {
    robot_ids: Vec<String>,
    obstacle_ids: Vec<String>,
    duration_s: f64,
    robots: Vec<RobotAcc>,
    pairs: Vec<PairAcc>,
    wall_touching: Vec<bool>,
    wall_contacts: u64,
    tracker: Option<TrackerAcc>,
}

impl Metrics {
    /// Empty metrics for `model` whose robots follow `references` (one per robot, in order);
    /// pairs are robot–robot (i < j) then robot–obstacle.
    pub fn new(model: &Model, references: &[Reference]) -> Self {
        let robots_m = model.robots();
        let n = robots_m.len();
        let robots = robots_m
            .iter()
            .enumerate()
            .map(|(i, r)| RobotAcc {
                reference: references.get(i).map_or(
                    ReferenceFacts {
                        length_m: 0.0,
                        end_s: f64::INFINITY,
                        goal_m: r.start_m,
                        goal_tolerance_m: r.goal_tolerance_m,
                    },
                    |rf| ReferenceFacts {
                        length_m: rf.length_m(),
                        end_s: rf.end_s(),
                        goal_m: rf.goal_m(),
                        goal_tolerance_m: rf.goal_tolerance_m(),
                    },
                ),
                sq_err: Vector3::zeros(),
                samples: 0,
                path_length_m: 0.0,
                hold_path_m: 0.0,
                last_position_m: r.start_m,
                first_goal_entry_s: None,
                settled_since_s: None,
                final_error_m: 0.0,
                hold_error_m: None,
                hold_error_clear_m: None,
                hold_dodge_s: 0.0,
                last_avoiding_s: None,
                last_hold_sample_s: None,
                sum_sq_dtau_n2: 0.0,
                dtau_samples: 0,
                effort_ns: 0.0,
                max_abs_tau_n: 0.0,
                saturated_steps: 0,
                fallbacks: 0,
                qp_failures: 0,
                qp_solves: 0,
                slack_active_steps: 0,
                solve_us: Vec::new(),
                max_abs_dtau_n: 0.0,
                last_command_n: None,
            })
            .collect();
        let mut pairs = Vec::new();
        for i in 0..n {
            for j in (i + 1)..n {
                pairs.push(PairAcc::new(
                    i,
                    j,
                    PairKindLabel::RobotRobot,
                    robots_m[i].plant.avoidance_radius_m + robots_m[j].plant.avoidance_radius_m,
                ));
            }
        }
        for (i, r) in robots_m.iter().enumerate() {
            for (j, o) in model.obstacles().iter().enumerate() {
                pairs.push(PairAcc::new(
                    i,
                    j,
                    PairKindLabel::RobotObstacle,
                    r.plant.avoidance_radius_m + o.avoidance_radius_m,
                ));
            }
        }
        Self {
            robot_ids: robots_m.iter().map(|r| r.id.clone()).collect(),
            obstacle_ids: model.obstacles().iter().map(|o| o.id.clone()).collect(),
            duration_s: model.duration_s(),
            robots,
            pairs,
            wall_touching: vec![false; n],
            wall_contacts: 0,
            tracker: (model.sensing_mode() == SensingMode::Camera).then(TrackerAcc::default),
        }
    }

    /// A camera frame's outcome against the bodies' true positions (robots, then obstacles);
    /// `in_view[k]` says whether body k was inside the frame.
    pub fn observe_frame(
        &mut self,
        report: &FrameReport,
        truth_m: &[Vector3<f64>],
        in_view: &[bool],
    ) {
        let Some(st) = self.tracker.as_mut() else {
            return;
        };
        st.frames += 1;
        st.bodies.resize(truth_m.len(), (0, 0, None));
        for (k, seen) in in_view.iter().enumerate() {
            if let (false, Some(b)) = (*seen, st.bodies.get_mut(k)) {
                b.1 += 1;
                b.2 = b.2.or(Some(report.t_s));
            }
        }
        for (k, obs) in report
            .robots
            .iter()
            .chain(report.obstacles.iter())
            .enumerate()
        {
            st.sightings += 1;
            let accepted = matches!(
                obs.status,
                ObservationStatus::Accepted | ObservationStatus::Restarted
            );
            if let (true, Some(fix), Some(own)) = (accepted, obs.fix_m, truth_m.get(k)) {
                st.accepted += 1;
                if let Some(b) = st.bodies.get_mut(k) {
                    b.0 += 1;
                }
                let e = (fix - own).xy().norm();
                st.sq_err_m2 += e * e;
                let nearest = truth_m
                    .iter()
                    .enumerate()
                    .min_by(|a, b| (fix - a.1).xy().norm().total_cmp(&(fix - b.1).xy().norm()))
                    .map(|(n, _)| n);
                if nearest != Some(k) {
                    st.id_switches += 1;
                }
            }
        }
    }

    /// The tracker's statistics so far (`camera` mode only).
    pub fn tracker_stats(&self) -> Option<TrackerStats> {
        self.tracker.as_ref().map(|st| TrackerStats {
            frames: st.frames,
            recall: st.accepted as f64 / st.sightings.max(1) as f64,
            rmse_m: (st.sq_err_m2 / st.accepted.max(1) as f64).sqrt(),
            id_switches: st.id_switches,
        })
    }

    /// Each body's tracking (`camera` mode; robots, then obstacles), a frame lasting
    /// `frame_period_s`.
    pub fn body_tracking(&self, frame_period_s: f64) -> Vec<BodyTracking> {
        let Some(st) = &self.tracker else {
            return Vec::new();
        };
        self.robot_ids
            .iter()
            .chain(&self.obstacle_ids)
            .enumerate()
            .map(|(k, id)| {
                let (accepted, out, first) = st.bodies.get(k).copied().unwrap_or_default();
                BodyTracking {
                    id: id.clone(),
                    recall: accepted as f64 / st.frames.max(1) as f64,
                    frames_out_of_view: out,
                    out_of_view_s: out as f64 * frame_period_s,
                    first_out_of_view_t_s: first,
                }
            })
            .collect()
    }

    /// Number of monitored pairs.
    pub fn pair_count(&self) -> usize {
        self.pairs.len()
    }

    /// The (kind, a, b) of pair `k`.
    #[cfg(test)]
    fn pair_bodies(&self, k: usize) -> Option<(PairKindLabel, usize, usize)> {
        self.pairs.get(k).map(|p| (p.kind, p.a, p.b))
    }

    /// Index of the pair (kind, a, b) in the order of [`Metrics::pair_summaries`].
    pub fn pair_index(&self, kind: PairKindLabel, a: usize, b: usize) -> Option<usize> {
        let n = self.robot_ids.len();
        let m = self.obstacle_ids.len();
        match kind {
            PairKindLabel::RobotRobot if a < b && b < n => {
                // Pairs (i, j), i < j, in row order: row a starts after sum_{i<a} (n-1-i).
                Some(a * (2 * n - a - 1) / 2 + (b - a - 1))
            }
            PairKindLabel::RobotObstacle if a < n && b < m => Some(n * (n - 1) / 2 + a * m + b),
            _ => None,
        }
    }

    /// A control-step sample of robot `i` at `t_s`: its position against the reference then.
    pub fn observe_tracking(
        &mut self,
        i: usize,
        t_s: f64,
        position_m: &Vector3<f64>,
        reference_m: &Vector3<f64>,
    ) {
        if let Some(r) = self.robots.get_mut(i) {
            let e = position_m - reference_m;
            r.sq_err += e.component_mul(&e);
            r.samples += 1;
            r.final_error_m = e.norm();
            let goal = &r.reference;
            let to_goal_m = (position_m - goal.goal_m).norm();
            if to_goal_m <= goal.goal_tolerance_m {
                r.first_goal_entry_s.get_or_insert(t_s);
                r.settled_since_s.get_or_insert(t_s);
            } else {
                r.settled_since_s = None;
            }
            // The station-keeping window (a tiny slack absorbs the control clock's rounding).
            if t_s + 1e-9 >= goal.end_s + HOLD_SETTLE_S {
                let worst = |m: Option<f64>| Some(m.map_or(to_goal_m, |m: f64| m.max(to_goal_m)));
                r.hold_error_m = worst(r.hold_error_m);
                let dodging = r
                    .last_avoiding_s
                    .is_some_and(|a| t_s + 1e-9 < a + HOLD_SETTLE_S);
                if dodging {
                    // The time since the previous sample (the window's first sample adds none).
                    r.hold_dodge_s += r.last_hold_sample_s.map_or(0.0, |p| t_s - p);
                } else {
                    r.hold_error_clear_m = worst(r.hold_error_clear_m);
                }
                r.last_hold_sample_s = Some(t_s);
            }
        }
    }

    /// A physics-step sample of robot `i`: its position after the step that ended at `t_s`,
    /// the applied force, saturation.
    pub fn observe_physics(
        &mut self,
        i: usize,
        t_s: f64,
        dt_s: f64,
        position_m: &Vector3<f64>,
        force_n: &Vector3<f64>,
        saturated: bool,
    ) {
        if let Some(r) = self.robots.get_mut(i) {
            let step_m = (position_m - r.last_position_m).norm();
            r.path_length_m += step_m;
            // A step that starts at or after the reference's stop is station keeping.
            if t_s - dt_s + 1e-9 >= r.reference.end_s {
                r.hold_path_m += step_m;
            }
            r.last_position_m = *position_m;
            r.effort_ns += force_n.norm() * dt_s;
            r.max_abs_tau_n = r.max_abs_tau_n.max(force_n.amax());
            if saturated {
                r.saturated_steps += 1;
            }
        }
    }

    /// Robot `i`'s control step at `t_s`: its output (after sanitising) and the command it sent.
    pub fn observe_control(&mut self, i: usize, t_s: f64, output: &ControlOutput) {
        if let Some(r) = self.robots.get_mut(i) {
            if output.avoiding {
                r.last_avoiding_s = Some(t_s);
            }
            if matches!(output.status, ControlStatus::Fallback(_)) {
                r.fallbacks += 1;
            }
            if output.qp_failed {
                r.qp_failures += 1;
            }
            if output.slack_active {
                r.slack_active_steps += 1;
            }
            if let Some(us) = output.solve_us {
                r.solve_us.push(us);
            }
            if output.solve_us.is_some() || output.qp_failed {
                r.qp_solves += 1;
            }
            let f = output.command.force_n;
            if let Some(last) = r.last_command_n {
                r.max_abs_dtau_n = r.max_abs_dtau_n.max((f - last).amax());
                r.sum_sq_dtau_n2 += (f - last).norm_squared();
                r.dtau_samples += 1;
            }
            r.last_command_n = Some(f);
        }
    }

    /// A physics-step sample of pair `k` with the positions of its bodies (a, b), m, which are
    /// kept at the minimum distance and at the first contact.
    pub fn observe_pair_at(
        &mut self,
        k: usize,
        t_s: f64,
        centre_distance_m: f64,
        touching: bool,
        positions_m: Option<(&Vector3<f64>, &Vector3<f64>)>,
    ) {
        let arrays = positions_m.map(|(a, b)| ([a.x, a.y, a.z], [b.x, b.y, b.z]));
        if let Some(p) = self.pairs.get_mut(k) {
            if centre_distance_m < p.min_distance_m {
                p.min_distance_m = centre_distance_m;
                p.t_min_s = t_s;
                p.at_min_m = arrays;
            }
            if touching {
                p.contact_steps += 1;
                if !p.touching {
                    p.contacts += 1;
                }
                if p.first_contact.is_none() {
                    p.first_contact = Some((t_s, arrays));
                }
            }
            p.touching = touching;
        }
    }

    /// A physics-step sample of whether robot `i` touches a wall or the floor.
    pub fn observe_wall(&mut self, i: usize, touching: bool) {
        if let Some(w) = self.wall_touching.get_mut(i) {
            if touching && !*w {
                self.wall_contacts += 1;
            }
            *w = touching;
        }
    }

    /// Robot-wall contact onsets so far.
    pub fn wall_contacts(&self) -> u64 {
        self.wall_contacts
    }

    /// Per-robot summaries.
    pub fn robot_summaries(&self) -> Vec<RobotSummary> {
        self.robots
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let n = r.samples.max(1) as f64;
                let mse = r.sq_err / n;
                let reference = &r.reference;
                let stops = reference.end_s < self.duration_s;
                RobotSummary {
                    id: self.robot_ids[i].clone(),
                    tracking_rmse_m: (mse.x + mse.y + mse.z).sqrt(),
                    tracking_mse_m2: mse.into(),
                    path_length_m: r.path_length_m,
                    reference_length_m: reference.length_m,
                    reference_end_s: stops.then_some(reference.end_s),
                    time_to_goal_s: r.settled_since_s,
                    first_goal_entry_s: r.first_goal_entry_s,
                    final_error_m: r.final_error_m,
                    hold_path_m: r.hold_path_m,
                    hold_error_m: r.hold_error_m,
                    hold_error_clear_m: r.hold_error_clear_m,
                    hold_dodge_s: r.hold_dodge_s,
                    control_effort_ns: r.effort_ns,
                    max_abs_tau_n: r.max_abs_tau_n,
                    saturated_steps: r.saturated_steps,
                    max_abs_dtau_n: r.max_abs_dtau_n,
                    rms_dtau_n: (r.sum_sq_dtau_n2 / r.dtau_samples.max(1) as f64).sqrt(),
                    path_excess_ratio: (reference.length_m > 0.0)
                        .then(|| (r.path_length_m - r.hold_path_m) / reference.length_m - 1.0),
                    slack_active_steps: r.slack_active_steps,
                    qp: QpSummary {
                        solves: r.qp_solves,
                        failures: r.qp_failures,
                        fallbacks: r.fallbacks,
                        p50_us: quantile(&r.solve_us, 0.5),
                        p99_us: quantile(&r.solve_us, 0.99),
                    },
                }
            })
            .collect()
    }

    /// Per-pair summaries: every pair when there are at most [`ALL_PAIRS_MAX`]; else (a swarm)
    /// every pair that touched or came within [`PAIR_RANGE_M`] of clearance, and the
    /// [`WORST_PAIRS`] of smallest minimum clearance, in pair order.
    pub fn pair_summaries(&self) -> Vec<PairSummary> {
        let keep = self.listed_pairs();
        self.pairs
            .iter()
            .zip(keep)
            .filter(|(_, keep)| *keep)
            .map(|(p, _)| PairSummary {
                a: self.robot_ids[p.a].clone(),
                b: match p.kind {
                    PairKindLabel::RobotRobot => self.robot_ids[p.b].clone(),
                    PairKindLabel::RobotObstacle => self.obstacle_ids[p.b].clone(),
                },
                kind: p.kind,
                min_distance_m: p.min_distance_m,
                min_clearance_m: p.min_distance_m - p.radius_sum_m,
                t_min_s: p.t_min_s,
                contacts: p.contacts,
                contact_steps: p.contact_steps,
                a_at_min_m: p.at_min_m.map(|x| x.0),
                b_at_min_m: p.at_min_m.map(|x| x.1),
                first_contact_s: p.first_contact.map(|x| x.0),
                a_at_first_contact_m: p.first_contact.and_then(|x| x.1).map(|x| x.0),
                b_at_first_contact_m: p.first_contact.and_then(|x| x.1).map(|x| x.1),
            })
            .collect()
    }

    /// Which pairs [`Metrics::pair_summaries`] lists, by pair index.
    fn listed_pairs(&self) -> Vec<bool> {
        let clearance = |p: &PairAcc| p.min_distance_m - p.radius_sum_m;
        if self.pairs.len() <= ALL_PAIRS_MAX {
            return vec![true; self.pairs.len()];
        }
        let mut keep: Vec<bool> = self
            .pairs
            .iter()
            .map(|p| p.contacts > 0 || clearance(p) <= PAIR_RANGE_M)
            .collect();
        let mut order: Vec<usize> = (0..self.pairs.len())
            .filter(|&k| clearance(&self.pairs[k]).is_finite())
            .collect();
        order.sort_by(|&a, &b| {
            clearance(&self.pairs[a])
                .total_cmp(&clearance(&self.pairs[b]))
                .then(a.cmp(&b))
        });
        for k in order.into_iter().take(WORST_PAIRS) {
            keep[k] = true;
        }
        keep
    }

    /// Total physical contacts over all pairs (walls excluded).
    pub fn total_contacts(&self) -> u64 {
        self.pairs.iter().map(|p| p.contacts).sum()
    }

    /// Minimum clearance over all pairs, m (None without pairs, or, in a swarm, when no pair
    /// came within [`PAIR_RANGE_M`]).
    pub fn min_clearance_m(&self) -> Option<f64> {
        self.pairs
            .iter()
            .map(|p| p.min_distance_m - p.radius_sum_m)
            .filter(|c| c.is_finite() || self.pairs.len() <= ALL_PAIRS_MAX)
            .reduce(f64::min)
    }
}

impl PairAcc {
    fn new(a: usize, b: usize, kind: PairKindLabel, radius_sum_m: f64) -> Self {
        Self {
            a,
            b,
            kind,
            radius_sum_m,
            min_distance_m: f64::INFINITY,
            t_min_s: 0.0,
            touching: false,
            contacts: 0,
            contact_steps: 0,
            at_min_m: None,
            first_contact: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two robots 2 m apart in open water, then the bodies in `more` (TOML), for the pair tests.
    fn open_water_with(more: &str) -> Model {
        let text = r#"
            name = "t"
            duration_s = 1.0
            [pool]
            kind = "open"
            [[robots]]
            start_m = [0.0, 0.0, -0.3]
            [[robots]]
            start_m = [2.0, 0.0, -0.3]
        "#;
        Model::from_toml(&format!("{text}{more}"), "t.toml", &[]).unwrap()
    }

    fn two_robots_in_open_water() -> Model {
        open_water_with("")
    }

    #[test]
    fn pair_index_matches_the_summary_order() {
        let s = open_water_with(
            r#"
            [[robots]]
            start_m = [4.0, 0.0, -0.3]
            [[robots]]
            start_m = [6.0, 0.0, -0.3]
            [[obstacles]]
            radius_m = 0.1
            path = { start_m = [0.0, 5.0, -0.3], end_m = [1.0, 5.0, -0.3], speed_mps = 0.1 }
            [[obstacles]]
            radius_m = 0.1
            path = { start_m = [3.0, 5.0, -0.3], end_m = [4.0, 5.0, -0.3], speed_mps = 0.1 }
        "#,
        );
        let m = Metrics::new(&s, &[]);
        assert_eq!(m.pair_count(), 6 + 8);
        for k in 0..m.pair_count() {
            let (kind, a, b) = m.pair_bodies(k).unwrap();
            assert_eq!(m.pair_index(kind, a, b), Some(k));
        }
        assert_eq!(m.pair_index(PairKindLabel::RobotRobot, 2, 1), None);
        assert_eq!(m.pair_index(PairKindLabel::RobotObstacle, 0, 2), None);
    }

    #[test]
    fn contacts_count_onsets_and_minimum_distance_keeps_its_time() {
        let mut m = Metrics::new(&two_robots_in_open_water(), &[]);
        for (k, (d, touch)) in [
            (1.0, false),
            (0.3, true),
            (0.29, true),
            (0.5, false),
            (0.3, true),
        ]
        .into_iter()
        .enumerate()
        {
            m.observe_pair_at(0, k as f64, d, touch, None);
        }
        let p = &m.pair_summaries()[0];
        assert_eq!(p.contacts, 2);
        assert_eq!(p.contact_steps, 3);
        assert_eq!(p.min_distance_m, 0.29);
        assert_eq!(p.t_min_s, 2.0);
        assert!((p.min_clearance_m - (0.29 - 0.6)).abs() < 1e-12);
        assert_eq!(m.total_contacts(), 2);
        assert_eq!(p.first_contact_s, Some(1.0));
        assert_eq!(p.a_at_min_m, None);
    }

    /// One robot in open water on a 1 m line at 0.1 m/s (it stops at 10 s), run `duration_s`.
    fn one_robot_on_a_1_m_line(duration_s: f64) -> Model {
        Model::from_toml(
            &format!(
                r#"
                name = "t"
                duration_s = {duration_s:?}
                [pool]
                kind = "open"
                [[robots]]
                start_m = [0.0, 0.0, -0.3]
                reference = {{ kind = "line", end_m = [1.0, 0.0, -0.3], speed_mps = 0.1 }}
                "#
            ),
            "t.toml",
            &[],
        )
        .unwrap()
    }

    #[test]
    fn goal_time_is_settle_and_stay_and_motion_after_the_stop_is_hold_path() {
        // One robot on a 1 m line at 0.1 m/s (stops at 10 s), run 20 s, tolerance 5 cm.
        let model = one_robot_on_a_1_m_line(20.0);
        let refs = Reference::for_model(&model);
        let mut m = Metrics::new(&model, &refs);
        let goal: Vector3<f64> = Vector3::new(1.0, 0.0, -0.3);
        // x(t): on the reference until 9 s, overshoots to 1.10 m by 12 s, back at 1.01 m from 14 s.
        let x_at = |t: f64| match t {
            t if t <= 9.0 => 0.1 * t,
            t if t <= 12.0 => 0.9 + 0.2 * (t - 9.0) / 3.0,
            t if t <= 14.0 => 1.1 - 0.09 * (t - 12.0) / 2.0,
            _ => 1.01,
        };
        for k in 0..200 {
            let t = k as f64 * 0.1;
            let p = Vector3::new(x_at(t), 0.0, -0.3);
            let r = refs[0].sample(t).0;
            m.observe_tracking(0, t, &p, &r);
            let next = Vector3::new(x_at(t + 0.1), 0.0, -0.3);
            m.observe_physics(0, t + 0.1, 0.1, &next, &Vector3::zeros(), false);
        }
        let r = &m.robot_summaries()[0];
        // First within 5 cm at 9.8 s (x = 0.953), left at ~10.6 s, back to stay at ~13.0 s.
        assert!((r.first_goal_entry_s.unwrap() - 9.8).abs() < 1e-9, "{r:?}");
        let settled = r.time_to_goal_s.unwrap();
        assert!(settled > 12.5 && settled < 13.5, "{settled}");
        assert_eq!(r.reference_end_s, Some(10.0));
        // Path: 0.9 m to 9 s, then 0.2 out and 0.09 back; x(10 s) = 0.9667 m before the stop.
        let before = 0.9 + 0.2 / 3.0;
        assert!((r.path_length_m - 1.19).abs() < 1e-6, "{}", r.path_length_m);
        assert!(
            (r.hold_path_m - (1.19 - before)).abs() < 1e-6,
            "{}",
            r.hold_path_m
        );
        assert!((r.path_excess_ratio.unwrap() - (before - 1.0)).abs() < 1e-6);
        // The hold window opens 5 s after the stop (15 s): 1 cm off from then on.
        assert!((r.hold_error_m.unwrap() - 0.01).abs() < 1e-9);
        assert!((r.final_error_m - (goal - Vector3::new(1.01, 0.0, -0.3)).norm()).abs() < 1e-9);
    }

    #[test]
    fn station_keeping_clear_of_obstacles_leaves_out_each_dodge_and_the_return_after_it() {
        // A 1 m line stopping at 10 s, run 40 s: at its goal but for a dodge 8 cm aside that
        // the controller reports from 24 s to 26 s, back at the goal at 28 s.
        let model = one_robot_on_a_1_m_line(40.0);
        let refs = Reference::for_model(&model);
        let mut m = Metrics::new(&model, &refs);
        let aside_m = |t: f64| match t {
            t if (24.0..26.0).contains(&t) => 0.08 * (t - 23.9).min(1.0),
            t if (26.0..28.0).contains(&t) => 0.08 * (28.0 - t) / 2.0,
            t if t >= 28.0 => 0.004,
            _ => 0.002,
        };
        for k in 0..400 {
            let t = k as f64 * 0.1;
            let out = ControlOutput {
                avoiding: (24.0..26.0).contains(&t),
                ..ControlOutput::from_command(crate::control::Command::default())
            };
            m.observe_control(0, t, &out);
            let r = refs[0].sample(t).0;
            let p = if t < 10.0 {
                r
            } else {
                Vector3::new(1.0, aside_m(t), -0.3)
            };
            m.observe_tracking(0, t, &p, &r);
        }
        let r = &m.robot_summaries()[0];
        // All of the window (from 15 s) counts in hold_error_m: the dodge's 8 cm.
        assert!((r.hold_error_m.unwrap() - 0.08).abs() < 1e-9, "{r:?}");
        // Left out: 24 s to 5 s after the last dodging step (25.9 s), so back in at 30.9 s.
        assert!(
            (r.hold_error_clear_m.unwrap() - 0.004).abs() < 1e-9,
            "{r:?}"
        );
        assert!((r.hold_dodge_s - 6.9).abs() < 1e-6, "{}", r.hold_dodge_s);
    }

    #[test]
    fn positions_are_kept_at_the_minimum_and_the_first_contact() {
        let mut m = Metrics::new(&two_robots_in_open_water(), &[]);
        let a = Vector3::new(0.0, 0.0, -0.3);
        for (k, (x, touch)) in [(1.0, false), (0.3, true), (0.25, true), (0.6, false)]
            .into_iter()
            .enumerate()
        {
            let b = Vector3::new(x, 0.0, -0.3);
            m.observe_pair_at(0, 0.1 * k as f64, x, touch, Some((&a, &b)));
        }
        let p = &m.pair_summaries()[0];
        assert_eq!(p.first_contact_s, Some(0.1));
        assert_eq!(p.b_at_first_contact_m, Some([0.3, 0.0, -0.3]));
        assert_eq!(p.a_at_first_contact_m, Some([0.0, 0.0, -0.3]));
        assert_eq!(p.b_at_min_m, Some([0.25, 0.0, -0.3]));
        assert!((p.t_min_s - 0.2).abs() < 1e-12);
    }
}

#[cfg(test)]
mod quantile_tests {
    use super::quantile;

    #[test]
    fn nearest_rank_quantiles() {
        let v: Vec<f64> = (1..=100).rev().map(f64::from).collect();
        assert_eq!(quantile(&v, 0.5), Some(50.0));
        assert_eq!(quantile(&v, 0.99), Some(99.0));
        assert_eq!(quantile(&v, 1.0), Some(100.0));
        assert_eq!(quantile(&[3.0], 0.99), Some(3.0));
        assert_eq!(quantile(&[], 0.5), None);
    }
}

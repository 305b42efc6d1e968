//! Plain CDR, as ROS 2 serialises messages: little-endian XCDR1 with the encapsulation header
//! `00 01 00 00`, every primitive aligned to its size (8 for `float64`) from the end of the
//! header; and the encoders of the messages the log writes.

use nalgebra::{UnitQuaternion, Vector3};

use super::WORLD_FRAME;
use crate::output::{EstimateRow, TrajectoryRow};

/// A little-endian plain-CDR buffer, starting with the encapsulation header.
#[derive(Debug, Clone)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    /// An empty message: just the header `00 01 00 00` (CDR_LE).
    pub fn new() -> Self {
        Self {
            buf: vec![0x00, 0x01, 0x00, 0x00],
        }
    }
    /// Pad so the next write is aligned to `n` bytes from the end of the header.
    fn align(&mut self, n: usize) {
        while !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }
    /// `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// `bool`.
    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }
    /// `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// `string`: length with the terminating NUL, bytes, NUL.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    /// `uint8[]`.
    pub fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.buf.extend_from_slice(b);
    }
    /// `float64[]` (with its length).
    pub fn f64_seq(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        self.f64_array(v);
    }
    /// `float64[N]` (no length).
    pub fn f64_array(&mut self, v: &[f64]) {
        for &x in v {
            self.f64(x);
        }
    }
    /// `builtin_interfaces/Time` from ns.
    pub fn time(&mut self, t_ns: u64) {
        self.i32((t_ns / 1_000_000_000) as i32);
        self.u32((t_ns % 1_000_000_000) as u32);
    }
    /// `std_msgs/Header`.
    pub fn header(&mut self, t_ns: u64, frame_id: &str) {
        self.time(t_ns);
        self.string(frame_id);
    }
    /// `geometry_msgs/Vector3` or `Point`.
    pub fn vec3(&mut self, v: &Vector3<f64>) {
        self.f64_array(v.as_slice());
    }
    /// `geometry_msgs/Quaternion` (x, y, z, w).
    pub fn quat(&mut self, q: &UnitQuaternion<f64>) {
        self.f64_array(&[q.i, q.j, q.k, q.w]);
    }
    /// The bytes.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

fn yaw_quat(yaw_rad: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_rad)
}

/// `nav_msgs/Odometry` of a body: pose in `world`, twist in the body frame (REP 105).
pub fn odometry_cdr(r: &TrajectoryRow, yaw_rate_radps: f64) -> Vec<u8> {
    let q = yaw_quat(r.yaw_rad);
    let v_body = q.inverse() * r.velocity_mps;
    let mut c = CdrWriter::new();
    c.header(r.t_ns(), WORLD_FRAME);
    c.string(&r.id);
    c.vec3(&r.position_m);
    c.quat(&q);
    c.f64_array(&[0.0; 36]);
    c.vec3(&v_body);
    c.vec3(&Vector3::new(0.0, 0.0, yaw_rate_radps));
    c.f64_array(&[0.0; 36]);
    c.finish()
}

/// `nav_msgs/Odometry` of what the controllers saw of a body (`row.id` its ROS 2 name): pose
/// and twist both in `world` (`child_frame_id` is `world`: the estimate's velocity is a world
/// velocity), with the filter's covariance where there is one (`camera` mode): pose x, y, z
/// variances on the diagonal, the plan velocity's 2 × 2 covariance from the speed and course
/// variances by the Jacobian of (v cos θ, v sin θ). Unknown entries are 0, as ROS has it.
pub fn estimate_odometry_cdr(row: &EstimateRow) -> Vec<u8> {
    let yaw = row.est_yaw_rad.unwrap_or(0.0);
    let mut pose_cov = [0.0; 36];
    let mut twist_cov = [0.0; 36];
    if let Some(v) = row.variance {
        pose_cov[0] = v.x_m2;
        pose_cov[7] = v.y_m2;
        pose_cov[14] = v.z_m2.unwrap_or(0.0);
        let speed = row.est_velocity_mps.xy().norm();
        let (s, c) = if speed > 0.0 {
            (
                row.est_velocity_mps.y / speed,
                row.est_velocity_mps.x / speed,
            )
        } else {
            (0.0, 1.0)
        };
        let vv = speed * speed * v.course_rad2;
        twist_cov[0] = c * c * v.speed_m2ps2 + s * s * vv;
        twist_cov[7] = s * s * v.speed_m2ps2 + c * c * vv;
        twist_cov[1] = c * s * (v.speed_m2ps2 - vv);
        twist_cov[6] = twist_cov[1];
    }
    let mut c = CdrWriter::new();
    c.header(row.t_ns(), WORLD_FRAME);
    c.string(WORLD_FRAME);
    c.vec3(&row.est_position_m);
    c.quat(&yaw_quat(yaw));
    c.f64_array(&pose_cov);
    c.vec3(&row.est_velocity_mps);
    c.vec3(&Vector3::zeros());
    c.f64_array(&twist_cov);
    c.finish()
}

fn transform_stamped(c: &mut CdrWriter, r: &TrajectoryRow) {
    c.header(r.t_ns(), WORLD_FRAME);
    c.string(&r.id);
    c.vec3(&r.position_m);
    c.quat(&yaw_quat(r.yaw_rad));
}

/// `tf2_msgs/TFMessage`: `world` → each body.
pub fn tf_cdr(rows: &[&TrajectoryRow]) -> Vec<u8> {
    let mut c = CdrWriter::new();
    c.u32(rows.len() as u32);
    for r in rows {
        transform_stamped(&mut c, r);
    }
    c.finish()
}

/// `rosgraph_msgs/Clock`.
pub fn clock_cdr(t_ns: u64) -> Vec<u8> {
    let mut c = CdrWriter::new();
    c.time(t_ns);
    c.finish()
}

/// `geometry_msgs/WrenchStamped`: the commanded force in `world`, no torque.
pub fn wrench_stamped_cdr(t_ns: u64, force_n: &Vector3<f64>) -> Vec<u8> {
    let mut c = CdrWriter::new();
    c.header(t_ns, WORLD_FRAME);
    c.vec3(force_n);
    c.vec3(&Vector3::zeros());
    c.finish()
}

/// `geometry_msgs/PointStamped` in `world`.
pub fn point_stamped_cdr(t_ns: u64, p_m: &Vector3<f64>) -> Vec<u8> {
    let mut c = CdrWriter::new();
    c.header(t_ns, WORLD_FRAME);
    c.vec3(p_m);
    c.finish()
}

/// `geometry_msgs/PoseStamped` of a body in `world`.
pub fn pose_stamped_cdr(r: &TrajectoryRow) -> Vec<u8> {
    let mut c = CdrWriter::new();
    c.header(r.t_ns(), WORLD_FRAME);
    c.vec3(&r.position_m);
    c.quat(&yaw_quat(r.yaw_rad));
    c.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_aligns_doubles_to_eight_after_the_header() {
        let mut c = CdrWriter::new();
        c.time(1_500_000_000); // 8 bytes
        c.string("ab"); // 4 + 3 = 7 bytes: at 15
        c.f64(1.0); // padded to 16
        let b = c.finish();
        assert_eq!(&b[..4], &[0, 1, 0, 0]);
        assert_eq!(&b[4..8], &1i32.to_le_bytes());
        assert_eq!(&b[8..12], &500_000_000u32.to_le_bytes());
        assert_eq!(&b[12..16], &3u32.to_le_bytes());
        assert_eq!(&b[16..19], b"ab\0");
        assert_eq!(b[19], 0);
        assert_eq!(&b[20..28], &1.0f64.to_le_bytes());
        assert_eq!(b.len(), 28);
    }
}

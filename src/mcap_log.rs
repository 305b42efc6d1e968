//! `run.mcap`: a run's output folder as an MCAP log (ROS 2 profile, CDR messages, `ros2msg`
//! schemas) that opens in Foxglove and `ros2 bag`.
//!
//! Read from `trajectory.csv` (one row per body per control step), at the simulated time stamps
//! (log time = publish time = header stamp = sim time, ns):
//!
//! | topic | type | per |
//! |---|---|---|
//! | `/clock` | `rosgraph_msgs/msg/Clock` | control step |
//! | `/tf` | `tf2_msgs/msg/TFMessage` (`world` → body) | control step |
//! | `/<robot>/odom` | `nav_msgs/msg/Odometry` | robot row |
//! | `/<robot>/cmd_wrench` | `geometry_msgs/msg/WrenchStamped` | robot row with a command |
//! | `/<robot>/reference` | `geometry_msgs/msg/PointStamped` | robot row with a reference |
//! | `/<obstacle>/pose` | `geometry_msgs/msg/PoseStamped` | obstacle row |
//! | `/camera/image/compressed` | `sensor_msgs/msg/CompressedImage` | frame (if `frames/`) |
//! | `/camera/camera_info` | `sensor_msgs/msg/CameraInfo` | frame (if `frames/`) |
//! | `/<body>/camera_fix` | `geometry_msgs/msg/PointStamped` | accepted fix (if `tracker.csv`) |
//!
//! Odometry follows REP 105: pose in `world`, twist in the body frame (`child_frame_id`), i.e.
//! the world velocity rotated by −yaw; the yaw rate is the backward difference of the logged yaw.
//! The CDR is written by hand: little-endian plain CDR (XCDR1) with the encapsulation header
//! `00 01 00 00`, every primitive aligned to its size (8 for `float64`) from the end of the header.

use std::collections::BTreeMap;
use std::fs;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use nalgebra::{UnitQuaternion, Vector3};

use crate::output::TRAJECTORY_HEADER;

/// Why `run.mcap` could not be written.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    /// A file of the output folder could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// `trajectory.csv` (or a frame's ground truth) is not as expected.
    #[error("{path}:{line}: {reason}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line (0: the whole file).
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// The MCAP writer failed.
    #[error("writing MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> McapError + '_ {
    move |source| McapError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Frame of the world (the pool) in every stamped message.
pub const WORLD_FRAME: &str = "world";
/// Frame of the camera's images.
pub const CAMERA_FRAME: &str = "camera";

/// One row of `trajectory.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryRecord {
    /// Simulated time, s.
    pub t_s: f64,
    /// Simulated time, ns (from the printed `t_s`).
    pub t_ns: u64,
    /// Body id.
    pub id: String,
    /// `robot` or `obstacle`.
    pub kind: String,
    /// Position in the world, m.
    pub position_m: Vector3<f64>,
    /// Velocity in the world, m/s.
    pub velocity_mps: Vector3<f64>,
    /// Yaw, rad.
    pub yaw_rad: f64,
    /// Reference position, m (robots).
    pub reference_m: Option<Vector3<f64>>,
    /// Commanded force in the world, N (robots).
    pub command_n: Option<Vector3<f64>>,
}

/// Read `trajectory.csv` (columns by name, after [`TRAJECTORY_HEADER`]).
pub fn read_trajectory(path: &Path) -> Result<Vec<TrajectoryRecord>, McapError> {
    let text = fs::read_to_string(path).map_err(io_err(path))?;
    let parse_err = |line: usize, reason: String| McapError::Parse {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| parse_err(1, "empty file".into()))?
        .split(',')
        .collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| parse_err(1, format!("no column `{name}`")))
    };
    let mut idx = BTreeMap::new();
    for name in TRAJECTORY_HEADER.split(',') {
        if name.starts_with("current_") {
            continue; // not logged
        }
        idx.insert(name, col(name)?);
    }
    let mut out = Vec::new();
    for (n, line) in lines.enumerate() {
        let line_no = n + 2;
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split(',').collect();
        let cell = |name: &str| -> &str {
            idx.get(name)
                .and_then(|&i| cells.get(i))
                .map_or("", |c| c.trim())
        };
        let num = |name: &str| -> Result<f64, McapError> {
            cell(name).parse::<f64>().map_err(|_| {
                parse_err(line_no, format!("`{name}`: not a number: `{}`", cell(name)))
            })
        };
        let vec3 = |p: &str, suffix: &str| -> Result<Option<Vector3<f64>>, McapError> {
            let names = [
                format!("{p}x{suffix}"),
                format!("{p}y{suffix}"),
                format!("{p}z{suffix}"),
            ];
            if names.iter().all(|n| cell(n).is_empty()) {
                return Ok(None);
            }
            Ok(Some(Vector3::new(
                num(&names[0])?,
                num(&names[1])?,
                num(&names[2])?,
            )))
        };
        let t_s = num("t_s")?;
        if !(t_s.is_finite() && t_s >= 0.0) {
            return Err(parse_err(line_no, format!("bad time {t_s}")));
        }
        let required = |v: Option<Vector3<f64>>, what: &str| {
            v.ok_or_else(|| parse_err(line_no, format!("no {what}")))
        };
        out.push(TrajectoryRecord {
            t_s,
            t_ns: (t_s * 1e9).round() as u64,
            id: cell("id").to_string(),
            kind: cell("kind").to_string(),
            position_m: required(vec3("", "_m")?, "position")?,
            velocity_mps: required(vec3("v", "_mps")?, "velocity")?,
            yaw_rad: num("yaw_rad")?,
            reference_m: vec3("ref_", "_m")?,
            command_n: vec3("f", "_n")?,
        });
    }
    Ok(out)
}

/// One accepted camera fix of `tracker.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraFix {
    /// Time of the frame, ns.
    pub t_ns: u64,
    /// Body id.
    pub id: String,
    /// The fix (world), m.
    pub fix_m: Vector3<f64>,
}

/// The accepted (and restarting) fixes of `tracker.csv` (see [`crate::output::TRACKER_HEADER`]).
pub fn read_camera_fixes(path: &Path) -> Result<Vec<CameraFix>, McapError> {
    let text = fs::read_to_string(path).map_err(io_err(path))?;
    let bad = |line: usize, reason: String| McapError::Parse {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| bad(1, format!("no column `{name}`")))
    };
    let (t, id, status) = (col("t_s")?, col("id")?, col("status")?);
    let xyz = [col("fix_x_m")?, col("fix_y_m")?, col("fix_z_m")?];
    let mut out = Vec::new();
    for (n, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        let cell = |i: usize| cells.get(i).map_or("", |c| c.trim());
        if !matches!(cell(status), "accepted" | "restarted") {
            continue;
        }
        let num = |i: usize| {
            cell(i)
                .parse::<f64>()
                .map_err(|_| bad(n + 2, format!("not a number: `{}`", cell(i))))
        };
        let t_s = num(t)?;
        out.push(CameraFix {
            t_ns: (t_s.max(0.0) * 1e9).round() as u64,
            id: cell(id).to_string(),
            fix_m: Vector3::new(num(xyz[0])?, num(xyz[1])?, num(xyz[2])?),
        });
    }
    Ok(out)
}

// ---------------------------------------------------------------------------------------------
// CDR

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
        while (self.buf.len() - 4) % n != 0 {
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

// ---------------------------------------------------------------------------------------------
// Schemas (ros2msg: top-level definition, then each dependency after an 80-`=` line and
// `MSG: pkg/msg/Type`). Field types are fully qualified so no parser has to resolve names.

const TIME: (&str, &str) = ("builtin_interfaces/msg/Time", "int32 sec\nuint32 nanosec\n");
const HEADER: (&str, &str) = (
    "std_msgs/msg/Header",
    "builtin_interfaces/Time stamp\nstring frame_id\n",
);
const VECTOR3: (&str, &str) = (
    "geometry_msgs/msg/Vector3",
    "float64 x\nfloat64 y\nfloat64 z\n",
);
const POINT: (&str, &str) = (
    "geometry_msgs/msg/Point",
    "float64 x\nfloat64 y\nfloat64 z\n",
);
const QUATERNION: (&str, &str) = (
    "geometry_msgs/msg/Quaternion",
    "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
);
const POSE: (&str, &str) = (
    "geometry_msgs/msg/Pose",
    "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
);
const POSE_COV: (&str, &str) = (
    "geometry_msgs/msg/PoseWithCovariance",
    "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
);
const TWIST: (&str, &str) = (
    "geometry_msgs/msg/Twist",
    "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
);
const TWIST_COV: (&str, &str) = (
    "geometry_msgs/msg/TwistWithCovariance",
    "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
);
const TRANSFORM: (&str, &str) = (
    "geometry_msgs/msg/Transform",
    "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
);
const TRANSFORM_STAMPED: (&str, &str) = (
    "geometry_msgs/msg/TransformStamped",
    "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
);
const WRENCH: (&str, &str) = (
    "geometry_msgs/msg/Wrench",
    "geometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque\n",
);
const ROI: (&str, &str) = (
    "sensor_msgs/msg/RegionOfInterest",
    "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
);

/// A message type: its name and its complete `ros2msg` definition.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MessageSchema {
    /// `pkg/msg/Type`.
    pub name: &'static str,
    /// The `ros2msg` text with its dependencies.
    pub text: String,
}

fn schema(name: &'static str, definition: &str, deps: &[(&str, &str)]) -> MessageSchema {
    let mut text = definition.to_string();
    for (dep, def) in deps {
        text.push_str(&"=".repeat(80));
        text.push_str("\nMSG: ");
        text.push_str(dep);
        text.push('\n');
        text.push_str(def);
    }
    MessageSchema { name, text }
}

/// `rosgraph_msgs/msg/Clock`.
pub fn clock_schema() -> MessageSchema {
    schema(
        "rosgraph_msgs/msg/Clock",
        "builtin_interfaces/Time clock\n",
        &[TIME],
    )
}

/// `tf2_msgs/msg/TFMessage`.
pub fn tf_schema() -> MessageSchema {
    schema(
        "tf2_msgs/msg/TFMessage",
        "geometry_msgs/TransformStamped[] transforms\n",
        &[
            TRANSFORM_STAMPED,
            HEADER,
            TIME,
            TRANSFORM,
            VECTOR3,
            QUATERNION,
        ],
    )
}

/// `nav_msgs/msg/Odometry`.
pub fn odometry_schema() -> MessageSchema {
    schema(
        "nav_msgs/msg/Odometry",
        "std_msgs/Header header\nstring child_frame_id\n\
         geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
        &[
            HEADER, TIME, POSE_COV, POSE, POINT, QUATERNION, TWIST_COV, TWIST, VECTOR3,
        ],
    )
}

/// `geometry_msgs/msg/WrenchStamped`.
pub fn wrench_stamped_schema() -> MessageSchema {
    schema(
        "geometry_msgs/msg/WrenchStamped",
        "std_msgs/Header header\ngeometry_msgs/Wrench wrench\n",
        &[HEADER, TIME, WRENCH, VECTOR3],
    )
}

/// `geometry_msgs/msg/PointStamped`.
pub fn point_stamped_schema() -> MessageSchema {
    schema(
        "geometry_msgs/msg/PointStamped",
        "std_msgs/Header header\ngeometry_msgs/Point point\n",
        &[HEADER, TIME, POINT],
    )
}

/// `geometry_msgs/msg/PoseStamped`.
pub fn pose_stamped_schema() -> MessageSchema {
    schema(
        "geometry_msgs/msg/PoseStamped",
        "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
        &[HEADER, TIME, POSE, POINT, QUATERNION],
    )
}

/// `sensor_msgs/msg/CompressedImage`.
pub fn compressed_image_schema() -> MessageSchema {
    schema(
        "sensor_msgs/msg/CompressedImage",
        "std_msgs/Header header\nstring format\nuint8[] data\n",
        &[HEADER, TIME],
    )
}

/// `sensor_msgs/msg/CameraInfo`.
pub fn camera_info_schema() -> MessageSchema {
    schema(
        "sensor_msgs/msg/CameraInfo",
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n\
         float64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\n\
         uint32 binning_y\nsensor_msgs/RegionOfInterest roi\n",
        &[HEADER, TIME, ROI],
    )
}

// ---------------------------------------------------------------------------------------------
// Messages

fn yaw_quat(yaw_rad: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_rad)
}

/// `nav_msgs/Odometry` of a body: pose in `world`, twist in the body frame (REP 105).
pub fn odometry_cdr(r: &TrajectoryRecord, yaw_rate_radps: f64) -> Vec<u8> {
    let q = yaw_quat(r.yaw_rad);
    let v_body = q.inverse() * r.velocity_mps;
    let mut c = CdrWriter::new();
    c.header(r.t_ns, WORLD_FRAME);
    c.string(&r.id);
    c.vec3(&r.position_m);
    c.quat(&q);
    c.f64_array(&[0.0; 36]);
    c.vec3(&v_body);
    c.vec3(&Vector3::new(0.0, 0.0, yaw_rate_radps));
    c.f64_array(&[0.0; 36]);
    c.finish()
}

fn transform_stamped(c: &mut CdrWriter, r: &TrajectoryRecord) {
    c.header(r.t_ns, WORLD_FRAME);
    c.string(&r.id);
    c.vec3(&r.position_m);
    c.quat(&yaw_quat(r.yaw_rad));
}

/// `tf2_msgs/TFMessage`: `world` → each body.
pub fn tf_cdr(rows: &[&TrajectoryRecord]) -> Vec<u8> {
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
pub fn pose_stamped_cdr(r: &TrajectoryRecord) -> Vec<u8> {
    let mut c = CdrWriter::new();
    c.header(r.t_ns, WORLD_FRAME);
    c.vec3(&r.position_m);
    c.quat(&yaw_quat(r.yaw_rad));
    c.finish()
}

// ---------------------------------------------------------------------------------------------
// Writing

struct Log<W: std::io::Write + std::io::Seek> {
    w: mcap::Writer<W>,
    schemas: BTreeMap<&'static str, u16>,
    channels: BTreeMap<String, u16>,
    sequence: BTreeMap<u16, u32>,
}

impl<W: std::io::Write + std::io::Seek> Log<W> {
    fn channel(&mut self, topic: &str, schema: fn() -> MessageSchema) -> Result<u16, McapError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let s = schema();
        let schema_id = match self.schemas.get(s.name) {
            Some(&id) => id,
            None => {
                let id = self.w.add_schema(s.name, "ros2msg", s.text.as_bytes())?;
                self.schemas.insert(s.name, id);
                id
            }
        };
        let id = self
            .w
            .add_channel(schema_id, topic, "cdr", &BTreeMap::new())?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    fn write(
        &mut self,
        topic: &str,
        schema: fn() -> MessageSchema,
        t_ns: u64,
        data: &[u8],
    ) -> Result<(), McapError> {
        let channel_id = self.channel(topic, schema)?;
        let seq = self.sequence.entry(channel_id).or_insert(0);
        *seq += 1;
        self.w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence: *seq,
                log_time: t_ns,
                publish_time: t_ns,
            },
            data,
        )?;
        Ok(())
    }
}

/// Wrap an angle to (−π, π].
fn wrap_rad(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

/// One camera frame of `frames/`.
struct CameraFrame {
    t_ns: u64,
    png: Vec<u8>,
    width_px: u32,
    height_px: u32,
    k: [f64; 9],
}

fn read_frames(dir: &Path) -> Result<Vec<CameraFrame>, McapError> {
    let images = dir.join("frames").join("images");
    let Ok(entries) = fs::read_dir(&images) else {
        return Ok(Vec::new());
    };
    let mut pngs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    pngs.sort();
    let mut out = Vec::new();
    for png in pngs {
        let Some(stem) = png.file_stem().and_then(|s| s.to_str()) else {
            continue;
        };
        let gt = dir.join("frames").join("gt").join(format!("{stem}.json"));
        // An image without its ground truth has no time stamp or intrinsics: skip it.
        let Ok(text) = fs::read_to_string(&gt) else {
            continue;
        };
        let bad = |reason: &str| McapError::Parse {
            path: gt.clone(),
            line: 0,
            reason: reason.to_string(),
        };
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(&e.to_string()))?;
        let t_s = v["t_s"].as_f64().ok_or_else(|| bad("no `t_s`"))?;
        let cam = &v["camera"];
        let width_px = cam["width_px"]
            .as_u64()
            .ok_or_else(|| bad("no `camera.width_px`"))? as u32;
        let height_px = cam["height_px"]
            .as_u64()
            .ok_or_else(|| bad("no `camera.height_px`"))? as u32;
        let mut k = [0.0; 9];
        for (i, kv) in k.iter_mut().enumerate() {
            *kv = cam["intrinsics"][i / 3][i % 3]
                .as_f64()
                .ok_or_else(|| bad("`camera.intrinsics` is not 3×3"))?;
        }
        out.push(CameraFrame {
            t_ns: (t_s * 1e9).round() as u64,
            png: fs::read(&png).map_err(io_err(&png))?,
            width_px,
            height_px,
            k,
        });
    }
    Ok(out)
}

fn camera_info_cdr(f: &CameraFrame) -> Vec<u8> {
    let k = &f.k;
    let mut c = CdrWriter::new();
    c.header(f.t_ns, CAMERA_FRAME);
    c.u32(f.height_px);
    c.u32(f.width_px);
    // An ideal pinhole: no distortion, P = [K | 0].
    c.string("plumb_bob");
    c.f64_seq(&[0.0; 5]);
    c.f64_array(k);
    c.f64_array(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    c.f64_array(&[
        k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, k[6], k[7], k[8], 0.0,
    ]);
    c.u32(0);
    c.u32(0);
    for v in [0, 0, 0, 0] {
        c.u32(v);
    }
    c.bool(false);
    c.finish()
}

/// Read the output folder `dir` and write `dir/run.mcap` (see the module doc); returns its path.
pub fn write_mcap(dir: &Path) -> Result<PathBuf, McapError> {
    let rows = read_trajectory(&dir.join("trajectory.csv"))?;
    let frames = read_frames(dir)?;
    let tracker = dir.join("tracker.csv");
    let fixes = if tracker.is_file() {
        read_camera_fixes(&tracker)?
    } else {
        Vec::new()
    };
    let mut fixes = fixes.into_iter().peekable();
    let path = dir.join("run.mcap");
    let partial = dir.join("run.mcap.partial");
    let file = fs::File::create(&partial).map_err(io_err(&partial))?;
    let writer = mcap::WriteOptions::new()
        .compression(None)
        .profile("ros2")
        .create(BufWriter::new(file))?;
    let mut log = Log {
        w: writer,
        schemas: BTreeMap::new(),
        channels: BTreeMap::new(),
        sequence: BTreeMap::new(),
    };
    // Previous (t_s, yaw) per body, for the yaw rate.
    let mut last_yaw: BTreeMap<&str, (f64, f64)> = BTreeMap::new();
    let mut frames = frames.into_iter().peekable();
    let mut start = 0;
    while start < rows.len() {
        let t_ns = rows[start].t_ns;
        let end = rows[start..]
            .iter()
            .position(|r| r.t_ns != t_ns)
            .map_or(rows.len(), |n| start + n);
        let step: Vec<&TrajectoryRecord> = rows[start..end].iter().collect();
        start = end;
        // Frames at or before this step go first, so log times never decrease.
        while let Some(f) = frames.next_if(|f| f.t_ns <= t_ns) {
            write_frame(&mut log, &f)?;
        }
        while let Some(f) = fixes.next_if(|f| f.t_ns <= t_ns) {
            let topic = format!("/{}/camera_fix", f.id);
            let data = point_stamped_cdr(f.t_ns, &f.fix_m);
            log.write(&topic, point_stamped_schema, f.t_ns, &data)?;
        }
        log.write("/clock", clock_schema, t_ns, &clock_cdr(t_ns))?;
        log.write("/tf", tf_schema, t_ns, &tf_cdr(&step))?;
        for r in step {
            if r.kind == "robot" {
                let yaw_rate = match last_yaw.get(r.id.as_str()) {
                    Some(&(t0, y0)) if r.t_s > t0 => wrap_rad(r.yaw_rad - y0) / (r.t_s - t0),
                    _ => 0.0,
                };
                let topic = format!("/{}/odom", r.id);
                log.write(&topic, odometry_schema, t_ns, &odometry_cdr(r, yaw_rate))?;
                if let Some(f) = &r.command_n {
                    let topic = format!("/{}/cmd_wrench", r.id);
                    let data = wrench_stamped_cdr(t_ns, f);
                    log.write(&topic, wrench_stamped_schema, t_ns, &data)?;
                }
                if let Some(p) = &r.reference_m {
                    let topic = format!("/{}/reference", r.id);
                    let data = point_stamped_cdr(t_ns, p);
                    log.write(&topic, point_stamped_schema, t_ns, &data)?;
                }
            } else {
                let topic = format!("/{}/pose", r.id);
                log.write(&topic, pose_stamped_schema, t_ns, &pose_stamped_cdr(r))?;
            }
            last_yaw.insert(r.id.as_str(), (r.t_s, r.yaw_rad));
        }
    }
    for f in frames {
        write_frame(&mut log, &f)?;
    }
    for f in fixes {
        let topic = format!("/{}/camera_fix", f.id);
        log.write(
            &topic,
            point_stamped_schema,
            f.t_ns,
            &point_stamped_cdr(f.t_ns, &f.fix_m),
        )?;
    }
    log.w.finish()?;
    drop(log);
    fs::rename(&partial, &path).map_err(io_err(&path))?;
    Ok(path)
}

fn write_frame<W: std::io::Write + std::io::Seek>(
    log: &mut Log<W>,
    f: &CameraFrame,
) -> Result<(), McapError> {
    let mut c = CdrWriter::new();
    c.header(f.t_ns, CAMERA_FRAME);
    c.string("png");
    c.bytes(&f.png);
    let image = c.finish();
    log.write(
        "/camera/image/compressed",
        compressed_image_schema,
        f.t_ns,
        &image,
    )?;
    log.write(
        "/camera/camera_info",
        camera_info_schema,
        f.t_ns,
        &camera_info_cdr(f),
    )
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

    #[test]
    fn schemas_list_every_dependency_once() {
        for s in [
            clock_schema(),
            tf_schema(),
            odometry_schema(),
            wrench_stamped_schema(),
            point_stamped_schema(),
            pose_stamped_schema(),
            compressed_image_schema(),
            camera_info_schema(),
        ] {
            // Every non-primitive field type has its MSG: block.
            let msgs: Vec<&str> = s
                .text
                .lines()
                .filter_map(|l| l.strip_prefix("MSG: "))
                .collect();
            for line in s.text.lines() {
                let ty = line.split_whitespace().next().unwrap_or("");
                // Drop an array suffix (`[]`, `[36]`).
                let ty = ty.split('[').next().unwrap_or("");
                if let Some((pkg, name)) = ty.split_once('/') {
                    if pkg == "MSG:" || line.starts_with("MSG:") {
                        continue;
                    }
                    let full = format!("{pkg}/msg/{name}");
                    assert_eq!(
                        msgs.iter().filter(|m| **m == full).count(),
                        1,
                        "{}: {full}",
                        s.name
                    );
                }
            }
        }
    }

    #[test]
    fn wrap_keeps_yaw_differences_short() {
        assert!((wrap_rad(2.0 * std::f64::consts::PI - 0.1) + 0.1).abs() < 1e-12);
        assert!((wrap_rad(-0.2) + 0.2).abs() < 1e-12);
    }
}

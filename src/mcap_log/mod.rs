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
//! | `/<body>/estimate` | `nav_msgs/msg/Odometry` | what the controllers saw (if `estimates.csv`) |
//!
//! `<robot>`, `<obstacle>` and `<body>` are the bodies' ROS 2 names ([`ros_names`]): the id
//! in lower case with every other character than `a-z`, `0-9` made `_` (`robot-1` →
//! `robot_1`), so that every topic and frame id is legal in ROS 2; the id → name mapping is in
//! the log's metadata record `shoal.ros_names`.
//!
//! Odometry follows REP 105: pose in `world`, twist in the body frame (`child_frame_id`), i.e.
//! the world velocity rotated by −yaw; the yaw rate is the backward difference of the logged yaw.
//! The CDR is written by hand (`mcap_log/cdr.rs`); the schemas are in `mcap_log/schemas.rs`.

use std::collections::BTreeMap;
use std::fs;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

mod cdr;
mod schemas;

pub use cdr::{
    clock_cdr, estimate_odometry_cdr, odometry_cdr, point_stamped_cdr, pose_stamped_cdr, tf_cdr,
    wrench_stamped_cdr, CdrWriter,
};
pub use schemas::{
    camera_info_schema, clock_schema, compressed_image_schema, odometry_schema,
    point_stamped_schema, pose_stamped_schema, tf_schema, wrench_stamped_schema, MessageSchema,
};

use nalgebra::Vector3;

use crate::frames::FrameGroundTruth;
use crate::output::{
    read_estimates, read_tracker, read_trajectory, OutputError, RowKind, TrajectoryRow,
};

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
    /// `trajectory.csv`, `tracker.csv` or a frame's ground truth could not be read.
    #[error(transparent)]
    Read(#[from] OutputError),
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

/// One accepted camera fix of `tracker.csv`.
struct CameraFix {
    /// Time of the frame, ns.
    t_ns: u64,
    /// Body id.
    id: String,
    /// The fix (world), m.
    fix_m: Vector3<f64>,
}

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
        if !gt.is_file() {
            continue;
        }
        let truth = FrameGroundTruth::read(&gt)?;
        let k = truth.camera.intrinsics;
        out.push(CameraFrame {
            t_ns: (truth.t_s * 1e9).round() as u64,
            png: fs::read(&png).map_err(io_err(&png))?,
            width_px: truth.camera.width_px,
            height_px: truth.camera.height_px,
            k: std::array::from_fn(|i| k[i / 3][i % 3]),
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

/// Name of the metadata record that maps each body id to its ROS 2 name.
pub const ROS_NAMES_METADATA: &str = "shoal.ros_names";

/// A ROS 2-legal name for each of `ids` (in order, duplicates given once): the id in lower
/// case, every character other than `a-z` and `0-9` made `_`, runs of `_` made one, no `_`
/// at either end, `b_` in front when it would start with a digit or be empty, and `_2`, `_3`, …
/// appended where two ids would get the same name. Each name is one token of a topic name
/// (the ROS 2 naming rules: `[a-z0-9_]`, not starting with a digit, no `__`).
pub fn ros_names<'a>(ids: impl IntoIterator<Item = &'a str>) -> BTreeMap<String, String> {
    let mut out: BTreeMap<String, String> = BTreeMap::new();
    let mut taken: std::collections::BTreeSet<String> = ["tf", "clock", "camera"]
        .into_iter()
        .map(str::to_string)
        .collect();
    for id in ids {
        if out.contains_key(id) {
            continue;
        }
        let mut name = String::new();
        for c in id.chars().flat_map(char::to_lowercase) {
            let c = if c.is_ascii_lowercase() || c.is_ascii_digit() {
                c
            } else {
                '_'
            };
            if !(c == '_' && (name.is_empty() || name.ends_with('_'))) {
                name.push(c);
            }
        }
        while name.ends_with('_') {
            name.pop();
        }
        if name.is_empty() || name.starts_with(|c: char| c.is_ascii_digit()) {
            name.insert_str(0, "b_");
        }
        let mut unique = name.clone();
        let mut k = 2;
        while taken.contains(&unique) {
            unique = format!("{name}_{k}");
            k += 1;
        }
        taken.insert(unique.clone());
        out.insert(id.to_string(), unique);
    }
    out
}

/// Read the output folder `dir` and write `dir/run.mcap` (see the module doc); returns its path.
pub fn write_mcap(dir: &Path) -> Result<PathBuf, McapError> {
    let mut rows = read_trajectory(&dir.join("trajectory.csv"))?;
    let frames = read_frames(dir)?;
    let tracker = dir.join("tracker.csv");
    let fixes: Vec<CameraFix> = if tracker.is_file() {
        read_tracker(&tracker)?
            .into_iter()
            .filter_map(|r| {
                let fix_m = r.fix_m.filter(|_| r.status.fused())?;
                Some(CameraFix {
                    t_ns: (r.t_s.max(0.0) * 1e9).round() as u64,
                    id: r.id,
                    fix_m,
                })
            })
            .collect()
    } else {
        Vec::new()
    };
    let estimates_csv = dir.join("estimates.csv");
    let mut estimates = if estimates_csv.is_file() {
        read_estimates(&estimates_csv)?
    } else {
        Vec::new()
    };
    // Every body under its ROS 2 name, in topics and frame ids alike.
    let names = ros_names(
        rows.iter()
            .map(|r| r.id.as_str())
            .chain(fixes.iter().map(|f| f.id.as_str()))
            .chain(estimates.iter().map(|e| e.id.as_str())),
    );
    let ros = |id: &str| names.get(id).cloned().unwrap_or_else(|| id.to_string());
    for r in &mut rows {
        r.id = ros(&r.id);
    }
    for e in &mut estimates {
        e.id = ros(&e.id);
    }
    let mut estimates = estimates.into_iter().peekable();
    let fixes: Vec<CameraFix> = fixes
        .into_iter()
        .map(|f| CameraFix {
            id: ros(&f.id),
            ..f
        })
        .collect();
    let mut fixes = fixes.into_iter().peekable();
    let path = dir.join("run.mcap");
    let (file, partial) = crate::output::folder::temp_beside(&path, ".partial")?;
    let mut writer = mcap::WriteOptions::new()
        .compression(None)
        .profile("ros2")
        .create(BufWriter::new(file))?;
    writer.write_metadata(&mcap::records::Metadata {
        name: ROS_NAMES_METADATA.to_string(),
        metadata: names.clone(),
    })?;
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
        let t_ns = rows[start].t_ns();
        let end = rows[start..]
            .iter()
            .position(|r| r.t_ns() != t_ns)
            .map_or(rows.len(), |n| start + n);
        let step: Vec<&TrajectoryRow> = rows[start..end].iter().collect();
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
        while let Some(e) = estimates.next_if(|e| e.t_ns() <= t_ns) {
            let topic = format!("/{}/estimate", e.id);
            log.write(&topic, odometry_schema, t_ns, &estimate_odometry_cdr(&e))?;
        }
        log.write("/clock", clock_schema, t_ns, &clock_cdr(t_ns))?;
        log.write("/tf", tf_schema, t_ns, &tf_cdr(&step))?;
        for r in step {
            if r.kind == RowKind::Robot {
                let yaw_rate = match last_yaw.get(r.id.as_str()) {
                    Some(&(t0, y0)) if r.t_s > t0 => {
                        crate::math::wrap_angle(r.yaw_rad - y0) / (r.t_s - t0)
                    }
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

//! `run.mcap`: a short run written as MCAP and read back with the mcap crate; the CDR of
//! Odometry and WrenchStamped decoded by hand and compared with `trajectory.csv`.

use std::collections::BTreeMap;
use std::path::Path;

/// A minimal little-endian plain-CDR reader (alignment from the end of the 4-byte header).
struct Cdr<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Cdr<'a> {
    fn new(b: &'a [u8]) -> Self {
        assert_eq!(&b[..4], &[0, 1, 0, 0], "CDR_LE encapsulation header");
        Self { b, at: 4 }
    }
    fn align(&mut self, n: usize) {
        while !(self.at - 4).is_multiple_of(n) {
            self.at += 1;
        }
    }
    fn u32(&mut self) -> u32 {
        self.align(4);
        let v = u32::from_le_bytes(self.b[self.at..self.at + 4].try_into().unwrap());
        self.at += 4;
        v
    }
    fn i32(&mut self) -> i32 {
        self.u32() as i32
    }
    fn f64(&mut self) -> f64 {
        self.align(8);
        let v = f64::from_le_bytes(self.b[self.at..self.at + 8].try_into().unwrap());
        self.at += 8;
        v
    }
    fn f64s<const N: usize>(&mut self) -> [f64; N] {
        std::array::from_fn(|_| self.f64())
    }
    fn string(&mut self) -> String {
        let n = self.u32() as usize;
        assert!(n >= 1 && self.b[self.at + n - 1] == 0, "NUL-terminated");
        let s = std::str::from_utf8(&self.b[self.at..self.at + n - 1])
            .unwrap()
            .to_string();
        self.at += n;
        s
    }
    fn stamp_ns(&mut self) -> u64 {
        let sec = self.i32();
        let nsec = self.u32();
        assert!(nsec < 1_000_000_000);
        sec as u64 * 1_000_000_000 + nsec as u64
    }
    fn done(&self) {
        assert_eq!(self.at, self.b.len(), "no bytes left over");
    }
}

struct Row {
    t_ns: u64,
    id: String,
    kind: String,
    cols: BTreeMap<String, f64>,
}

fn read_csv(path: &Path) -> Vec<Row> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            let mut cols = BTreeMap::new();
            for (h, c) in header.iter().zip(&cells) {
                if let Ok(v) = c.parse::<f64>() {
                    cols.insert(h.clone(), v);
                }
            }
            Row {
                t_ns: (cols["t_s"] * 1e9).round() as u64,
                id: cells[1].to_string(),
                kind: cells[2].to_string(),
                cols,
            }
        })
        .collect()
}

fn close(a: f64, b: f64, what: &str) {
    // The CSV prints 6 decimals.
    assert!((a - b).abs() <= 1.5e-6, "{what}: {a} vs {b}");
}

#[test]
fn a_short_run_reads_back_from_mcap_with_the_trajectory_values() {
    let scenario = shoal::Model::load(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/crossing_obstacle.toml"),
        &[("duration_s", "3")],
    )
    .unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let summary =
        shoal::run_model(&scenario, tmp.path(), shoal::run::RunOptions::default()).unwrap();
    assert!(summary.complete);

    // A fake camera dataset of two frames (the bytes need not be a real PNG here).
    let frames = tmp.path().join("frames");
    std::fs::create_dir_all(frames.join("images")).unwrap();
    std::fs::create_dir_all(frames.join("gt")).unwrap();
    for (i, t) in [(0, 0.5), (1, 1.5)] {
        std::fs::write(frames.join(format!("images/{i:06}.png")), b"\x89PNGfake").unwrap();
        let gt = shoal::frames::FrameGroundTruth {
            frame: i,
            t_s: t,
            image: format!("images/{i:06}.png"),
            camera: shoal::frames::FrameCamera {
                width_px: 64,
                height_px: 48,
                intrinsics: [[50.0, 0.0, 32.0], [0.0, 50.0, 24.0], [0.0, 0.0, 1.0]],
                world_from_camera: [[0.0; 4]; 4],
                pixel_from_world: [[0.0; 4]; 3],
                distortion_k: [0.0; 2],
                refractive_index: 1.333,
                water_surface_z_m: 0.0,
            },
            bodies: Vec::new(),
            labels: Vec::new(),
        };
        let text = serde_json::to_string(&gt).unwrap();
        std::fs::write(frames.join(format!("gt/{i:06}.json")), text).unwrap();
    }

    // A fake tracker.csv: one accepted fix and one miss of the first robot.
    let robot_id = scenario.robots()[0].id.clone();
    std::fs::write(
        tmp.path().join("tracker.csv"),
        format!(
            "{}\n0.5000,{robot_id},robot,accepted,0.25,0.5,-0.36,10,20,0.25,0.5,-0.5,0.0\n\
             1.5000,{robot_id},robot,missed,,,,,,0.3,0.5,-0.5,\n",
            shoal::output::TRACKER_HEADER
        ),
    )
    .unwrap();

    let path = shoal::mcap_log::write_mcap(tmp.path()).unwrap();
    assert_eq!(path, tmp.path().join("run.mcap"));
    let bytes = std::fs::read(&path).unwrap();
    let rows = read_csv(&tmp.path().join("trajectory.csv"));
    let steps = rows
        .iter()
        .map(|r| r.t_ns)
        .collect::<std::collections::BTreeSet<_>>()
        .len();
    assert_eq!(summary.control_steps as usize, steps);

    // Header profile.
    let mut header_profile = None;
    for rec in ::mcap::read::LinearReader::new(&bytes).unwrap() {
        if let ::mcap::records::Record::Header(h) = rec.unwrap() {
            header_profile = Some(h.profile);
        }
    }
    assert_eq!(header_profile.as_deref(), Some("ros2"));

    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    let mut schemas: BTreeMap<String, String> = BTreeMap::new();
    let mut odom: BTreeMap<(String, u64), Vec<u8>> = BTreeMap::new();
    let mut wrench: BTreeMap<(String, u64), Vec<u8>> = BTreeMap::new();
    let mut tf_sizes = Vec::new();
    let mut last_log_time = 0;
    for m in ::mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let topic = m.channel.topic.clone();
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(m.channel.message_encoding, "cdr");
        assert_eq!(schema.encoding, "ros2msg");
        schemas.insert(topic.clone(), schema.name.clone());
        assert_eq!(m.log_time, m.publish_time);
        assert!(m.log_time >= last_log_time, "log times never decrease");
        last_log_time = m.log_time;
        *counts.entry(topic.clone()).or_default() += 1;
        if let Some(robot) = topic
            .strip_prefix('/')
            .and_then(|t| t.strip_suffix("/odom"))
        {
            odom.insert((robot.to_string(), m.log_time), m.data.to_vec());
        }
        if let Some(robot) = topic
            .strip_prefix('/')
            .and_then(|t| t.strip_suffix("/cmd_wrench"))
        {
            wrench.insert((robot.to_string(), m.log_time), m.data.to_vec());
        }
        if topic == "/tf" {
            let mut c = Cdr::new(&m.data);
            tf_sizes.push(c.u32());
        }
        if topic == "/clock" {
            let mut c = Cdr::new(&m.data);
            assert_eq!(c.stamp_ns(), m.log_time);
            c.done();
        }
    }

    let robots: Vec<&Row> = rows.iter().filter(|r| r.kind == "robot").collect();
    let obstacles: Vec<&Row> = rows.iter().filter(|r| r.kind == "obstacle").collect();
    assert!(!robots.is_empty() && !obstacles.is_empty());
    assert_eq!(robots[0].id, robot_id);
    // Topics and frame ids carry the bodies' ROS 2 names.
    let ros = |id: &str| shoal::mcap_log::ros_names([id]).remove(id).unwrap();
    let robot_id = ros(&robot_id);
    let obstacle_id = ros(&obstacles[0].id);

    let expected_schemas = [
        ("/clock".to_string(), "rosgraph_msgs/msg/Clock"),
        ("/tf".to_string(), "tf2_msgs/msg/TFMessage"),
        (format!("/{robot_id}/odom"), "nav_msgs/msg/Odometry"),
        (
            format!("/{robot_id}/cmd_wrench"),
            "geometry_msgs/msg/WrenchStamped",
        ),
        (
            format!("/{robot_id}/reference"),
            "geometry_msgs/msg/PointStamped",
        ),
        (
            format!("/{obstacle_id}/pose"),
            "geometry_msgs/msg/PoseStamped",
        ),
        (
            "/camera/image/compressed".to_string(),
            "sensor_msgs/msg/CompressedImage",
        ),
        (
            "/camera/camera_info".to_string(),
            "sensor_msgs/msg/CameraInfo",
        ),
        (
            format!("/{robot_id}/camera_fix"),
            "geometry_msgs/msg/PointStamped",
        ),
    ];
    assert_eq!(
        schemas,
        expected_schemas
            .iter()
            .map(|(t, s)| (t.clone(), s.to_string()))
            .collect::<BTreeMap<_, _>>()
    );

    // One message per trajectory row (per step for /clock and /tf, per frame for the camera).
    let n = |id: &str, col: &str| {
        rows.iter()
            .filter(|r| ros(&r.id) == id && r.cols.contains_key(col))
            .count()
    };
    assert_eq!(counts["/clock"], steps);
    assert_eq!(counts["/tf"], steps);
    assert_eq!(counts[&format!("/{robot_id}/odom")], robots.len());
    assert_eq!(robots.len(), steps);
    assert_eq!(
        counts[&format!("/{robot_id}/cmd_wrench")],
        n(&robot_id, "fx_n")
    );
    assert_eq!(
        counts[&format!("/{robot_id}/reference")],
        n(&robot_id, "ref_x_m")
    );
    assert_eq!(counts[&format!("/{obstacle_id}/pose")], obstacles.len());
    assert_eq!(counts["/camera/image/compressed"], 2);
    assert_eq!(counts["/camera/camera_info"], 2);
    assert_eq!(counts[&format!("/{robot_id}/camera_fix")], 1);
    assert!(tf_sizes.iter().all(|&k| k as usize == rows.len() / steps));

    // Decode a few Odometry and WrenchStamped messages by hand.
    let mut moving = 0;
    for r in robots.iter().step_by(7) {
        let data = &odom[&(ros(&r.id), r.t_ns)];
        let mut c = Cdr::new(data);
        assert_eq!(c.stamp_ns(), r.t_ns);
        assert_eq!(c.string(), "world");
        assert_eq!(c.string(), ros(&r.id));
        let p = c.f64s::<3>();
        let q = c.f64s::<4>();
        let _pose_cov = c.f64s::<36>();
        let v_body = c.f64s::<3>();
        let w = c.f64s::<3>();
        let _twist_cov = c.f64s::<36>();
        c.done();
        for (i, ax) in ["x", "y", "z"].iter().enumerate() {
            close(p[i], r.cols[&format!("{ax}_m")], "position");
        }
        // A yaw-only unit quaternion.
        close(q[0], 0.0, "qx");
        close(q[1], 0.0, "qy");
        close(
            q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3],
            1.0,
            "|q|",
        );
        let yaw = 2.0 * q[2].atan2(q[3]);
        let d = (yaw - r.cols["yaw_rad"]).rem_euclid(std::f64::consts::TAU);
        close(d.min(std::f64::consts::TAU - d), 0.0, "yaw");
        // The twist is in the body frame: rotate it back into the world.
        let (s, co) = yaw.sin_cos();
        let v_world = [
            co * v_body[0] - s * v_body[1],
            s * v_body[0] + co * v_body[1],
            v_body[2],
        ];
        for (i, ax) in ["x", "y", "z"].iter().enumerate() {
            close(v_world[i], r.cols[&format!("v{ax}_mps")], "velocity");
        }
        close(w[0], 0.0, "wx");
        close(w[1], 0.0, "wy");
        if v_world[0].abs() > 1e-3 {
            moving += 1;
        }

        let data = &wrench[&(ros(&r.id), r.t_ns)];
        let mut c = Cdr::new(data);
        assert_eq!(c.stamp_ns(), r.t_ns);
        assert_eq!(c.string(), "world");
        let f = c.f64s::<3>();
        let torque = c.f64s::<3>();
        c.done();
        for (i, ax) in ["x", "y", "z"].iter().enumerate() {
            close(f[i], r.cols[&format!("f{ax}_n")], "force");
        }
        assert_eq!(torque, [0.0; 3]);
    }
    assert!(moving > 0, "the robot moves, so the velocity check bites");
}

#[test]
fn a_folder_without_a_trajectory_is_an_error_not_a_file() {
    let tmp = tempfile::tempdir().unwrap();
    assert!(shoal::mcap_log::write_mcap(tmp.path()).is_err());
    assert!(!tmp.path().join("run.mcap").exists());
}

/// Issue 16: in `camera` mode nothing said what the controllers acted on. `estimates.csv` holds
/// every body's estimate beside its truth with the filter's variances, and `run.mcap` carries
/// it as `/<body>/estimate` with that covariance.
#[test]
fn camera_run_logs_what_the_controllers_saw_with_the_filters_covariance_in_csv_and_mcap() {
    let model = shoal::Model::load(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/pool_formation.toml"),
        &[("duration_s", "2")],
    )
    .unwrap();
    assert_eq!(model.sensing_mode(), shoal::scenario::SensingMode::Camera);
    let tmp = tempfile::tempdir().unwrap();
    let summary = shoal::run_model(&model, tmp.path(), shoal::run::RunOptions::default()).unwrap();
    assert!(summary.complete);
    let est = shoal::output::read_estimates(&tmp.path().join("estimates.csv")).unwrap();
    let traj = shoal::output::read_trajectory(&tmp.path().join("trajectory.csv")).unwrap();
    assert_eq!(est.len(), traj.len());
    let mut differs = 0;
    for (e, t) in est.iter().zip(&traj) {
        assert_eq!((e.t_s, &e.id, e.kind), (t.t_s, &t.id, t.kind));
        assert_eq!(e.position_m, t.position_m, "the truth beside the estimate");
        let v = e.variance.expect("camera mode logs the filter's variances");
        assert!(v.x_m2 > 0.0 && v.y_m2 > 0.0 && v.speed_m2ps2 > 0.0 && v.course_rad2 > 0.0);
        let robot = e.kind == shoal::output::RowKind::Robot;
        assert_eq!(v.z_m2.is_some(), robot, "depth filter: robots only");
        assert_eq!(e.est_yaw_rad.is_some(), robot);
        assert!(e.plan_error_m() < 0.05, "{}: {} m", e.id, e.plan_error_m());
        if e.plan_error_m() > 1e-4 {
            differs += 1;
        }
    }
    assert!(differs > est.len() / 2, "estimates are not the truth");

    shoal::mcap_log::write_mcap(tmp.path()).unwrap();
    let bytes = std::fs::read(tmp.path().join("run.mcap")).unwrap();
    let ros = |id: &str| shoal::mcap_log::ros_names([id]).remove(id).unwrap();
    let mut seen = 0;
    for m in ::mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let Some(body) = m
            .channel
            .topic
            .strip_prefix('/')
            .and_then(|t| t.strip_suffix("/estimate"))
        else {
            continue;
        };
        assert_eq!(
            m.channel.schema.as_ref().unwrap().name,
            "nav_msgs/msg/Odometry"
        );
        let e = est
            .iter()
            .find(|e| ros(&e.id) == body && e.t_ns() == m.log_time)
            .expect("one estimate row per message");
        let mut c = Cdr::new(&m.data);
        assert_eq!(c.stamp_ns(), e.t_ns());
        assert_eq!(c.string(), "world");
        assert_eq!(c.string(), "world");
        let p = c.f64s::<3>();
        let _q = c.f64s::<4>();
        let pose_cov = c.f64s::<36>();
        let v = c.f64s::<3>();
        let _w = c.f64s::<3>();
        let twist_cov = c.f64s::<36>();
        c.done();
        for a in 0..3 {
            close(p[a], e.est_position_m[a], "estimated position");
            close(v[a], e.est_velocity_mps[a], "estimated velocity");
        }
        let var = e.variance.unwrap();
        approx::assert_relative_eq!(pose_cov[0], var.x_m2, max_relative = 1e-5);
        approx::assert_relative_eq!(pose_cov[7], var.y_m2, max_relative = 1e-5);
        assert!(twist_cov[0] >= 0.0 && twist_cov[7] >= 0.0);
        seen += 1;
    }
    assert_eq!(seen, est.len());
}

//! The `ros2msg` schemas of the messages the log writes, each with the definitions it depends
//! on, as `ros2 bag` and Foxglove read them.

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

#[cfg(test)]
mod tests {
    use super::*;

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
}

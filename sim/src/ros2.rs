//! The ROS 2 messages a flight is recorded in, their `ros2msg` schema texts, and their CDR
//! encoding.
//!
//! # Encoding
//!
//! Every message payload is little-endian plain CDR (XCDR1) with the 4-byte encapsulation
//! header `00 01 00 00` (representation `CDR_LE`, options 0), as ROS 2's default RMWs write it.
//! Alignment is relative to the first byte after that header: a primitive of size n starts at
//! an offset that is a multiple of n (f64 on 8, f32/i32/u32 and the u32 length of a string or
//! sequence on 4). A string is its byte length including the terminating NUL as u32, the bytes,
//! then NUL; `T[]` is a u32 count then the elements; `T[N]` is the N elements with no count.
//!
//! ```text
//! geometry_msgs/msg/PoseStamped, frame_id "world" (5 chars):
//! offset  0  i32  header.stamp.sec
//!         4  u32  header.stamp.nanosec
//!         8  u32  6 = len("world") + 1
//!        12  u8×6 "world\0"
//!        18  pad 6 (to the f64 boundary)
//!        24  f64×3 pose.position x y z
//!        48  f64×4 pose.orientation x y z w             (80 bytes after the header)
//! ```
//!
//! # Schemas
//!
//! Schema encoding `ros2msg`, schema name `pkg/msg/Type`, and the data is the complete message
//! definition as rosbag2's `LocalMessageDefinitionSource` builds it: the type's own `.msg`
//! text, then for every dependency not yet written (depth first, each message's dependencies in
//! sorted order) a line of 80 `=`, a line `MSG: pkg/Type`, and that type's text. Relative field
//! types (`Pose pose` inside `geometry_msgs`) name a type of the containing package.
//!
//! The `.msg` texts are the field lines (with their default values) of the upstream files,
//! comments removed:
//!
//! | package | repository, commit |
//! |---|---|
//! | builtin_interfaces | ros2/rcl_interfaces f6b3741 (rolling, 2024-06) |
//! | std_msgs, geometry_msgs, nav_msgs, sensor_msgs | ros2/common_interfaces c0c0bc5 (rolling, 2024-11) |
//! | tf2_msgs | ros2/geometry2 1b005c6 (rolling, 2024-10) |
//! | apriltag_msgs | christianrauch/apriltag_msgs 84bd66c (2.0.1, the ROS 2 package) |
//!
//! # Time
//!
//! The flight clock is simulated time, like Gazebo's `/clock`: `t_s = 0` at the start of the
//! flight is stamp `0 s 0 ns` (the Unix epoch), and both MCAP `log_time` and `publish_time`
//! are the header stamp in nanoseconds. Times are quantized to 1 ns on the way in
//! ([`ns_from_time_s`]) and read back as [`time_s_from_ns`]; a time on that grid round-trips
//! exactly.

use std::collections::BTreeSet;

use nalgebra::{Quaternion as NaQuaternion, Translation3, UnitQuaternion};
use planner::math::{Iso3, Real};
use serde::de::{DeserializeOwned, Error as _, SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// MCAP profile of a ROS 2 bag (the header record's `profile`).
pub const PROFILE: &str = "ros2";
/// MCAP schema encoding of ROS 2 `.msg` definitions.
pub const SCHEMA_ENCODING: &str = "ros2msg";
/// MCAP message encoding of CDR payloads.
pub const MESSAGE_ENCODING: &str = "cdr";

/// The world frame (x east, y north, z up), the parent of ground truth and estimates.
pub const WORLD_FRAME: &str = "world";
/// The odometry frame: parent frame of `/odometry` (whose pose is not provided).
pub const ODOM_FRAME: &str = "odom";
/// The vehicle frame (x forward, y left, z up; REP 103 `base_link`).
pub const VEHICLE_FRAME: &str = "base_link";
/// The camera's optical frame (x right, y down, z forward).
pub const CAMERA_FRAME: &str = "camera_optical_frame";
/// The AprilTag family written into every detection (the project's tags are tag36h11).
pub const TAG_FAMILY: &str = "tag36h11";

/// Nanoseconds in a second.
pub const NS_PER_S: u64 = 1_000_000_000;

/// MCAP channel metadata key under which rosbag2 keeps a topic's offered QoS profiles.
pub const QOS_METADATA_KEY: &str = "offered_qos_profiles";

/// rosbag2's YAML of one offered QoS profile (Humble's numeric form, which `ros2 bag play`
/// and rosbags read): keep-last `depth`, reliable, the given durability (1 transient local,
/// 2 volatile), automatic liveliness, no deadline, lifespan or lease (Humble's "infinite").
fn qos_profile_yaml(depth: u32, durability: u8) -> String {
    const INFINITE: &str = "\n    sec: 2147483647\n    nsec: 4294967295";
    format!(
        "- history: 1\n  depth: {depth}\n  reliability: 1\n  durability: {durability}\n  \
         deadline:{INFINITE}\n  lifespan:{INFINITE}\n  liveliness: 1\n  \
         liveliness_lease_duration:{INFINITE}\n  avoid_ros_namespace_conventions: false"
    )
}

/// The QoS a latched topic such as `/tf_static` is offered with: transient local, depth 1, so
/// that `ros2 bag play` republishes it to late subscribers (tf2's static listener asks for
/// transient local and hears nothing from a volatile publisher).
pub fn latched_qos_yaml() -> String {
    qos_profile_yaml(1, 1)
}

/// The QoS of a stream (rclcpp's default publisher: keep last 10, reliable, volatile).
pub fn stream_qos_yaml() -> String {
    qos_profile_yaml(10, 2)
}

/// A flight time in seconds to the nearest nanosecond, or `None` if it is not finite, negative,
/// or beyond what a ROS 2 stamp (`int32 sec`) holds.
pub fn ns_from_time_s(t_s: Real) -> Option<u64> {
    if !t_s.is_finite() || t_s < 0.0 || t_s > i32::MAX as Real {
        return None;
    }
    Some((t_s * 1e9).round() as u64)
}

/// Seconds of a nanosecond time: the f64 nearest to `ns / 10⁹`. The inverse of
/// [`ns_from_time_s`] on the nanosecond grid: `ns_from_time_s(time_s_from_ns(n)) == Some(n)`.
pub fn time_s_from_ns(ns: u64) -> Real {
    ns as Real / 1e9
}

/// `builtin_interfaces/msg/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds within the second, `< 10⁹`.
    pub nanosec: u32,
}

impl Time {
    /// The stamp of a nanosecond time (see [`ns_from_time_s`] for the range).
    pub fn from_ns(ns: u64) -> Time {
        Time {
            sec: (ns / NS_PER_S) as i32,
            nanosec: (ns % NS_PER_S) as u32,
        }
    }

    /// Nanoseconds since the epoch (negative before it), or `None` if `nanosec ≥ 10⁹`.
    pub fn to_ns(&self) -> Option<i64> {
        (self.nanosec < NS_PER_S as u32)
            .then(|| self.sec as i64 * NS_PER_S as i64 + self.nanosec as i64)
    }
}

/// Deserializes a CDR string as a sequence of bytes (so a corrupt length fails at the end of
/// the payload instead of allocating it up front), dropping the terminating NUL.
fn de_string<'de, D: Deserializer<'de>>(d: D) -> Result<String, D::Error> {
    let mut bytes = Vec::<u8>::deserialize(d)?;
    if bytes.last() == Some(&0) {
        bytes.pop();
    }
    String::from_utf8(bytes).map_err(D::Error::custom)
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Acquisition time.
    pub stamp: Time,
    /// Frame the data is expressed in.
    #[serde(deserialize_with = "de_string")]
    pub frame_id: String,
}

/// `geometry_msgs/msg/Point`, metres.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion` (x y z w order on the wire).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// i component.
    pub x: f64,
    /// j component.
    pub y: f64,
    /// k component.
    pub z: f64,
    /// Real part.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// A quaternion of a message as a rotation: kept bit for bit when its norm is 1 to 1e-12,
/// renormalized when within 1e-3 of 1, refused otherwise (zero, NaN, not a rotation).
fn unit_quaternion(q: &Quaternion) -> Result<UnitQuaternion<Real>, String> {
    let raw = NaQuaternion::new(q.w, q.x, q.y, q.z);
    let norm = raw.norm();
    if !norm.is_finite() || (norm - 1.0).abs() > 1e-3 {
        return Err(format!(
            "quaternion (x {}, y {}, z {}, w {}) is not a rotation (norm {norm})",
            q.x, q.y, q.z, q.w
        ));
    }
    if (norm - 1.0).abs() <= 1e-12 {
        Ok(UnitQuaternion::new_unchecked(raw))
    } else {
        Ok(UnitQuaternion::new_normalize(raw))
    }
}

/// `geometry_msgs/msg/Pose`: the pose of a child frame in its parent, `parent_from_child`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Child origin in the parent frame, metres.
    pub position: Point,
    /// Child orientation in the parent frame.
    pub orientation: Quaternion,
}

impl Pose {
    /// The pose of `parent_from_child`, bit for bit.
    pub fn from_iso(parent_from_child: &Iso3) -> Pose {
        let t = parent_from_child.translation.vector;
        let q = parent_from_child.rotation.quaternion();
        Pose {
            position: Point {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            orientation: Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        }
    }

    /// `parent_from_child`; see [`Pose`] docs for the quaternion check.
    pub fn to_iso(&self) -> Result<Iso3, String> {
        let p = self.position;
        Ok(Iso3::from_parts(
            Translation3::new(p.x, p.y, p.z),
            unit_quaternion(&self.orientation)?,
        ))
    }
}

/// `geometry_msgs/msg/Transform` (`parent_from_child`, as in TF).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Child origin in the parent frame, metres.
    pub translation: Vector3,
    /// Child orientation in the parent frame.
    pub rotation: Quaternion,
}

impl Transform {
    /// The transform of `parent_from_child`, bit for bit.
    pub fn from_iso(parent_from_child: &Iso3) -> Transform {
        let p = Pose::from_iso(parent_from_child);
        Transform {
            translation: Vector3 {
                x: p.position.x,
                y: p.position.y,
                z: p.position.z,
            },
            rotation: p.orientation,
        }
    }

    /// `parent_from_child`.
    pub fn to_iso(&self) -> Result<Iso3, String> {
        let t = self.translation;
        Ok(Iso3::from_parts(
            Translation3::new(t.x, t.y, t.z),
            unit_quaternion(&self.rotation)?,
        ))
    }
}

/// A row-major 6×6 covariance `float64[36]` in ROS order (x y z rotX rotY rotZ).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Covariance6(pub [f64; 36]);

impl Default for Covariance6 {
    fn default() -> Self {
        Covariance6([0.0; 36])
    }
}

impl Covariance6 {
    /// A diagonal covariance.
    pub fn diagonal(variances: [f64; 6]) -> Self {
        let mut c = [0.0; 36];
        for (i, v) in variances.iter().enumerate() {
            c[7 * i] = *v;
        }
        Covariance6(c)
    }

    /// The ROS marker for "this quantity is not provided": element 0 is −1, the rest 0 (the
    /// convention documented in `sensor_msgs/msg/Imu`).
    pub fn not_provided() -> Self {
        let mut c = [0.0; 36];
        c[0] = -1.0;
        Covariance6(c)
    }
}

impl Serialize for Covariance6 {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        // A fixed array: 36 f64 without a count (serde's own arrays stop at 32).
        let mut t = s.serialize_tuple(36)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for Covariance6 {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Covariance6;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("float64[36]")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Covariance6, A::Error> {
                let mut c = [0.0; 36];
                for (i, v) in c.iter_mut().enumerate() {
                    *v = seq
                        .next_element()?
                        .ok_or_else(|| A::Error::invalid_length(i, &self))?;
                }
                Ok(Covariance6(c))
            }
        }
        d.deserialize_tuple(36, V)
    }
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// `parent_from_child`.
    pub pose: Pose,
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Its covariance (x y z rotX rotY rotZ, row-major).
    pub covariance: Covariance6,
}

/// `geometry_msgs/msg/PoseWithCovarianceStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovarianceStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// Pose and covariance.
    pub pose: PoseWithCovariance,
}

/// `geometry_msgs/msg/Twist`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: Vector3,
    /// Angular velocity, rad/s.
    pub angular: Vector3,
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Its covariance (vx vy vz ωx ωy ωz, row-major).
    pub covariance: Covariance6,
}

/// `nav_msgs/msg/Odometry`: pose in `header.frame_id`, twist in `child_frame_id`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Stamp and the pose's parent frame.
    pub header: Header,
    /// The frame of the twist (the body).
    #[serde(deserialize_with = "de_string")]
    pub child_frame_id: String,
    /// Pose of the child in `header.frame_id`.
    pub pose: PoseWithCovariance,
    /// Velocity of the child, expressed in the child frame.
    pub twist: TwistWithCovariance,
}

/// `sensor_msgs/msg/RegionOfInterest`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    /// Leftmost pixel.
    pub x_offset: u32,
    /// Topmost pixel.
    pub y_offset: u32,
    /// Height, pixels (0: full image).
    pub height: u32,
    /// Width, pixels (0: full image).
    pub width: u32,
    /// Whether a rectified ROI is wanted.
    pub do_rectify: bool,
}

/// `sensor_msgs/msg/CameraInfo`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Stamp and optical frame.
    pub header: Header,
    /// Image height, pixels.
    pub height: u32,
    /// Image width, pixels.
    pub width: u32,
    /// Distortion model name.
    #[serde(deserialize_with = "de_string")]
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Intrinsics `[fx 0 cx; 0 fy cy; 0 0 1]`, row-major.
    pub k: [f64; 9],
    /// Rectification rotation, row-major.
    pub r: [f64; 9],
    /// Projection `[fx' 0 cx' Tx; 0 fy' cy' Ty; 0 0 1 0]`, row-major.
    pub p: [f64; 12],
    /// Horizontal binning.
    pub binning_x: u32,
    /// Vertical binning.
    pub binning_y: u32,
    /// Region of interest.
    pub roi: RegionOfInterest,
}

/// `apriltag_msgs/msg/Point`: a pixel, x right and y down.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PixelPoint {
    /// Column coordinate, pixels.
    pub x: f64,
    /// Row coordinate, pixels.
    pub y: f64,
}

/// `apriltag_msgs/msg/AprilTagDetection`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AprilTagDetection {
    /// Tag family, e.g. `tag36h11`.
    #[serde(deserialize_with = "de_string")]
    pub family: String,
    /// Tag id.
    pub id: i32,
    /// Corrected bit errors.
    pub hamming: i32,
    /// Detector's goodness (unused by AprilTag 3).
    pub goodness: f32,
    /// Detector's decision margin.
    pub decision_margin: f32,
    /// Centre, pixels.
    pub centre: PixelPoint,
    /// Corners, pixels, counter-clockwise from the tag's bottom-left.
    pub corners: [PixelPoint; 4],
    /// Homography from tag coordinates (x right, y down, corners at ±1) to pixels, row-major.
    pub homography: [f64; 9],
}

/// `apriltag_msgs/msg/AprilTagDetectionArray`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AprilTagDetectionArray {
    /// Stamp and optical frame of the image.
    pub header: Header,
    /// The detections (possibly none).
    pub detections: Vec<AprilTagDetection>,
}

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// Child frame.
    #[serde(deserialize_with = "de_string")]
    pub child_frame_id: String,
    /// `parent_from_child`.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

/// A ROS 2 message type of this module.
pub trait RosMessage: Serialize + DeserializeOwned {
    /// Its full name, `pkg/msg/Type` (the MCAP schema name).
    const TYPE_NAME: &'static str;
}

macro_rules! ros_message {
    ($($t:ty => $name:literal),* $(,)?) => {
        $(impl RosMessage for $t { const TYPE_NAME: &'static str = $name; })*
    };
}

ros_message! {
    PoseStamped => "geometry_msgs/msg/PoseStamped",
    PoseWithCovarianceStamped => "geometry_msgs/msg/PoseWithCovarianceStamped",
    Odometry => "nav_msgs/msg/Odometry",
    CameraInfo => "sensor_msgs/msg/CameraInfo",
    AprilTagDetectionArray => "apriltag_msgs/msg/AprilTagDetectionArray",
    TfMessage => "tf2_msgs/msg/TFMessage",
}

/// The `.msg` texts (field lines of the upstream files, comments removed; see the module docs).
const DEFINITIONS: &[(&str, &str)] = &[
    ("builtin_interfaces/msg/Time", "int32 sec\nuint32 nanosec\n"),
    ("std_msgs/msg/Header", "builtin_interfaces/Time stamp\nstring frame_id\n"),
    ("geometry_msgs/msg/Point", "float64 x\nfloat64 y\nfloat64 z\n"),
    ("geometry_msgs/msg/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
    ("geometry_msgs/msg/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"),
    ("geometry_msgs/msg/Pose", "Point position\nQuaternion orientation\n"),
    ("geometry_msgs/msg/PoseStamped", "std_msgs/Header header\nPose pose\n"),
    ("geometry_msgs/msg/PoseWithCovariance", "Pose pose\nfloat64[36] covariance\n"),
    ("geometry_msgs/msg/PoseWithCovarianceStamped", "std_msgs/Header header\nPoseWithCovariance pose\n"),
    ("geometry_msgs/msg/Twist", "Vector3 linear\nVector3 angular\n"),
    ("geometry_msgs/msg/TwistWithCovariance", "Twist twist\nfloat64[36] covariance\n"),
    ("geometry_msgs/msg/Transform", "Vector3 translation\nQuaternion rotation\n"),
    ("geometry_msgs/msg/TransformStamped", "std_msgs/Header header\nstring child_frame_id\nTransform transform\n"),
    (
        "nav_msgs/msg/Odometry",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n\
         geometry_msgs/TwistWithCovariance twist\n",
    ),
    (
        "sensor_msgs/msg/RegionOfInterest",
        "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
    ),
    (
        "sensor_msgs/msg/CameraInfo",
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\n\
         float64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nRegionOfInterest roi\n",
    ),
    ("tf2_msgs/msg/TFMessage", "geometry_msgs/TransformStamped[] transforms\n"),
    ("apriltag_msgs/msg/Point", "float64 x\nfloat64 y\n"),
    (
        "apriltag_msgs/msg/AprilTagDetection",
        "string family\nint32 id\nint32 hamming\nfloat32 goodness\nfloat32 decision_margin\nPoint centre\n\
         Point[4] corners\nfloat64[9] homography\n",
    ),
    ("apriltag_msgs/msg/AprilTagDetectionArray", "std_msgs/Header header\nAprilTagDetection[] detections\n"),
];

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

/// `pkg/Type` or `pkg/msg/Type` as `(pkg, Type)`.
fn split_type_name(name: &str) -> Option<(&str, &str)> {
    let mut parts = name.split('/');
    match (parts.next(), parts.next(), parts.next(), parts.next()) {
        (Some(pkg), Some(ty), None, None) => Some((pkg, ty)),
        (Some(pkg), Some("msg"), Some(ty), None) => Some((pkg, ty)),
        _ => None,
    }
}

/// `pkg/msg/Type` of `pkg/Type` or `pkg/msg/Type` (schema names are compared in this form).
pub fn canonical_type_name(name: &str) -> String {
    match split_type_name(name) {
        Some((pkg, ty)) => format!("{pkg}/msg/{ty}"),
        None => name.to_string(),
    }
}

/// The `.msg` text of one type (without its dependencies), if it is one of this module's.
pub fn message_text(type_name: &str) -> Option<&'static str> {
    let canonical = canonical_type_name(type_name);
    DEFINITIONS
        .iter()
        .find(|(n, _)| *n == canonical)
        .map(|(_, text)| *text)
}

/// The complex field types of a `.msg` text as `pkg/Type`, sorted, relative names resolved in
/// `package` (rosbag2's rule). Constants are of primitive types, so they are skipped with them.
fn dependencies(text: &str, package: &str) -> BTreeSet<String> {
    let mut deps = BTreeSet::new();
    for line in text.lines() {
        let line = line.split('#').next().unwrap_or("").trim();
        let Some(ty) = line.split_whitespace().next() else {
            continue;
        };
        let base = ty.split('[').next().unwrap_or(ty);
        let base = base.split("<=").next().unwrap_or(base); // bounded string `string<=N`
        if PRIMITIVES.contains(&base) {
            continue;
        }
        deps.insert(if base.contains('/') {
            base.to_string()
        } else {
            format!("{package}/{base}")
        });
    }
    deps
}

/// The complete `ros2msg` definition of a type (its text and all its dependencies, in
/// rosbag2's order and format), or `None` if a type in it is not one of this module's.
pub fn full_definition(type_name: &str) -> Option<String> {
    fn append(type_name: &str, seen: &mut BTreeSet<String>) -> Option<String> {
        let (package, _) = split_type_name(type_name)?;
        let text = message_text(type_name)?;
        let mut out = text.to_string();
        for dep in dependencies(text, package) {
            if seen.insert(dep.clone()) {
                out.push('\n');
                out.push_str(&"=".repeat(80));
                out.push_str("\nMSG: ");
                out.push_str(&dep);
                out.push('\n');
                out.push_str(&append(&dep, seen)?);
            }
        }
        Some(out)
    }
    append(type_name, &mut BTreeSet::new())
}

/// The schema data of a message type of this module.
pub fn schema_of<M: RosMessage>() -> String {
    full_definition(M::TYPE_NAME).expect("every RosMessage has its definitions in DEFINITIONS")
}

/// A message as a CDR payload: the encapsulation header `00 01 00 00`, then little-endian CDR.
pub fn encode<M: Serialize>(message: &M) -> Result<Vec<u8>, cdr::Error> {
    cdr::serialize::<_, _, cdr::CdrLe>(message, cdr::Infinite)
}

/// A CDR payload (either byte order, from its encapsulation header) as a message. Never reads
/// or allocates past the payload: a corrupt length is an error.
pub fn decode<M: DeserializeOwned>(payload: &[u8]) -> Result<M, cdr::Error> {
    cdr::deserialize_from::<_, M, _>(payload, cdr::Bounded(payload.len() as u64))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_definition_resolves_and_names_are_unique() {
        assert!(DEFINITIONS.len() >= 20);
        let names: BTreeSet<_> = DEFINITIONS.iter().map(|(n, _)| *n).collect();
        assert_eq!(names.len(), DEFINITIONS.len());
        for (name, _) in DEFINITIONS {
            assert!(full_definition(name).is_some(), "{name} does not resolve");
        }
    }

    #[test]
    fn time_grid_round_trips() {
        for ns in [
            0,
            1,
            999_999_999,
            1_000_000_000,
            33_333_333 * 917,
            86_400 * NS_PER_S + 7,
        ] {
            assert_eq!(ns_from_time_s(time_s_from_ns(ns)), Some(ns));
            assert_eq!(Time::from_ns(ns).to_ns(), Some(ns as i64));
        }
        assert_eq!(ns_from_time_s(-1e-3), None);
        assert_eq!(ns_from_time_s(f64::NAN), None);
    }
}

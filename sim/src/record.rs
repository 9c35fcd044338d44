//! A flight as one MCAP file in ROS 2 encoding, which rosbag2-based tools, Foxglove, evo and
//! Rerun open as a ROS 2 bag, and which [`read_flight`] turns back into the same [`Flight`].
//!
//! # Layout
//!
//! Profile `ros2`; every channel has message encoding `cdr` and a `ros2msg` schema with the
//! complete definition (see [`crate::ros2`] for the encoding, the schema texts and the clock).
//!
//! ```text
//! topic                 type                                       frame            one per
//! /tf_static            tf2_msgs/msg/TFMessage                     base_link →      flight (first stamp)
//!                                                                  camera_optical_frame: T_cv⁻¹;
//!                                                                  world → odom: the start pose
//! /ground_truth         geometry_msgs/msg/PoseStamped              world            ground-truth sample
//!                       pose = world_from_vehicle
//! /tf                   tf2_msgs/msg/TFMessage                     world →          ground-truth sample
//!                       the same pose as a transform, so that      base_link
//!                       TF viewers (Rerun, Foxglove, tf2) place the vehicle and its camera
//!                       in the world
//! /odometry             nav_msgs/msg/Odometry                      odom, child      odometry sample
//!                       twist = [v; ω] in base_link (body frame)   base_link
//!                       twist covariance = diag(σ_v², σ_v², σ_v², σ_ω², σ_ω², σ_ω²) (white noise only)
//!                       pose = identity, covariance[0] = −1: "not provided" (sensor_msgs/Imu rule)
//! /camera/camera_info   sensor_msgs/msg/CameraInfo                 camera_optical_  camera frame
//!                       plumb_bob, d = 0⁵, K, R = 1, P = [K 0]     frame
//! /tag_detections       apriltag_msgs/msg/AprilTagDetectionArray   camera_optical_  camera frame (also
//!                       family tag36h11, corners in pixels BL BR   frame            when empty)
//!                       TR TL, centre and homography from them, hamming 0,
//!                       goodness 0, decision_margin 0 (no image: not simulated)
//! /ekf/pose             geometry_msgs/msg/PoseWithCovarianceStamped world           estimate sample
//!                       (write_flight_with_estimate only)          (covariance as the caller gives it)
//! ```
//!
//! The homography maps tag coordinates (x right, y down, corners at ±1: BL (−1, 1), BR (1, 1),
//! TR (1, −1), TL (−1, −1), as AprilTag 3 defines them) to pixels with `h₃₃ = 1`; the centre is
//! the image of (0, 0). Degenerate corners give a zero homography and the corners' mean.
//!
//! Everything else of a flight is in four metadata records of string pairs, whose floats are
//! written in Rust's shortest round-trip form so that they read back bit for bit:
//!
//! ```text
//! pga_tapp/flight        format_version, scenario, scenario_sha256, phase, trajectory, seed,
//!                        altitude_m, plan, parameters_json, camera_rate_hz
//! pga_tapp/camera        fu_px fv_px cu_px cv_px width_px height_px,
//!                        camera_from_vehicle.translation_m ("x y z"),
//!                        camera_from_vehicle.rotation_xyzw ("x y z w")
//! pga_tapp/sensor_noise  sigma_px sigma_px_per_m odometry_sigma_mps odometry_sigma_radps
//! pga_tapp/tag_map       count; per tag i (5 digits): i.tag_id i.location i.center_m
//!                        i.normal i.size_m
//! ```
//!
//! and, for people and other tools, the same as one JSON attachment `flight.json` (the reader
//! does not use it: serde_json's default float parsing is not exact).
//!
//! # Guarantees
//!
//! - Deterministic: the same flight gives the same bytes (no wall clock; fixed chunk size
//!   1 MiB, zstd level 3 single-threaded, fixed record order).
//! - `read_flight(write_flight(f)) == f` when every time of `f` is on the nanosecond grid
//!   ([`crate::ros2::time_s_from_ns`]); otherwise times move by at most 0.5 ns.
//! - Writing is atomic: the bytes are built in memory, written to a temporary file in the
//!   target's directory, synced and renamed over the target. On any error the temporary file is
//!   removed and the target is as it was (absent, or the previous file).
//! - Reading checks every CRC the file carries (chunks, data section, summary) before it decodes
//!   a message, finds topics by name and schemas by type name (not by ids), and answers a
//!   truncated, corrupt or foreign file with a [`RecordError`] naming the file and the problem.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::io::Cursor;
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata, Record};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{Attachment, Compression, McapError, WriteOptions, Writer};
use nalgebra::{SMatrix, SVector, Translation3};
use planner::camera::{CameraRig, Pinhole};
use planner::math::{Iso3, Real, Vec2, Vec3};

use crate::flight::{
    CameraFrame, Flight, FlightInfo, GroundTruth, MapTag, Odometry, SensorNoise, TagDetection,
    Trajectory,
};
use crate::ros2::{self, RosMessage};

/// Ground truth, `geometry_msgs/msg/PoseStamped`.
pub const TOPIC_GROUND_TRUTH: &str = "/ground_truth";
/// Odometry, `nav_msgs/msg/Odometry`.
pub const TOPIC_ODOMETRY: &str = "/odometry";
/// Camera calibration per frame, `sensor_msgs/msg/CameraInfo`.
pub const TOPIC_CAMERA_INFO: &str = "/camera/camera_info";
/// Tag detections per frame, `apriltag_msgs/msg/AprilTagDetectionArray`.
pub const TOPIC_TAG_DETECTIONS: &str = "/tag_detections";
/// The camera mount, `tf2_msgs/msg/TFMessage`.
pub const TOPIC_TF_STATIC: &str = "/tf_static";
/// The ground truth as a transform, `tf2_msgs/msg/TFMessage` (`world → base_link`).
pub const TOPIC_TF: &str = "/tf";
/// The estimator's poses, `geometry_msgs/msg/PoseWithCovarianceStamped`.
pub const TOPIC_ESTIMATE: &str = "/ekf/pose";

/// Metadata record with the flight's identity and parameters.
pub const METADATA_FLIGHT: &str = "pga_tapp/flight";
/// Metadata record with the camera intrinsics and `T_cv`.
pub const METADATA_CAMERA: &str = "pga_tapp/camera";
/// Metadata record with the sensor noise.
pub const METADATA_NOISE: &str = "pga_tapp/sensor_noise";
/// Metadata record with the tag map.
pub const METADATA_TAG_MAP: &str = "pga_tapp/tag_map";
/// The JSON attachment (informational copy of the metadata).
pub const ATTACHMENT_JSON: &str = "flight.json";

/// Version of the metadata layout above.
const FORMAT_VERSION: &str = "1";
/// Uncompressed chunk size target, bytes.
const CHUNK_SIZE: u64 = 1 << 20;
/// Largest record (or decompressed chunk) the reader accepts beyond the file's own size: a
/// bound on what a corrupt length field can make it allocate.
const MAX_RECORD_BYTES: usize = 256 << 20;
/// zstd level.
const ZSTD_LEVEL: u32 = 3;
/// The library string of the header record (no build-specific text: it is part of the bytes).
const LIBRARY: &str = concat!(
    "pga-tapp sim ",
    env!("CARGO_PKG_VERSION"),
    " (mcap-rs 0.26)"
);

/// One pose of an estimator, for `/ekf/pose`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimatedPose {
    /// Time since the start of the flight, seconds.
    pub t_s: Real,
    /// The estimated pose, `world_from_vehicle`.
    pub world_from_vehicle: Iso3,
    /// Covariance, row-major 6×6 in ROS order (x y z rotX rotY rotZ); ROS reads it as the
    /// uncertainty of the pose in the `world` frame. The caller converts its own.
    pub covariance: [f64; 36],
}

/// What can go wrong recording or reading a flight.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The flight breaks a rule of the recording (times, ids); nothing was written.
    #[error("cannot record the flight: {what}")]
    InvalidFlight {
        /// What is wrong and where, e.g. `ground_truth[3]: t_s = NaN`.
        what: String,
    },
    /// The MCAP writer failed in memory (a bug, not a user error).
    #[error("cannot encode the flight as MCAP: {what}")]
    Encode {
        /// The writer's or CDR encoder's message.
        what: String,
    },
    /// Reading or writing the file failed.
    #[error("{}: cannot {action}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file does not start with MCAP's magic bytes: some other kind of file.
    #[error("{}: not an MCAP file (it does not start with MCAP's magic bytes); give a flight that `sim fly` or `eval` wrote", path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// The file is not a complete, intact MCAP file.
    #[error("{}: not a valid MCAP file (truncated or corrupt)", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the MCAP reader found (bad magic, CRC mismatch, unexpected end, ...).
        source: McapError,
    },
    /// A topic that a flight needs is not in the file.
    #[error("{}: no topic `{topic}` of type {type_name}", path.display())]
    MissingTopic {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: &'static str,
        /// The ROS 2 type expected on it.
        type_name: &'static str,
    },
    /// A topic has a schema or encoding the reader cannot decode.
    #[error("{}: topic `{topic}` is {found}, expected {expected}", path.display())]
    WrongType {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Its schema name and encodings.
        found: String,
        /// What the reader decodes.
        expected: String,
    },
    /// A message does not decode or holds an impossible value.
    #[error("{}: topic `{topic}`, message {index} (log time {log_time_ns} ns): {what}", path.display())]
    BadMessage {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Index of the message within its topic, in file order.
        index: usize,
        /// Its MCAP log time.
        log_time_ns: u64,
        /// What is wrong.
        what: String,
    },
    /// The file decodes, but what it holds is not a flight the estimator can use.
    #[error("{}: {what}; give a flight that `sim fly` or `eval` wrote, or correct the writer that made it", path.display())]
    ImpossibleFlight {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// A metadata record is missing or malformed.
    #[error("{}: metadata `{name}`: {what}", path.display())]
    BadMetadata {
        /// The file.
        path: PathBuf,
        /// The metadata record.
        name: String,
        /// What is missing or wrong.
        what: String,
    },
}

fn encode_error(e: impl std::fmt::Display) -> RecordError {
    RecordError::Encode {
        what: e.to_string(),
    }
}

// ------------------------------------------------------------------------------------------
// Writing
// ------------------------------------------------------------------------------------------

/// Writes a flight to `path` (atomically; see the module docs).
pub fn write_flight(flight: &Flight, path: &Path) -> Result<(), RecordError> {
    let bytes = encode_flight(flight, None)?;
    write_file_atomically(path, &bytes)
}

/// Writes a flight and an estimate of it (`/ekf/pose`) to `path` (atomically).
pub fn write_flight_with_estimate(
    flight: &Flight,
    estimate: &[EstimatedPose],
    path: &Path,
) -> Result<(), RecordError> {
    let bytes = encode_flight(flight, Some(estimate))?;
    write_file_atomically(path, &bytes)
}

/// The MCAP bytes of a flight (and an estimate, which adds `/ekf/pose` even when empty).
pub fn encode_flight(
    flight: &Flight,
    estimate: Option<&[EstimatedPose]>,
) -> Result<Vec<u8>, RecordError> {
    let stamps = validate(flight, estimate)?;

    let mut writer = WriteOptions::new()
        .profile(ros2::PROFILE)
        .library(LIBRARY)
        .compression(Some(Compression::Zstd))
        .compression_level(ZSTD_LEVEL)
        .compression_threads(0)
        .chunk_size(Some(CHUNK_SIZE))
        .create(Cursor::new(Vec::new()))
        .map_err(encode_error)?;

    for record in metadata_records(flight) {
        writer.write_metadata(&record).map_err(encode_error)?;
    }
    writer
        .attach(&Attachment {
            log_time: 0,
            create_time: 0,
            name: ATTACHMENT_JSON.into(),
            media_type: "application/json".into(),
            data: Cow::Owned(flight_json(flight).into_bytes()),
        })
        .map_err(encode_error)?;

    // Channels in a fixed order (so ids are fixed), messages merged by time, then by this order.
    let stream = ros2::stream_qos_yaml;
    let tf_channel =
        add_channel::<ros2::TfMessage>(&mut writer, TOPIC_TF_STATIC, ros2::latched_qos_yaml())?;
    let gt_channel = add_channel::<ros2::PoseStamped>(&mut writer, TOPIC_GROUND_TRUTH, stream())?;
    let odom_channel = add_channel::<ros2::Odometry>(&mut writer, TOPIC_ODOMETRY, stream())?;
    let info_channel = add_channel::<ros2::CameraInfo>(&mut writer, TOPIC_CAMERA_INFO, stream())?;
    let det_channel =
        add_channel::<ros2::AprilTagDetectionArray>(&mut writer, TOPIC_TAG_DETECTIONS, stream())?;
    let tf_gt_channel = add_channel::<ros2::TfMessage>(&mut writer, TOPIC_TF, stream())?;
    let est_channel = match estimate {
        Some(_) => Some(add_channel::<ros2::PoseWithCovarianceStamped>(
            &mut writer,
            TOPIC_ESTIMATE,
            stream(),
        )?),
        None => None,
    };

    let mut out: Vec<Outgoing> = Vec::new();
    let mut push = |ns: u64, channel: u16, index: usize, payload: Vec<u8>| {
        out.push(Outgoing {
            log_time_ns: ns,
            channel,
            index,
            payload,
        });
    };

    let first_ns = stamps.first_ns;
    push(
        first_ns,
        tf_channel,
        0,
        encode(&tf_static(
            &flight.camera,
            flight.ground_truth.first().map(|g| &g.world_from_vehicle),
            first_ns,
        ))?,
    );
    for (i, (gt, &ns)) in flight
        .ground_truth
        .iter()
        .zip(&stamps.ground_truth)
        .enumerate()
    {
        let msg = ros2::PoseStamped {
            header: header(ns, ros2::WORLD_FRAME),
            pose: ros2::Pose::from_iso(&gt.world_from_vehicle),
        };
        push(ns, gt_channel, i, encode(&msg)?);
        let tf = ros2::TfMessage {
            transforms: vec![ros2::TransformStamped {
                header: header(ns, ros2::WORLD_FRAME),
                child_frame_id: ros2::VEHICLE_FRAME.to_string(),
                transform: ros2::Transform::from_iso(&gt.world_from_vehicle),
            }],
        };
        push(ns, tf_gt_channel, i, encode(&tf)?);
    }
    let twist_covariance = odometry_covariance(&flight.noise);
    for (i, (od, &ns)) in flight.odometry.iter().zip(&stamps.odometry).enumerate() {
        push(
            ns,
            odom_channel,
            i,
            encode(&odometry_message(od, ns, twist_covariance))?,
        );
    }
    let info_template = camera_info(&flight.camera.pinhole);
    for (i, (frame, &ns)) in flight.frames.iter().zip(&stamps.frames).enumerate() {
        let mut info = info_template.clone();
        info.header.stamp = ros2::Time::from_ns(ns);
        push(ns, info_channel, i, encode(&info)?);
        push(ns, det_channel, i, encode(&detection_array(frame, ns))?);
    }
    if let (Some(channel), Some(estimate)) = (est_channel, estimate) {
        for (i, (e, &ns)) in estimate.iter().zip(&stamps.estimate).enumerate() {
            let msg = ros2::PoseWithCovarianceStamped {
                header: header(ns, ros2::WORLD_FRAME),
                pose: ros2::PoseWithCovariance {
                    pose: ros2::Pose::from_iso(&e.world_from_vehicle),
                    covariance: ros2::Covariance6(e.covariance),
                },
            };
            push(ns, channel, i, encode(&msg)?);
        }
    }
    // Channel ids follow the fixed order above, so (time, channel, index) is a total order.
    out.sort_by_key(|m| (m.log_time_ns, m.channel, m.index));

    let mut sequence: HashMap<u16, u32> = HashMap::new();
    for m in &out {
        let seq = sequence.entry(m.channel).or_insert(0);
        let header = MessageHeader {
            channel_id: m.channel,
            sequence: *seq,
            log_time: m.log_time_ns,
            publish_time: m.log_time_ns,
        };
        *seq = seq.wrapping_add(1);
        writer
            .write_to_known_channel(&header, &m.payload)
            .map_err(encode_error)?;
    }
    writer.finish().map_err(encode_error)?;
    Ok(writer.into_inner().into_inner())
}

struct Outgoing {
    log_time_ns: u64,
    channel: u16,
    index: usize,
    payload: Vec<u8>,
}

fn encode<M: serde::Serialize>(message: &M) -> Result<Vec<u8>, RecordError> {
    ros2::encode(message).map_err(encode_error)
}

/// A channel of `M` on `topic`, with the offered QoS that rosbag2 records in its metadata
/// (`qos_yaml`: [`ros2::latched_qos_yaml`] or [`ros2::stream_qos_yaml`]).
fn add_channel<M: RosMessage>(
    writer: &mut Writer<Cursor<Vec<u8>>>,
    topic: &str,
    qos_yaml: String,
) -> Result<u16, RecordError> {
    let schema = ros2::schema_of::<M>();
    let schema_id = writer
        .add_schema(M::TYPE_NAME, ros2::SCHEMA_ENCODING, schema.as_bytes())
        .map_err(encode_error)?;
    let metadata = BTreeMap::from([(ros2::QOS_METADATA_KEY.to_string(), qos_yaml)]);
    writer
        .add_channel(schema_id, topic, ros2::MESSAGE_ENCODING, &metadata)
        .map_err(encode_error)
}

fn header(ns: u64, frame: &str) -> ros2::Header {
    ros2::Header {
        stamp: ros2::Time::from_ns(ns),
        frame_id: frame.to_string(),
    }
}

/// The nanosecond stamps of every sample, checked.
struct Stamps {
    first_ns: u64,
    ground_truth: Vec<u64>,
    odometry: Vec<u64>,
    frames: Vec<u64>,
    estimate: Vec<u64>,
}

/// Times finite, in `[0, 2³¹)` s and non-decreasing per stream; tag ids fit `int32`.
fn validate(flight: &Flight, estimate: Option<&[EstimatedPose]>) -> Result<Stamps, RecordError> {
    fn stream(name: &str, times: impl Iterator<Item = Real>) -> Result<Vec<u64>, RecordError> {
        let mut out: Vec<u64> = Vec::new();
        let mut previous = None;
        for (i, t_s) in times.enumerate() {
            let ns = ros2::ns_from_time_s(t_s).ok_or_else(|| RecordError::InvalidFlight {
                what: format!("{name}[{i}]: t_s = {t_s} is not a time in [0, 2^31) s"),
            })?;
            if let Some(prev) = previous {
                if t_s < prev {
                    return Err(RecordError::InvalidFlight {
                        what: format!(
                            "{name}[{i}]: t_s = {t_s} s comes before {name}[{}] at {prev} s",
                            i - 1
                        ),
                    });
                }
            }
            previous = Some(t_s);
            out.push(ns);
        }
        Ok(out)
    }
    let ground_truth = stream("ground_truth", flight.ground_truth.iter().map(|s| s.t_s))?;
    let odometry = stream("odometry", flight.odometry.iter().map(|s| s.t_s))?;
    let frames = stream("frames", flight.frames.iter().map(|s| s.t_s))?;
    let estimate = stream("estimate", estimate.unwrap_or(&[]).iter().map(|s| s.t_s))?;
    for (i, frame) in flight.frames.iter().enumerate() {
        if let Some(d) = frame.detections.iter().find(|d| d.tag_id > i32::MAX as u32) {
            return Err(RecordError::InvalidFlight {
                what: format!(
                    "frames[{i}]: tag id {} does not fit the message's int32",
                    d.tag_id
                ),
            });
        }
    }
    let first_ns = [&ground_truth, &odometry, &frames, &estimate]
        .iter()
        .filter_map(|s| s.first().copied())
        .min();
    Ok(Stamps {
        first_ns: first_ns.unwrap_or(0),
        ground_truth,
        odometry,
        frames,
        estimate,
    })
}

/// `/tf_static`: `base_link → camera_optical_frame` is `vehicle_from_camera = T_cv⁻¹`; and
/// `world → odom` is the start pose (`world_from_vehicle` of the first ground-truth sample),
/// the origin of `/odometry`'s frame (REP 105: odometry starts where the vehicle starts), so
/// that the tree holds every frame the bag names.
fn tf_static(camera: &CameraRig, start: Option<&Iso3>, ns: u64) -> ros2::TfMessage {
    let mut transforms = vec![ros2::TransformStamped {
        header: header(ns, ros2::VEHICLE_FRAME),
        child_frame_id: ros2::CAMERA_FRAME.to_string(),
        transform: ros2::Transform::from_iso(&camera.camera_from_vehicle.inverse()),
    }];
    if let Some(world_from_odom) = start {
        transforms.push(ros2::TransformStamped {
            header: header(ns, ros2::WORLD_FRAME),
            child_frame_id: ros2::ODOM_FRAME.to_string(),
            transform: ros2::Transform::from_iso(world_from_odom),
        });
    }
    ros2::TfMessage { transforms }
}

fn odometry_covariance(noise: &SensorNoise) -> ros2::Covariance6 {
    let v = noise.odometry_sigma_mps * noise.odometry_sigma_mps;
    let w = noise.odometry_sigma_radps * noise.odometry_sigma_radps;
    ros2::Covariance6::diagonal([v, v, v, w, w, w])
}

fn odometry_message(od: &Odometry, ns: u64, twist_covariance: ros2::Covariance6) -> ros2::Odometry {
    let v = od.linear_mps;
    let w = od.angular_radps;
    ros2::Odometry {
        header: header(ns, ros2::ODOM_FRAME),
        child_frame_id: ros2::VEHICLE_FRAME.to_string(),
        pose: ros2::PoseWithCovariance {
            pose: ros2::Pose::default(),
            covariance: ros2::Covariance6::not_provided(),
        },
        twist: ros2::TwistWithCovariance {
            twist: ros2::Twist {
                linear: ros2::Vector3 {
                    x: v.x,
                    y: v.y,
                    z: v.z,
                },
                angular: ros2::Vector3 {
                    x: w.x,
                    y: w.y,
                    z: w.z,
                },
            },
            covariance: twist_covariance,
        },
    }
}

/// CameraInfo of an undistorted pinhole: plumb_bob with zero coefficients, R = 1, P = [K | 0].
fn camera_info(pinhole: &Pinhole) -> ros2::CameraInfo {
    let Pinhole {
        fu_px,
        fv_px,
        cu_px,
        cv_px,
        width_px,
        height_px,
    } = *pinhole;
    ros2::CameraInfo {
        header: header(0, ros2::CAMERA_FRAME),
        height: height_px,
        width: width_px,
        distortion_model: "plumb_bob".to_string(),
        d: vec![0.0; 5],
        k: [fu_px, 0.0, cu_px, 0.0, fv_px, cv_px, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            fu_px, 0.0, cu_px, 0.0, 0.0, fv_px, cv_px, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
        binning_x: 0,
        binning_y: 0,
        roi: ros2::RegionOfInterest::default(),
    }
}

/// Tag coordinates of the corners BL, BR, TR, TL (AprilTag 3: x right, y down, side 2).
pub const TAG_CORNERS: [(f64, f64); 4] = [(-1.0, 1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)];

/// The homography (row-major, `h₃₃ = 1`) taking [`TAG_CORNERS`] to `corners_px`, by the
/// 8×8 direct linear transform; `None` if the corners are degenerate.
pub fn tag_homography(corners_px: &[Vec2; 4]) -> Option<[f64; 9]> {
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    let mut b = SVector::<f64, 8>::zeros();
    for (k, ((x, y), uv)) in TAG_CORNERS.iter().zip(corners_px).enumerate() {
        let (u, v) = (uv.x, uv.y);
        let r = 2 * k;
        a.row_mut(r)
            .copy_from_slice(&[*x, *y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y]);
        a.row_mut(r + 1)
            .copy_from_slice(&[0.0, 0.0, 0.0, *x, *y, 1.0, -v * x, -v * y]);
        b[r] = u;
        b[r + 1] = v;
    }
    let h = a.lu().solve(&b)?;
    let out = [h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], 1.0];
    out.iter().all(|v| v.is_finite()).then_some(out)
}

fn detection_array(frame: &CameraFrame, ns: u64) -> ros2::AprilTagDetectionArray {
    let detections = frame
        .detections
        .iter()
        .map(|d| {
            let corners = d.corners_px.map(|c| ros2::PixelPoint { x: c.x, y: c.y });
            let (homography, centre) = match tag_homography(&d.corners_px) {
                // The image of the tag centre (0, 0) is the third column over h₃₃ = 1.
                Some(h) => (h, ros2::PixelPoint { x: h[2], y: h[5] }),
                None => {
                    let mean = d.corners_px.iter().sum::<Vec2>() / 4.0;
                    (
                        [0.0; 9],
                        ros2::PixelPoint {
                            x: mean.x,
                            y: mean.y,
                        },
                    )
                }
            };
            ros2::AprilTagDetection {
                family: ros2::TAG_FAMILY.to_string(),
                id: d.tag_id as i32,
                hamming: 0,
                goodness: 0.0,
                decision_margin: 0.0,
                centre,
                corners,
                homography,
            }
        })
        .collect();
    ros2::AprilTagDetectionArray {
        header: header(ns, ros2::CAMERA_FRAME),
        detections,
    }
}

/// A float in Rust's shortest form that parses back to the same bits.
fn fmt_f64(v: Real) -> String {
    format!("{v:?}")
}

fn fmt_vec(values: &[Real]) -> String {
    values
        .iter()
        .map(|v| fmt_f64(*v))
        .collect::<Vec<_>>()
        .join(" ")
}

fn metadata_records(flight: &Flight) -> Vec<Metadata> {
    let record = |name: &str, pairs: Vec<(String, String)>| Metadata {
        name: name.to_string(),
        metadata: pairs.into_iter().collect(),
    };
    let info = &flight.info;
    let flight_md = record(
        METADATA_FLIGHT,
        vec![
            ("format_version".into(), FORMAT_VERSION.into()),
            ("scenario".into(), info.scenario.clone()),
            ("scenario_sha256".into(), info.scenario_sha256.clone()),
            ("phase".into(), info.phase.clone()),
            (
                "trajectory".into(),
                info.trajectory.label().to_ascii_lowercase(),
            ),
            ("seed".into(), info.seed.to_string()),
            ("altitude_m".into(), fmt_f64(info.altitude_m)),
            ("plan".into(), info.plan.clone()),
            ("parameters_json".into(), info.parameters_json.clone()),
            ("camera_rate_hz".into(), fmt_f64(flight.camera_rate_hz)),
        ],
    );
    let p = &flight.camera.pinhole;
    let t_cv = &flight.camera.camera_from_vehicle;
    let q = t_cv.rotation.quaternion();
    let camera_md = record(
        METADATA_CAMERA,
        vec![
            ("fu_px".into(), fmt_f64(p.fu_px)),
            ("fv_px".into(), fmt_f64(p.fv_px)),
            ("cu_px".into(), fmt_f64(p.cu_px)),
            ("cv_px".into(), fmt_f64(p.cv_px)),
            ("width_px".into(), p.width_px.to_string()),
            ("height_px".into(), p.height_px.to_string()),
            (
                "camera_from_vehicle.translation_m".into(),
                fmt_vec(t_cv.translation.vector.as_slice()),
            ),
            (
                "camera_from_vehicle.rotation_xyzw".into(),
                fmt_vec(&[q.i, q.j, q.k, q.w]),
            ),
        ],
    );
    let n = &flight.noise;
    let noise_md = record(
        METADATA_NOISE,
        vec![
            ("sigma_px".into(), fmt_f64(n.sigma_px)),
            ("sigma_px_per_m".into(), fmt_f64(n.sigma_px_per_m)),
            ("odometry_sigma_mps".into(), fmt_f64(n.odometry_sigma_mps)),
            (
                "odometry_sigma_radps".into(),
                fmt_f64(n.odometry_sigma_radps),
            ),
        ],
    );
    let mut tags = vec![("count".to_string(), flight.tag_map.len().to_string())];
    for (i, tag) in flight.tag_map.iter().enumerate() {
        tags.push((format!("{i:05}.tag_id"), tag.tag_id.to_string()));
        tags.push((format!("{i:05}.location"), tag.location.clone()));
        tags.push((format!("{i:05}.center_m"), fmt_vec(&tag.center)));
        tags.push((format!("{i:05}.normal"), fmt_vec(&tag.normal)));
        tags.push((format!("{i:05}.size_m"), fmt_f64(tag.size_m)));
    }
    vec![
        flight_md,
        camera_md,
        noise_md,
        record(METADATA_TAG_MAP, tags),
    ]
}

fn flight_json(flight: &Flight) -> String {
    let t_cv = &flight.camera.camera_from_vehicle;
    let q = t_cv.rotation.quaternion();
    let value = serde_json::json!({
        "format_version": FORMAT_VERSION,
        "info": flight.info,
        "camera": {
            "pinhole": flight.camera.pinhole,
            "camera_from_vehicle": {
                "translation_m": t_cv.translation.vector.as_slice(),
                "rotation_xyzw": [q.i, q.j, q.k, q.w],
            },
        },
        "camera_rate_hz": flight.camera_rate_hz,
        "noise": flight.noise,
        "tag_map": flight.tag_map,
    });
    serde_json::to_string_pretty(&value).expect("a JSON value always serializes")
}

/// Writes `bytes` to `path` by the planner's atomic writer (a temporary file renamed over it).
fn write_file_atomically(path: &Path, bytes: &[u8]) -> Result<(), RecordError> {
    planner::plan::write_atomically(path, bytes).map_err(|source| RecordError::Io {
        path: path.to_path_buf(),
        action: "write",
        source,
    })
}

// ------------------------------------------------------------------------------------------
// Reading
// ------------------------------------------------------------------------------------------

/// Reads a flight written by [`write_flight`] (or any MCAP with its topics and metadata).
pub fn read_flight(path: &Path) -> Result<Flight, RecordError> {
    let file = scan(path)?;

    let info_md = file.metadata(METADATA_FLIGHT)?;
    let version = info_md.get("format_version")?;
    if version != FORMAT_VERSION {
        return Err(info_md.error(format!(
            "format_version is {version}, this reader reads {FORMAT_VERSION}"
        )));
    }
    let trajectory: Trajectory = info_md
        .get("trajectory")?
        .parse()
        .map_err(|e: String| info_md.error(e))?;
    let info = FlightInfo {
        scenario: info_md.get("scenario")?.to_string(),
        scenario_sha256: info_md.get("scenario_sha256")?.to_string(),
        phase: info_md.get("phase")?.to_string(),
        trajectory,
        seed: info_md.parse("seed")?,
        altitude_m: info_md.parse("altitude_m")?,
        plan: info_md.get("plan")?.to_string(),
        parameters_json: info_md.get("parameters_json")?.to_string(),
    };
    let camera_rate_hz: Real = info_md.parse("camera_rate_hz")?;

    let cam_md = file.metadata(METADATA_CAMERA)?;
    let pinhole = Pinhole {
        fu_px: cam_md.parse("fu_px")?,
        fv_px: cam_md.parse("fv_px")?,
        cu_px: cam_md.parse("cu_px")?,
        cv_px: cam_md.parse("cv_px")?,
        width_px: cam_md.parse("width_px")?,
        height_px: cam_md.parse("height_px")?,
    };
    let [tx, ty, tz] = cam_md.floats::<3>("camera_from_vehicle.translation_m")?;
    let [qx, qy, qz, qw] = cam_md.floats::<4>("camera_from_vehicle.rotation_xyzw")?;
    let rotation = ros2::Quaternion {
        x: qx,
        y: qy,
        z: qz,
        w: qw,
    };
    let rotation = ros2::Pose {
        position: ros2::Point::default(),
        orientation: rotation,
    }
    .to_iso()
    .map_err(|e| cam_md.error(format!("camera_from_vehicle.rotation_xyzw: {e}")))?
    .rotation;
    let camera = CameraRig {
        pinhole,
        camera_from_vehicle: Iso3::from_parts(Translation3::new(tx, ty, tz), rotation),
    };

    let noise_md = file.metadata(METADATA_NOISE)?;
    let noise = SensorNoise {
        sigma_px: noise_md.parse("sigma_px")?,
        sigma_px_per_m: noise_md.parse("sigma_px_per_m")?,
        odometry_sigma_mps: noise_md.parse("odometry_sigma_mps")?,
        odometry_sigma_radps: noise_md.parse("odometry_sigma_radps")?,
    };

    let tags_md = file.metadata(METADATA_TAG_MAP)?;
    let count: usize = tags_md.parse("count")?;
    let mut tag_map = Vec::with_capacity(count.min(tags_md.map.len()));
    for i in 0..count {
        tag_map.push(MapTag {
            tag_id: tags_md.parse(&format!("{i:05}.tag_id"))?,
            location: tags_md.get(&format!("{i:05}.location"))?.to_string(),
            center: tags_md.floats::<3>(&format!("{i:05}.center_m"))?,
            normal: tags_md.floats::<3>(&format!("{i:05}.normal"))?,
            size_m: tags_md.parse(&format!("{i:05}.size_m"))?,
        });
    }

    let ground_truth = file
        .decode::<ros2::PoseStamped>(TOPIC_GROUND_TRUTH)?
        .into_iter()
        .map(|(m, msg)| {
            Ok(GroundTruth {
                t_s: file.time_s(&m, &msg.header.stamp)?,
                world_from_vehicle: msg.pose.to_iso().map_err(|e| file.bad(&m, e))?,
            })
        })
        .collect::<Result<Vec<_>, RecordError>>()?;

    let odometry = file
        .decode::<ros2::Odometry>(TOPIC_ODOMETRY)?
        .into_iter()
        .map(|(m, msg)| {
            let (v, w) = (msg.twist.twist.linear, msg.twist.twist.angular);
            Ok(Odometry {
                t_s: file.time_s(&m, &msg.header.stamp)?,
                linear_mps: Vec3::new(v.x, v.y, v.z),
                angular_radps: Vec3::new(w.x, w.y, w.z),
            })
        })
        .collect::<Result<Vec<_>, RecordError>>()?;

    // Every CameraInfo must describe the camera of the metadata.
    let expected_k = camera_info(&pinhole).k;
    for (m, msg) in file.decode::<ros2::CameraInfo>(TOPIC_CAMERA_INFO)? {
        if msg.k != expected_k || msg.width != pinhole.width_px || msg.height != pinhole.height_px {
            return Err(file.bad(
                &m,
                format!(
                    "camera {}×{} K {:?} differs from the metadata's {}×{} K {:?}",
                    msg.width, msg.height, msg.k, pinhole.width_px, pinhole.height_px, expected_k
                ),
            ));
        }
    }

    let frames = file
        .decode::<ros2::AprilTagDetectionArray>(TOPIC_TAG_DETECTIONS)?
        .into_iter()
        .map(|(m, msg)| {
            let detections = msg
                .detections
                .iter()
                .map(|d| {
                    let tag_id = u32::try_from(d.id)
                        .map_err(|_| file.bad(&m, format!("negative tag id {}", d.id)))?;
                    Ok(TagDetection {
                        tag_id,
                        corners_px: d.corners.map(|c| Vec2::new(c.x, c.y)),
                    })
                })
                .collect::<Result<Vec<_>, RecordError>>()?;
            Ok(CameraFrame {
                t_s: file.time_s(&m, &msg.header.stamp)?,
                detections,
            })
        })
        .collect::<Result<Vec<_>, RecordError>>()?;

    let flight = Flight {
        info,
        camera,
        camera_rate_hz,
        noise,
        tag_map,
        ground_truth,
        odometry,
        frames,
    };
    check_read_flight(&flight).map_err(|what| RecordError::ImpossibleFlight {
        path: path.to_path_buf(),
        what,
    })?;
    Ok(flight)
}

/// What a flight read from a file must satisfy before an estimator runs on it: a camera that
/// projects (a focal length of 0 made the PnP's SVD spin forever), noise the filter can weigh
/// by, one entry a tag id, and streams in strictly increasing time (a topic recorded twice, or
/// out of order, would count every sample twice).
fn check_read_flight(flight: &Flight) -> Result<(), String> {
    let p = &flight.camera.pinhole;
    let positive = |v: Real| v.is_finite() && v > 0.0;
    if !(positive(p.fu_px) && positive(p.fv_px)) {
        return Err(format!(
            "metadata `{METADATA_CAMERA}`: focal lengths fu_px = {}, fv_px = {} must be positive",
            p.fu_px, p.fv_px
        ));
    }
    if !(p.cu_px.is_finite() && p.cv_px.is_finite() && p.width_px > 0 && p.height_px > 0) {
        return Err(format!(
            "metadata `{METADATA_CAMERA}`: principal point ({}, {}) px in a {}×{} image: give a finite point and a non-empty image",
            p.cu_px, p.cv_px, p.width_px, p.height_px
        ));
    }
    if !positive(flight.camera_rate_hz) {
        return Err(format!(
            "metadata `{METADATA_FLIGHT}`: camera_rate_hz = {} must be positive",
            flight.camera_rate_hz
        ));
    }
    let n = &flight.noise;
    let non_negative = |v: Real| v.is_finite() && v >= 0.0;
    if !(positive(n.sigma_px)
        && non_negative(n.sigma_px_per_m)
        && non_negative(n.odometry_sigma_mps)
        && non_negative(n.odometry_sigma_radps))
    {
        return Err(format!(
            "metadata `{METADATA_NOISE}`: sigma_px = {} must be positive and sigma_px_per_m = {}, odometry_sigma_mps = {}, odometry_sigma_radps = {} finite and ≥ 0",
            n.sigma_px, n.sigma_px_per_m, n.odometry_sigma_mps, n.odometry_sigma_radps
        ));
    }
    let mut ids = std::collections::HashSet::new();
    for (i, t) in flight.tag_map.iter().enumerate() {
        if !ids.insert(t.tag_id) {
            return Err(format!(
                "metadata `{METADATA_TAG_MAP}`: tag id {} is mapped twice (entry {i:05} again): an estimator could not tell which tag it saw",
                t.tag_id
            ));
        }
        let normal = Vec3::from(t.normal);
        if !(t.center.iter().all(|v| v.is_finite())
            && (normal.norm() - 1.0).abs() < 1e-6
            && positive(t.size_m))
        {
            return Err(format!(
                "metadata `{METADATA_TAG_MAP}`: entry {i:05} (tag {}) has centre {:?}, normal {:?}, size {} m: give a finite centre, a unit normal and a positive size",
                t.tag_id, t.center, t.normal, t.size_m
            ));
        }
    }
    let increasing = |topic: &str, times: &mut dyn Iterator<Item = Real>| -> Result<(), String> {
        let mut previous: Option<Real> = None;
        for (i, t) in times.enumerate() {
            if !(t.is_finite() && t >= 0.0) {
                return Err(format!(
                    "topic `{topic}`, message {i}: stamp {t} s is not a time ≥ 0"
                ));
            }
            if let Some(prev) = previous.filter(|&prev| t <= prev) {
                return Err(format!(
                    "topic `{topic}`, message {i}: stamp {t} s does not come after the previous one ({prev} s): the topic is recorded twice or out of order"
                ));
            }
            previous = Some(t);
        }
        Ok(())
    };
    increasing(
        TOPIC_GROUND_TRUTH,
        &mut flight.ground_truth.iter().map(|s| s.t_s),
    )?;
    increasing(TOPIC_ODOMETRY, &mut flight.odometry.iter().map(|s| s.t_s))?;
    increasing(
        TOPIC_TAG_DETECTIONS,
        &mut flight.frames.iter().map(|s| s.t_s),
    )?;
    Ok(())
}

/// Reads the estimate (`/ekf/pose`) of a file written by [`write_flight_with_estimate`].
pub fn read_estimate(path: &Path) -> Result<Vec<EstimatedPose>, RecordError> {
    let file = scan(path)?;
    file.decode::<ros2::PoseWithCovarianceStamped>(TOPIC_ESTIMATE)?
        .into_iter()
        .map(|(m, msg)| {
            Ok(EstimatedPose {
                t_s: file.time_s(&m, &msg.header.stamp)?,
                world_from_vehicle: msg.pose.pose.to_iso().map_err(|e| file.bad(&m, e))?,
                covariance: msg.pose.covariance.0,
            })
        })
        .collect()
}

struct SchemaInfo {
    name: String,
    encoding: String,
}

struct ChannelInfo {
    topic: String,
    schema_id: u16,
    message_encoding: String,
}

struct RawMessage {
    channel_id: u16,
    log_time_ns: u64,
    payload: Vec<u8>,
}

/// Which message of a topic a decoded value came from (for errors).
struct MessageRef {
    topic: String,
    index: usize,
    log_time_ns: u64,
}

/// Everything of a file the reader uses, after every CRC has been checked.
struct ScannedFile {
    path: PathBuf,
    schemas: HashMap<u16, SchemaInfo>,
    channels: HashMap<u16, ChannelInfo>,
    messages: Vec<RawMessage>,
    metadata: HashMap<String, BTreeMap<String, String>>,
}

/// Reads the whole file linearly, validating chunk, data-section and summary CRCs and the
/// structure to the end magic; messages are kept as raw payloads until that has passed.
fn scan(path: &Path) -> Result<ScannedFile, RecordError> {
    let bytes = std::fs::read(path).map_err(|source| RecordError::Io {
        path: path.to_path_buf(),
        action: "read",
        source,
    })?;
    if !bytes.starts_with(mcap::MAGIC) && !mcap::MAGIC.starts_with(&bytes) {
        return Err(RecordError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    let mcap_error = |source| RecordError::Mcap {
        path: path.to_path_buf(),
        source,
    };
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_validate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_check_finishes_after_end_magic(true)
            .with_record_length_limit(bytes.len().max(MAX_RECORD_BYTES)),
    );
    let mut file = ScannedFile {
        path: path.to_path_buf(),
        schemas: HashMap::new(),
        channels: HashMap::new(),
        messages: Vec::new(),
        metadata: HashMap::new(),
    };
    let mut cursor = 0;
    let mut saw_footer = false;
    while let Some(event) = reader.next_event() {
        match event.map_err(mcap_error)? {
            LinearReadEvent::ReadRequest(wanted) => {
                // Hand over only what exists: a corrupt length never allocates past the file.
                let n = wanted.min(bytes.len() - cursor);
                reader.insert(n).copy_from_slice(&bytes[cursor..cursor + n]);
                reader.notify_read(n);
                cursor += n;
            }
            LinearReadEvent::Record { opcode, data } => match mcap::parse_record(opcode, data)
                .map_err(mcap_error)?
            {
                Record::Schema { header, .. } => {
                    file.schemas.insert(
                        header.id,
                        SchemaInfo {
                            name: header.name,
                            encoding: header.encoding,
                        },
                    );
                }
                Record::Channel(c) => {
                    file.channels.insert(
                        c.id,
                        ChannelInfo {
                            topic: c.topic,
                            schema_id: c.schema_id,
                            message_encoding: c.message_encoding,
                        },
                    );
                }
                Record::Message { header, data } => file.messages.push(RawMessage {
                    channel_id: header.channel_id,
                    log_time_ns: header.log_time,
                    payload: data.into_owned(),
                }),
                Record::Metadata(m) => file.metadata.entry(m.name).or_default().extend(m.metadata),
                Record::Footer(_) => saw_footer = true,
                _ => {}
            },
        }
    }
    if !saw_footer {
        return Err(mcap_error(McapError::BadFooter));
    }
    Ok(file)
}

/// One metadata record, with parsing that names the record and key on failure.
struct MetadataView<'a> {
    path: &'a Path,
    name: &'static str,
    map: &'a BTreeMap<String, String>,
}

impl MetadataView<'_> {
    fn error(&self, what: String) -> RecordError {
        RecordError::BadMetadata {
            path: self.path.to_path_buf(),
            name: self.name.to_string(),
            what,
        }
    }

    fn get(&self, key: &str) -> Result<&str, RecordError> {
        self.map
            .get(key)
            .map(String::as_str)
            .ok_or_else(|| self.error(format!("no key `{key}`")))
    }

    fn parse<T: std::str::FromStr>(&self, key: &str) -> Result<T, RecordError>
    where
        T::Err: std::fmt::Display,
    {
        let text = self.get(key)?;
        text.parse()
            .map_err(|e| self.error(format!("`{key}` = `{text}`: {e}")))
    }

    fn floats<const N: usize>(&self, key: &str) -> Result<[Real; N], RecordError> {
        let text = self.get(key)?;
        let values = text
            .split_whitespace()
            .map(str::parse::<Real>)
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| self.error(format!("`{key}` = `{text}`: {e}")))?;
        values.try_into().map_err(|v: Vec<Real>| {
            self.error(format!("`{key}` has {} numbers, expected {N}", v.len()))
        })
    }
}

impl ScannedFile {
    fn metadata(&self, name: &'static str) -> Result<MetadataView<'_>, RecordError> {
        let map = self
            .metadata
            .get(name)
            .ok_or_else(|| RecordError::BadMetadata {
                path: self.path.clone(),
                name: name.to_string(),
                what: "no such metadata record (not a flight written by sim::record?)".to_string(),
            })?;
        Ok(MetadataView {
            path: &self.path,
            name,
            map,
        })
    }

    fn bad(&self, m: &MessageRef, what: impl Into<String>) -> RecordError {
        RecordError::BadMessage {
            path: self.path.clone(),
            topic: m.topic.clone(),
            index: m.index,
            log_time_ns: m.log_time_ns,
            what: what.into(),
        }
    }

    fn time_s(&self, m: &MessageRef, stamp: &ros2::Time) -> Result<Real, RecordError> {
        let ns = stamp
            .to_ns()
            .ok_or_else(|| self.bad(m, format!("stamp nanosec {} ≥ 10⁹", stamp.nanosec)))?;
        Ok(ns as Real / 1e9)
    }

    /// Every message on `topic` (from every channel of that topic), decoded as `M` after
    /// checking the channel's schema name and encodings, in header-stamp order (stable).
    fn decode<M: RosMessage + HasStamp>(
        &self,
        topic: &'static str,
    ) -> Result<Vec<(MessageRef, M)>, RecordError> {
        let expected = ros2::canonical_type_name(M::TYPE_NAME);
        let mut channel_ids = Vec::new();
        for (id, channel) in &self.channels {
            if channel.topic != topic {
                continue;
            }
            let schema = self.schemas.get(&channel.schema_id);
            let name = schema.map(|s| ros2::canonical_type_name(&s.name));
            let schema_encoding = schema.map(|s| s.encoding.as_str()).unwrap_or("");
            // The layout is ours; any schema language naming the same type describes it.
            let schema_ok = matches!(schema_encoding, "ros2msg" | "ros2idl" | "omgidl");
            if name.as_deref() != Some(expected.as_str())
                || !schema_ok
                || channel.message_encoding != ros2::MESSAGE_ENCODING
            {
                return Err(RecordError::WrongType {
                    path: self.path.clone(),
                    topic: topic.to_string(),
                    found: format!(
                        "schema `{}` ({}), message encoding `{}`",
                        name.unwrap_or_else(|| "(none)".into()),
                        if schema_encoding.is_empty() {
                            "no schema encoding"
                        } else {
                            schema_encoding
                        },
                        channel.message_encoding
                    ),
                    expected: format!("schema `{expected}` (ros2msg), message encoding `cdr`"),
                });
            }
            channel_ids.push(*id);
        }
        if channel_ids.is_empty() {
            return Err(RecordError::MissingTopic {
                path: self.path.clone(),
                topic,
                type_name: M::TYPE_NAME,
            });
        }
        let mut out = Vec::new();
        for (index, raw) in self
            .messages
            .iter()
            .filter(|m| channel_ids.contains(&m.channel_id))
            .enumerate()
        {
            let m = MessageRef {
                topic: topic.to_string(),
                index,
                log_time_ns: raw.log_time_ns,
            };
            let msg: M = ros2::decode(&raw.payload)
                .map_err(|e| self.bad(&m, format!("does not decode as {}: {e}", M::TYPE_NAME)))?;
            out.push((m, msg));
        }
        out.sort_by_key(|(_, msg)| msg.stamp().to_ns().unwrap_or(i64::MIN));
        Ok(out)
    }
}

/// The header stamp of a message (for ordering what is read).
trait HasStamp {
    fn stamp(&self) -> ros2::Time;
}

macro_rules! has_stamp {
    ($($t:ty),*) => { $(impl HasStamp for $t { fn stamp(&self) -> ros2::Time { self.header.stamp } })* };
}

has_stamp!(
    ros2::PoseStamped,
    ros2::Odometry,
    ros2::CameraInfo,
    ros2::AprilTagDetectionArray,
    ros2::PoseWithCovarianceStamped
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn homography_maps_tag_corners_and_centre() {
        let corners = [
            Vec2::new(100.0, 220.0),
            Vec2::new(160.0, 214.0),
            Vec2::new(158.0, 150.0),
            Vec2::new(99.0, 160.0),
        ];
        let h = tag_homography(&corners).unwrap();
        let apply = |x: f64, y: f64| {
            let w = h[6] * x + h[7] * y + h[8];
            Vec2::new(
                (h[0] * x + h[1] * y + h[2]) / w,
                (h[3] * x + h[4] * y + h[5]) / w,
            )
        };
        for ((x, y), c) in TAG_CORNERS.iter().zip(&corners) {
            assert!((apply(*x, *y) - c).norm() < 1e-9);
        }
        // The centre is where the diagonals cross.
        let centre = apply(0.0, 0.0);
        let cross = |a: Vec2, b: Vec2, p: Vec2| (b - a).perp(&(p - a));
        assert!(cross(corners[0], corners[2], centre).abs() < 1e-6);
        assert!(cross(corners[1], corners[3], centre).abs() < 1e-6);
        assert!(tag_homography(&[Vec2::new(1.0, 1.0); 4]).is_none());
    }
}

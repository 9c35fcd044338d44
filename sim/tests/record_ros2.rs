//! The ROS 2 side of the recording, checked independently of the encoder: CDR bytes against
//! layouts computed by hand, schema texts against the rosbag2 format and their own closure,
//! and the MCAP header, channel and schema encodings that Foxglove, rosbags and Rerun expect.

use std::collections::{BTreeMap, BTreeSet};

use planner::camera::CameraRig;
use planner::math::{Iso3, Vec2};
use sim::record;
use sim::ros2::{self, RosMessage};
use sim::{
    CameraFrame, Flight, FlightInfo, GroundTruth, MapTag, Odometry, SensorNoise, TagDetection,
    Trajectory,
};

/// Little-endian byte builder; every padding is written explicitly by the test, from the
/// offsets worked out in its comments.
#[derive(Default)]
struct Bytes(Vec<u8>);

impl Bytes {
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn i32(&mut self, v: i32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f32(&mut self, v: f32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f64(&mut self, v: f64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn raw(&mut self, b: &[u8]) -> &mut Self {
        self.0.extend_from_slice(b);
        self
    }
    fn pad(&mut self, n: usize) -> &mut Self {
        self.0.extend(std::iter::repeat_n(0u8, n));
        self
    }
    /// Offset from the start of the CDR body (after the 4-byte encapsulation header).
    fn offset(&self) -> usize {
        self.0.len() - 4
    }
}

#[test]
fn pose_stamped_cdr_matches_the_hand_computed_layout() {
    let msg = ros2::PoseStamped {
        header: ros2::Header {
            stamp: ros2::Time {
                sec: 12,
                nanosec: 345_000_000,
            },
            frame_id: "world".into(),
        },
        pose: ros2::Pose {
            position: ros2::Point {
                x: 1.25,
                y: -2.5,
                z: 1.5,
            },
            orientation: ros2::Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.6,
                w: 0.8,
            },
        },
    };
    let mut b = Bytes::default();
    b.raw(&[0x00, 0x01, 0x00, 0x00]); // CDR_LE, options 0
    b.i32(12).u32(345_000_000); //         offsets 0, 4
    b.u32(6).raw(b"world\0"); //           8: length with the NUL; 12..18 the bytes
    assert_eq!(b.offset(), 18);
    b.pad(6); //                           18 → 24, the next f64 boundary
    b.f64(1.25).f64(-2.5).f64(1.5); //     24..48
    b.f64(0.0).f64(0.0).f64(0.6).f64(0.8); // 48..80
    assert_eq!(b.offset(), 80);
    let encoded = ros2::encode(&msg).unwrap();
    assert_eq!(encoded, b.0);
    assert_eq!(ros2::decode::<ros2::PoseStamped>(&encoded).unwrap(), msg);
}

#[test]
fn apriltag_detection_array_cdr_matches_the_hand_computed_layout() {
    let detection = |family: &str, id: i32, base: f64| ros2::AprilTagDetection {
        family: family.into(),
        id,
        hamming: 1,
        goodness: 0.25,
        decision_margin: 42.5,
        centre: ros2::PixelPoint {
            x: base,
            y: base + 1.0,
        },
        corners: [0, 1, 2, 3].map(|k| ros2::PixelPoint {
            x: base + 10.0 * k as f64,
            y: base - k as f64,
        }),
        homography: [0, 1, 2, 3, 4, 5, 6, 7, 8].map(|k| base * 0.5 + k as f64),
    };
    let msg = ros2::AprilTagDetectionArray {
        header: ros2::Header {
            stamp: ros2::Time { sec: 2, nanosec: 5 },
            frame_id: "cam".into(),
        },
        detections: vec![detection("tag36h11", 7, 100.0), detection("a", 586, 300.0)],
    };
    let mut b = Bytes::default();
    b.raw(&[0x00, 0x01, 0x00, 0x00]);
    b.i32(2).u32(5); //                    0, 4
    b.u32(4).raw(b"cam\0"); //             8; 12..16
    b.u32(2); //                           16: two detections
    let body = |b: &mut Bytes, pad_before_centre: usize, d: &ros2::AprilTagDetection| {
        b.i32(d.id)
            .i32(d.hamming)
            .f32(d.goodness)
            .f32(d.decision_margin);
        b.pad(pad_before_centre);
        b.f64(d.centre.x).f64(d.centre.y);
        for c in &d.corners {
            b.f64(c.x).f64(c.y);
        }
        for h in d.homography {
            b.f64(h);
        }
    };
    // First: family at 20 (len 9) → bytes 24..33; id needs 4-alignment: pad 3 → 36;
    // id 36, hamming 40, goodness 44, margin 48 → 52; centre needs 8: pad 4 → 56;
    // centre 56..72, corners 72..136, homography 136..208.
    b.u32(9).raw(b"tag36h11\0").pad(3);
    assert_eq!(b.offset(), 36);
    body(&mut b, 4, &msg.detections[0]);
    assert_eq!(b.offset(), 208);
    // Second: family at 208 (len 2) → 212..214; pad 2 → 216; id .. margin 216..232 (8-aligned,
    // no pad); centre 232..248, corners 248..312, homography 312..384.
    b.u32(2).raw(b"a\0").pad(2);
    assert_eq!(b.offset(), 216);
    body(&mut b, 0, &msg.detections[1]);
    assert_eq!(b.offset(), 384);
    let encoded = ros2::encode(&msg).unwrap();
    assert_eq!(encoded, b.0);
    assert_eq!(
        ros2::decode::<ros2::AprilTagDetectionArray>(&encoded).unwrap(),
        msg
    );
}

#[test]
fn odometry_cdr_matches_the_hand_computed_layout() {
    let mut twist_cov = [0.0; 36];
    twist_cov[35] = 9.0;
    let msg = ros2::Odometry {
        header: ros2::Header {
            stamp: ros2::Time {
                sec: 0,
                nanosec: 200_000_000,
            },
            frame_id: "odom".into(),
        },
        child_frame_id: "base_link".into(),
        pose: ros2::PoseWithCovariance {
            pose: ros2::Pose::default(),
            covariance: ros2::Covariance6::not_provided(),
        },
        twist: ros2::TwistWithCovariance {
            twist: ros2::Twist {
                linear: ros2::Vector3 {
                    x: 0.5,
                    y: 0.0,
                    z: -0.1,
                },
                angular: ros2::Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: 0.3,
                },
            },
            covariance: ros2::Covariance6(twist_cov),
        },
    };
    let mut b = Bytes::default();
    b.raw(&[0x00, 0x01, 0x00, 0x00]);
    b.i32(0).u32(200_000_000); //             0, 4
    b.u32(5).raw(b"odom\0"); //               8; 12..17
    b.pad(3); //                              17 → 20 for the u32 length
    b.u32(10).raw(b"base_link\0"); //         20; 24..34
    b.pad(6); //                              34 → 40 for f64
    b.f64(0.0)
        .f64(0.0)
        .f64(0.0)
        .f64(0.0)
        .f64(0.0)
        .f64(0.0)
        .f64(1.0); // pose 40..96
    b.f64(-1.0); //                           covariance[0] at 96, the rest 0 (no count: fixed array)
    for _ in 1..36 {
        b.f64(0.0);
    }
    assert_eq!(b.offset(), 96 + 36 * 8);
    b.f64(0.5).f64(0.0).f64(-0.1).f64(0.0).f64(0.0).f64(0.3);
    for v in twist_cov {
        b.f64(v);
    }
    assert_eq!(b.offset(), 384 + 48 + 288);
    let encoded = ros2::encode(&msg).unwrap();
    assert_eq!(encoded, b.0);
    assert_eq!(ros2::decode::<ros2::Odometry>(&encoded).unwrap(), msg);
}

#[test]
fn corrupt_payloads_are_errors_not_panics_or_huge_allocations() {
    let msg = ros2::AprilTagDetectionArray::default();
    let encoded = ros2::encode(&msg).unwrap();
    for cut in 0..encoded.len() {
        assert!(
            ros2::decode::<ros2::AprilTagDetectionArray>(&encoded[..cut]).is_err(),
            "cut at {cut}"
        );
    }
    // A string length of 4 GB in a 16-byte payload fails at once.
    let mut huge = encoded.clone();
    huge[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(ros2::decode::<ros2::AprilTagDetectionArray>(&huge).is_err());
    // An unknown representation is refused.
    let mut xcdr = encoded;
    xcdr[1] = 0x07;
    assert!(ros2::decode::<ros2::AprilTagDetectionArray>(&xcdr).is_err());
}

#[test]
fn big_endian_payloads_decode_too() {
    let mut b = Vec::new();
    b.extend_from_slice(&[0x00, 0x00, 0x00, 0x00]); // CDR_BE
    b.extend_from_slice(&7i32.to_be_bytes()); // offsets 0, 4, 8, 12
    b.extend_from_slice(&9u32.to_be_bytes());
    b.extend_from_slice(&2u32.to_be_bytes());
    b.extend_from_slice(b"w\0");
    b.extend_from_slice(&[0; 2]); // "w\0" ends at 14; position.x needs 8-alignment: 16
    for v in [1.0f64, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0] {
        b.extend_from_slice(&v.to_be_bytes());
    }
    let msg: ros2::PoseStamped = ros2::decode(&b).unwrap();
    assert_eq!(msg.header.stamp, ros2::Time { sec: 7, nanosec: 9 });
    assert_eq!(msg.header.frame_id, "w");
    assert_eq!(
        msg.pose.position,
        ros2::Point {
            x: 1.0,
            y: 2.0,
            z: 3.0
        }
    );
    assert_eq!(msg.pose.orientation.w, 1.0);
}

/// The sections of a `ros2msg` text: the top-level text, then `(type, text)` per `MSG:` block.
fn sections(schema: &str) -> (String, Vec<(String, String)>) {
    let separator = format!("\n{}\n", "=".repeat(80));
    let mut parts = schema.split(&separator);
    let top = parts.next().unwrap().to_string();
    let deps = parts
        .map(|p| {
            let (first, rest) = p.split_once('\n').unwrap();
            let name = first
                .strip_prefix("MSG: ")
                .unwrap_or_else(|| panic!("block without `MSG: `: {first}"));
            (name.to_string(), rest.to_string())
        })
        .collect();
    (top, deps)
}

/// Every complex type used anywhere in a schema is defined in it (relative names resolve in
/// the package of the text they appear in), and each is defined once.
fn assert_closed(type_name: &str, schema: &str) {
    const PRIMITIVES: &[&str] = &[
        "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
        "uint32", "int64", "uint64", "string",
    ];
    let (top, deps) = sections(schema);
    let package = |name: &str| name.split('/').next().unwrap().to_string();
    let short = |name: &str| name.replace("/msg/", "/");
    let defined: BTreeSet<String> = deps.iter().map(|(n, _)| short(n)).collect();
    assert_eq!(
        defined.len(),
        deps.len(),
        "{type_name}: a type is defined twice"
    );
    let mut texts = vec![(short(type_name), top)];
    texts.extend(deps.iter().map(|(n, t)| (short(n), t.clone())));
    let mut used = 0;
    for (owner, text) in &texts {
        for line in text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'))
        {
            let ty = line.split_whitespace().next().unwrap();
            let base = ty.split('[').next().unwrap();
            if PRIMITIVES.contains(&base) {
                continue;
            }
            let full = if base.contains('/') {
                base.to_string()
            } else {
                format!("{}/{base}", package(owner))
            };
            assert!(
                defined.contains(&full),
                "{type_name}: `{line}` in {owner} uses {full}, which is not defined"
            );
            used += 1;
        }
    }
    assert!(used >= 1, "{type_name}: no complex field checked");
}

fn small_flight() -> Flight {
    Flight {
        info: FlightInfo {
            scenario: "s".into(),
            scenario_sha256: "0".repeat(64),
            phase: "T1".into(),
            trajectory: Trajectory::Cwk,
            seed: 1,
            altitude_m: 1.5,
            plan: "trace/ga".into(),
            parameters_json: "{}".into(),
        },
        camera: CameraRig::bebop2(),
        camera_rate_hz: 30.0,
        noise: SensorNoise {
            sigma_px: 1.0,
            sigma_px_per_m: 0.0,
            odometry_sigma_mps: 0.02,
            odometry_sigma_radps: 0.01,
        },
        tag_map: vec![MapTag {
            tag_id: 0,
            location: "W1/0/0/1.5".into(),
            center: [4.0, 0.5, 1.5],
            normal: [-1.0, 0.0, 0.0],
            size_m: 0.23,
        }],
        ground_truth: vec![GroundTruth {
            t_s: 0.0,
            world_from_vehicle: Iso3::identity(),
        }],
        odometry: vec![Odometry {
            t_s: 0.0,
            linear_mps: Default::default(),
            angular_radps: Default::default(),
        }],
        frames: vec![CameraFrame {
            t_s: 0.0,
            detections: vec![TagDetection {
                tag_id: 0,
                corners_px: [
                    Vec2::new(400.0, 260.0),
                    Vec2::new(440.0, 260.0),
                    Vec2::new(440.0, 220.0),
                    Vec2::new(400.0, 220.0),
                ],
            }],
        }],
    }
}

/// A file that decodes but holds no usable flight is refused when read, by what is wrong: a
/// focal length of 0 (the estimator's PnP spun forever on it), a tag id mapped twice, a noise
/// the filter cannot weigh by, a stream recorded twice.
#[test]
fn impossible_flights_are_refused_when_read() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.mcap");
    let good = small_flight();
    record::write_flight(&good, &path).unwrap();
    assert_eq!(record::read_flight(&path).unwrap(), good);
    type Spoil = Box<dyn Fn(&mut Flight)>;
    let cases: Vec<(&str, Spoil)> = vec![
        (
            "focal lengths fu_px = 0",
            Box::new(|f| f.camera.pinhole.fu_px = 0.0),
        ),
        (
            "fv_px = -500",
            Box::new(|f| f.camera.pinhole.fv_px = -500.0),
        ),
        (
            "tag id 0 is mapped twice",
            Box::new(|f| f.tag_map.push(f.tag_map[0].clone())),
        ),
        ("sigma_px = -1", Box::new(|f| f.noise.sigma_px = -1.0)),
        (
            "a unit normal",
            Box::new(|f| f.tag_map[0].normal = [0.0, 0.0, 0.0]),
        ),
        (
            "recorded twice or out of order",
            Box::new(|f| f.frames.push(f.frames[0].clone())),
        ),
    ];
    for (says, spoil) in cases {
        let mut bad = good.clone();
        spoil(&mut bad);
        record::write_flight(&bad, &path).unwrap();
        let e = record::read_flight(&path).unwrap_err().to_string();
        assert!(e.contains(says) && e.contains("f.mcap"), "{says}: {e}");
    }
}

#[test]
fn schema_texts_are_complete_rosbag2_definitions() {
    // The exact text rosbag2 would store for PoseStamped (its dependencies sorted per level).
    let eq = "=".repeat(80);
    let expected = format!(
        "std_msgs/Header header\nPose pose\n\
         \n{eq}\nMSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n\
         \n{eq}\nMSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n\
         \n{eq}\nMSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n\
         \n{eq}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
         \n{eq}\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
    );
    assert_eq!(ros2::schema_of::<ros2::PoseStamped>(), expected);

    // The schemas in a written file: names, encodings, closure, and the expected dependencies.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.mcap");
    record::write_flight_with_estimate(&small_flight(), &[], &path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a summary section");
    let mut by_topic = BTreeMap::new();
    for channel in summary.channels.values() {
        let schema = channel.schema.as_ref().expect("every channel has a schema");
        assert_eq!(schema.encoding, "ros2msg", "{}", channel.topic);
        assert_eq!(channel.message_encoding, "cdr", "{}", channel.topic);
        let text = std::str::from_utf8(&schema.data).unwrap().to_string();
        assert_closed(&schema.name, &text);
        by_topic.insert(channel.topic.clone(), (schema.name.clone(), text));
    }
    let wanted = [
        (
            "/ground_truth",
            "geometry_msgs/msg/PoseStamped",
            &[
                "std_msgs/Header",
                "builtin_interfaces/Time",
                "geometry_msgs/Pose",
                "geometry_msgs/Point",
                "geometry_msgs/Quaternion",
            ][..],
        ),
        (
            "/odometry",
            "nav_msgs/msg/Odometry",
            &[
                "geometry_msgs/PoseWithCovariance",
                "geometry_msgs/TwistWithCovariance",
                "geometry_msgs/Twist",
                "geometry_msgs/Vector3",
                "std_msgs/Header",
            ][..],
        ),
        (
            "/camera/camera_info",
            "sensor_msgs/msg/CameraInfo",
            &[
                "sensor_msgs/RegionOfInterest",
                "std_msgs/Header",
                "builtin_interfaces/Time",
            ][..],
        ),
        (
            "/tag_detections",
            "apriltag_msgs/msg/AprilTagDetectionArray",
            &[
                "apriltag_msgs/AprilTagDetection",
                "apriltag_msgs/Point",
                "std_msgs/Header",
            ][..],
        ),
        (
            "/ekf/pose",
            "geometry_msgs/msg/PoseWithCovarianceStamped",
            &[
                "geometry_msgs/PoseWithCovariance",
                "geometry_msgs/Pose",
                "std_msgs/Header",
            ][..],
        ),
        (
            "/tf_static",
            "tf2_msgs/msg/TFMessage",
            &[
                "geometry_msgs/TransformStamped",
                "geometry_msgs/Transform",
                "geometry_msgs/Vector3",
            ][..],
        ),
        (
            "/tf",
            "tf2_msgs/msg/TFMessage",
            &[
                "geometry_msgs/TransformStamped",
                "geometry_msgs/Transform",
                "geometry_msgs/Vector3",
            ][..],
        ),
    ];
    assert_eq!(by_topic.len(), wanted.len());
    for (topic, type_name, deps) in wanted {
        let (name, text) = by_topic
            .get(topic)
            .unwrap_or_else(|| panic!("no channel {topic}"));
        assert_eq!(name, type_name);
        for dep in deps {
            assert!(
                text.contains(&format!("\n{eq}\nMSG: {dep}\n")),
                "{topic}: no definition of {dep}"
            );
        }
    }
    assert!(by_topic["/tag_detections"]
        .1
        .contains("Point[4] corners\nfloat64[9] homography\n"));
    assert!(by_topic["/camera/camera_info"]
        .1
        .starts_with("std_msgs/Header header\nuint32 height\nuint32 width\n"));
}

#[test]
fn the_file_is_a_ros2_bag_for_foxglove_and_rosbags() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.mcap");
    let flight = small_flight();
    record::write_flight(&flight, &path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let header = mcap::read::LinearReader::new(&bytes)
        .unwrap()
        .find_map(|r| match r.unwrap() {
            mcap::records::Record::Header(h) => Some(h),
            _ => None,
        })
        .unwrap();
    assert_eq!(header.profile, "ros2");
    // Messages carry header stamps as log and publish time; each decodes by its schema name.
    let mut topics = BTreeSet::new();
    let mut tf_samples = 0;
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let m = message.unwrap();
        assert_eq!(m.log_time, m.publish_time);
        assert_eq!(
            &m.data[..4],
            &[0, 1, 0, 0],
            "{}: CDR_LE encapsulation",
            m.channel.topic
        );
        topics.insert(m.channel.topic.clone());
        let schema = m.channel.schema.as_ref().unwrap().name.clone();
        match schema.as_str() {
            ros2::PoseStamped::TYPE_NAME => {
                let msg: ros2::PoseStamped = ros2::decode(&m.data).unwrap();
                assert_eq!(msg.header.frame_id, "world");
            }
            ros2::Odometry::TYPE_NAME => {
                let msg: ros2::Odometry = ros2::decode(&m.data).unwrap();
                assert_eq!(
                    (msg.header.frame_id.as_str(), msg.child_frame_id.as_str()),
                    ("odom", "base_link")
                );
                assert_eq!(msg.pose.covariance.0[0], -1.0);
                assert_eq!(msg.twist.covariance.0[0], 0.02 * 0.02);
                assert_eq!(msg.twist.covariance.0[35], 0.01 * 0.01);
            }
            ros2::CameraInfo::TYPE_NAME => {
                let msg: ros2::CameraInfo = ros2::decode(&m.data).unwrap();
                assert_eq!(msg.distortion_model, "plumb_bob");
                assert_eq!(msg.d, vec![0.0; 5]);
                assert_eq!((msg.width, msg.height), (856, 480));
                assert_eq!(
                    msg.k,
                    [537.29, 0.0, 427.33, 0.0, 527.0, 240.23, 0.0, 0.0, 1.0]
                );
                assert_eq!(msg.p[3], 0.0);
                assert_eq!(msg.header.frame_id, "camera_optical_frame");
            }
            ros2::AprilTagDetectionArray::TYPE_NAME => {
                let msg: ros2::AprilTagDetectionArray = ros2::decode(&m.data).unwrap();
                let d = &msg.detections[0];
                assert_eq!(d.family, "tag36h11");
                // A square's centre is its middle; corners keep their order.
                assert!(
                    (d.centre.x - 420.0).abs() < 1e-9 && (d.centre.y - 240.0).abs() < 1e-9,
                    "{:?}",
                    d.centre
                );
                assert_eq!(d.corners[0], ros2::PixelPoint { x: 400.0, y: 260.0 });
                assert_eq!(d.corners[3], ros2::PixelPoint { x: 400.0, y: 220.0 });
            }
            ros2::TfMessage::TYPE_NAME if m.channel.topic == "/tf" => {
                // The ground truth again, as world → base_link, sample for sample.
                let msg: ros2::TfMessage = ros2::decode(&m.data).unwrap();
                let t = &msg.transforms[0];
                assert_eq!(
                    (t.header.frame_id.as_str(), t.child_frame_id.as_str()),
                    ("world", "base_link")
                );
                let gt = &flight.ground_truth[tf_samples];
                let world_from_vehicle = t.transform.to_iso().unwrap();
                assert!(
                    (world_from_vehicle.translation.vector
                        - gt.world_from_vehicle.translation.vector)
                        .norm()
                        < 1e-12
                );
                assert!(
                    world_from_vehicle
                        .rotation
                        .angle_to(&gt.world_from_vehicle.rotation)
                        < 1e-12
                );
                tf_samples += 1;
            }
            ros2::TfMessage::TYPE_NAME => {
                let msg: ros2::TfMessage = ros2::decode(&m.data).unwrap();
                let t = &msg.transforms[0];
                assert_eq!(
                    (t.header.frame_id.as_str(), t.child_frame_id.as_str()),
                    ("base_link", "camera_optical_frame")
                );
                let vehicle_from_camera = t.transform.to_iso().unwrap();
                let expected = flight.camera.camera_from_vehicle.inverse();
                assert!(
                    (vehicle_from_camera.translation.vector - expected.translation.vector).norm()
                        < 1e-15
                );
                assert!(vehicle_from_camera.rotation.angle_to(&expected.rotation) < 1e-12);
                assert!(
                    (vehicle_from_camera.translation.x - 0.10).abs() < 1e-15,
                    "camera 0.10 m ahead"
                );
                // And the origin of /odometry's frame at the start pose, so that every frame
                // the bag names is in the tree.
                assert_eq!(msg.transforms.len(), 2);
                let o = &msg.transforms[1];
                assert_eq!(
                    (o.header.frame_id.as_str(), o.child_frame_id.as_str()),
                    ("world", "odom")
                );
                let world_from_odom = o.transform.to_iso().unwrap();
                let start = flight.ground_truth[0].world_from_vehicle;
                assert!(
                    (world_from_odom.translation.vector - start.translation.vector).norm() < 1e-12
                );
                assert!(world_from_odom.rotation.angle_to(&start.rotation) < 1e-9);
            }
            other => panic!("unexpected schema {other}"),
        }
    }
    assert_eq!(topics.len(), 6, "{topics:?}");
    assert_eq!(tf_samples, flight.ground_truth.len());
    // Metadata records and the JSON attachment are listed in the summary.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let names: BTreeSet<_> = summary
        .metadata_indexes
        .iter()
        .map(|m| m.name.as_str())
        .collect();
    assert_eq!(
        names,
        BTreeSet::from([
            "pga_tapp/camera",
            "pga_tapp/flight",
            "pga_tapp/sensor_noise",
            "pga_tapp/tag_map"
        ])
    );
    let attachment = mcap::read::attachment(&bytes, &summary.attachment_indexes[0]).unwrap();
    assert_eq!(
        (attachment.name.as_str(), attachment.media_type.as_str()),
        ("flight.json", "application/json")
    );
    let json: serde_json::Value = serde_json::from_slice(&attachment.data).unwrap();
    assert_eq!(json["tag_map"][0]["location"], "W1/0/0/1.5");
    assert_eq!(json["camera"]["pinhole"]["width_px"], 856);
}

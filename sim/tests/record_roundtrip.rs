//! The MCAP recording of a flight: exact round trip, determinism, refusal of damaged files,
//! atomic writes, and reading a file laid out differently by another writer.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use nalgebra::{Translation3, UnitQuaternion};
use planner::camera::CameraRig;
use planner::math::{Iso3, Vec2, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim::record::{self, EstimatedPose, RecordError};
use sim::ros2::time_s_from_ns;
use sim::{
    CameraFrame, Flight, FlightInfo, GroundTruth, MapTag, Odometry, SensorNoise, TagDetection,
    Trajectory,
};

const GT_PERIOD_NS: u64 = 10_000_000; // 100 Hz
const ODOM_PERIOD_NS: u64 = 200_000_000; // 5 Hz
const FRAME_PERIOD_NS: u64 = 33_333_333; // 30 Hz

/// A synthetic 3 s flight with times on the nanosecond grid, random poses, twists, detections
/// and a tag map whose numbers have all 17 significant digits.
fn synthetic_flight(seed: u64) -> Flight {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let duration_ns = 3_000_000_000u64;
    let pose = |rng: &mut ChaCha8Rng, t_s: f64| {
        let yaw = 0.7 * t_s + rng.random_range(-0.01..0.01);
        let rotation = UnitQuaternion::from_euler_angles(
            rng.random_range(-0.05..0.05),
            rng.random_range(-0.05..0.05),
            yaw,
        );
        let p = Vec3::new(
            2.0 + t_s.cos(),
            3.0 + t_s.sin(),
            1.5 + rng.random_range(-0.02..0.02),
        );
        Iso3::from_parts(Translation3::from(p), rotation)
    };
    let ground_truth = (0..=duration_ns / GT_PERIOD_NS)
        .map(|k| {
            let t_s = time_s_from_ns(k * GT_PERIOD_NS);
            GroundTruth {
                t_s,
                world_from_vehicle: pose(&mut rng, t_s),
            }
        })
        .collect();
    let odometry = (0..=duration_ns / ODOM_PERIOD_NS)
        .map(|k| Odometry {
            t_s: time_s_from_ns(k * ODOM_PERIOD_NS),
            linear_mps: Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-0.1..0.1),
            ),
            angular_radps: Vec3::new(
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
                rng.random_range(-1.0..1.0),
            ),
        })
        .collect();
    let frames = (0..duration_ns / FRAME_PERIOD_NS)
        .map(|k| {
            let n = rng.random_range(0..4usize);
            let detections = (0..n)
                .map(|_| {
                    let c = Vec2::new(rng.random_range(60.0..800.0), rng.random_range(60.0..420.0));
                    let h = rng.random_range(10.0..50.0);
                    let jitter = |rng: &mut ChaCha8Rng| {
                        Vec2::new(rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0))
                    };
                    TagDetection {
                        tag_id: rng.random_range(0..600),
                        corners_px: [
                            c + Vec2::new(-h, h) + jitter(&mut rng),
                            c + Vec2::new(h, h) + jitter(&mut rng),
                            c + Vec2::new(h, -h) + jitter(&mut rng),
                            c + Vec2::new(-h, -h) + jitter(&mut rng),
                        ],
                    }
                })
                .collect();
            CameraFrame {
                t_s: time_s_from_ns(k * FRAME_PERIOD_NS),
                detections,
            }
        })
        .collect();
    let tag_map = (0..5u32)
        .map(|i| {
            let yaw: f64 = rng.random_range(-3.0..3.0);
            MapTag {
                tag_id: 3 * i + 1,
                location: if i == 2 {
                    "Wänd \"Süd\"/e1/p2/h1.5 ✓".into()
                } else {
                    format!("W{i}/e0/p{i}/h1.5")
                },
                center: [
                    rng.random_range(0.0..8.0),
                    rng.random_range(0.0..8.0),
                    1.5 + rng.random::<f64>() * 1e-4,
                ],
                normal: [yaw.cos(), yaw.sin(), 0.0],
                size_m: [0.12, 0.165, 0.23][i as usize % 3],
            }
        })
        .collect();
    Flight {
        info: FlightInfo {
            scenario: "sample-unit".into(),
            scenario_sha256: "9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08".into(),
            phase: "T3".into(),
            trajectory: Trajectory::Spn,
            seed,
            altitude_m: 1.5,
            plan: "trace/ga".into(),
            parameters_json: r#"{"uav":{"fu_px":537.29,"note":"quotes \" and \\ and ünïcode"},"flight":{"speed_mps":0.5}}"#
                .into(),
        },
        camera: CameraRig::bebop2(),
        camera_rate_hz: 30.0,
        noise: SensorNoise {
            sigma_px: 1.0,
            sigma_px_per_m: 0.05,
            odometry_sigma_mps: 0.03,
            odometry_sigma_radps: 0.01 + rng.random::<f64>() * 1e-3,
        },
        tag_map,
        ground_truth,
        odometry,
        frames,
    }
}

fn synthetic_estimate(flight: &Flight, seed: u64) -> Vec<EstimatedPose> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    flight
        .frames
        .iter()
        .map(|f| {
            let mut covariance = [0.0; 36];
            for (i, c) in covariance.iter_mut().enumerate() {
                *c = if i % 7 == 0 {
                    rng.random_range(1e-4..1e-2)
                } else {
                    rng.random_range(-1e-6..1e-6)
                };
            }
            let p = Vec3::new(rng.random(), rng.random(), 1.5);
            let world_from_vehicle = Iso3::from_parts(
                Translation3::from(p),
                UnitQuaternion::from_euler_angles(0.0, 0.0, rng.random_range(-3.0..3.0)),
            );
            EstimatedPose {
                t_s: f.t_s,
                world_from_vehicle,
                covariance,
            }
        })
        .collect()
}

fn assert_not_vacuous(flight: &Flight) {
    assert!(
        flight.ground_truth.len() > 200 && flight.odometry.len() > 10 && flight.frames.len() > 80
    );
    assert!(
        flight
            .frames
            .iter()
            .map(|f| f.detections.len())
            .sum::<usize>()
            > 50
    );
    assert!(
        flight.frames.iter().any(|f| f.detections.is_empty()),
        "empty frames must be covered too"
    );
}

#[test]
fn written_and_read_back_gives_the_same_flight() {
    let dir = tempfile::tempdir().unwrap();
    for seed in [1, 2, 3] {
        let flight = synthetic_flight(seed);
        assert_not_vacuous(&flight);
        let path = dir.path().join(format!("flight-{seed}.mcap"));
        record::write_flight(&flight, &path).unwrap();
        let read = record::read_flight(&path).unwrap();
        assert_eq!(read, flight, "seed {seed}");
    }
}

#[test]
fn the_same_flight_gives_byte_identical_files() {
    let dir = tempfile::tempdir().unwrap();
    let flight = synthetic_flight(7);
    let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
    record::write_flight(&flight, &a).unwrap();
    record::write_flight(&flight.clone(), &b).unwrap();
    let (bytes_a, bytes_b) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert!(bytes_a.len() > 10_000);
    assert!(bytes_a == bytes_b, "two recordings of one flight differ");
    // And a different flight does not (the comparison can fail).
    let other = record::encode_flight(&synthetic_flight(8), None).unwrap();
    assert_ne!(other, bytes_a);
    // Reading and writing again is a fixed point.
    let again = record::encode_flight(&record::read_flight(&a).unwrap(), None).unwrap();
    assert!(again == bytes_a);
}

#[test]
fn off_grid_times_move_by_at_most_half_a_nanosecond_and_then_stay() {
    let mut flight = synthetic_flight(4);
    for (k, gt) in flight.ground_truth.iter_mut().enumerate() {
        gt.t_s = k as f64 * 0.01; // 0.030000000000000002 and friends: not on the 1 ns grid
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("off-grid.mcap");
    record::write_flight(&flight, &path).unwrap();
    let read = record::read_flight(&path).unwrap();
    let mut moved = 0;
    for (a, b) in flight.ground_truth.iter().zip(&read.ground_truth) {
        assert!(
            (a.t_s - b.t_s).abs() <= 0.5e-9 + 1e-15,
            "{} → {}",
            a.t_s,
            b.t_s
        );
        assert_eq!(a.world_from_vehicle, b.world_from_vehicle);
        moved += usize::from(a.t_s != b.t_s);
    }
    assert!(moved > 0, "the test needs off-grid times");
    assert_eq!(read.frames, flight.frames);
    assert_eq!(read.odometry, flight.odometry);
    let path2 = dir.path().join("again.mcap");
    record::write_flight(&read, &path2).unwrap();
    assert_eq!(record::read_flight(&path2).unwrap(), read);
}

#[test]
fn an_estimate_is_recorded_beside_the_flight() {
    let dir = tempfile::tempdir().unwrap();
    let flight = synthetic_flight(5);
    let estimate = synthetic_estimate(&flight, 55);
    assert!(estimate.len() > 80);
    let path = dir.path().join("with-estimate.mcap");
    record::write_flight_with_estimate(&flight, &estimate, &path).unwrap();
    assert_eq!(record::read_estimate(&path).unwrap(), estimate);
    assert_eq!(record::read_flight(&path).unwrap(), flight);

    // An empty estimate is a topic without messages, not a missing topic.
    let empty = dir.path().join("empty-estimate.mcap");
    record::write_flight_with_estimate(&flight, &[], &empty).unwrap();
    assert_eq!(record::read_estimate(&empty).unwrap(), vec![]);

    // A plain flight has no estimate to read.
    let plain = dir.path().join("plain.mcap");
    record::write_flight(&flight, &plain).unwrap();
    let err = record::read_estimate(&plain).unwrap_err();
    assert!(
        matches!(
            err,
            RecordError::MissingTopic {
                topic: "/ekf/pose",
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("plain.mcap"), "{err}");
}

/// Every damaged copy must be refused with an error that names the file.
fn assert_refused(path: &Path, what: &str) {
    match record::read_flight(path) {
        Ok(_) => panic!("{what}: a damaged file was read as a flight"),
        Err(e) => assert!(
            e.to_string().contains(&path.display().to_string()),
            "{what}: `{e}` does not name the file"
        ),
    }
}

#[test]
fn truncated_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = record::encode_flight(&synthetic_flight(9), None).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut cuts: Vec<usize> = vec![
        0,
        1,
        8,
        9,
        30,
        bytes.len() / 2,
        bytes.len() - 8,
        bytes.len() - 9,
        bytes.len() - 1,
    ];
    cuts.extend((0..60).map(|_| rng.random_range(0..bytes.len())));
    let path = dir.path().join("truncated.mcap");
    for cut in cuts {
        std::fs::write(&path, &bytes[..cut]).unwrap();
        assert_refused(&path, &format!("cut at {cut} of {}", bytes.len()));
    }
    // One error is checked in full: it says what is wrong.
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let err = record::read_flight(&path).unwrap_err();
    assert!(matches!(err, RecordError::Mcap { .. }), "{err}");
    assert!(err.to_string().contains("truncated or corrupt"), "{err}");
    // Another kind of file is named as such, not as a damaged MCAP.
    for other in [
        &b"hello\n"[..],
        b"{\"format\": 1}",
        &[0x89, b'P', b'N', b'G', 13, 10, 26, 10],
    ] {
        std::fs::write(&path, other).unwrap();
        let err = record::read_flight(&path).unwrap_err();
        assert!(matches!(err, RecordError::NotMcap { .. }), "{err}");
        assert!(err.to_string().contains("not an MCAP file"), "{err}");
    }
}

#[test]
fn files_with_flipped_bytes_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = record::encode_flight(&synthetic_flight(10), None).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1010);
    let n = bytes.len();
    // The magic, the header, the data section's start and end, the summary and the footer ...
    let mut positions: Vec<usize> = vec![
        0,
        5,
        8,
        12,
        40,
        n / 3,
        n / 2,
        n - 100,
        n - 40,
        n - 29,
        n - 20,
        n - 12,
        n - 9,
        n - 1,
    ];
    // ... and a seeded sample of the rest.
    positions.extend((0..150).map(|_| rng.random_range(0..n)));
    let path = dir.path().join("flipped.mcap");
    for pos in positions {
        let mut damaged = bytes.clone();
        damaged[pos] ^= 1 << rng.random_range(0..8);
        std::fs::write(&path, &damaged).unwrap();
        assert_refused(&path, &format!("bit flipped at byte {pos} of {n}"));
    }
}

#[test]
fn a_flight_that_cannot_be_recorded_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.mcap");
    let mut flight = synthetic_flight(11);
    flight.frames[4].t_s = f64::NAN;
    let err = record::write_flight(&flight, &path).unwrap_err();
    assert!(matches!(err, RecordError::InvalidFlight { .. }), "{err}");
    assert!(err.to_string().contains("frames[4]"), "{err}");

    let mut flight = synthetic_flight(11);
    flight.odometry.swap(2, 3);
    let err = record::write_flight(&flight, &path).unwrap_err();
    assert!(err.to_string().contains("odometry[3]"), "{err}");

    let mut flight = synthetic_flight(11);
    flight.ground_truth[0].t_s = -0.5;
    assert!(record::write_flight(&flight, &path).is_err());

    // A target that is a directory: the rename fails, and the temporary file goes too.
    let target = dir.path().join("a-directory.mcap");
    std::fs::create_dir(&target).unwrap();
    std::fs::write(target.join("keep"), b"x").unwrap();
    let err = record::write_flight(&synthetic_flight(11), &target).unwrap_err();
    assert!(matches!(err, RecordError::Io { .. }), "{err}");
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        left,
        vec![std::ffi::OsString::from("a-directory.mcap")],
        "files left behind: {left:?}"
    );
}

/// Rewrites a recording as another writer might: unchunked and uncompressed, a foreign schema
/// and channel first (so every id differs), channels in reverse order, schema names in the
/// short `pkg/Type` form, and optionally one schema renamed.
fn rewrite_foreign(bytes: &[u8], rename: Option<(&str, &str)>) -> Vec<u8> {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let mut writer = mcap::WriteOptions::new()
        .profile("ros2")
        .use_chunks(false)
        .compression(None)
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let dummy = writer
        .add_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
        .unwrap();
    let dummy_channel = writer
        .add_channel(dummy, "/chatter", "cdr", &BTreeMap::new())
        .unwrap();
    let mut channels: Vec<_> = summary.channels.values().cloned().collect();
    channels.sort_by_key(|c| std::cmp::Reverse(c.id));
    let mut ids = BTreeMap::new();
    for channel in &channels {
        let schema = channel.schema.as_ref().unwrap();
        let mut name = schema.name.replace("/msg/", "/");
        if let Some((topic, new_name)) = rename {
            if channel.topic == topic {
                name = new_name.to_string();
            }
        }
        let schema_id = writer
            .add_schema(&name, &schema.encoding, &schema.data)
            .unwrap();
        let id = writer
            .add_channel(
                schema_id,
                &channel.topic,
                &channel.message_encoding,
                &channel.metadata,
            )
            .unwrap();
        ids.insert(channel.id, id);
    }
    for index in &summary.metadata_indexes {
        writer
            .write_metadata(&mcap::read::metadata(bytes, index).unwrap())
            .unwrap();
    }
    let header = mcap::records::MessageHeader {
        channel_id: dummy_channel,
        sequence: 0,
        log_time: 0,
        publish_time: 0,
    };
    writer
        .write_to_known_channel(&header, &[0, 1, 0, 0, 3, 0, 0, 0, b'h', b'i', 0])
        .unwrap();
    for message in mcap::MessageStream::new(bytes).unwrap() {
        let message = message.unwrap();
        let header = mcap::records::MessageHeader {
            channel_id: ids[&message.channel.id],
            sequence: message.sequence,
            log_time: message.log_time,
            publish_time: message.publish_time,
        };
        writer
            .write_to_known_channel(&header, &message.data)
            .unwrap();
    }
    writer.finish().unwrap();
    writer.into_inner().into_inner()
}

#[test]
fn a_file_from_another_writer_is_read_by_topic_and_schema_name() {
    let dir = tempfile::tempdir().unwrap();
    let flight = synthetic_flight(12);
    let ours = record::encode_flight(&flight, None).unwrap();
    let path = dir.path().join("foreign.mcap");
    let foreign = rewrite_foreign(&ours, None);
    assert_ne!(foreign, ours);
    std::fs::write(&path, &foreign).unwrap();
    assert_eq!(record::read_flight(&path).unwrap(), flight);

    // The same file with the ground truth under another type is refused, naming the topic.
    let wrong = rewrite_foreign(
        &ours,
        Some(("/ground_truth", "geometry_msgs/msg/PointStamped")),
    );
    std::fs::write(&path, &wrong).unwrap();
    let err = record::read_flight(&path).unwrap_err();
    assert!(matches!(err, RecordError::WrongType { .. }), "{err}");
    assert!(
        err.to_string().contains("/ground_truth") && err.to_string().contains("PointStamped"),
        "{err}"
    );
}

#[test]
fn a_bag_without_the_flight_metadata_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let ours = record::encode_flight(&synthetic_flight(13), None).unwrap();
    let summary = mcap::Summary::read(&ours).unwrap().unwrap();
    // Copy everything but the metadata.
    let mut writer = mcap::WriteOptions::new()
        .profile("ros2")
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let mut ids = BTreeMap::new();
    for channel in summary.channels.values() {
        let schema = channel.schema.as_ref().unwrap();
        let schema_id = writer
            .add_schema(&schema.name, &schema.encoding, &schema.data)
            .unwrap();
        ids.insert(
            channel.id,
            writer
                .add_channel(schema_id, &channel.topic, "cdr", &BTreeMap::new())
                .unwrap(),
        );
    }
    for message in mcap::MessageStream::new(&ours).unwrap() {
        let m = message.unwrap();
        let header = mcap::records::MessageHeader {
            channel_id: ids[&m.channel.id],
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        writer.write_to_known_channel(&header, &m.data).unwrap();
    }
    writer.finish().unwrap();
    let path = dir.path().join("no-metadata.mcap");
    std::fs::write(&path, writer.into_inner().into_inner()).unwrap();
    let err = record::read_flight(&path).unwrap_err();
    assert!(matches!(err, RecordError::BadMetadata { .. }), "{err}");
    assert!(err.to_string().contains("pga_tapp/flight"), "{err}");
}

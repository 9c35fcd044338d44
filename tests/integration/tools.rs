//! Standard tools open a recorded flight as a ROS 2 bag.
//!
//! - evo (through rosbags, with its own copies of the ROS 2 message types, so it checks our
//!   CDR layouts independently): `evo_traj mcap` reads `/ground_truth`, `/odometry` and
//!   `/ekf/pose` back pose for pose, and `evo_ape mcap` scores a known offset estimate;
//! - rerun 0.36.3: `rerun mcap check --full` (structure and timelines, with every ROS 2
//!   message decoded by its schema), `rerun mcap convert --disable-raw-fallback` to `.rrd`,
//!   `rerun rrd verify`, and the message values its schema-driven (reflection) decoder reads
//!   from our bytes through the Python SDK's `rerun.experimental.McapReader`.
//!
//! - rosbags (the reader evo uses): the offered QoS of every topic, which `ros2 bag play` needs
//!   to republish `/tf_static` as a latched (transient local) topic.
//! - rerun 0.36.3 again, on `eval`'s own Rerun logs: `rerun rrd compare` finds the same data in
//!   the logs of a run on one thread and on two (the bytes differ: row and chunk ids come from
//!   the clock), and a difference in one noise parameter.
//!
//! The tools live in the repository's `.venv` (installed by `.ci/python-tools.sh`). A missing
//! tool fails the test, unless `PGA_TAPP_SKIP_TOOLS` is set: then it is skipped with a message.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::{Translation3, UnitQuaternion};
use planner::camera::{CameraRig, TagGeometry};
use planner::math::{Iso3, Pt3, Vec3};
use sim::record::{self, EstimatedPose};
use sim::ros2::time_s_from_ns;
use sim::{
    CameraFrame, Flight, FlightInfo, GroundTruth, MapTag, Odometry, SensorNoise, TagDetection,
    Trajectory,
};

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ is inside the workspace")
        .to_path_buf()
}

/// `.venv/bin/<name>` of the workspace. Missing, it fails the test (a skipped check would pass
/// unseen), unless `PGA_TAPP_SKIP_TOOLS` is set: then `None`, with a message.
pub(crate) fn venv_tool(name: &str) -> Option<PathBuf> {
    let path = workspace_root().join(".venv").join("bin").join(name);
    if path.is_file() {
        return Some(path);
    }
    assert!(
        std::env::var_os("PGA_TAPP_SKIP_TOOLS").is_some(),
        "{} is missing: run `bash .ci/python-tools.sh` first (the README's test command does), or set PGA_TAPP_SKIP_TOOLS=1 to skip the checks by external tools",
        path.display()
    );
    eprintln!(
        "SKIPPED (PGA_TAPP_SKIP_TOOLS): {} not found; `bash .ci/python-tools.sh` installs evo and rerun-sdk",
        path.display()
    );
    None
}

/// Runs a tool in `cwd`, asserts that it succeeds, and returns its stdout and stderr.
fn run<S: AsRef<OsStr>>(tool: &Path, args: &[S], cwd: &Path) -> (String, String) {
    let output = Command::new(tool)
        .args(args)
        .current_dir(cwd)
        // evo keeps its settings under $HOME/.evo: give it a fresh one, not the user's.
        .env("HOME", cwd)
        .env("MPLBACKEND", "Agg")
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", tool.display()));
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    let shown: Vec<String> = args
        .iter()
        .map(|a| a.as_ref().to_string_lossy().into_owned())
        .collect();
    assert!(
        output.status.success(),
        "{} {} failed ({}):\n--- stdout\n{stdout}\n--- stderr\n{stderr}",
        tool.display(),
        shown.join(" "),
        output.status
    );
    (stdout, stderr)
}

const GT_PERIOD_NS: u64 = 10_000_000;
const ODOM_PERIOD_NS: u64 = 200_000_000;
const FRAME_PERIOD_NS: u64 = 33_333_333;
const DURATION_NS: u64 = 4_000_000_000;

fn world_from_vehicle(t_s: f64) -> Iso3 {
    // A 1.5 m circle at 1.5 m altitude, yawing to look at the tags on the wall at x = 4.
    let p = Vec3::new(1.0 + 0.5 * (0.8 * t_s).cos(), 0.5 * (0.8 * t_s).sin(), 1.5);
    Iso3::from_parts(
        Translation3::from(p),
        UnitQuaternion::from_euler_angles(0.02, -0.01, 0.2 * (0.8 * t_s).sin()),
    )
}

/// A 4 s flight past two tags, with detections projected by the real camera model.
fn synthetic_flight() -> Flight {
    let camera = CameraRig::bebop2();
    let tags = [
        (
            3u32,
            TagGeometry {
                center: Pt3::new(4.0, 0.3, 1.5),
                normal: -Vec3::x(),
                size_m: 0.23,
            },
        ),
        (
            8u32,
            TagGeometry {
                center: Pt3::new(4.0, -0.6, 1.4),
                normal: -Vec3::x(),
                size_m: 0.165,
            },
        ),
    ];
    let ground_truth = (0..=DURATION_NS / GT_PERIOD_NS)
        .map(|k| time_s_from_ns(k * GT_PERIOD_NS))
        .map(|t_s| GroundTruth {
            t_s,
            world_from_vehicle: world_from_vehicle(t_s),
        });
    let odometry = (0..=DURATION_NS / ODOM_PERIOD_NS).map(|k| Odometry {
        t_s: time_s_from_ns(k * ODOM_PERIOD_NS),
        linear_mps: Vec3::new(0.4, 0.1 * k as f64, 0.0),
        angular_radps: Vec3::new(0.0, 0.0, 0.16),
    });
    let frames = (0..DURATION_NS / FRAME_PERIOD_NS).map(|k| {
        let t_s = time_s_from_ns(k * FRAME_PERIOD_NS);
        let vehicle_from_world = world_from_vehicle(t_s).inverse();
        let detections = tags
            .iter()
            .filter_map(|(id, tag)| {
                let corners_px = camera.project_corners(&vehicle_from_world, &tag.corners())?;
                corners_px
                    .iter()
                    .all(|c| camera.pinhole.contains(c))
                    .then_some(TagDetection {
                        tag_id: *id,
                        corners_px,
                    })
            })
            .collect();
        CameraFrame { t_s, detections }
    });
    Flight {
        info: FlightInfo {
            scenario: "tools-check".into(),
            scenario_sha256: "0".repeat(64),
            phase: "T1".into(),
            trajectory: Trajectory::Lsa,
            seed: 7,
            altitude_m: 1.5,
            plan: "trace/ga".into(),
            parameters_json: "{}".into(),
        },
        camera,
        camera_rate_hz: 30.0,
        noise: SensorNoise {
            sigma_px: 1.0,
            sigma_px_per_m: 0.0,
            odometry_sigma_mps: 0.02,
            odometry_sigma_radps: 0.01,
        },
        tag_map: tags
            .iter()
            .map(|(id, t)| MapTag {
                tag_id: *id,
                location: format!("W1/0/{id}/1.5"),
                center: t.center.coords.into(),
                normal: t.normal.into(),
                size_m: t.size_m,
            })
            .collect(),
        ground_truth: ground_truth.collect(),
        odometry: odometry.collect(),
        frames: frames.collect(),
    }
}

/// The ground truth moved 0.1 m east at every sample: translation APE RMSE exactly 0.1 m.
fn offset_estimate(flight: &Flight) -> Vec<EstimatedPose> {
    let mut covariance = [0.0; 36];
    for i in 0..6 {
        covariance[7 * i] = 0.01;
    }
    flight
        .ground_truth
        .iter()
        .map(|gt| EstimatedPose {
            t_s: gt.t_s,
            world_from_vehicle: Translation3::new(0.1, 0.0, 0.0) * gt.world_from_vehicle,
            covariance,
        })
        .collect()
}

/// Parses a TUM file: `t x y z qx qy qz qw` a line.
fn read_tum(path: &Path) -> Vec<[f64; 8]> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            v.try_into()
                .unwrap_or_else(|v: Vec<f64>| panic!("TUM line with {} numbers: {l}", v.len()))
        })
        .collect()
}

/// Rotation angle between two unit quaternions given as (x, y, z, w), radians.
fn angle_between(a: [f64; 4], b: [f64; 4]) -> f64 {
    let dot = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3])
        .abs()
        .min(1.0);
    2.0 * dot.acos()
}

#[test]
fn evo_reads_ground_truth_odometry_and_estimate_from_the_bag() {
    let Some(evo_traj) = venv_tool("evo_traj") else {
        return;
    };
    let Some(evo_ape) = venv_tool("evo_ape") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let flight = synthetic_flight();
    let estimate = offset_estimate(&flight);
    let bag = dir.path().join("flight.mcap");
    record::write_flight_with_estimate(&flight, &estimate, &bag).unwrap();

    let (stdout, _) = run(
        &evo_traj,
        &[
            OsStr::new("mcap"),
            bag.as_os_str(),
            OsStr::new("/ground_truth"),
            OsStr::new("/odometry"),
            OsStr::new("/ekf/pose"),
            OsStr::new("--save_as_tum"),
        ],
        dir.path(),
    );
    println!("evo_traj:\n{stdout}");
    // evo names the TUM file after the topic.
    let gt = read_tum(&dir.path().join("ground_truth.tum"));
    assert_eq!(
        gt.len(),
        flight.ground_truth.len(),
        "poses in /ground_truth"
    );
    for (row, sample) in gt.iter().zip(&flight.ground_truth) {
        assert!(
            (row[0] - sample.t_s).abs() < 1e-6,
            "stamp {} vs {}",
            row[0],
            sample.t_s
        );
        let p = sample.world_from_vehicle.translation.vector;
        assert!(
            (Vec3::new(row[1], row[2], row[3]) - p).norm() < 1e-6,
            "position at {}",
            row[0]
        );
        let q = sample.world_from_vehicle.rotation;
        assert!(angle_between([row[4], row[5], row[6], row[7]], [q.i, q.j, q.k, q.w]) < 1e-6);
    }
    let odom = read_tum(&dir.path().join("odometry.tum"));
    assert_eq!(odom.len(), flight.odometry.len(), "messages in /odometry");
    assert!(
        odom.iter()
            .all(|r| r[1..4].iter().all(|v| *v == 0.0) && r[7] == 1.0),
        "odometry pose is identity"
    );
    let ekf = read_tum(&dir.path().join("ekf_pose.tum"));
    assert_eq!(ekf.len(), estimate.len(), "poses in /ekf/pose");

    let (stdout, _) = run(
        &evo_ape,
        &[
            OsStr::new("mcap"),
            bag.as_os_str(),
            OsStr::new("/ground_truth"),
            OsStr::new("/ekf/pose"),
        ],
        dir.path(),
    );
    println!("evo_ape:\n{stdout}");
    let rmse: f64 = stdout
        .lines()
        .find_map(|l| l.trim().strip_prefix("rmse"))
        .unwrap_or_else(|| panic!("no rmse in evo_ape's output:\n{stdout}"))
        .trim()
        .parse()
        .unwrap();
    assert!(
        (rmse - 0.1).abs() < 1e-6,
        "APE RMSE {rmse}, expected the 0.1 m offset"
    );
}

/// Rows per entity in `rerun rrd print` output, counting only chunks of decoded data (not the
/// one-row chunk describing the MCAP channel), with their data columns.
fn decoded_rows(print: &str) -> std::collections::BTreeMap<String, (usize, String)> {
    let mut rows = std::collections::BTreeMap::new();
    for line in print.lines().filter(|l| l.starts_with("Chunk(")) {
        let Some((head, columns)) = line.split_once(" - data columns: [") else {
            continue;
        };
        let Some((head, entity)) = head.rsplit_once(" - ") else {
            continue;
        };
        if columns.starts_with("McapChannel:") || entity.starts_with("/__") {
            continue;
        }
        let n: usize = head
            .split_once(" with ")
            .and_then(|(_, r)| r.split_whitespace().next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no row count in `{line}`"));
        let entry = rows.entry(entity.to_string()).or_insert((0, String::new()));
        entry.0 += n;
        entry.1 = columns.trim_end_matches(']').to_string();
    }
    rows
}

#[test]
fn rerun_checks_converts_and_verifies_the_bag() {
    let Some(rerun) = venv_tool("rerun") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let flight = synthetic_flight();
    let estimate = offset_estimate(&flight);
    let bag = dir.path().join("flight.mcap");
    record::write_flight_with_estimate(&flight, &estimate, &bag).unwrap();
    // HOME is the temporary directory (see `run`): opt that fresh profile out of analytics.
    run(&rerun, &["analytics", "disable"], dir.path());

    let (stdout, stderr) = run(
        &rerun,
        &[
            OsStr::new("mcap"),
            OsStr::new("check"),
            OsStr::new("--full"),
            bag.as_os_str(),
        ],
        dir.path(),
    );
    println!("rerun mcap check --full:\n{stdout}{stderr}");
    assert!(
        stdout.contains("ros2_timestamp"),
        "the ROS 2 header stamps were not decoded:\n{stdout}"
    );
    for topic in [
        "/ground_truth",
        "/odometry",
        "/camera/camera_info",
        "/tag_detections",
        "/ekf/pose",
    ] {
        let line = stdout
            .lines()
            .find(|l| l.split_whitespace().nth(3) == Some(topic))
            .unwrap_or_else(|| panic!("rerun mcap check does not list {topic}:\n{stdout}"));
        assert!(line.starts_with("ok"), "rerun mcap check: {line}");
    }
    assert_reports_no(
        "rerun mcap check",
        &stdout,
        &stderr,
        &["error", "skipping", "failed", "cannot be reflected"],
    );

    let (stdout, _) = run(
        &rerun,
        &[OsStr::new("mcap"), OsStr::new("info"), bag.as_os_str()],
        dir.path(),
    );
    println!("rerun mcap info:\n{stdout}");
    assert!(stdout.contains("Profile                  ros2"), "{stdout}");
    for topic in [
        "/ground_truth",
        "/odometry",
        "/camera/camera_info",
        "/tag_detections",
        "/ekf/pose",
        "/tf_static",
        "/tf",
    ] {
        assert!(
            stdout.contains(topic),
            "rerun mcap info does not list {topic}:\n{stdout}"
        );
    }

    // Convert with semantic decoders only: a channel they cannot decode would be missing.
    let rrd = dir.path().join("flight.rrd");
    let (stdout, stderr) = run(
        &rerun,
        &[
            OsStr::new("mcap"),
            OsStr::new("convert"),
            OsStr::new("--disable-raw-fallback"),
            bag.as_os_str(),
            OsStr::new("-o"),
            rrd.as_os_str(),
        ],
        dir.path(),
    );
    println!("rerun mcap convert:\n{stdout}{stderr}");
    assert_reports_no(
        "rerun mcap convert",
        &stdout,
        &stderr,
        &["error", "skipping", "failed to", "cannot be reflected"],
    );
    let (stdout, stderr) = run(
        &rerun,
        &[OsStr::new("rrd"), OsStr::new("verify"), rrd.as_os_str()],
        dir.path(),
    );
    println!("rerun rrd verify:\n{stdout}{stderr}");
    assert!(
        format!("{stdout}{stderr}").contains("verified without error"),
        "{stdout}{stderr}"
    );

    // Every message became a row of decoded data, of the archetype rerun maps its type to.
    let (stdout, _) = run(
        &rerun,
        &[OsStr::new("rrd"), OsStr::new("print"), rrd.as_os_str()],
        dir.path(),
    );
    let rows = decoded_rows(&stdout);
    println!("rerun rrd print, decoded rows: {rows:#?}");
    let expected = [
        (
            "/ground_truth",
            flight.ground_truth.len(),
            "InstancePoses3D",
        ),
        (
            "/ekf/pose",
            estimate.len(),
            "geometry_msgs.msg.PoseWithCovarianceStamped",
        ),
        ("/odometry", flight.odometry.len(), "nav_msgs.msg.Odometry"),
        ("/camera/camera_info", flight.frames.len(), "Pinhole"),
        (
            "/tag_detections",
            flight.frames.len(),
            "apriltag_msgs.msg.AprilTagDetectionArray",
        ),
        // One message, two transforms (base_link → camera, world → odom): a row each.
        ("/tf_static", 2, "Transform3D"),
        ("/tf", flight.ground_truth.len(), "Transform3D"),
    ];
    for (topic, count, archetype) in expected {
        let (n, columns) = rows
            .get(topic)
            .unwrap_or_else(|| panic!("no decoded data for {topic}:\n{stdout}"));
        assert_eq!(*n, count, "{topic}: rows of {columns}");
        assert!(
            columns.contains(archetype),
            "{topic}: columns {columns}, expected {archetype}"
        );
    }
}

/// Reads `/tag_detections` and `/odometry` with rerun's schema-driven ROS 2 decoder (it parses
/// our `ros2msg` texts and walks the CDR bytes with them) and prints the messages as JSON.
const RERUN_DECODE_SCRIPT: &str = r#"
import json, sys
from rerun.experimental import McapReader
out = {"/tag_detections": [], "/odometry": []}
for chunk in McapReader(sys.argv[1]).stream():
    if chunk.entity_path not in out:
        continue
    batch = chunk.to_record_batch()
    for name in batch.schema.names:
        if name.endswith(":message"):
            for row in batch.column(name).to_pylist():
                out[chunk.entity_path].extend(row)
for messages in out.values():
    messages.sort(key=lambda m: (m["header"]["stamp"]["sec"], m["header"]["stamp"]["nanosec"]))
print(json.dumps(out))
"#;

#[test]
fn rerun_decodes_our_bytes_by_our_schema_texts() {
    let Some(_) = venv_tool("rerun") else { return };
    let Some(python) = venv_tool("python") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let flight = synthetic_flight();
    let bag = dir.path().join("flight.mcap");
    record::write_flight(&flight, &bag).unwrap();
    let (stdout, _) = run(
        &python,
        &[
            OsStr::new("-c"),
            OsStr::new(RERUN_DECODE_SCRIPT),
            bag.as_os_str(),
        ],
        dir.path(),
    );
    let decoded: serde_json::Value =
        serde_json::from_str(stdout.trim()).expect("the script prints JSON");
    let close = |v: &serde_json::Value, x: f64| {
        (v.as_f64().expect("a number") - x).abs() <= 1e-9 * (1.0 + x.abs())
    };

    let arrays = decoded["/tag_detections"].as_array().unwrap();
    assert_eq!(arrays.len(), flight.frames.len());
    let mut checked = 0;
    for (msg, frame) in arrays.iter().zip(&flight.frames) {
        let ns = (frame.t_s * 1e9).round() as u64;
        assert_eq!(msg["header"]["stamp"]["sec"], ns / 1_000_000_000);
        assert_eq!(msg["header"]["stamp"]["nanosec"], ns % 1_000_000_000);
        assert_eq!(msg["header"]["frame_id"], "camera_optical_frame");
        let detections = msg["detections"].as_array().unwrap();
        assert_eq!(detections.len(), frame.detections.len());
        for (d, expected) in detections.iter().zip(&frame.detections) {
            assert_eq!(d["family"], "tag36h11");
            assert_eq!(d["id"], expected.tag_id);
            for (c, e) in d["corners"]
                .as_array()
                .unwrap()
                .iter()
                .zip(&expected.corners_px)
            {
                assert!(
                    close(&c["x"], e.x) && close(&c["y"], e.y),
                    "corner {c} vs {e:?}"
                );
            }
            assert_eq!(d["homography"].as_array().unwrap().len(), 9);
            checked += 1;
        }
    }
    assert!(checked > 20, "too few detections checked: {checked}");

    let odometry = decoded["/odometry"].as_array().unwrap();
    assert_eq!(odometry.len(), flight.odometry.len());
    for (msg, expected) in odometry.iter().zip(&flight.odometry) {
        assert_eq!(msg["child_frame_id"], "base_link");
        let twist = &msg["twist"]["twist"];
        for (axis, k) in [("x", 0), ("y", 1), ("z", 2)] {
            assert!(
                close(&twist["linear"][axis], expected.linear_mps[k]),
                "{twist}"
            );
            assert!(
                close(&twist["angular"][axis], expected.angular_radps[k]),
                "{twist}"
            );
        }
        assert!(close(&msg["pose"]["covariance"][0], -1.0));
        assert!(close(&msg["twist"]["covariance"][35], 0.01 * 0.01));
    }
}

/// Fails if `tool`'s output contains any of `bad` (case-insensitive).
fn assert_reports_no(tool: &str, stdout: &str, stderr: &str, bad: &[&str]) {
    let all = format!("{stdout}{stderr}").to_lowercase();
    for word in bad {
        assert!(
            !all.contains(word),
            "{tool} reports `{word}`:\n{stdout}{stderr}"
        );
    }
}

/// Prints, as JSON, each topic's offered QoS profiles as rosbags' MCAP reader parses them.
const ROSBAGS_QOS_SCRIPT: &str = r#"
import json, sys
from pathlib import Path
from rosbags.highlevel import AnyReader
out = {}
with AnyReader([Path(sys.argv[1])]) as reader:
    for c in reader.connections:
        out[c.topic] = [
            {"history": q.history.name, "depth": q.depth, "reliability": q.reliability.name,
             "durability": q.durability.name}
            for q in c.ext.offered_qos_profiles
        ]
print(json.dumps(out))
"#;

#[test]
fn rosbags_reads_tf_static_as_latched_and_the_streams_as_volatile() {
    let Some(python) = venv_tool("python") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("flight.mcap");
    record::write_flight(&synthetic_flight(), &bag).unwrap();
    let (stdout, _) = run(
        &python,
        &[
            OsStr::new("-c"),
            OsStr::new(ROSBAGS_QOS_SCRIPT),
            bag.as_os_str(),
        ],
        dir.path(),
    );
    let qos: serde_json::Value =
        serde_json::from_str(stdout.trim()).expect("the script prints JSON");
    let topics = qos.as_object().unwrap();
    assert_eq!(topics.len(), 6, "{qos}");
    for (topic, profiles) in topics {
        let profiles = profiles.as_array().unwrap();
        assert_eq!(profiles.len(), 1, "{topic}: {qos}");
        let p = &profiles[0];
        let (durability, depth) = if topic == "/tf_static" {
            ("TRANSIENT_LOCAL", 1)
        } else {
            ("VOLATILE", 10)
        };
        assert_eq!(p["durability"], durability, "{topic}: {p}");
        assert_eq!(p["depth"], depth, "{topic}: {p}");
        assert_eq!(p["reliability"], "RELIABLE", "{topic}: {p}");
        assert_eq!(p["history"], "KEEP_LAST", "{topic}: {p}");
    }
}

/// `eval ARGS --out OUT` in this process, on a rayon pool of `threads` threads.
fn eval_on_threads(args: &[&str], out: &Path, threads: usize) {
    use clap::Parser;
    let mut argv = vec!["eval"];
    argv.extend_from_slice(args);
    argv.extend_from_slice(&["--out", out.to_str().unwrap()]);
    let cli = eval::cli::Cli::try_parse_from(argv).unwrap();
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| eval::cli::run(cli))
        .unwrap();
}

/// `rerun rrd compare --unordered` of two logs, each compacted first by `rerun rrd optimize`
/// (so that chunks cut by the logger's batching at different moments match): whether they hold
/// the same data, row ids and the `log_time` timeline aside.
fn same_rerun_data(rerun: &Path, a: &Path, b: &Path, scratch: &Path) -> bool {
    let compacted: Vec<PathBuf> = [a, b]
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let out = scratch.join(format!("compacted-{i}.rrd"));
            run(
                rerun,
                &[
                    OsStr::new("rrd"),
                    OsStr::new("optimize"),
                    f.as_os_str(),
                    OsStr::new("-o"),
                    out.as_os_str(),
                ],
                scratch,
            );
            out
        })
        .collect();
    let out = Command::new(rerun)
        .args(["rrd", "compare", "--unordered"])
        .args(&compacted)
        .current_dir(scratch)
        .env("HOME", scratch)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", rerun.display()));
    // (Shown with `--nocapture`, and by the harness when the caller's assertion fails.)
    eprintln!(
        "rerun rrd compare --unordered {} {}: {}\n{}{}",
        a.display(),
        b.display(),
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out.status.success()
}

/// The thread-count test of `eval` compares every output byte for byte but the Rerun logs; this
/// compares their data. As a control, a run whose odometry noise differs by 0.1 % must differ.
#[test]
fn rerun_logs_hold_the_same_data_on_one_thread_and_on_two() {
    let Some(rerun) = venv_tool("rerun") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let scratch = dir.path().join("scratch");
    std::fs::create_dir_all(&scratch).unwrap();
    run(&rerun, &["analytics", "disable"], &scratch);
    let args = [
        "--quiet",
        "--seeds",
        "1",
        "--counts",
        "6",
        "--trajectories",
        "spn",
        "--set",
        "ga.iterations=100",
    ];
    let (one, two, other) = (
        dir.path().join("one"),
        dir.path().join("two"),
        dir.path().join("other"),
    );
    eval_on_threads(&args, &one, 1);
    eval_on_threads(&args, &two, 2);
    let mut changed = args.to_vec();
    changed.extend_from_slice(&["--set", "uav.odometry_sigma_mps=0.03003"]);
    eval_on_threads(&changed, &other, 2);

    let log = |d: &Path| d.join("spn.rrd");
    for d in [&one, &two, &other] {
        assert!(log(d).is_file(), "no Rerun log in {}", d.display());
    }
    assert_ne!(
        std::fs::read(log(&one)).unwrap(),
        std::fs::read(log(&two)).unwrap(),
        "the logs' bytes are equal: compare them byte for byte in eval's thread-count test instead"
    );
    assert!(
        same_rerun_data(&rerun, &log(&one), &log(&two), &scratch),
        "the Rerun logs of one and two threads hold different data"
    );
    assert!(
        !same_rerun_data(&rerun, &log(&one), &log(&other), &scratch),
        "rerun rrd compare found no difference where the odometry noise differs"
    );
}

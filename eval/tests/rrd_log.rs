//! The Rerun run log: a synthetic flight (a circle in the sample unit, tags of a plan made up
//! from Algorithm 1's options, detections by the real camera model, an estimate with a known
//! error) written to `.rrd`, read back with the SDK's decoder, and checked by the Python CLI
//! (`rerun rrd verify`) when `/work/main/.venv` has it.
//!
//! Set `RRD_TEST_OUT=/some/dir` to keep the files written here (for the screenshot tool).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

use eval::estimate::{Estimate, EstimateSample, FilterStats};
use eval::rrd::{self, RrdError, RunLog};
use nalgebra::Translation3;
use planner::camera::CameraRig;
use planner::math::{world_from_vehicle_planar, Iso3, Mat6, Pt3, Real, Vec2, Vec3};
use planner::plan::{CellUtility, PhasePlan, PlannedTag};
use planner::scenario::Scenario;
use planner::scene::Scene;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim::flight::{
    CameraFrame, Flight, FlightInfo, GroundTruth, MapTag, SensorNoise, TagDetection, Trajectory,
};

struct Fixture {
    scenario: Scenario,
    phase: usize,
    plan: PhasePlan,
}

/// The sample unit's phase T3 with every third option of 16.5 cm holding a tag, and a made-up
/// utility heatmap (higher near the tags).
fn fixture() -> Fixture {
    fixture_with_every_nth_option(3)
}

/// The sample unit's T3 with a tag of its first size (16.5 cm) on every `step`-th placement
/// option.
fn fixture_with_every_nth_option(step: usize) -> Fixture {
    let scenario = Scenario::sample_unit(&[]).unwrap();
    let scene = Scene::build(&scenario);
    let phase = scenario.phase_index("T3").unwrap();
    let size_m = scenario.tags.sizes_m[0];
    let tags: Vec<PlannedTag> = scene
        .locations_in(phase)
        .step_by(step)
        .enumerate()
        .map(|(k, (_, l))| PlannedTag {
            location: l.key.clone(),
            tag_id: k as u32,
            center: l.center,
            normal: l.normal,
            height_m: l.center[2],
            size_m,
        })
        .collect();
    assert!(
        tags.len() >= 10,
        "too few tags for a meaningful fixture: {}",
        tags.len()
    );
    let cells = &scene.cells[phase][0];
    assert!(cells.len() > 50, "too few cells: {}", cells.len());
    let cell_utility: Vec<CellUtility> = cells
        .iter()
        .map(|c| {
            let d = tags
                .iter()
                .map(|t| {
                    ((t.center[0] - c.center[0]).powi(2) + (t.center[1] - c.center[1]).powi(2))
                        .sqrt()
                })
                .fold(Real::INFINITY, Real::min);
            CellUtility {
                i: c.i,
                j: c.j,
                center: c.center,
                utility: (1.0 - d / 4.0).clamp(0.0, 1.0),
            }
        })
        .collect();
    let plan = PhasePlan {
        name: scenario.phases[phase].name.clone(),
        tags_by_size: vec![tags.len()],
        placements: tags.len(),
        removals: 0,
        options: scene.locations_in(phase).count(),
        share_of_options: tags.len() as Real / scene.locations_in(phase).count() as Real,
        utility: cell_utility.iter().map(|c| c.utility).sum(),
        cells: cells.len(),
        cell_utility,
        tags,
    };
    Fixture {
        scenario,
        phase,
        plan,
    }
}

/// A circular flight of `duration_s` around (5.0, 5.5) at 1.5 m, radius 1.5 m, the camera
/// facing outward; ground truth at 100 Hz, camera at 30 Hz with 1 px corner noise; and an
/// estimate at every frame that is off by a slow 3 cm wobble, with a covariance whose position
/// block has standard deviations 2, 3, 1 cm (vehicle x, y, z).
fn flight_and_estimate(fx: &Fixture, duration_s: Real, seed: u64) -> (Flight, Estimate) {
    let rig = CameraRig::bebop2();
    let pose_at = |t: Real| {
        let a = 2.0 * std::f64::consts::PI * t / duration_s.max(4.0);
        let p = Pt3::new(5.0 + 1.5 * a.cos(), 5.5 + 1.5 * a.sin(), 1.5);
        world_from_vehicle_planar(&p, a)
    };
    let ground_truth: Vec<GroundTruth> = (0..=(duration_s * 100.0).round() as usize)
        .map(|k| {
            let t_s = k as Real / 100.0;
            GroundTruth {
                t_s,
                world_from_vehicle: pose_at(t_s),
            }
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let geometries: Vec<_> = fx
        .plan
        .tags
        .iter()
        .map(|t| (t.tag_id, t.geometry()))
        .collect();
    let frames: Vec<CameraFrame> = (0..(duration_s * 30.0).floor() as usize)
        .map(|k| {
            let t_s = k as Real / 30.0;
            let vehicle_from_world = pose_at(t_s).inverse();
            let cam = rig.center_in_world(&vehicle_from_world);
            let detections = geometries
                .iter()
                .filter(|(_, g)| {
                    g.normal.dot(&(cam - g.center)) > 0.0 && (cam - g.center).norm() < 8.0
                })
                .filter_map(|(id, g)| {
                    let uv = rig.project_corners(&vehicle_from_world, &g.corners())?;
                    uv.iter()
                        .all(|c| rig.pinhole.contains(c))
                        .then(|| TagDetection {
                            tag_id: *id,
                            corners_px: uv.map(|c| {
                                c + Vec2::new(
                                    rng.random_range(-1.0..1.0),
                                    rng.random_range(-1.0..1.0),
                                )
                            }),
                        })
                })
                .collect();
            CameraFrame { t_s, detections }
        })
        .collect();
    let flight = Flight {
        info: FlightInfo {
            scenario: fx.scenario.name.clone(),
            scenario_sha256: fx.scenario.content_sha256.clone(),
            phase: fx.plan.name.clone(),
            trajectory: Trajectory::Spn,
            seed,
            altitude_m: 1.5,
            plan: "synthetic/test".into(),
            parameters_json: "{}".into(),
        },
        camera: rig,
        camera_rate_hz: 30.0,
        noise: SensorNoise {
            sigma_px: 1.0,
            sigma_px_per_m: 0.0,
            odometry_sigma_mps: 0.05,
            odometry_sigma_radps: 0.01,
        },
        tag_map: fx
            .plan
            .tags
            .iter()
            .map(|t| MapTag {
                tag_id: t.tag_id,
                location: t.location.clone(),
                center: t.center,
                normal: t.normal,
                size_m: t.size_m,
            })
            .collect(),
        ground_truth,
        odometry: Vec::new(),
        frames,
    };
    let mut covariance =
        Mat6::from_diagonal(&nalgebra::Vector6::new(4e-4, 9e-4, 1e-4, 1e-4, 1e-4, 4e-4));
    covariance[(0, 1)] = 2e-4;
    covariance[(1, 0)] = 2e-4;
    let samples = flight
        .frames
        .iter()
        .map(|f| {
            let wobble = Vec3::new(0.03 * (f.t_s).sin(), 0.03 * (0.7 * f.t_s).cos(), 0.01);
            let truth = pose_at(f.t_s);
            EstimateSample {
                t_s: f.t_s,
                world_from_vehicle: Iso3::from_parts(
                    Translation3::from(truth.translation.vector + wobble),
                    truth.rotation,
                ),
                covariance,
            }
        })
        .collect();
    let detected = flight
        .frames
        .iter()
        .filter(|f| !f.detections.is_empty())
        .count();
    assert!(
        detected * 2 > flight.frames.len(),
        "the fixture should see tags in most frames: {detected}/{}",
        flight.frames.len()
    );
    let stats = FilterStats {
        frames: flight.frames.len(),
        frames_with_detection: detected,
        ..Default::default()
    };
    (flight, Estimate { samples, stats })
}

fn summary(name: &str) -> String {
    format!(
        "# {name}\n\n| parameter | value |\n|---|---|\n| trajectory | SPN |\n| RMSE | 0.031 m |\n"
    )
}

/// The CLI from the workspace's `.venv`. Missing, it fails the test, unless
/// `PGA_TAPP_SKIP_TOOLS` is set: then `None`, with a message.
fn rerun_cli() -> Option<PathBuf> {
    let cli = Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/rerun");
    if cli.exists() {
        return Some(cli);
    }
    if std::env::var_os("PGA_TAPP_SKIP_TOOLS").is_none() {
        panic!(
            "{} is missing: run `bash .ci/python-tools.sh` first (the README's test command does), or set PGA_TAPP_SKIP_TOOLS=1 to skip the checks by external tools",
            cli.display()
        );
    }
    eprintln!(
        "SKIP `rerun rrd verify`: {} is missing (pip install rerun-sdk==0.36.3 into .venv)",
        cli.display()
    );
    None
}

fn run_cli(cli: &Path, args: &[&str]) -> (bool, String) {
    let out = Command::new(cli)
        .args(args)
        .env("RERUN_ANALYTICS", "off")
        .output()
        .expect("the rerun CLI runs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

/// Entity paths of the recording (not the blueprint) and whether a blueprint store is present,
/// read back with the SDK's decoder.
fn decoded_entity_paths(path: &Path) -> (BTreeSet<String>, bool) {
    use rerun::external::re_log_encoding::DecoderApp;
    use rerun::log::{Chunk, LogMsg};
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut paths = BTreeSet::new();
    let mut blueprint = false;
    for msg in DecoderApp::decode_eager(file).unwrap() {
        if let LogMsg::ArrowMsg(store_id, arrow) = msg.unwrap() {
            if store_id.kind() == rerun::StoreKind::Blueprint {
                blueprint = true;
                continue;
            }
            let chunk = Chunk::from_arrow_msg(&arrow).unwrap();
            // `EntityPath` displays with a leading slash; `__properties` is Rerun's own
            // (recording name and start time).
            let p = chunk
                .entity_path()
                .to_string()
                .trim_start_matches('/')
                .to_string();
            if !p.starts_with("__") {
                paths.insert(p);
            }
        }
    }
    (paths, blueprint)
}

/// The recording's (not the blueprint's) chunks on `entity`, read back with the SDK's decoder.
fn decoded_chunks(path: &Path, entity: &str) -> Vec<rerun::log::Chunk> {
    use rerun::external::re_log_encoding::DecoderApp;
    use rerun::log::{Chunk, LogMsg};
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut out = Vec::new();
    for msg in DecoderApp::decode_eager(file).unwrap() {
        if let LogMsg::ArrowMsg(store_id, arrow) = msg.unwrap() {
            if store_id.kind() == rerun::StoreKind::Blueprint {
                continue;
            }
            let chunk = Chunk::from_arrow_msg(&arrow).unwrap();
            if chunk.entity_path().to_string().trim_start_matches('/') == entity {
                out.push(chunk);
            }
        }
    }
    out
}

/// Every `show_labels` value logged on `entity`.
fn decoded_show_labels(path: &Path, entity: &str) -> Vec<bool> {
    let mut out = Vec::new();
    for chunk in decoded_chunks(path, entity) {
        for batch in
            chunk.iter_component::<rerun::components::ShowLabels>("Boxes3D:show_labels".into())
        {
            out.extend(batch.iter().map(|v| v.0 .0));
        }
    }
    out
}

/// Every `Points3D:positions` instance logged on `entity`, in order.
fn decoded_marker_positions(path: &Path, entity: &str) -> Vec<[f32; 3]> {
    let mut out = Vec::new();
    for chunk in decoded_chunks(path, entity) {
        for batch in
            chunk.iter_component::<rerun::components::Position3D>("Points3D:positions".into())
        {
            out.extend(batch.iter().map(|p| [p.x(), p.y(), p.z()]));
        }
    }
    out
}

/// `fx` flown for `duration_s` (see [`flight_and_estimate`]) and written as one run `name`
/// into `dir`.
fn one_run_rrd(fx: &Fixture, name: &str, duration_s: Real, seed: u64, dir: &Path) -> PathBuf {
    let (flight, estimate) = flight_and_estimate(fx, duration_s, seed);
    let path = dir.join(format!("rrd-{name}.rrd"));
    let text = summary(name);
    let run = RunLog {
        run_name: name,
        scenario: &fx.scenario,
        phase: fx.phase,
        plan_phase: &fx.plan,
        flight: &flight,
        estimate: &estimate,
        summary_markdown: &text,
    };
    rrd::write_rrd(&path, "pga_tapp_test", &[run]).unwrap();
    path
}

fn keep(path: &Path) {
    if let Some(dir) = std::env::var_os("RRD_TEST_OUT") {
        let dest = Path::new(&dir).join(path.file_name().unwrap());
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::copy(path, &dest).unwrap();
        eprintln!("kept {}", dest.display());
    }
}

fn expected_paths(fx: &Fixture, run_names: &[&str]) -> Vec<String> {
    let mut v = vec![String::new()]; // the root, "/"
    v.extend(rrd::world_entity_paths(&fx.scenario, fx.phase));
    for n in run_names {
        v.extend(rrd::run_entity_paths(n));
    }
    v
}

#[test]
fn one_run_writes_a_verified_rrd_with_every_documented_entity_path() {
    let fx = fixture();
    let dir = tempfile::tempdir().unwrap();
    let path = one_run_rrd(&fx, "spn", 6.0, 7, dir.path());

    let size = std::fs::metadata(&path).unwrap().len();
    eprintln!("{}: {size} bytes", path.display());
    assert!(size > 20_000, "suspiciously small recording: {size} bytes");
    // Written atomically: nothing else is left in the folder.
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(leftovers.len(), 1, "{leftovers:?}");

    let (paths, blueprint) = decoded_entity_paths(&path);
    assert!(blueprint, "no blueprint in the file");
    let expected = expected_paths(&fx, &["spn"]);
    assert!(expected.len() > 25, "{expected:?}");
    let missing: Vec<&String> = expected.iter().filter(|p| !paths.contains(*p)).collect();
    assert!(
        missing.is_empty(),
        "documented but not logged: {missing:?}\nlogged: {paths:?}"
    );
    let undocumented: Vec<&String> = paths.iter().filter(|p| !expected.contains(p)).collect();
    assert!(
        undocumented.is_empty(),
        "logged but not documented: {undocumented:?}"
    );
    // The viewer hides the labels of entities with many instances unless they say to show
    // them: the tags do, so that their `#id size` stays readable with 30+ tags.
    assert!(
        (10..=rrd::MAX_TAG_LABELS).contains(&fx.plan.tags.len()),
        "{}",
        fx.plan.tags.len()
    );
    assert_eq!(decoded_show_labels(&path, "runs/spn/plan/tags"), vec![true]);

    keep(&path);
    if let Some(cli) = rerun_cli() {
        let (ok, out) = run_cli(&cli, &["rrd", "verify", path.to_str().unwrap()]);
        eprintln!("rerun rrd verify:\n{out}");
        assert!(ok, "rerun rrd verify failed:\n{out}");
        let (ok, out) = run_cli(&cli, &["rrd", "print", path.to_str().unwrap()]);
        assert!(ok, "rerun rrd print failed:\n{out}");
        for p in [
            "runs/spn/vehicle/camera/detections",
            "runs/spn/error/norm_m",
            "world/building/W-W",
        ] {
            assert!(
                out.contains(p),
                "`rerun rrd print` does not mention {p}:\n{out}"
            );
        }
    }
}

#[test]
fn three_runs_share_one_world_and_a_two_minute_flight_stays_small() {
    let fx = fixture();
    let flights: Vec<(Flight, Estimate)> = (0..3)
        .map(|k| flight_and_estimate(&fx, 120.0, 100 + k))
        .collect();
    let names = ["cwk/trace", "lsa trace", "spn-trace"];
    let texts: Vec<String> = names.iter().map(|n| summary(n)).collect();
    let runs: Vec<RunLog> = flights
        .iter()
        .zip(&names)
        .zip(&texts)
        .map(|(((flight, estimate), name), text)| RunLog {
            run_name: name,
            scenario: &fx.scenario,
            phase: fx.phase,
            plan_phase: &fx.plan,
            flight,
            estimate,
            summary_markdown: text,
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rrd-three-runs.rrd");
    rrd::write_rrd(&path, "pga_tapp_test", &runs).unwrap();
    let size = std::fs::metadata(&path).unwrap().len();
    eprintln!("{}: {size} bytes for 3 × 120 s", path.display());
    assert!(
        size < 3 * 3_000_000,
        "too large for 3 two-minute runs: {size} bytes"
    );

    // Names with `/` and spaces are sanitized, not split into deeper paths.
    assert_eq!(rrd::run_path_name("cwk/trace"), "cwk_trace");
    let (paths, _) = decoded_entity_paths(&path);
    let expected = expected_paths(&fx, &names);
    let missing: Vec<&String> = expected.iter().filter(|p| !paths.contains(*p)).collect();
    assert!(missing.is_empty(), "missing: {missing:?}");
    assert!(paths.contains("runs/lsa_trace/summary"));
    keep(&path);
    if let Some(cli) = rerun_cli() {
        let (ok, out) = run_cli(&cli, &["rrd", "verify", path.to_str().unwrap()]);
        eprintln!("rerun rrd verify:\n{out}");
        assert!(ok, "rerun rrd verify failed:\n{out}");
    }
}

#[test]
fn runs_that_cannot_share_a_recording_are_refused_with_a_reason() {
    let fx = fixture();
    let (flight, estimate) = flight_and_estimate(&fx, 2.0, 1);
    let run = |name: &'static str, phase: usize| RunLog {
        run_name: name,
        scenario: &fx.scenario,
        phase,
        plan_phase: &fx.plan,
        flight: &flight,
        estimate: &estimate,
        summary_markdown: "",
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("refused.rrd");
    let err =
        rrd::write_rrd(&path, "t", &[run("a b", fx.phase), run("a_b", fx.phase)]).unwrap_err();
    assert!(matches!(err, RrdError::DuplicateRunName { .. }), "{err}");
    assert!(err.to_string().contains("distinct names"), "{err}");
    let err = rrd::write_rrd(&path, "t", &[run("a", fx.phase), run("b", 0)]).unwrap_err();
    assert!(matches!(err, RrdError::MixedWorlds { .. }), "{err}");
    assert!(
        err.to_string().contains("one .rrd per scenario and phase"),
        "{err}"
    );
    // The same project with other parameters is another world, and the message says how.
    let mut changed = fx.scenario.clone();
    changed.overrides.push("uav.sigma_px=2".into());
    let other = RunLog {
        scenario: &changed,
        ..run("b", fx.phase)
    };
    let err = rrd::write_rrd(&path, "t", &[run("a", fx.phase), other]).unwrap_err();
    assert!(matches!(err, RrdError::MixedWorlds { .. }), "{err}");
    assert!(err.to_string().contains("--set uav.sigma_px=2"), "{err}");
    let err = rrd::write_rrd(&path, "t", &[run("a", 99)]).unwrap_err();
    assert!(matches!(err, RrdError::PhaseOutOfRange { .. }), "{err}");
    assert!(matches!(
        rrd::write_rrd(&path, "t", &[]).unwrap_err(),
        RrdError::NoRuns
    ));
    let err = rrd::write_rrd(&path, "", &[run("a", fx.phase)]).unwrap_err();
    assert!(matches!(err, RrdError::ApplicationId { .. }), "{err}");
    assert!(!path.exists(), "a refused log must not leave a file");
}

#[test]
fn position_error_pairs_each_estimate_with_the_nearest_ground_truth() {
    let fx = fixture();
    let (flight, estimate) = flight_and_estimate(&fx, 3.0, 2);
    let errors = rrd::position_errors(&flight, &estimate);
    assert_eq!(errors.len(), estimate.samples.len());
    // The circle of a 3 s flight takes 4 s: 2.36 m/s.
    let speed_mps = 2.0 * std::f64::consts::PI * 1.5 / 4.0;
    for (e, s) in errors.iter().zip(&estimate.samples) {
        // Paired with the ground truth at most half a sample (5 ms) away, exactly.
        let gt = rrd::nearest_ground_truth(&flight.ground_truth, e.t_s).unwrap();
        assert!(
            (gt.t_s - e.t_s).abs() <= 0.005 + 1e-12,
            "t = {}: paired with {}",
            e.t_s,
            gt.t_s
        );
        let direct =
            s.world_from_vehicle.translation.vector - gt.world_from_vehicle.translation.vector;
        assert!((e.error_in_world_m - direct).norm() < 1e-15);
        // So it is the fixture's wobble up to the distance flown in those 5 ms.
        let want = Vec3::new(0.03 * e.t_s.sin(), 0.03 * (0.7 * e.t_s).cos(), 0.01);
        assert!(
            (e.error_in_world_m - want).norm() <= speed_mps * 0.005 + 1e-9,
            "t = {}: {:?} vs {want:?}",
            e.t_s,
            e.error_in_world_m
        );
        // √(4 + 9 + 1) cm² = 3.74 cm
        assert!((e.sigma_m - 14e-4_f64.sqrt()).abs() < 1e-12);
        // The rotation error from the quaternions: 2 atan2(|v|, |w|) of q_true⁻¹ q_est (to
        // 1e-5°: an angle from acos(w) loses digits below about 1e-6°).
        let dq = gt.world_from_vehicle.rotation.inverse() * s.world_from_vehicle.rotation;
        let want_deg = (2.0 * dq.imag().norm().atan2(dq.w.abs())).to_degrees();
        assert!(
            (e.rotation_error_deg - want_deg).abs() < 1e-5,
            "t = {}: {} vs {want_deg} deg",
            e.t_s,
            e.rotation_error_deg
        );
    }
    // The per-axis σ in the world: √diag(C_wv Σ_ρρ C_wvᵀ), multiplied out here.
    for (e, s) in errors.iter().zip(&estimate.samples) {
        let c = s
            .world_from_vehicle
            .rotation
            .to_rotation_matrix()
            .into_inner();
        let sigma_rho = s.covariance.fixed_view::<3, 3>(0, 0).into_owned();
        let world = c * sigma_rho * c.transpose();
        for k in 0..3 {
            assert!(
                (e.sigma_world_m[k] - world[(k, k)].sqrt()).abs() < 1e-12,
                "t = {}: axis {k}",
                e.t_s
            );
        }
        // The rotation only shares the variance among the axes.
        assert!((e.sigma_world_m.norm_squared() - e.sigma_m.powi(2)).abs() < 1e-12);
    }
    assert!(
        errors.iter().any(|e| e.rotation_error_deg > 0.01),
        "the fixture's estimates all have the true attitude: the rotation error is untested"
    );
    let gt = &flight.ground_truth;
    assert_eq!(rrd::nearest_ground_truth(gt, -1.0).unwrap().t_s, 0.0);
    assert_eq!(rrd::nearest_ground_truth(gt, 0.014).unwrap().t_s, 0.01);
    assert_eq!(rrd::nearest_ground_truth(gt, 0.016).unwrap().t_s, 0.02);
    assert_eq!(
        rrd::nearest_ground_truth(gt, 1e9).unwrap().t_s,
        gt.last().unwrap().t_s
    );
    assert!(rrd::nearest_ground_truth(&[], 1.0).is_none());
}

#[test]
fn the_module_doc_lists_every_entity_path_template() {
    let source = include_str!("../src/rrd.rs");
    let doc: String = source
        .lines()
        .filter(|l| l.starts_with("//!"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert!(rrd::ENTITY_PATHS.len() > 15);
    for (template, _) in rrd::ENTITY_PATHS {
        let listed =
            doc.contains(&format!("//! {template} ")) || doc.contains(&format!("//! {template}\n"));
        assert!(
            listed,
            "ENTITY_PATHS has `{template}` but the module doc does not list it"
        );
    }
}

#[test]
fn labels_of_many_tags_are_left_to_the_viewer_and_every_tag_has_a_marker() {
    // Every option of the sample unit's T3: past `MAX_TAG_LABELS`, forced labels pile up over
    // clustered tags, so the recording asks for none (the viewer shows a hovered tag's).
    let fx = fixture_with_every_nth_option(1);
    assert!(
        fx.plan.tags.len() > rrd::MAX_TAG_LABELS,
        "{}",
        fx.plan.tags.len()
    );
    let dir = tempfile::tempdir().unwrap();
    let path = one_run_rrd(&fx, "cwk", 2.0, 3, dir.path());
    assert_eq!(
        decoded_show_labels(&path, "runs/cwk/plan/tags"),
        vec![false]
    );
    // One marker a tag, 3 cm in front of its centre.
    let markers = decoded_marker_positions(&path, "runs/cwk/plan/tag_markers");
    assert_eq!(markers.len(), fx.plan.tags.len());
    for (m, t) in markers.iter().zip(&fx.plan.tags) {
        let g = t.geometry();
        let expected = g.center.coords + g.normal * 0.03;
        let d = (0..3)
            .map(|k| (m[k] as Real - expected[k]).abs())
            .fold(0.0, Real::max);
        assert!(
            d < 1e-5,
            "tag #{}: marker {m:?}, expected {expected:?}",
            t.tag_id
        );
    }
}

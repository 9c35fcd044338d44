//! The sensor models against the ground truth, each checked from outside the sim: the
//! noise-free corners are projected here from the flight's ground-truth pose, the camera rig
//! (the planner's camera model) and the tag map, and the odometry is compared with a fault-free
//! flight of the same seed.
//!
//! ```text
//! outliers     share of corners farther than 8 σ (max-norm) from the noise-free projection
//!              = p · (1 − (8σ / outlier_px)²) within 4 binomial σ; offsets within ±outlier_px;
//!              none that far when p = 0
//! logistic     detections with a smallest side below the threshold model's sl_min_px occur;
//!              per bin of projected side, detections = Σ P(side_i) within 4 σ of the
//!              Poisson-binomial, P(s) = 1 / (1 + exp(−(s − L50) / w))
//! corner noise σ(d) = sigma_px + sigma_px_per_m · d: per bin of camera-to-tag distance, the
//!              sum of squared residuals = Σ σ(d_i)² within 4 σ (Var r² = 2 σ⁴ per coordinate)
//! odometry     v_m = (1 + scale) v + b_v, ω_m = ω + [0, 0, b_yaw] against the fault-free flight
//!              of the same seed (no white noise), to 1e-12
//! /tf          every transform of the recording is world_from_vehicle of its ground-truth
//!              sample (not the inverse), to 1e-9
//! ```
//!
//! All seeds are fixed; the statistical bounds are 4 standard deviations of the model's own
//! distribution, so a correct sim fails them with probability ~1e-4 per bin, and the fixed
//! seeds make every run the same.

use planner::camera::TagGeometry;
use planner::detect::{DetectionLimits, Visibility};
use planner::math::{Iso3, Real, Vec2, Vec3};
use planner::plan::Plan;
use planner::scenario::Scenario;
use planner::scene::Scene;
use sim::fly::Simulation;
use sim::ros2::{self, RosMessage};
use sim::{record, Flight, MapTag, Trajectory};

/// The sample unit with `overrides`, and a plan with a tag on every location.
fn sample_unit(overrides: &[&str]) -> (Scenario, Plan) {
    let s = Scenario::sample_unit(&overrides.iter().map(|o| o.to_string()).collect::<Vec<_>>())
        .unwrap();
    let plan = Plan::every_location(&s, &Scene::build(&s));
    (s, plan)
}

fn geometry(tag: &MapTag) -> TagGeometry {
    TagGeometry {
        center: tag.center.into(),
        normal: Vec3::from(tag.normal),
        size_m: tag.size_m,
    }
}

/// `vehicle_from_world` of the ground-truth sample at `t_s` (camera frames fall on it).
fn vehicle_from_world_at(flight: &Flight, t_s: Real) -> Iso3 {
    let gt = &flight.ground_truth;
    let rate_hz = (gt.len() - 1) as Real / gt.last().unwrap().t_s;
    let g = &gt[(t_s * rate_hz).round() as usize];
    assert!(
        (g.t_s - t_s).abs() < 1e-9,
        "no ground truth at frame time {t_s} s"
    );
    g.world_from_vehicle.inverse()
}

/// One detection with what the test computed for it from the ground truth.
struct Residual {
    /// Camera centre to tag centre, metres.
    distance_m: Real,
    /// Detected minus noise-free projected corner, pixels (BL, BR, TR, TL).
    offsets_px: [Vec2; 4],
}

/// Every detection of `flight` against the noise-free projection of its tag.
fn residuals(flight: &Flight) -> Vec<Residual> {
    let rig = flight.camera;
    let mut out = Vec::new();
    for frame in &flight.frames {
        let vehicle_from_world = vehicle_from_world_at(flight, frame.t_s);
        let camera_in_world = rig.center_in_world(&vehicle_from_world);
        for d in &frame.detections {
            let tag = geometry(
                flight
                    .tag_map
                    .iter()
                    .find(|t| t.tag_id == d.tag_id)
                    .unwrap(),
            );
            let projected = rig
                .project_corners(&vehicle_from_world, &tag.corners())
                .unwrap();
            out.push(Residual {
                distance_m: (camera_in_world - tag.center).norm(),
                offsets_px: std::array::from_fn(|k| d.corners_px[k] - projected[k]),
            });
        }
    }
    out
}

fn max_norm(v: &Vec2) -> Real {
    v.x.abs().max(v.y.abs())
}

#[test]
fn outliers_displace_a_share_p_of_corners_within_outlier_px() {
    const FAR_SIGMAS: Real = 8.0;
    let p = 0.05;
    let (s, plan) = sample_unit(&["flight.outlier_prob=0.05"]);
    assert_eq!(s.flight.outlier_prob, p);
    let outlier_px = s.flight.outlier_px;
    let sigma = |d: Real| s.uav.sigma_px + s.uav.sigma_px_per_m * d;
    let flight = Simulation::new(&s, &plan, "T3", Trajectory::Cwk, 21)
        .unwrap()
        .run();
    let (mut corners, mut far, mut widest_px) = (0usize, 0usize, 0.0_f64);
    // An outlier offset is U(−a, a)² (a = outlier_px): it stays within r = 8σ in max-norm with
    // probability (r / a)², so the expected share of far corners is p (1 − (r / a)²). A Gaussian
    // corner lies beyond 8σ in max-norm with probability < 4 Φ(−8) ≈ 3e-15: never.
    let mut expected_far = 0.0;
    let mut variance = 0.0;
    for r in residuals(&flight) {
        let far_px = FAR_SIGMAS * sigma(r.distance_m);
        assert!(far_px < outlier_px);
        let q = p * (1.0 - (far_px / outlier_px).powi(2));
        for o in &r.offsets_px {
            corners += 1;
            expected_far += q;
            variance += q * (1.0 - q);
            assert!(
                max_norm(o) <= outlier_px * (1.0 + 1e-12),
                "corner off by {o:?} px, beyond ±{outlier_px} px"
            );
            if max_norm(o) > far_px {
                far += 1;
                widest_px = widest_px.max(max_norm(o));
            }
        }
    }
    eprintln!("{corners} corners, {far} far (expected {expected_far:.1}), widest {widest_px} px");
    assert!(corners > 4000, "only {corners} corners");
    assert!(
        (far as Real - expected_far).abs() <= 4.0 * variance.sqrt(),
        "{far} of {corners} corners beyond {FAR_SIGMAS} σ, expected {expected_far:.1} ± {:.1}",
        variance.sqrt()
    );
    // The offsets spread over the whole ±outlier_px: the largest of ~200 uniform max-norms
    // falls short of 0.9 a with probability 0.81^200 ≈ 5e-19.
    assert!(
        widest_px > 0.9 * outlier_px,
        "outliers reach only {widest_px} px of ±{outlier_px}"
    );

    // Without outliers no corner is that far.
    let (s0, _) = sample_unit(&["flight.outlier_prob=0.0"]);
    let clean = Simulation::new(&s0, &plan, "T3", Trajectory::Cwk, 21)
        .unwrap()
        .run();
    let clean = residuals(&clean);
    assert!(clean.len() * 4 > 4000);
    for r in &clean {
        for o in &r.offsets_px {
            assert!(
                max_norm(o) <= FAR_SIGMAS * sigma(r.distance_m),
                "corner off by {o:?} px with outlier_prob = 0"
            );
        }
    }
}

/// The smallest side of a projected quadrilateral, pixels.
fn min_side_px(corners: &[Vec2; 4]) -> Real {
    (0..4)
        .map(|k| (corners[(k + 1) % 4] - corners[k]).norm())
        .fold(Real::INFINITY, Real::min)
}

#[test]
fn logistic_detection_follows_the_logistic_of_the_projected_side() {
    // Small tags, so that the sides of the flight span the logistic's transition.
    let (s, plan) = sample_unit(&[
        "flight.detection=logistic",
        "tags.sizes_m=[0.08]",
        "flight.dropout_prob=0.0",
    ]);
    let (l50_px, width_px) = (s.flight.logistic_l50_px, s.flight.logistic_width_px);
    let probability = |side_px: Real| 1.0 / (1.0 + (-(side_px - l50_px) / width_px).exp());
    // Candidates: the tags that pass every geometric check but the side cut.
    let geometric = DetectionLimits {
        dov_m: s.uav.dov_m,
        sl_min_px: 0.0,
    };
    // Bins of 1 px of projected side from 8 to 22 px: (candidates, detections, Σ P, Σ P (1 − P)).
    const BIN_LO_PX: Real = 8.0;
    const BINS: usize = 14;
    let mut bins = [(0usize, 0usize, 0.0_f64, 0.0_f64); BINS];
    let mut below_sl_min = 0;
    for (phase, trajectory, seed) in [
        ("T3", Trajectory::Cwk, 31),
        ("T3", Trajectory::Spn, 32),
        ("T2", Trajectory::Cwk, 33),
    ] {
        let sim = Simulation::new(&s, &plan, phase, trajectory, seed).unwrap();
        let flight = sim.run();
        for frame in &flight.frames {
            let vehicle_from_world = vehicle_from_world_at(&flight, frame.t_s);
            for tag in &flight.tag_map {
                let g = geometry(tag);
                let in_view = matches!(
                    sim.world
                        .visibility(&flight.camera, &geometric, &vehicle_from_world, &g),
                    Visibility::Detected { .. }
                );
                let detected = frame.detections.iter().any(|d| d.tag_id == tag.tag_id);
                assert!(
                    in_view || !detected,
                    "tag {} detected out of view",
                    tag.tag_id
                );
                if !in_view {
                    continue;
                }
                let side_px = min_side_px(
                    &flight
                        .camera
                        .project_corners(&vehicle_from_world, &g.corners())
                        .unwrap(),
                );
                below_sl_min += usize::from(detected && side_px <= s.uav.sl_min_px);
                let bin = ((side_px - BIN_LO_PX).floor()) as isize;
                if (0..BINS as isize).contains(&bin) {
                    let b = &mut bins[bin as usize];
                    let p = probability(side_px);
                    b.0 += 1;
                    b.1 += usize::from(detected);
                    b.2 += p;
                    b.3 += p * (1.0 - p);
                }
            }
        }
    }
    eprintln!("{below_sl_min} detections below sl_min_px; bins (n, detected, expected): {bins:?}");
    // The threshold rule would detect none of these.
    assert!(
        below_sl_min > 100,
        "only {below_sl_min} detections below sl_min_px = {}",
        s.uav.sl_min_px
    );
    // Each bin's count of detections is a sum of independent Bernoulli(P(side_i)) (one draw
    // per tag and frame): mean Σ P, variance Σ P (1 − P); the 0.5 is the continuity correction
    // of an integer count, for the bins whose variance is tiny.
    let mut tested = 0;
    for (i, (n, detected, mean, variance)) in bins.iter().enumerate() {
        if *n < 50 {
            continue;
        }
        tested += 1;
        assert!(
            (*detected as Real - mean).abs() <= 4.0 * variance.sqrt() + 0.5,
            "side {}..{} px: {detected} of {n} detected, expected {mean:.1} ± {:.1}",
            BIN_LO_PX + i as Real,
            BIN_LO_PX + i as Real + 1.0,
            variance.sqrt()
        );
    }
    // The bins span the transition: some mostly missed, some mostly detected.
    assert!(tested >= 10, "only {tested} bins with 50 candidates");
    assert!(bins[0].0 >= 50 && bins[0].2 < 0.1 * bins[0].0 as Real);
    assert!(bins[BINS - 1].0 >= 50 && bins[BINS - 1].2 > 0.9 * bins[BINS - 1].0 as Real);
}

#[test]
fn corner_noise_grows_with_the_distance_to_the_tag() {
    let (s, plan) = sample_unit(&["uav.sigma_px=0.5", "uav.sigma_px_per_m=0.5"]);
    let sigma = |d: Real| s.uav.sigma_px + s.uav.sigma_px_per_m * d;
    let mut all = Vec::new();
    for (phase, seed) in [("T3", 41), ("T2", 42)] {
        let flight = Simulation::new(&s, &plan, phase, Trajectory::Cwk, seed)
            .unwrap()
            .run();
        all.extend(residuals(&flight));
    }
    // Bins of 1 m of distance: (coordinates, Σ r², Σ σ², Σ 2 σ⁴). Each coordinate of a
    // residual is N(0, σ(d)²), so r² has mean σ² and variance 2 σ⁴.
    const BINS: usize = 8;
    let mut bins = [(0usize, 0.0_f64, 0.0_f64, 0.0_f64); BINS];
    for r in &all {
        let bin = (r.distance_m.floor() as usize).min(BINS - 1);
        let sigma2 = sigma(r.distance_m).powi(2);
        for o in &r.offsets_px {
            for c in [o.x, o.y] {
                let b = &mut bins[bin];
                b.0 += 1;
                b.1 += c * c;
                b.2 += sigma2;
                b.3 += 2.0 * sigma2 * sigma2;
            }
        }
    }
    let rms = |b: &(usize, Real, Real, Real)| (b.1 / b.0 as Real).sqrt();
    let model_rms = |b: &(usize, Real, Real, Real)| (b.2 / b.0 as Real).sqrt();
    let mut tested = Vec::new();
    for (i, b) in bins.iter().enumerate() {
        eprintln!(
            "{i}..{} m: {} coordinates, RMS {:.3} px, model {:.3} px",
            i + 1,
            b.0,
            rms(b),
            model_rms(b)
        );
        if b.0 < 200 {
            continue;
        }
        assert!(
            (b.1 - b.2).abs() <= 4.0 * b.3.sqrt(),
            "{i}..{} m: RMS {} px, expected {} px",
            i + 1,
            rms(b),
            model_rms(b)
        );
        tested.push(i);
    }
    assert!(
        tested.len() >= 4,
        "only bins {tested:?} have 200 coordinates"
    );
    // The farthest tested bin is clearly noisier than the nearest (σ grows by ≥ 1.5 px over
    // the ≥ 3 m between them).
    let (near, far) = (&bins[tested[0]], &bins[*tested.last().unwrap()]);
    assert!(
        rms(far) > rms(near) + 1.0,
        "RMS {} px far, {} px near",
        rms(far),
        rms(near)
    );
}

#[test]
fn odometry_faults_are_scale_times_velocity_plus_bias() {
    let noise_free = ["uav.odometry_sigma_mps=0.0", "uav.odometry_sigma_radps=0.0"];
    let (clean_s, plan) = sample_unit(&noise_free);
    let bias_mps = Vec3::new(0.05, -0.02, 0.01);
    let (bias_yaw_radps, scale_error) = (0.003, 0.04);
    let (faulty_s, _) = sample_unit(&[
        noise_free[0],
        noise_free[1],
        "uav.odometry_bias_mps=[0.05, -0.02, 0.01]",
        "uav.odometry_bias_yaw_radps=0.003",
        "uav.odometry_scale_error=0.04",
    ]);
    for trajectory in [Trajectory::Cwk, Trajectory::Spn] {
        let clean = sim::fly::fly(&clean_s, &plan, "T3", trajectory, 51).unwrap();
        let faulty = sim::fly::fly(&faulty_s, &plan, "T3", trajectory, 51).unwrap();
        assert_eq!(clean.ground_truth, faulty.ground_truth);
        assert_eq!(clean.odometry.len(), faulty.odometry.len());
        let (mut fastest_mps, mut fastest_radps) = (0.0_f64, 0.0_f64);
        for (c, f) in clean.odometry.iter().zip(&faulty.odometry) {
            assert_eq!(c.t_s, f.t_s);
            let linear = c.linear_mps * (1.0 + scale_error) + bias_mps;
            let angular = c.angular_radps + Vec3::new(0.0, 0.0, bias_yaw_radps);
            assert!(
                (f.linear_mps - linear).norm() < 1e-12,
                "{trajectory:?} t = {} s: linear {:?}, expected {linear:?}",
                c.t_s,
                f.linear_mps
            );
            assert!(
                (f.angular_radps - angular).norm() < 1e-12,
                "{trajectory:?} t = {} s: angular {:?}, expected {angular:?}",
                c.t_s,
                f.angular_radps
            );
            fastest_mps = fastest_mps.max(c.linear_mps.norm());
            fastest_radps = fastest_radps.max(c.angular_radps.z.abs());
        }
        // The flight moves and turns, so the scale error is exercised.
        assert!(fastest_mps > 0.3 && fastest_radps > 0.3, "{trajectory:?}");
        // The fault-free odometry is the ground truth's body velocity: the finite difference
        // of the ground-truth position over one odometry interval, rotated into the vehicle.
        let dt_s = 1.0 / clean_s.uav.odometry_rate_hz;
        let mut compared = 0;
        for pair in clean.odometry.windows(2) {
            let at = |t_s: Real| {
                clean
                    .ground_truth
                    .iter()
                    .find(|g| (g.t_s - t_s).abs() < 1e-9)
                    .map(|g| g.world_from_vehicle)
            };
            let (Some(a), Some(b)) = (at(pair[0].t_s), at(pair[1].t_s)) else {
                continue;
            };
            // A straight segment (no turn within the interval): v = R_wvᵀ Δp / Δt exactly.
            if (a.rotation.angle_to(&b.rotation)) > 1e-12 {
                continue;
            }
            let v = a.rotation.inverse() * (b.translation.vector - a.translation.vector) / dt_s;
            assert!((pair[0].linear_mps - v).norm() < 1e-9);
            compared += 1;
        }
        if trajectory == Trajectory::Cwk {
            assert!(compared > 50, "only {compared} straight intervals");
        }
    }
}

#[test]
fn tf_carries_world_from_vehicle_of_every_ground_truth_sample() {
    let (s, plan) = sample_unit(&[]);
    let flight = sim::fly::fly(&s, &plan, "T3", Trajectory::Spn, 61).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tf.mcap");
    record::write_flight(&flight, &path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let mut transforms = Vec::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let m = message.unwrap();
        if m.channel.topic == record::TOPIC_TF {
            assert_eq!(
                m.channel.schema.as_ref().unwrap().name,
                ros2::TfMessage::TYPE_NAME
            );
            let tf: ros2::TfMessage = ros2::decode(&m.data).unwrap();
            assert_eq!(tf.transforms.len(), 1);
            transforms.push(tf.transforms[0].clone());
        }
    }
    assert_eq!(transforms.len(), flight.ground_truth.len());
    // The poses are far from the identity and from their inverses, so a transform written the
    // wrong way round cannot pass.
    let mut largest_inverse_gap = 0.0_f64;
    for (g, t) in flight.ground_truth.iter().zip(&transforms) {
        assert_eq!(
            t.header.stamp.to_ns(),
            Some(ros2::ns_from_time_s(g.t_s).unwrap() as i64)
        );
        assert_eq!(
            (t.header.frame_id.as_str(), t.child_frame_id.as_str()),
            (ros2::WORLD_FRAME, ros2::VEHICLE_FRAME)
        );
        let world_from_vehicle = t.transform.to_iso().unwrap();
        let truth = &g.world_from_vehicle;
        let dt_m = (world_from_vehicle.translation.vector - truth.translation.vector).norm();
        let dr_rad = world_from_vehicle.rotation.angle_to(&truth.rotation);
        assert!(
            dt_m < 1e-9 && dr_rad < 1e-9,
            "t = {} s: /tf off by {dt_m} m, {dr_rad} rad",
            g.t_s
        );
        let inverse = truth.inverse();
        largest_inverse_gap =
            largest_inverse_gap.max((inverse.translation.vector - truth.translation.vector).norm());
    }
    assert!(largest_inverse_gap > 1.0);
    assert!(flight
        .ground_truth
        .iter()
        .any(|g| g.world_from_vehicle.rotation.angle() > 1.0));
}

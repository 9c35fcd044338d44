//! PnP, PnP initialization of the filter, scoring (evo's association), TUM files and the ROS
//! covariance conversion.

mod ekf_common;

use ekf_common::{
    detect, geometry, make_flight, max_between, normal, position_errors, room_tags, Spec,
};
use eval::ekf::{run_ekf, EkfConfig, Initialization};
use eval::estimate::{Estimate, EstimateSample};
use eval::pnp::{homography_pose, refine, solve, PnpError, TagObservation};
use eval::score::{
    associate, left_covariance_of_world_from_vehicle, ros_pose_covariance, score, tum_line,
    write_tum_estimate, write_tum_ground_truth, EVO_MAX_DIFF_S,
};
use planner::camera::CameraRig;
use planner::math::{
    se3_exp, se3_log, world_from_vehicle_planar, Iso3, Mat6, Pt3, Real, Vec2, Vec3, Vec6,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn poses() -> Vec<Iso3> {
    vec![
        world_from_vehicle_planar(&Pt3::new(5.0, 3.7, 1.4), 0.15),
        world_from_vehicle_planar(&Pt3::new(5.5, 4.0, 1.5), 0.0),
        world_from_vehicle_planar(&Pt3::new(3.0, 5.0, 1.6), 1.9)
            * se3_exp(&Vec6::new(0.0, 0.0, 0.0, 0.05, -0.04, 0.0)),
        world_from_vehicle_planar(&Pt3::new(2.0, 2.5, 1.2), -2.4),
        world_from_vehicle_planar(&Pt3::new(4.0, 4.0, 1.5), 3.1)
            * se3_exp(&Vec6::new(0.0, 0.0, 0.0, -0.03, 0.08, 0.0)),
    ]
}

fn observations(rig: &CameraRig, t_vw: &Iso3) -> Vec<TagObservation> {
    let tags = room_tags();
    detect(rig, &tags, t_vw)
        .into_iter()
        .map(|(id, px)| TagObservation {
            corners_in_world: geometry(&tags[id as usize]).corners(),
            corners_px: px,
        })
        .collect()
}

fn pose_error(a: &Iso3, b: &Iso3) -> (Real, Real) {
    let (wa, wb) = (a.inverse(), b.inverse());
    (
        (wa.translation.vector - wb.translation.vector).norm(),
        wa.rotation.angle_to(&wb.rotation),
    )
}

#[test]
fn pnp_recovers_the_pose_from_noise_free_corners() {
    let rig = CameraRig::bebop2();
    let mut single = 0;
    let mut multi = 0;
    for wfv in poses() {
        let t_vw = wfv.inverse();
        let obs = observations(&rig, &t_vw);
        assert!(!obs.is_empty(), "pose {wfv:?} sees no tag");
        // Each tag alone: the homography, then the refinement.
        for o in &obs {
            let h = homography_pose(&rig, o).unwrap();
            let (ep, er) = pose_error(&h, &t_vw);
            assert!(ep < 1e-6 && er < 1e-6, "homography: {ep} m, {er} rad");
            let s = refine(&rig, std::slice::from_ref(o), h).unwrap();
            let (ep, er) = pose_error(&s.vehicle_from_world, &t_vw);
            assert!(ep < 1e-6 && er < 1e-6, "one tag: {ep} m, {er} rad");
            assert!(s.rms_px < 1e-6);
            single += 1;
        }
        // All tags of the frame, from scratch.
        let s = solve(&rig, &obs).unwrap();
        let (ep, er) = pose_error(&s.vehicle_from_world, &t_vw);
        println!(
            "{} tags: {ep:.2e} m, {er:.2e} rad, {} iterations",
            obs.len(),
            s.iterations
        );
        assert!(ep < 1e-6 && er < 1e-6, "all tags: {ep} m, {er} rad");
        if obs.len() > 1 {
            multi += 1;
        }
    }
    assert!(
        single >= 8 && multi >= 3,
        "{single} single-tag, {multi} multi-tag cases"
    );
}

#[test]
fn pnp_with_pixel_noise_has_a_pixel_sized_residual_and_refines_from_a_rough_guess() {
    let rig = CameraRig::bebop2();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let t_vw = poses()[0].inverse();
    let mut obs = observations(&rig, &t_vw);
    for o in obs.iter_mut() {
        for c in o.corners_px.iter_mut() {
            *c += Vec2::new(normal(&mut rng), normal(&mut rng));
        }
    }
    let s = solve(&rig, &obs).unwrap();
    let (ep, er) = pose_error(&s.vehicle_from_world, &t_vw);
    println!(
        "σ = 1 px, {} tags: rms {:.3} px, error {ep:.4} m, {er:.5} rad",
        obs.len(),
        s.rms_px
    );
    assert!(s.rms_px > 0.5 && s.rms_px < 1.5);
    assert!(ep < 0.05 && er < 0.02);
    // From 20 cm and 5° off.
    let guess = se3_exp(&Vec6::new(0.2, -0.1, 0.05, 0.05, 0.03, -0.06)) * t_vw;
    let r = refine(&rig, &obs, guess).unwrap();
    assert!(pose_error(&r.vehicle_from_world, &s.vehicle_from_world).0 < 1e-6);
}

#[test]
fn pnp_refuses_degenerate_input() {
    let rig = CameraRig::bebop2();
    assert_eq!(solve(&rig, &[]), Err(PnpError::NoObservations));
    let t_vw = poses()[0].inverse();
    let mut o = observations(&rig, &t_vw)[0];
    o.corners_px[2] = Vec2::new(Real::NAN, 1.0);
    assert_eq!(homography_pose(&rig, &o), Err(PnpError::Degenerate));
    let mut o = observations(&rig, &t_vw)[0];
    o.corners_in_world = [o.corners_in_world[0]; 4];
    assert_eq!(homography_pose(&rig, &o), Err(PnpError::Degenerate));
    // A guess that puts the tag behind the camera.
    let o = observations(&rig, &t_vw)[0];
    let behind = se3_exp(&Vec6::new(0.0, 0.0, 0.0, 0.0, 0.0, std::f64::consts::PI)) * t_vw;
    assert_eq!(refine(&rig, &[o], behind), Err(PnpError::BehindCamera));
}

#[test]
fn the_filter_can_start_from_a_pnp_solve_of_the_first_detection() {
    let mut flight = make_flight(&Spec::noisy(8.0, 21));
    // No tags in the first half second: the filter starts at 0.5 s.
    for f in flight.frames.iter_mut().filter(|f| f.t_s < 0.5) {
        f.detections.clear();
    }
    let config = EkfConfig {
        initialization: Initialization::FirstDetectionPnp,
        ..EkfConfig::default()
    };
    let estimate = run_ekf(&flight, &config);
    let first = estimate.samples[0].t_s;
    assert!(
        (first - 0.5).abs() < 1e-9,
        "starts at the first detection, not {first}"
    );
    let errors = position_errors(&flight, &estimate);
    let s = score(&estimate, &flight.ground_truth).unwrap();
    println!(
        "PnP start: first error {:.4} m, RMSE {:.4} m, NEES {:.2}",
        errors[0].1, s.position_rmse_m, s.nees_mean
    );
    // A single frame's PnP at 2.5-5.5 m is good to decimetres, and its covariance says so.
    let g0 = eval::score::ground_truth_at(&flight.ground_truth, first).unwrap();
    let nees0 = eval::score::nees(
        &g0,
        &estimate.samples[0].world_from_vehicle,
        &estimate.samples[0].covariance,
    )
    .unwrap();
    println!("PnP start: NEES of the first sample {nees0:.2}");
    assert!(errors[0].1 < 0.3);
    assert!(nees0 < eval::score::chi2_quantile(0.999, 6.0));
    assert!(max_between(&errors, 1.5, 8.1) < 0.06);
}

/// evo's `associate_trajectories` with its linear fallback (`np.argmin`, the first minimum) to
/// check [`associate`] against: on stamps without duplicates it pairs what evo's binary search
/// pairs (evo itself, duplicates included, is checked in `tests/integration/evo.rs`).
fn evo_reference(reference: &[Real], estimate: &[Real], max_diff: Real) -> Vec<(usize, usize)> {
    let snd_longer = estimate.len() > reference.len();
    let (short, long) = if snd_longer {
        (reference, estimate)
    } else {
        (estimate, reference)
    };
    let mut out = Vec::new();
    for (i, s) in short.iter().enumerate() {
        let diffs: Vec<Real> = long.iter().map(|l| (l - s).abs()).collect();
        let mut arg = 0;
        for (j, d) in diffs.iter().enumerate() {
            if *d < diffs[arg] {
                arg = j;
            }
        }
        if diffs[arg] <= max_diff {
            out.push(if snd_longer { (i, arg) } else { (arg, i) });
        }
    }
    out
}

#[test]
fn association_and_rmse_are_evos() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut cases = 0;
    for trial in 0..20 {
        // 100 Hz reference with jitter and gaps; 30 Hz estimate with an offset.
        let mut reference = Vec::new();
        for j in 0..400 {
            if rng.random::<Real>() > 0.1 {
                reference.push(j as Real * 0.01 + 1e-4 * normal(&mut rng));
            }
        }
        let offset = rng.random_range(-0.02..0.02);
        let estimate: Vec<Real> = (0..120).map(|k| k as Real / 30.0 + offset).collect();
        let (r, e) = if trial % 5 == 4 {
            (estimate.clone(), reference.clone())
        } else {
            (reference.clone(), estimate.clone())
        };
        let ours = associate(&r, &e, EVO_MAX_DIFF_S);
        assert_eq!(ours, evo_reference(&r, &e, EVO_MAX_DIFF_S), "trial {trial}");
        cases += ours.len();
    }
    assert!(cases > 1000);

    // The score's RMSE is the RMSE over those pairs.
    let flight = make_flight(&Spec::noisy(6.0, 4));
    let mut estimate = run_ekf(&flight, &EkfConfig::default());
    // Shift the stamps by 3 ms so that the nearest ground truth is not at the same instant.
    for s in estimate.samples.iter_mut() {
        s.t_s += 0.003;
    }
    let sc = score(&estimate, &flight.ground_truth).unwrap();
    let gt_t: Vec<Real> = flight.ground_truth.iter().map(|g| g.t_s).collect();
    let est_t: Vec<Real> = estimate.samples.iter().map(|s| s.t_s).collect();
    let pairs = evo_reference(&gt_t, &est_t, 0.01);
    let sq: Real = pairs
        .iter()
        .map(|&(i, j)| {
            (flight.ground_truth[i].world_from_vehicle.translation.vector
                - estimate.samples[j].world_from_vehicle.translation.vector)
                .norm_squared()
        })
        .sum();
    let rmse = (sq / pairs.len() as Real).sqrt();
    println!(
        "shifted by 3 ms: evo RMSE {:.5} m, interpolated {:.5} m, offset {:.4} s",
        sc.position_rmse_m, sc.position_rmse_interpolated_m, sc.max_time_offset_s
    );
    assert_eq!(sc.pairs, pairs.len());
    assert!((sc.position_rmse_m - rmse).abs() < 1e-12);
    assert!(sc.max_time_offset_s > 0.002 && sc.max_time_offset_s <= 0.01);
}

#[test]
fn a_perfect_estimate_scores_zero() {
    let flight = make_flight(&Spec::noisy(3.0, 1));
    let samples = flight
        .frames
        .iter()
        .map(|f| EstimateSample {
            t_s: f.t_s,
            world_from_vehicle: eval::score::ground_truth_at(&flight.ground_truth, f.t_s).unwrap(),
            covariance: Mat6::identity() * 1e-4,
        })
        .collect();
    let estimate = Estimate {
        samples,
        stats: Default::default(),
    };
    let s = score(&estimate, &flight.ground_truth).unwrap();
    assert_eq!(s.pairs, flight.frames.len());
    assert_eq!(s.max_time_offset_s, 0.0);
    assert!(s.position_rmse_m < 1e-12 && s.rotation_rmse_deg < 1e-9 && s.nees_mean < 1e-12);
    let json = serde_json::to_string(&s).unwrap();
    assert!(json.contains("position_rmse_m"));
    assert!(score(&Estimate::default(), &flight.ground_truth).is_err());
}

#[test]
fn tum_files_round_trip() {
    let flight = make_flight(&Spec::noisy(2.0, 2));
    let estimate = run_ekf(&flight, &EkfConfig::default());
    let dir = tempfile::tempdir().unwrap();
    let est_path = dir.path().join("sub/estimate.tum");
    let gt_path = dir.path().join("ground_truth.tum");
    write_tum_estimate(&est_path, &estimate).unwrap();
    write_tum_ground_truth(&gt_path, &flight.ground_truth).unwrap();
    for (path, poses) in [
        (
            &est_path,
            estimate
                .samples
                .iter()
                .map(|s| (s.t_s, s.world_from_vehicle))
                .collect::<Vec<_>>(),
        ),
        (
            &gt_path,
            flight
                .ground_truth
                .iter()
                .map(|g| (g.t_s, g.world_from_vehicle))
                .collect(),
        ),
    ] {
        let text = std::fs::read_to_string(path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), poses.len());
        for (line, (t, p)) in lines.iter().zip(&poses) {
            let v: Vec<Real> = line.split(' ').map(|x| x.parse().unwrap()).collect();
            assert_eq!(v.len(), 8);
            assert!((v[0] - t).abs() < 1e-9);
            assert!((Vec3::new(v[1], v[2], v[3]) - p.translation.vector).norm() < 1e-8);
            let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                v[7], v[4], v[5], v[6],
            ));
            assert!(q.angle_to(&p.rotation) < 1e-9);
            assert!(v[7] >= 0.0);
        }
    }
    // No temporary file left behind.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    let line = tum_line(1.5, &Iso3::identity());
    assert_eq!(line, "1.500000000 0.000000000 0.000000000 0.000000000 0.000000000000 0.000000000000 0.000000000000 1.000000000000\n");
}

/// `[δr; δφ]` of `world_from_vehicle` for a left perturbation ε of `T_vw`.
fn ros_error(wfv: &Iso3, eps: &Vec6) -> Vec6 {
    let perturbed = (se3_exp(eps) * wfv.inverse()).inverse();
    let dr = perturbed.translation.vector - wfv.translation.vector;
    let dphi = (perturbed.rotation * wfv.rotation.inverse()).scaled_axis();
    Vec6::new(dr.x, dr.y, dr.z, dphi.x, dphi.y, dphi.z)
}

#[test]
fn ros_covariance_is_position_then_world_rotation_of_world_from_vehicle() {
    let wfv = world_from_vehicle_planar(&Pt3::new(5.0, 3.0, 1.5), 2.2)
        * se3_exp(&Vec6::new(0.0, 0.0, 0.0, 0.1, -0.2, 0.0));
    let sigma = {
        let a = Mat6::from_fn(|i, j| {
            ((i * 7 + j * 3) % 5) as Real * 0.1 + if i == j { 1.0 } else { 0.0 }
        });
        a * a.transpose() * 1e-4
    };
    // Finite differences: B = ∂[δr; δφ]/∂ε, Σ_ros = B Σ Bᵀ.
    let mut b = Mat6::zeros();
    let h = 1e-6;
    for i in 0..6 {
        let mut d = Vec6::zeros();
        d[i] = h;
        b.set_column(
            i,
            &((ros_error(&wfv, &d) - ros_error(&wfv, &-d)) / (2.0 * h)),
        );
    }
    let expected = b * sigma * b.transpose();
    let got = Mat6::from_row_slice(&ros_pose_covariance(&wfv, &sigma));
    let rel = (got - expected).norm() / expected.norm();
    assert!(rel < 1e-8, "finite differences: {rel}");
    // Row-major: the (x, rot Z) entry is index 5, (rot Z, x) index 30.
    assert_eq!(ros_pose_covariance(&wfv, &sigma)[5], got[(0, 5)]);

    // Monte Carlo, small Σ so that the linearization holds.
    let small = sigma * 1e-2;
    let l = small.cholesky().unwrap().l();
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let n = 40_000;
    let mut cov_ros = Mat6::zeros();
    let mut cov_left = Mat6::zeros();
    for _ in 0..n {
        let z = Vec6::from_fn(|_, _| normal(&mut rng));
        let eps = l * z;
        let e = ros_error(&wfv, &eps);
        cov_ros += e * e.transpose() / n as Real;
        let perturbed = (se3_exp(&eps) * wfv.inverse()).inverse();
        let delta = se3_log(&(perturbed * wfv.inverse()));
        cov_left += delta * delta.transpose() / n as Real;
    }
    let want_ros = Mat6::from_row_slice(&ros_pose_covariance(&wfv, &small));
    let want_left = left_covariance_of_world_from_vehicle(&wfv, &small);
    let rel_ros = (cov_ros - want_ros).norm() / want_ros.norm();
    let rel_left = (cov_left - want_left).norm() / want_left.norm();
    // The other convention is measurably different here (lever arm of 6 m).
    let rel_wrong = (cov_ros - want_left).norm() / want_left.norm();
    println!("Monte Carlo ({n}): ROS rel. error {rel_ros:.3}, left-of-T_wv rel. error {rel_left:.3}, ROS vs Ad Σ Adᵀ {rel_wrong:.3}");
    assert!(rel_ros < 0.03 && rel_left < 0.03);
    assert!(rel_wrong > 0.3);
}

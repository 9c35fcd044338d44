//! The EKF on synthetic flights: information agreement with the planner, tracking, NEES
//! consistency, outliers, a stretch without tags, adversarial input, and the prediction's
//! Jacobians against finite differences.

mod ekf_common;

use ekf_common::{
    accurate_exp, accurate_log, detect, geometry, make_flight, max_between, position_errors,
    rms_between, room_tags, Motion, Spec,
};
use eval::ekf::{
    motion_jacobians, run_ekf, se3_left_jacobian, twist_increment, CorrectionOutcome, Ekf,
    EkfConfig, SkipReason,
};
use eval::estimate::Estimate;
use eval::score::{ground_truth_at, nees, nees_band, score};
use planner::camera::{tag_information, CameraRig};
use planner::math::{
    se3_exp, se3_log, world_from_vehicle_planar, Iso3, Mat6, Pt3, Real, Vec2, Vec3, Vec6,
};
use sim::flight::{CameraFrame, Odometry, SensorNoise, TagDetection};

fn assert_spd(p: &Mat6, what: &str) {
    assert!(
        p.iter().all(|x| x.is_finite()),
        "{what}: non-finite covariance"
    );
    assert!(
        (p - p.transpose()).abs().max() <= 1e-12 * p.abs().max(),
        "{what}: not symmetric"
    );
    let eig = p.symmetric_eigen().eigenvalues;
    assert!(eig.min() > 0.0, "{what}: not positive definite: {eig:?}");
}

fn assert_sane(estimate: &Estimate) {
    assert!(!estimate.samples.is_empty());
    for s in &estimate.samples {
        assert!(s.t_s.is_finite());
        assert!(s
            .world_from_vehicle
            .translation
            .vector
            .iter()
            .all(|x| x.is_finite()));
        assert!(s
            .world_from_vehicle
            .rotation
            .coords
            .iter()
            .all(|x| x.is_finite()));
        assert_spd(&s.covariance, &format!("sample at {} s", s.t_s));
    }
}

fn hover_pose() -> Iso3 {
    // 3 m from the east wall, yawed a little, slightly rolled and pitched.
    world_from_vehicle_planar(&Pt3::new(5.0, 3.7, 1.4), 0.15)
        * se3_exp(&Vec6::new(0.0, 0.0, 0.0, 0.03, -0.02, 0.0))
}

#[test]
fn inverse_covariance_after_n_frames_is_prior_plus_n_planner_fims() {
    for sigma_px in [1.0, 0.5] {
        information_after_n_frames_is_prior_plus_n_planner_fims(sigma_px, 0.0);
    }
}

/// With corner noise growing with distance, σ(d) = sigma_px + sigma_px_per_m · d, the filter's
/// R of each tag uses σ at that tag's distance, as the planner's FIM does: P⁻¹ after n frames is
/// P₀⁻¹ + n Σ_tags FIM(σ(d_tag)), with d_tag from the camera centre to the tag centre measured
/// here. The hover pose sees tags at different distances, so a σ that ignored the distance (or
/// took one tag's for all) would not match.
#[test]
fn inverse_covariance_with_distance_dependent_noise_uses_each_tags_distance() {
    for (sigma_px, sigma_px_per_m) in [(1.0, 0.5), (0.2, 1.5)] {
        information_after_n_frames_is_prior_plus_n_planner_fims(sigma_px, sigma_px_per_m);
    }
}

/// From the hover pose, noise-free corners of every detected tag for n frames (with zero
/// odometry between them): compares the filter's P⁻¹ with P₀⁻¹ + n Σ_tags FIM, the FIMs by the
/// planner's `tag_information` with σ(d) = sigma_px + sigma_px_per_m · d worked out here.
fn information_after_n_frames_is_prior_plus_n_planner_fims(sigma_px: Real, sigma_px_per_m: Real) {
    let rig = CameraRig::bebop2();
    let tags = room_tags();
    let t_vw = hover_pose().inverse();
    let detected = detect(&rig, &tags, &t_vw);
    assert!(
        detected.len() >= 2,
        "the hover pose sees {} tags",
        detected.len()
    );
    let noise = SensorNoise {
        sigma_px,
        sigma_px_per_m,
        odometry_sigma_mps: 0.0,
        odometry_sigma_radps: 0.0,
    };
    let config = EkfConfig::default();
    let p0 = config.prior_covariance();
    let mut ekf = Ekf::new(rig, noise, &config, t_vw, p0).unwrap();
    let mut fim = Mat6::zeros();
    let camera = rig.center_in_world(&t_vw);
    let mut distances = Vec::new();
    for (id, _) in &detected {
        let tag = geometry(&tags[*id as usize]);
        let d = (camera - tag.center).norm();
        distances.push(d);
        let sigma = sigma_px + sigma_px_per_m * d;
        fim += tag_information(&rig.measure(&t_vw, &tag.corners()).unwrap().1, sigma);
    }
    let (near, far) = distances
        .iter()
        .fold((Real::INFINITY, 0.0), |(a, b), &d| (d.min(a), d.max(b)));
    assert!(
        far > near + 0.5,
        "the tags' distances must differ: {distances:?}"
    );
    let n = 30;
    for _ in 0..n {
        ekf.predict(1.0 / 30.0, &Vec3::zeros(), &Vec3::zeros())
            .unwrap();
        for (id, px) in &detected {
            let corners = geometry(&tags[*id as usize]).corners();
            assert!(matches!(
                ekf.correct(&corners, px),
                CorrectionOutcome::Fused { .. }
            ));
        }
    }
    let info = ekf.covariance().try_inverse().unwrap();
    let expected = p0.try_inverse().unwrap() + fim * n as Real;
    let rel = (info - expected).norm() / expected.norm();
    println!(
        "σ = {sigma_px} px + {sigma_px_per_m} px/m, {} tags at {near:.2}-{far:.2} m: \
         relative error of P⁻¹ = {rel:.3e}",
        detected.len()
    );
    assert!(rel < 1e-6, "relative error {rel}");
    // And the pose did not move (noise-free corners at the true pose).
    assert!((ekf.vehicle_from_world().translation.vector - t_vw.translation.vector).norm() < 1e-12);
}

#[test]
fn noise_free_odometry_dead_reckons_the_ground_truth() {
    // No tags at all: prediction alone must reproduce the ground truth (kinematics sign).
    let spec = Spec {
        blackout_s: Some((0.0, 1e9)),
        ..Spec::noise_free(12.0)
    };
    let flight = make_flight(&spec);
    let config = EkfConfig {
        sensor_noise: Some(SensorNoise {
            odometry_sigma_mps: 0.05,
            odometry_sigma_radps: 0.02,
            ..flight.noise
        }),
        ..EkfConfig::default()
    };
    let estimate = run_ekf(&flight, &config);
    assert_sane(&estimate);
    let worst = position_errors(&flight, &estimate)
        .iter()
        .map(|e| e.1)
        .fold(0.0, Real::max);
    println!("dead reckoning, 12 s: max position error {worst:.3e} m");
    assert!(worst < 1e-9, "{worst}");
    assert_eq!(estimate.stats.updates, 0);
    assert_eq!(estimate.samples.len(), flight.frames.len());
}

#[test]
fn noise_free_measurements_and_odometry_track_the_ground_truth_to_a_millimetre() {
    let flight = make_flight(&Spec::noise_free(15.0));
    let model = SensorNoise {
        sigma_px: 1.0,
        sigma_px_per_m: 0.0,
        odometry_sigma_mps: 0.05,
        odometry_sigma_radps: 0.02,
    };
    let config = EkfConfig {
        sensor_noise: Some(model),
        ..EkfConfig::default()
    };
    let estimate = run_ekf(&flight, &config);
    assert_sane(&estimate);
    let s = score(&estimate, &flight.ground_truth).unwrap();
    println!("noise-free from the start pose: {s:?}");
    assert!(s.position_max_m < 1e-3, "{}", s.position_max_m);
    assert_eq!(s.max_time_offset_s, 0.0);
    assert!(s.detection_share > 0.9, "{}", s.detection_share);
    assert!(estimate.stats.updates > 2 * flight.frames.len());
    assert_eq!(estimate.stats.rejected_outliers + estimate.stats.skipped, 0);

    // From a start pose off by 3 cm and 1° (prior 5 cm, 2°): converges below 1 mm within 2 s.
    let mut offset = flight.clone();
    offset.ground_truth[0].world_from_vehicle *=
        se3_exp(&Vec6::new(0.02, -0.015, 0.015, 0.01, -0.01, 0.012));
    let config = EkfConfig {
        prior_sigma_position_m: 0.05,
        prior_sigma_rotation_rad: 2f64.to_radians(),
        ..config
    };
    let estimate = run_ekf(&offset, &config);
    assert_sane(&estimate);
    let errors = position_errors(&flight, &estimate);
    println!(
        "noise-free from an offset start: error at 0 s {:.4} m, max after 2 s {:.2e} m",
        errors[0].1,
        max_between(&errors, 2.0, 15.1)
    );
    assert!(errors[0].1 > 0.01);
    assert!(max_between(&errors, 2.0, 15.1) < 1e-3);
}

#[test]
fn the_filter_is_consistent_over_seeds() {
    // NEES at checkpoints 2 s apart (independent enough: the tags reset the error many times
    // in between), over 40 seeds: the mean must lie in the 95% band of χ²(6 M K)/(M K).
    let seeds = 40u64;
    let checkpoints_s = [2.0, 4.0, 6.0, 8.0, 10.0, 12.0];
    let mut values = Vec::new();
    let mut time_averaged = 0.0;
    let mut rmse = 0.0;
    for seed in 0..seeds {
        let flight = make_flight(&Spec::noisy(12.0, 1000 + seed));
        let estimate = run_ekf(&flight, &EkfConfig::default());
        assert_sane(&estimate);
        let s = score(&estimate, &flight.ground_truth).unwrap();
        time_averaged += s.nees_mean / seeds as Real;
        rmse += s.position_rmse_m / seeds as Real;
        for &t in &checkpoints_s {
            let sample = estimate
                .samples
                .iter()
                .find(|x| (x.t_s - t).abs() < 1e-9)
                .expect("a frame at the checkpoint");
            let g = ground_truth_at(&flight.ground_truth, t).unwrap();
            values.push(nees(&g, &sample.world_from_vehicle, &sample.covariance).unwrap());
        }
    }
    let mean = values.iter().sum::<Real>() / values.len() as Real;
    let (lo, hi) = nees_band(6, values.len(), 0.95);
    println!("NEES over {} checkpoint samples: mean {mean:.3}, 95% band [{lo:.3}, {hi:.3}]; time-averaged NEES {time_averaged:.3}; mean RMSE {rmse:.4} m", values.len());
    assert!(
        mean > lo && mean < hi,
        "mean NEES {mean} outside [{lo}, {hi}]"
    );
}

#[test]
fn five_percent_outlier_corners_do_not_derail_the_filter() {
    let mut clean_sum = 0.0;
    let mut dirty_sum = 0.0;
    let mut rejected = 0;
    for seed in 0..6u64 {
        let clean = make_flight(&Spec::noisy(12.0, 2000 + seed));
        let dirty = make_flight(&Spec {
            outlier_corner_probability: 0.05,
            ..Spec::noisy(12.0, 2000 + seed)
        });
        let e_clean = run_ekf(&clean, &EkfConfig::default());
        let e_dirty = run_ekf(&dirty, &EkfConfig::default());
        assert_sane(&e_dirty);
        clean_sum += score(&e_clean, &clean.ground_truth)
            .unwrap()
            .position_rmse_m;
        dirty_sum += score(&e_dirty, &dirty.ground_truth)
            .unwrap()
            .position_rmse_m;
        rejected += e_dirty.stats.rejected_outliers;
        assert_eq!(e_dirty.stats.reinitializations, 0);
    }
    println!("RMSE clean {:.4} m, with 5% outlier corners {:.4} m ({:+.1}%), {rejected} tag measurements rejected", clean_sum / 6.0, dirty_sum / 6.0, 100.0 * (dirty_sum / clean_sum - 1.0));
    assert!(rejected > 100);
    assert!(
        dirty_sum <= 1.2 * clean_sum,
        "clean {clean_sum}, dirty {dirty_sum}"
    );
}

#[test]
fn ten_seconds_without_tags_drift_and_recover_within_two_seconds() {
    let (dark_from, dark_to) = (6.0, 16.0);
    let flight = make_flight(&Spec {
        blackout_s: Some((dark_from, dark_to)),
        ..Spec::noisy(22.0, 7)
    });
    let estimate = run_ekf(&flight, &EkfConfig::default());
    assert_sane(&estimate);
    let errors = position_errors(&flight, &estimate);
    let before = rms_between(&errors, 1.0, dark_from);
    let in_dark = max_between(&errors, dark_from, dark_to);
    let after = max_between(&errors, dark_to + 2.0, 22.1);
    let sigma_at = |t: Real| {
        let s = estimate
            .samples
            .iter()
            .find(|s| (s.t_s - t).abs() < 0.02)
            .unwrap();
        (s.covariance[(0, 0)] + s.covariance[(1, 1)] + s.covariance[(2, 2)]).sqrt()
    };
    println!(
        "blackout: RMSE before {before:.4} m, max in the dark {in_dark:.4} m (σ at its end {:.4} m), max from 2 s after {after:.4} m; rejected {}, reinit {}",
        sigma_at(dark_to - 0.05),
        estimate.stats.rejected_outliers,
        estimate.stats.reinitializations
    );
    assert!(
        in_dark > 3.0 * before,
        "no visible drift: {in_dark} vs {before}"
    );
    assert!(sigma_at(dark_to - 0.05) > 5.0 * sigma_at(dark_from - 0.05));
    assert!(
        after < 3.0 * before.max(0.003),
        "not recovered: {after} vs {before}"
    );
}

/// The stretch without tags of [`biased_dark_flight`], seconds.
const BIASED_DARK_S: (Real, Real) = (4.0, 14.0);

/// A 20 s flight with `bias_mps` of unmodelled odometry bias along x and no tags from 4 to
/// 14 s: its flight, the estimate, the largest error in the dark and from 2 s after it, and
/// that largest error from 2 s after for the same biased odometry with tags all along (the bias
/// costs accuracy by itself).
fn biased_dark_flight(bias_mps: Real) -> (sim::flight::Flight, Estimate, Real, Real, Real) {
    let (dark_from, dark_to) = BIASED_DARK_S;
    let biased = Spec {
        odometry_bias_mps: Vec3::new(bias_mps, 0.0, 0.0),
        ..Spec::noisy(20.0, 11)
    };
    let flight = make_flight(&Spec {
        blackout_s: Some((dark_from, dark_to)),
        ..biased.clone()
    });
    let estimate = run_ekf(&flight, &EkfConfig::default());
    assert_sane(&estimate);
    let errors = position_errors(&flight, &estimate);
    let in_dark = max_between(&errors, dark_from, dark_to);
    let after = max_between(&errors, dark_to + 2.0, 20.1);
    let reference = make_flight(&biased);
    let reference_after = max_between(
        &position_errors(&reference, &run_ekf(&reference, &EkfConfig::default())),
        dark_to + 2.0,
        20.1,
    );
    println!(
        "bias {bias_mps} m/s: max in the dark {in_dark:.3} m, max from 2 s after {after:.4} m (without the gap {reference_after:.4} m), reinit {}, rejected {}",
        estimate.stats.reinitializations, estimate.stats.rejected_outliers
    );
    (flight, estimate, in_dark, after, reference_after)
}

#[test]
fn biased_odometry_in_the_dark_is_recovered_by_pnp_reinitialization() {
    // 0.2 m/s of unmodelled bias for 10 s: 1.6 m off, far outside the covariance, so the gate
    // rejects the returning tags until the filter re-initializes from PnP.
    let (flight, estimate, in_dark, after, reference_after) = biased_dark_flight(0.2);
    assert!(in_dark > 1.0);
    assert!(estimate.stats.reinitializations >= 1);
    assert!(
        after < 1.5 * reference_after + 0.005,
        "{after} vs {reference_after}"
    );

    // Without re-initialization the gate never lets the tags back in.
    let stuck = run_ekf(
        &flight,
        &EkfConfig {
            reinit_after_rejected_frames: 0,
            ..EkfConfig::default()
        },
    );
    let stuck_after = max_between(
        &position_errors(&flight, &stuck),
        BIASED_DARK_S.1 + 2.0,
        20.1,
    );
    println!("bias, no reinit: max from 2 s after {stuck_after:.3} m");
    assert!(stuck_after > 2.0 * after);

    // At 0.1 m/s, 0.8 m off, a returning tag passes the gate once the covariance has grown
    // enough, and the iterated correction recovers from it, whether or not a re-initialization
    // comes first (none does now; with the plain update one did): as well within 2 s.
    let (_, _, in_dark, after, reference_after) = biased_dark_flight(0.1);
    assert!(in_dark > 0.3);
    assert!(
        after < 1.5 * reference_after + 0.005,
        "{after} vs {reference_after}"
    );
}

#[test]
fn adversarial_input_is_counted_and_never_breaks_the_covariance() {
    let spec = Spec {
        motion: Motion::Hover(hover_pose()),
        ..Spec::noisy(4.0, 3)
    };
    let mut flight = make_flight(&spec);
    let base = run_ekf(&flight, &EkfConfig::default()).stats;
    assert_eq!(base.skipped, 0);
    let good = flight.frames[10].detections[0];
    // A tag behind the camera: the west-wall tags (normal +x) while the vehicle faces +x.
    let behind = room_tags()
        .iter()
        .find(|t| t.normal[0] > 0.5)
        .unwrap()
        .tag_id;
    let bad = [
        TagDetection {
            tag_id: 999,
            ..good
        },
        TagDetection {
            tag_id: behind,
            ..good
        },
        TagDetection {
            tag_id: good.tag_id,
            corners_px: good.corners_px.map(|c| c + Vec2::new(1e6, -1e6)),
        },
        TagDetection {
            tag_id: good.tag_id,
            corners_px: [Vec2::new(Real::NAN, 3.0); 4],
        },
        TagDetection {
            tag_id: good.tag_id,
            corners_px: [Vec2::new(Real::INFINITY, 3.0); 4],
        },
        TagDetection {
            tag_id: good.tag_id,
            corners_px: [Vec2::new(400.0, 200.0); 4],
        },
        TagDetection {
            tag_id: good.tag_id,
            corners_px: good.corners_px.map(|c| c * 1e300),
        },
    ];
    for k in 0..bad.len() {
        flight.frames[20 + 5 * k].detections.push(bad[k]);
        flight.frames[20 + 5 * k].detections.rotate_right(1); // the bad one first
    }
    // An out-of-order frame, a frame with a NaN time, and a NaN odometry sample.
    flight.frames.insert(
        60,
        CameraFrame {
            t_s: 0.5,
            detections: vec![good],
        },
    );
    flight.frames.insert(
        61,
        CameraFrame {
            t_s: Real::NAN,
            detections: vec![good],
        },
    );
    flight.odometry[5] = Odometry {
        linear_mps: Vec3::new(Real::NAN, 0.0, 0.0),
        ..flight.odometry[5]
    };

    let estimate = run_ekf(&flight, &EkfConfig::default());
    assert_sane(&estimate);
    let st = estimate.stats;
    println!("adversarial: {st:?}");
    // unknown id, behind the camera, NaN, ∞ are skipped; the 1e6 px shift, the collapsed tag
    // and the 1e300-scaled corners are gated (or skipped when the innovation overflows).
    let (skipped, rejected) = (
        st.skipped - base.skipped,
        st.rejected_outliers - base.rejected_outliers,
    );
    assert!(skipped >= 4 + 2, "{st:?}"); // + the two frames not processed
    assert!(skipped + rejected >= bad.len() + 2, "{st:?}");
    assert!(rejected >= 2, "{st:?}");
    assert_eq!(st.skipped_odometry, 1);
    assert_eq!(
        estimate.samples.len(),
        flight.frames.len() - 2,
        "the out-of-order and NaN-time frames give no sample"
    );
    assert!(estimate.samples.windows(2).all(|w| w[0].t_s < w[1].t_s));
    let s = score(&estimate, &flight.ground_truth).unwrap();
    assert!(s.position_max_m < 0.05, "{}", s.position_max_m);

    // The step-wise API reports each case.
    let rig = CameraRig::bebop2();
    let t_vw = hover_pose().inverse();
    let mut ekf = Ekf::new(
        rig,
        flight.noise,
        &EkfConfig::default(),
        t_vw,
        EkfConfig::default().prior_covariance(),
    )
    .unwrap();
    let tags = room_tags();
    let corners = geometry(&tags[good.tag_id as usize]).corners();
    let behind_corners = geometry(&tags[behind as usize]).corners();
    assert_eq!(
        ekf.correct(&behind_corners, &good.corners_px),
        CorrectionOutcome::Skipped(SkipReason::BehindCamera)
    );
    assert_eq!(
        ekf.correct(&corners, &bad[3].corners_px),
        CorrectionOutcome::Skipped(SkipReason::NonFinite)
    );
    assert!(matches!(
        ekf.correct(&corners, &bad[2].corners_px),
        CorrectionOutcome::Rejected { .. }
    ));
    assert_eq!(
        ekf.predict(0.1, &Vec3::new(Real::NAN, 0.0, 0.0), &Vec3::zeros()),
        Err(SkipReason::NonFinite)
    );
    assert_eq!(
        ekf.predict(-0.1, &Vec3::zeros(), &Vec3::zeros()),
        Err(SkipReason::NonFinite)
    );
    assert_spd(ekf.covariance(), "after refusals");
    // Without a gate a huge outlier is fused, but the covariance stays SPD and nothing is NaN.
    let mut ungated = Ekf::new(
        rig,
        flight.noise,
        &EkfConfig {
            gate_probability: None,
            ..EkfConfig::default()
        },
        t_vw,
        EkfConfig::default().prior_covariance(),
    )
    .unwrap();
    let outcome = ungated.correct(&corners, &bad[2].corners_px);
    println!("ungated 1e6 px outlier: {outcome:?}");
    assert_spd(ungated.covariance(), "ungated outlier");
    assert!(ungated
        .vehicle_from_world()
        .translation
        .vector
        .iter()
        .all(|x| x.is_finite()));
}

fn examples() -> Vec<(Real, Vec3, Vec3)> {
    vec![
        (
            1.0 / 30.0,
            Vec3::new(0.0, 0.3, 0.05),
            Vec3::new(0.02, -0.01, 0.2),
        ),
        (0.2, Vec3::new(1.0, -0.5, 0.2), Vec3::new(0.0, 0.0, 1e-9)),
        (0.2, Vec3::new(0.5, 0.0, 0.0), Vec3::new(0.3, -0.6, 2.0)),
        (0.5, Vec3::new(-0.2, 0.4, 0.1), Vec3::new(0.0, 0.0, 5.0)),
        (0.05, Vec3::zeros(), Vec3::zeros()),
    ]
}

/// Central-difference Jacobian of a map R⁶ → R⁶ at 0.
fn fd_jacobian(f: impl Fn(&Vec6) -> Vec6, h: Real) -> Mat6 {
    let mut j = Mat6::zeros();
    for i in 0..6 {
        let mut d = Vec6::zeros();
        d[i] = h;
        j.set_column(i, &((f(&d) - f(&-d)) / (2.0 * h)));
    }
    j
}

#[test]
fn prediction_jacobians_match_finite_differences_of_the_motion_model() {
    let ex = examples();
    assert!(ex.len() >= 5);
    let t_bar = hover_pose().inverse();
    for (dt, v, w) in ex {
        let (f, l) = motion_jacobians(dt, &v, &w);
        let xi = twist_increment(dt, &v, &w);
        let step = se3_exp(&xi);
        let predicted = step * t_bar;
        // ε_k = log(f(exp(ε^) T̄) f(T̄)⁻¹) as a function of the prior perturbation ε.
        let f_fd = fd_jacobian(
            |e| accurate_log(&(step * accurate_exp(e) * t_bar * predicted.inverse())),
            1e-6,
        );
        // ... and of an error δϖ of the twist ϖ = −[v; ω].
        let l_fd = fd_jacobian(
            |d| accurate_log(&(accurate_exp(&(xi + d * dt)) * t_bar * predicted.inverse())),
            1e-6,
        );
        let (ef, el) = ((f - f_fd).abs().max(), (l - l_fd).abs().max());
        assert!(ef < 1e-8, "F error {ef} at dt {dt} v {v:?} w {w:?}");
        assert!(el < 1e-8, "L error {el} at dt {dt} v {v:?} w {w:?}");

        // The filter propagates its covariance with exactly these: one sample held for dt.
        let noise = SensorNoise {
            sigma_px: 1.0,
            sigma_px_per_m: 0.0,
            odometry_sigma_mps: 0.05,
            odometry_sigma_radps: 0.02,
        };
        let p0 = Mat6::from_diagonal(&Vec6::new(1e-4, 2e-4, 3e-4, 1e-5, 2e-5, 3e-5))
            + Mat6::from_element(1e-6);
        let mut ekf =
            Ekf::new(CameraRig::bebop2(), noise, &EkfConfig::default(), t_bar, p0).unwrap();
        ekf.predict(dt, &v, &w).unwrap();
        let sigma = Mat6::from_diagonal(&Vec6::new(0.0025, 0.0025, 0.0025, 0.0004, 0.0004, 0.0004));
        let expected = f_fd * p0 * f_fd.transpose() + l_fd * sigma * l_fd.transpose();
        let rel = (ekf.covariance() - expected).norm() / expected.norm();
        assert!(rel < 1e-7, "propagated covariance off by {rel}");
        let mean_err = se3_log(&(ekf.vehicle_from_world() * predicted.inverse())).norm();
        assert!(mean_err < 1e-12);
    }
}

#[test]
fn a_held_sample_split_into_steps_propagates_like_one_step() {
    // The held error is one draw for the whole hold: propagating it in k steps must give the
    // covariance of a single step of the whole hold (F and L compose), not k independent draws.
    let noise = SensorNoise {
        sigma_px: 1.0,
        sigma_px_per_m: 0.0,
        odometry_sigma_mps: 0.05,
        odometry_sigma_radps: 0.02,
    };
    let t_bar = hover_pose().inverse();
    let p0 = Mat6::from_diagonal(&Vec6::new(1e-4, 2e-4, 3e-4, 1e-5, 2e-5, 3e-5));
    let mut checked = 0;
    for (dt, v, w) in examples() {
        let mut one =
            Ekf::new(CameraRig::bebop2(), noise, &EkfConfig::default(), t_bar, p0).unwrap();
        one.predict(dt, &v, &w).unwrap();
        for k in [2, 6, 7] {
            let mut split =
                Ekf::new(CameraRig::bebop2(), noise, &EkfConfig::default(), t_bar, p0).unwrap();
            split.hold_odometry(&v, &w).unwrap();
            for _ in 0..k {
                split.propagate(dt / k as Real).unwrap();
            }
            let rel = (split.covariance() - one.covariance()).norm() / one.covariance().norm();
            assert!(rel < 1e-10, "{k} steps of {dt}: {rel}");
            let pose_err =
                se3_log(&(split.vehicle_from_world() * one.vehicle_from_world().inverse())).norm();
            assert!(pose_err < 1e-12);
            checked += 1;
        }
        // Independent draws would add less: the split is not a white-noise model.
        let mut white =
            Ekf::new(CameraRig::bebop2(), noise, &EkfConfig::default(), t_bar, p0).unwrap();
        for _ in 0..6 {
            white.predict(dt / 6.0, &v, &w).unwrap();
        }
        assert!(white.covariance().trace() < one.covariance().trace());
    }
    assert!(checked >= 15);
}

#[test]
fn left_jacobian_matches_finite_differences_on_both_branches() {
    let ex = [
        Vec6::new(0.3, -0.2, 0.5, 0.0, 0.0, 0.0),
        Vec6::new(0.3, -0.2, 0.5, 1e-8, -2e-8, 1e-8),
        Vec6::new(1.0, 2.0, -0.5, 0.05, -0.03, 0.07),
        Vec6::new(1.0, 2.0, -0.5, 0.08, -0.06, 0.02),
        Vec6::new(-0.4, 0.2, 0.1, 0.1, 0.02, -0.03),
        Vec6::new(0.3, 0.0, 2.0, 1.5, 1.0, -0.5),
        Vec6::new(0.1, 0.2, 0.3, 0.0, 0.0, 3.0),
    ];
    let below = ex
        .iter()
        .filter(|x| x.fixed_rows::<3>(3).norm() < eval::ekf::LEFT_JACOBIAN_SERIES_BELOW_RAD)
        .count();
    assert!(
        below >= 3 && ex.len() - below >= 3,
        "examples on both branches"
    );
    for xi in ex {
        let j = se3_left_jacobian(&xi);
        // exp((ξ + δ)^) ≈ exp((J δ)^) exp(ξ^)
        let fd = fd_jacobian(
            |d| accurate_log(&(accurate_exp(&(xi + d)) * accurate_exp(&xi).inverse())),
            1e-6,
        );
        let err = (j - fd).abs().max();
        assert!(err < 1e-8, "{xi:?}: {err}");
    }
    // Continuity across the branch switch (J moves by about 1e-10 over these 2e-9 rad).
    let a = se3_left_jacobian(&Vec6::new(0.5, -1.0, 0.2, 0.0, 0.0, 0.1 - 1e-9));
    let b = se3_left_jacobian(&Vec6::new(0.5, -1.0, 0.2, 0.0, 0.0, 0.1 + 1e-9));
    assert!((a - b).abs().max() < 1e-9, "{}", (a - b).abs().max());
}

#[test]
fn tags_correct_the_pose_but_not_the_held_twist_whose_error_still_widens_the_pose() {
    // The held twist is a consider state (module docs): a correction leaves it and its
    // covariance W alone, and updates C = cov(ε, w) so that the next propagation still adds
    // the twist's error to the pose. Checked against the same algebra written without the
    // augmented 12-state: P, C, W carried separately, for one linearization (the plain update;
    // the iterated one applies the same algebra at its last linearization and is checked by
    // `the_iterated_correction_reaches_the_map_estimate_of_prior_and_tag`).
    let rig = CameraRig::bebop2();
    let tags = room_tags();
    let noise = SensorNoise {
        sigma_px: 1.0,
        sigma_px_per_m: 0.0,
        odometry_sigma_mps: 0.05,
        odometry_sigma_radps: 0.02,
    };
    let config = EkfConfig {
        gate_probability: None,
        update_iterations: 1,
        ..EkfConfig::default()
    };
    let truth = hover_pose().inverse();
    // The filter starts a little off the truth, so that the innovations are not zero.
    let start = se3_exp(&Vec6::new(0.01, -0.008, 0.005, 0.002, -0.003, 0.004)) * truth;
    let p0 = config.prior_covariance();
    let (v, w) = (Vec3::new(0.3, -0.1, 0.05), Vec3::new(0.0, 0.01, 0.2));
    let (dt1, dt2) = (0.05, 0.08);
    let mut ekf = Ekf::new(rig, noise, &config, start, p0).unwrap();
    ekf.hold_odometry(&v, &w).unwrap();
    ekf.propagate(dt1).unwrap();

    // The same steps by hand.
    let w_cov = ekf.odometry_covariance();
    let (f1, l1) = motion_jacobians(dt1, &v, &w);
    let mut p = f1 * p0 * f1.transpose() + l1 * w_cov * l1.transpose();
    let mut c = l1 * w_cov;
    let mut t_bar = se3_exp(&twist_increment(dt1, &v, &w)) * start;
    assert!((ekf.covariance() - p).norm() < 1e-12 * p.norm());

    let detected = detect(&rig, &tags, &truth);
    assert!(detected.len() >= 2, "{} tags", detected.len());
    let mut moved = 0.0;
    for (id, px) in &detected {
        let corners = geometry(&tags[*id as usize]).corners();
        assert!(matches!(
            ekf.correct(&corners, px),
            CorrectionOutcome::Fused { .. }
        ));
        let (predicted, g) = rig.measure(&t_bar, &corners).unwrap();
        let mut y = nalgebra::SVector::<Real, 8>::zeros();
        for k in 0..4 {
            y[2 * k] = px[k].x - predicted[2 * k];
            y[2 * k + 1] = px[k].y - predicted[2 * k + 1];
        }
        let r = nalgebra::SMatrix::<Real, 8, 8>::identity() * noise.sigma_px.powi(2);
        let s = g * p * g.transpose() + r;
        let k_gain = p * g.transpose() * s.try_inverse().unwrap();
        let delta = k_gain * y;
        moved += delta.norm();
        let i_kg = Mat6::identity() - k_gain * g;
        let jl = se3_left_jacobian(&delta);
        p = jl * (i_kg * p * i_kg.transpose() + k_gain * r * k_gain.transpose()) * jl.transpose();
        c = jl * i_kg * c;
        t_bar = se3_exp(&delta) * t_bar;
        // The held twist is still the odometry sample, to the bit.
        assert_eq!(ekf.held_velocities(), (v, w));
    }
    assert!(moved > 1e-3, "the corrections moved the pose by {moved}");
    assert!((ekf.covariance() - p).norm() < 1e-9 * p.norm());
    let pose_err = se3_log(&(ekf.vehicle_from_world() * t_bar.inverse())).norm();
    assert!(pose_err < 1e-12, "{pose_err}");

    // The next propagation with the untouched W and the corrected C.
    ekf.propagate(dt2).unwrap();
    let (f2, l2) = motion_jacobians(dt2, &v, &w);
    let fclt = f2 * c * l2.transpose();
    let expected = f2 * p * f2.transpose() + fclt + fclt.transpose() + l2 * w_cov * l2.transpose();
    let rel = (ekf.covariance() - expected).norm() / expected.norm();
    assert!(rel < 1e-9, "{rel}");
    // Without the twist's error (C, W dropped) the pose would come out more certain than it is.
    let added = (expected - f2 * p * f2.transpose()).trace();
    let held = (l2 * w_cov * l2.transpose()).trace();
    assert!(added > 0.5 * held, "{added:e} against {held:e}");
}

/// The iterated correction is the MAP estimate of its prior and one tag: at its result ξ*
/// (`T⁺ = exp(ξ*^) T̄`, in the prior's coordinates) the gradient of the cost
/// `J(ξ) = ½ ξᵀ P⁻¹ ξ + ½ ‖z − g(exp(ξ^) T̄)‖² / σ²`, taken here by central finite differences
/// of the planner's measurement model, vanishes. The plain EKF update (one iteration) stops at
/// the first linearization, whose gradient does not vanish when the prior is far off, as it is
/// after a long stretch without tags (here 15 cm and 1.5°, within a prior of that size).
#[test]
fn the_iterated_correction_reaches_the_map_estimate_of_prior_and_tag() {
    let rig = CameraRig::bebop2();
    let tags = room_tags();
    let truth = hover_pose().inverse();
    let detected = detect(&rig, &tags, &truth);
    let (id, px) = &detected[0];
    let corners = geometry(&tags[*id as usize]).corners();
    let noise = SensorNoise {
        sigma_px: 1.0,
        sigma_px_per_m: 0.0,
        odometry_sigma_mps: 0.0,
        odometry_sigma_radps: 0.0,
    };
    let offset = Vec6::new(0.12, -0.09, 0.03, 0.015, -0.02, 0.025);
    let prior_mean = se3_exp(&offset) * truth;
    let p0 = Mat6::from_diagonal(&Vec6::new(
        0.15f64.powi(2),
        0.15f64.powi(2),
        0.15f64.powi(2),
        0.026f64.powi(2),
        0.026f64.powi(2),
        0.026f64.powi(2),
    ));
    let info0 = p0.try_inverse().unwrap();
    let cost = |xi: &Vec6| {
        let (g, _) = rig.measure(&(se3_exp(xi) * prior_mean), &corners).unwrap();
        let mut r2 = 0.0;
        for k in 0..4 {
            r2 += (px[k].x - g[2 * k]).powi(2) + (px[k].y - g[2 * k + 1]).powi(2);
        }
        0.5 * xi.dot(&(info0 * xi)) + 0.5 * r2 / noise.sigma_px.powi(2)
    };
    let gradient = |xi: &Vec6| {
        let h = 1e-6;
        Vec6::from_fn(|i, _| {
            let mut a = *xi;
            let mut b = *xi;
            a[i] += h;
            b[i] -= h;
            (cost(&a) - cost(&b)) / (2.0 * h)
        })
    };
    let corrected = |update_iterations: usize| {
        let config = EkfConfig {
            gate_probability: None,
            update_iterations,
            ..EkfConfig::default()
        };
        let mut ekf = Ekf::new(rig, noise, &config, prior_mean, p0).unwrap();
        assert!(matches!(
            ekf.correct(&corners, px),
            CorrectionOutcome::Fused { .. }
        ));
        // ξ* in the prior's coordinates: T⁺ = exp(ξ*^) T̄.
        accurate_log(&(ekf.vehicle_from_world() * prior_mean.inverse()))
    };
    let scale = gradient(&Vec6::zeros()).norm();
    let iterated = corrected(EkfConfig::default().update_iterations);
    let plain = corrected(1);
    let (g_iterated, g_plain) = (gradient(&iterated).norm(), gradient(&plain).norm());
    println!(
        "|∇J| at the prior {scale:.3e}, after the plain update {g_plain:.3e}, iterated \
         {g_iterated:.3e}; errors {:.4} / {:.4}",
        accurate_log(&(se3_exp(&plain) * prior_mean * truth.inverse())).norm(),
        accurate_log(&(se3_exp(&iterated) * prior_mean * truth.inverse())).norm(),
    );
    assert!(
        g_iterated < 1e-6 * scale,
        "{g_iterated:e} against {scale:e}"
    );
    assert!(g_plain > 1e-3 * scale, "{g_plain:e} against {scale:e}");
}

//! Plan → fly → estimate → score, across the three crates, on the sample unit's localizability
//! setting (T3, 1.5 m, 23 cm tags).

use eval::ekf::{run_ekf, EkfConfig};
use eval::experiments::{fly_and_score, LOCALIZABILITY_OVERRIDES};
use eval::score::{monte_carlo_nees, nees_series, score};
use planner::metric::Metric;
use planner::optimize::Optimizer;
use planner::plan::Plan;
use planner::planning::{make_plan, PlanRequest};
use planner::scenario::Scenario;
use sim::fly::Simulation;
use sim::{SensorNoise, Trajectory};

fn setting(extra: &[&str]) -> Scenario {
    let mut o: Vec<String> = LOCALIZABILITY_OVERRIDES
        .iter()
        .map(|s| s.to_string())
        .collect();
    o.extend(extra.iter().map(|s| s.to_string()));
    Scenario::sample_unit(&o).unwrap()
}

fn plan(s: &Scenario, optimizer: Optimizer, max_tags: usize) -> Plan {
    let request = PlanRequest {
        metric: Metric::Trace,
        optimizer,
        max_tags: Some(max_tags),
        phases: vec!["T3".into()],
        seed: Some(1),
    };
    let mut s = s.clone();
    s.ga.iterations = 300;
    make_plan(&s, &request, |_, _| {}).unwrap().plan
}

/// The noise model the filter assumes when the sim is noise-free (R must stay positive).
fn nominal_noise() -> SensorNoise {
    SensorNoise {
        sigma_px: 1.0,
        sigma_px_per_m: 0.0,
        odometry_sigma_mps: 0.03,
        odometry_sigma_radps: 0.01,
    }
}

fn noise_free_rmse(s: &Scenario, plan: &Plan, traj: Trajectory) -> eval::score::Score {
    let (flight, estimate) = noise_free_run(s, plan, traj, None);
    score(&estimate, &flight.ground_truth).unwrap()
}

/// A noise-free flight and its estimate. With `start_error` `e`, the filter starts at
/// `T_wv exp(e)` (`e` on the right of the first ground-truth pose, where it starts) with a
/// prior that covers the offset, while the returned flight keeps the true pose.
fn noise_free_run(
    s: &Scenario,
    plan: &Plan,
    traj: Trajectory,
    start_error: Option<planner::math::Vec6>,
) -> (sim::flight::Flight, eval::estimate::Estimate) {
    let mut simulation = Simulation::new(s, plan, "T3", traj, 0).unwrap();
    simulation.camera.sigma_px = 0.0;
    simulation.camera.sigma_px_per_m = 0.0;
    simulation.odometry.sigma_mps = 0.0;
    simulation.odometry.sigma_radps = 0.0;
    simulation.odometry.bias_mps = nalgebra::Vector3::zeros();
    simulation.odometry.bias_yaw_radps = 0.0;
    simulation.odometry.scale_error = 0.0;
    let flight = simulation.run();
    let mut cfg = EkfConfig {
        sensor_noise: Some(nominal_noise()),
        ..EkfConfig::default()
    };
    let mut start = flight.clone();
    if let Some(e) = start_error {
        start.ground_truth[0].world_from_vehicle *= planner::math::se3_exp(&e);
        cfg.prior_sigma_position_m = 0.05;
        cfg.prior_sigma_rotation_rad = 2f64.to_radians();
    }
    let estimate = run_ekf(&start, &cfg);
    (flight, estimate)
}

/// Noise-free: exact corners, exact odometry. The Bebop's odometry (5 Hz) is a zero-order hold
/// of the path: between two samples the true path curves away from the held twist by up to a
/// few millimetres, which no filter can know. With odometry at the camera rate the hold is
/// exact at every frame, so any error left is the estimator's own: rounding, under 1 µm (it
/// measures about 4e-15 m). With the 5 Hz hold it stays under 5 mm. Started off the true pose,
/// the estimate must come back onto it, to the same rounding floor, by the corrections alone.
#[test]
fn noise_free_flight_with_every_option_occupied_is_estimated_to_a_micrometre() {
    let camera_rate = setting(&["uav.odometry_rate_hz=30"]);
    let bebop_rate = setting(&[]);
    let all = plan(&camera_rate, Optimizer::All, 0);
    // Every option of T3 (85 ± 5, as in the paper) carries a tag.
    assert!((80..=90).contains(&all.phases[0].tags.len()));
    for traj in Trajectory::ALL {
        let exact = noise_free_rmse(&camera_rate, &all, traj);
        let held = noise_free_rmse(&bebop_rate, &all, traj);
        eprintln!(
            "{}: noise-free RMSE {:.3e} m (odometry at 30 Hz), {:.3e} m (at 5 Hz), {} samples, {:.0}% frames with tags",
            traj.label(),
            exact.position_rmse_m,
            held.position_rmse_m,
            exact.pairs,
            100.0 * exact.detection_share
        );
        assert!(exact.pairs > 100);
        assert!(
            exact.position_rmse_m < 1e-6,
            "{}: {} m",
            traj.label(),
            exact.position_rmse_m
        );
        assert!(
            held.position_rmse_m < 5e-3,
            "{}: {} m with the 5 Hz hold",
            traj.label(),
            held.position_rmse_m
        );

        // From a start off by about 3 cm and 1°, the corrections alone must bring the estimate
        // onto the true path. On CWK the first frame sees tags and leaves 1 mm of the 3 cm; LSA
        // and SPN see none for their first 2 s. The error then falls by one to two decades
        // every 5 s, to the rounding floor (about 1e-14 m) by 30 s on all three. From 30 s on
        // it must be under 0.1 nm.
        let start_error = planner::math::Vec6::new(0.02, -0.015, 0.015, 0.01, -0.01, 0.012);
        let (flight, estimate) = noise_free_run(&camera_rate, &all, traj, Some(start_error));
        let truth_at = |t_s: f64| {
            flight
                .ground_truth
                .iter()
                .find(|g| (g.t_s - t_s).abs() < 1e-9)
                .expect("the sim puts a ground-truth sample at every frame")
                .world_from_vehicle
        };
        let error_m = |e: &eval::estimate::EstimateSample| {
            (e.world_from_vehicle.translation.vector - truth_at(e.t_s).translation.vector).norm()
        };
        let first_m = error_m(&estimate.samples[0]);
        let late_max_m = estimate
            .samples
            .iter()
            .filter(|e| e.t_s >= 30.0)
            .map(error_m)
            .fold(0.0, f64::max);
        eprintln!(
            "{}: from an offset start, error {first_m:.3e} m after the first frame, at most {late_max_m:.3e} m from 30 s on",
            traj.label()
        );
        assert!(first_m > 1e-4, "{}: {first_m} m", traj.label());
        assert!(estimate.samples.iter().filter(|e| e.t_s >= 30.0).count() > 100);
        assert!(late_max_m < 1e-10, "{}: {late_max_m} m", traj.label());
    }
}

#[test]
fn default_noise_gives_a_few_centimetres() {
    let s = setting(&[]);
    let p = plan(&s, Optimizer::Ga, 34);
    for traj in Trajectory::ALL {
        for seed in 0..3 {
            let (_, _, sc) =
                fly_and_score(&s, &p, "T3", traj, seed, &EkfConfig::default()).unwrap();
            eprintln!(
                "{} seed {seed}: RMSE {:.2} cm, NEES {:.2} ({} samples)",
                traj.label(),
                100.0 * sc.position_rmse_m,
                sc.nees_mean,
                sc.nees_samples
            );
            assert!(
                sc.position_rmse_m < 0.10,
                "{}: RMSE {} m is not a few cm",
                traj.label(),
                sc.position_rmse_m
            );
            assert!(sc.position_rmse_m > 1e-4, "noise must show");
        }
    }
}

/// Bar-Shalom's Monte Carlo consistency test on real flights: the same plan and trajectory
/// flown with independent noise seeds; at each frame the NEES averaged over the runs must lie
/// in its 95 % χ² band about as often as a consistent filter puts it there. The same test
/// must reject a filter told the wrong noise (too little: overconfident; too much: cautious).
#[test]
fn the_filter_passes_the_monte_carlo_nees_test_and_mistuned_ones_fail_it() {
    let s = setting(&[]);
    let p = plan(&s, Optimizer::Ga, 34);
    let runs = 12;
    let consistency = |traj: Trajectory, ekf: &EkfConfig| {
        let series: Vec<_> = (0..runs)
            .map(|seed| {
                let (flight, estimate, _) = fly_and_score(&s, &p, "T3", traj, seed, ekf).unwrap();
                nees_series(&estimate, &flight.ground_truth)
            })
            .collect();
        monte_carlo_nees(&series, 6, 0.95).unwrap()
    };
    let overconfident = EkfConfig {
        process_noise_inflation: 0.5,
        measurement_noise_inflation: 0.5,
        ..EkfConfig::default()
    };
    let cautious = EkfConfig {
        process_noise_inflation: 2.0,
        measurement_noise_inflation: 2.0,
        ..EkfConfig::default()
    };
    for traj in Trajectory::ALL {
        let ok = consistency(traj, &EkfConfig::default());
        let over = consistency(traj, &overconfident);
        let under = consistency(traj, &cautious);
        eprintln!(
            "{}: {} runs x {} frames, band [{:.2}, {:.2}]; default: mean {:.2}, inside {:.1}%, \
             above {:.1}%, below {:.1}%, max {:.1}; overconfident: mean {:.2}, above {:.1}%; \
             cautious: mean {:.2}, below {:.1}%",
            traj.label(),
            ok.runs,
            ok.steps,
            ok.band.0,
            ok.band.1,
            ok.mean,
            100.0 * ok.inside,
            100.0 * ok.above,
            100.0 * ok.below,
            ok.max,
            over.mean,
            100.0 * over.above,
            under.mean,
            100.0 * under.below,
        );
        assert!(ok.steps > 1000 && ok.runs == runs as usize);
        // Consistent, at worst a little cautious (the manoeuvre noise that covers the 5 Hz
        // hold is a bound, not a match): most frames in the band, few above it.
        assert!(ok.inside >= 0.70, "{}: {ok:?}", traj.label());
        assert!(ok.above <= 0.10, "{}: overconfident: {ok:?}", traj.label());
        assert!((5.0..7.0).contains(&ok.mean), "{}: {ok:?}", traj.label());
        // Nowhere badly overconfident: when tags also corrected the held twist, a twist fitted
        // to the start of a hold in which the acceleration then changed reached 73 (CWK) and
        // 221 (LSA) here.
        assert!(ok.max <= 5.0 * ok.band.1, "{}: {ok:?}", traj.label());
        // Half or double the noise variances the filter assumes: most frames leave the band,
        // on the side the mistuning predicts.
        assert!(
            over.above >= 0.5 && over.inside <= 0.5,
            "{}: {over:?}",
            traj.label()
        );
        assert!(
            under.below >= 0.5 && under.inside <= 0.5,
            "{}: {under:?}",
            traj.label()
        );
    }
}

#[test]
fn outlier_corners_do_not_derail_the_filter() {
    let clean = setting(&[]);
    let dirty = setting(&["flight.outlier_prob=0.05"]);
    let p = plan(&clean, Optimizer::Ga, 34);
    for traj in [Trajectory::Cwk, Trajectory::Lsa] {
        let (_, _, a) = fly_and_score(&clean, &p, "T3", traj, 4, &EkfConfig::default()).unwrap();
        let (_, _, b) = fly_and_score(&dirty, &p, "T3", traj, 4, &EkfConfig::default()).unwrap();
        eprintln!(
            "{}: clean {:.2} cm ({} rejected), 5% outliers {:.2} cm ({} rejected)",
            traj.label(),
            100.0 * a.position_rmse_m,
            a.stats.rejected_outliers,
            100.0 * b.position_rmse_m,
            b.stats.rejected_outliers
        );
        // The clean flight's rejections are the gate's false alarms (a few); with 5 % of the
        // corners displaced, a detection holds an outlier with probability 1 − 0.95⁴ ≈ 19 %,
        // so the gate must reject many times more (else the outliers were never injected, or
        // never caught).
        assert!(
            b.stats.rejected_outliers > 20 * a.stats.rejected_outliers.max(5),
            "{}: {} rejections with outliers against {} without",
            traj.label(),
            b.stats.rejected_outliers,
            a.stats.rejected_outliers
        );
        assert!(
            b.position_rmse_m <= 1.2 * a.position_rmse_m,
            "{}: {} vs clean {}",
            traj.label(),
            b.position_rmse_m,
            a.position_rmse_m
        );
    }
}

#[test]
fn a_stretch_without_tags_drifts_and_recovers_within_two_seconds() {
    let s = setting(&[]);
    let p = plan(&s, Optimizer::Ga, 34);
    let mut flight = sim::fly::fly(&s, &p, "T3", Trajectory::Cwk, 2).unwrap();
    let t_end = flight.frames.last().unwrap().t_s;
    let (g0, g1) = (0.3 * t_end, 0.3 * t_end + 10.0);
    for f in flight
        .frames
        .iter_mut()
        .filter(|f| f.t_s >= g0 && f.t_s < g1)
    {
        f.detections.clear();
    }
    let back = flight
        .frames
        .iter()
        .find(|f| f.t_s >= g1 && !f.detections.is_empty())
        .expect("tags after the gap")
        .t_s;
    let estimate = run_ekf(&flight, &EkfConfig::default());
    let err_at = |t: f64| -> f64 {
        let e = estimate
            .samples
            .iter()
            .min_by(|a, b| (a.t_s - t).abs().total_cmp(&(b.t_s - t).abs()))
            .unwrap();
        let g = eval::score::ground_truth_at(&flight.ground_truth, e.t_s).unwrap();
        (e.world_from_vehicle.translation.vector - g.translation.vector).norm()
    };
    let before = err_at(g0 - 0.1);
    let end_of_gap = err_at(g1 - 0.05);
    let recovered = err_at(back + 2.0);
    eprintln!(
        "error before the gap {:.2} cm, at its end {:.2} cm, 2 s after tags return {:.2} cm",
        100.0 * before,
        100.0 * end_of_gap,
        100.0 * recovered
    );
    assert!(
        end_of_gap > 2.0 * before.max(0.005),
        "no drift without tags"
    );
    assert!(
        recovered < 0.5 * end_of_gap && recovered < 0.05,
        "not recovered within 2 s"
    );
}

#[test]
fn more_planned_tags_give_a_better_estimate() {
    // More tags (by the planner's own utility) must not make the estimate worse on average.
    let s = setting(&[]);
    let few = plan(&s, Optimizer::Greedy, 8);
    let many = plan(&s, Optimizer::Greedy, 40);
    let mean_rmse = |p: &Plan| -> f64 {
        (0..3)
            .map(|seed| {
                fly_and_score(&s, p, "T3", Trajectory::Lsa, seed, &EkfConfig::default())
                    .unwrap()
                    .2
                    .position_rmse_m
            })
            .sum::<f64>()
            / 3.0
    };
    let (a, b) = (mean_rmse(&few), mean_rmse(&many));
    eprintln!(
        "LSA: 8 tags {:.2} cm, 40 tags {:.2} cm",
        100.0 * a,
        100.0 * b
    );
    assert!(b < a, "40 tags ({b}) not better than 8 ({a})");
}

/// The same Monte Carlo test where the large project's CWK loop in T5 flies for some 20 s
/// without a tag and then meets one, some 15 cm and 1° off with a prior of that size. A single
/// linearization there moved the estimate most of the way but left it outside its new, small
/// covariance: in 9 of 12 seeds the NEES at that first detection exceeded 200 (in 11 at one
/// return or another), up to 66,000
/// (a seed-averaged peak of 9,245 with the plan `eval large` makes). The iterated correction
/// (Gauss-Newton to the MAP estimate of prior and tag) must keep that frame in line with the
/// rest; the plain update is run too, to show that this flight does exercise the case.
#[test]
fn meeting_a_tag_after_a_long_stretch_without_any_keeps_the_filter_consistent() {
    let s = Scenario::large_project(&[]).unwrap();
    // The plan `eval large` makes (trace, the scenario's GA and seed).
    let request = PlanRequest {
        metric: Metric::Trace,
        ..PlanRequest::default()
    };
    let p = make_plan(&s, &request, |_, _| {}).unwrap().plan;
    let runs = 12;
    let consistency = |ekf: &EkfConfig| {
        let series: Vec<_> = (0..runs)
            .map(|seed| {
                let (flight, estimate, _) =
                    fly_and_score(&s, &p, "T5", Trajectory::Cwk, seed, ekf).unwrap();
                nees_series(&estimate, &flight.ground_truth)
            })
            .collect();
        monte_carlo_nees(&series, 6, 0.95).unwrap()
    };
    let iterated = consistency(&EkfConfig::default());
    let plain = consistency(&EkfConfig {
        update_iterations: 1,
        ..EkfConfig::default()
    });
    eprintln!(
        "large project T5, CWK, {} runs x {} frames, band [{:.2}, {:.2}]: iterated mean {:.2}, \
         inside {:.1}%, above {:.1}%, max {:.1}; plain mean {:.2}, above {:.1}%, max {:.1}",
        iterated.runs,
        iterated.steps,
        iterated.band.0,
        iterated.band.1,
        iterated.mean,
        100.0 * iterated.inside,
        100.0 * iterated.above,
        iterated.max,
        plain.mean,
        100.0 * plain.above,
        plain.max
    );
    assert!(iterated.steps > 3000);
    assert!(
        plain.max > 20.0 * plain.band.1,
        "the plain update no longer fails on this flight, so it no longer tests a return to the \
         tags far off the prior (has the plan changed?): {plain:?}"
    );
    assert!(iterated.max <= 5.0 * iterated.band.1, "{iterated:?}");
    assert!(iterated.inside >= 0.80, "{iterated:?}");
    assert!(iterated.above <= 0.05, "{iterated:?}");
    assert!((4.5..7.0).contains(&iterated.mean), "{iterated:?}");
}

//! Whole flights: trajectory limits and shapes, refusal of unflyable paths, odometry that
//! dead-reckons to the ground truth, and determinism of the noise.

use planner::math::{se3_exp, Iso3, Pt2, Real, Vec3, Vec6};
use planner::plan::Plan;
use planner::scenario::Scenario;
use planner::scene::Scene;
use sim::fly::{fly, FlightSummary, SimError, Simulation};
use sim::trajectory::wrap_angle;
use sim::world::PathError;
use sim::{Flight, Trajectory};

/// A plan with a tag of the first size on every location of every phase; tag id = location
/// index in the scene.
fn plan_every_location(s: &Scenario) -> Plan {
    Plan::every_location(s, &Scene::build(s))
}

fn sample_unit(overrides: &[&str]) -> (Scenario, Plan) {
    let s = Scenario::sample_unit(&overrides.iter().map(|o| o.to_string()).collect::<Vec<_>>())
        .unwrap();
    let plan = plan_every_location(&s);
    (s, plan)
}

fn yaw_of(pose: &Iso3) -> Real {
    let x = pose.rotation * Vec3::x();
    x.y.atan2(x.x)
}

#[test]
fn noise_free_odometry_dead_reckons_to_the_ground_truth_on_every_trajectory() {
    let (s, plan) = sample_unit(&["uav.odometry_sigma_mps=0.0", "uav.odometry_sigma_radps=0.0"]);
    for trajectory in Trajectory::ALL {
        let flight = fly(&s, &plan, "T3", trajectory, 1).unwrap();
        let start = flight.ground_truth[0].world_from_vehicle;
        let mut vehicle_from_world = start.inverse();
        let (mut compared, mut worst_m, mut worst_rad) = (0, 0.0_f64, 0.0_f64);
        for (k, o) in flight.odometry.iter().enumerate() {
            // Compare at this stamp, where the ground truth has a sample.
            if let Some(g) = flight
                .ground_truth
                .iter()
                .find(|g| (g.t_s - o.t_s).abs() < 1e-9)
            {
                let truth = g.world_from_vehicle.inverse();
                let err = truth * vehicle_from_world.inverse();
                worst_m = worst_m.max(err.translation.vector.norm());
                worst_rad = worst_rad.max(err.rotation.angle());
                compared += 1;
            }
            let Some(next) = flight.odometry.get(k + 1) else {
                break;
            };
            let dt = next.t_s - o.t_s;
            let twist = Vec6::new(
                o.linear_mps.x,
                o.linear_mps.y,
                o.linear_mps.z,
                o.angular_radps.x,
                o.angular_radps.y,
                o.angular_radps.z,
            );
            // T_vw(k+1) = exp(−Δt [v; ω]^) T_vw(k)   (DESIGN.md kinematics, the EKF's prediction)
            vehicle_from_world = se3_exp(&(-twist * dt)) * vehicle_from_world;
        }
        let end = flight.ground_truth.last().unwrap();
        assert!(
            compared + 1 >= flight.odometry.len(),
            "{trajectory:?}: compared {compared} of {}",
            flight.odometry.len()
        );
        assert!(
            compared > 200,
            "{trajectory:?}: a flight of {} s has only {compared} odometry stamps",
            end.t_s
        );
        assert!(
            worst_m < 1e-6 && worst_rad < 1e-6,
            "{trajectory:?}: dead reckoning off by {worst_m} m, {worst_rad} rad"
        );
        // The flight moved and turned a lot, so this is not vacuous; it ends at its start pose.
        let yaw_travel: Real = flight
            .ground_truth
            .windows(2)
            .map(|w| {
                wrap_angle(yaw_of(&w[1].world_from_vehicle) - yaw_of(&w[0].world_from_vehicle))
                    .abs()
            })
            .sum();
        assert!(
            yaw_travel > 6.0,
            "{trajectory:?}: yaw travel {yaw_travel} rad"
        );
        let back = start.inverse() * end.world_from_vehicle;
        assert!(
            back.translation.vector.norm() < 1e-12 && back.rotation.angle() < 1e-9,
            "{trajectory:?} does not end at its start pose"
        );
    }
}

#[test]
fn trajectories_respect_speed_acceleration_and_yaw_rate_limits() {
    let (s, plan) = sample_unit(&[]);
    let f = &s.flight;
    for trajectory in Trajectory::ALL {
        let sim = Simulation::new(&s, &plan, "T3", trajectory, 0).unwrap();
        let gt = sim.path.ground_truth(1000.0); // finer than the flight's, for differences
        let dt = 1e-3;
        let pos = |i: usize| gt[i].world_from_vehicle.translation.vector;
        let (mut v_max, mut a_max, mut w_max) = (0.0_f64, 0.0_f64, 0.0_f64);
        for i in 1..gt.len() - 1 {
            v_max = v_max.max((pos(i + 1) - pos(i)).norm() / dt);
            a_max = a_max.max((pos(i + 1) - pos(i) * 2.0 + pos(i - 1)).norm() / (dt * dt));
            w_max = w_max.max(
                wrap_angle(
                    yaw_of(&gt[i + 1].world_from_vehicle) - yaw_of(&gt[i].world_from_vehicle),
                )
                .abs()
                    / dt,
            );
            assert!(
                pos(i).z == sim.path.altitude_m,
                "planar at the flight altitude"
            );
        }
        let yaw_limit = match trajectory {
            Trajectory::Spn => f.yaw_rate_dps.max(f.spin_rate_dps),
            _ => f.yaw_rate_dps,
        }
        .to_radians();
        assert!(
            v_max <= f.speed_mps * (1.0 + 1e-9),
            "{trajectory:?}: speed {v_max}"
        );
        assert!(
            v_max > 0.95 * f.speed_mps,
            "{trajectory:?} never cruises: {v_max}"
        );
        assert!(
            a_max <= f.accel_mps2 * (1.0 + 1e-6),
            "{trajectory:?}: acceleration {a_max}"
        );
        assert!(
            w_max <= yaw_limit * (1.0 + 1e-9),
            "{trajectory:?}: yaw rate {w_max}"
        );
        assert!(
            w_max > 0.95 * yaw_limit.min(f.spin_rate_dps.to_radians()),
            "{trajectory:?}: yaw rate never reached {w_max}"
        );
        // Starts and ends with a hover of hover_s at the start pose.
        let still = |t: Real| sim.path.world_from_vehicle_at(t);
        let start = still(0.0);
        for t in [
            0.5 * f.hover_s,
            f.hover_s,
            sim.path.duration_s - f.hover_s,
            sim.path.duration_s,
        ] {
            let d = start.inverse() * still(t);
            assert!(
                d.translation.vector.norm() < 1e-12 && d.rotation.angle() < 1e-9,
                "{trajectory:?} moves during the hover at {t}"
            );
        }
    }
}

#[test]
fn cwk_looks_at_the_wall_it_passes_lsa_looks_ahead_spn_spins() {
    let (s, plan) = sample_unit(&[]);
    for trajectory in Trajectory::ALL {
        let sim = Simulation::new(&s, &plan, "T3", trajectory, 0).unwrap();
        let c = &sim.path.corners;
        assert_eq!(c.len(), 4, "the ROI's box");
        // The LIVING ROI [0.5, 5] × [0.5, 7.5] shrunk by 0.75 m, counter-clockwise.
        assert!(
            (c[0] - Pt2::new(1.25, 1.25)).norm() < 1e-12
                && (c[2] - Pt2::new(4.25, 6.75)).norm() < 1e-12
        );
        let mut checked = 0;
        let gt = sim.path.ground_truth(100.0);
        for w in gt.windows(2) {
            let dp = w[1].world_from_vehicle.translation.vector
                - w[0].world_from_vehicle.translation.vector;
            if dp.norm() / 0.01 < 0.4 {
                continue; // near a corner
            }
            let travel = dp.normalize();
            let camera_axis = w[0].world_from_vehicle.rotation * Vec3::x();
            let outward = Vec3::new(travel.y, -travel.x, 0.0); // right of travel on a CCW loop
            match trajectory {
                Trajectory::Cwk => assert!(
                    (camera_axis - outward).norm() < 1e-9,
                    "CWK camera {camera_axis:?}, outward {outward:?}"
                ),
                Trajectory::Lsa => assert!(
                    (camera_axis - travel).norm() < 1e-9,
                    "LSA camera {camera_axis:?}, travel {travel:?}"
                ),
                Trajectory::Spn => {}
            }
            checked += 1;
        }
        assert!(checked > 1000);
        if trajectory == Trajectory::Spn {
            // Yaw rate is positive (counter-clockwise) while moving, and it turns many times.
            let total: Real = gt
                .windows(2)
                .map(|w| {
                    wrap_angle(yaw_of(&w[1].world_from_vehicle) - yaw_of(&w[0].world_from_vehicle))
                })
                .sum();
            assert!(
                wrap_angle(total).abs() < 1e-9,
                "SPN ends at the start yaw: {total}"
            );
            let forward: Real = gt
                .windows(2)
                .map(|w| {
                    wrap_angle(yaw_of(&w[1].world_from_vehicle) - yaw_of(&w[0].world_from_vehicle))
                        .max(0.0)
                })
                .sum();
            assert!(
                forward > 2.0 * std::f64::consts::TAU,
                "SPN spun {forward} rad"
            );
        }
    }
}

#[test]
fn a_path_through_a_wall_or_a_no_fly_zone_is_refused_with_its_name() {
    // Through the column C1 ([2.6, 3.0] × [4.0, 4.4]).
    let (s, plan) = sample_unit(&["flight.waypoints=[[1.5, 4.2], [4.0, 4.2]]"]);
    let err = Simulation::new(&s, &plan, "T3", Trajectory::Lsa, 0)
        .err()
        .unwrap();
    let msg = format!("{err:#}");
    assert!(
        msg.contains("`C1`") && msg.contains("t = ") && msg.contains("waypoints"),
        "{msg}"
    );
    match err {
        SimError::Path {
            reason:
                PathError::Collision {
                    element,
                    position_m,
                    t_s,
                },
            ..
        } => {
            assert_eq!(element, "C1");
            // First contact: the body's front (half length 0.165 m) touches x = 2.6.
            assert!(
                (position_m[0] - (2.6 - 0.165)).abs() < 1e-3,
                "{position_m:?}"
            );
            assert!(t_s > s.flight.hover_s);
        }
        other => panic!("{other:?}"),
    }
    // Through the scaffold, a no-fly zone in T2 only.
    let (s, plan) = sample_unit(&["flight.waypoints=[[1.0, 5.6], [4.0, 5.6]]"]);
    let err = Simulation::new(&s, &plan, "T2", Trajectory::Cwk, 0)
        .err()
        .unwrap();
    let msg = err.to_string();
    assert!(
        msg.contains("`SCAFFOLD`") && msg.contains("T2") && msg.contains("CWK"),
        "{msg}"
    );
    assert!(matches!(
        err,
        SimError::Path {
            reason: PathError::NoFly { .. },
            ..
        }
    ));
    assert!(
        Simulation::new(&s, &plan, "T3", Trajectory::Cwk, 0).is_ok(),
        "the scaffold is gone in T3"
    );
    // Starting inside a wall is refused at t = 0.
    let (s, plan) = sample_unit(&["flight.waypoints=[[0.05, 2.0], [2.0, 2.0]]"]);
    match Simulation::new(&s, &plan, "T1", Trajectory::Lsa, 0)
        .err()
        .unwrap()
    {
        SimError::Path {
            reason: PathError::Collision { element, t_s, .. },
            ..
        } => {
            assert_eq!((element.as_str(), t_s), ("W-W", 0.0));
        }
        other => panic!("{other:?}"),
    }
    // The default loops of the sample unit are flyable in T3.
    let (s, plan) = sample_unit(&[]);
    for trajectory in Trajectory::ALL {
        Simulation::new(&s, &plan, "T3", trajectory, 0).unwrap();
    }
}

#[test]
fn same_seed_same_flight_different_seed_different_noise() {
    let (s, plan) = sample_unit(&["flight.dropout_prob=0.1", "flight.outlier_prob=0.05"]);
    let a = fly(&s, &plan, "T3", Trajectory::Spn, 42).unwrap();
    let b = fly(&s, &plan, "T3", Trajectory::Spn, 42).unwrap();
    assert_eq!(a, b);
    let c = fly(&s, &plan, "T3", Trajectory::Spn, 43).unwrap();
    assert_eq!(
        a.ground_truth, c.ground_truth,
        "the truth does not depend on the seed"
    );
    assert_ne!(a.odometry, c.odometry);
    assert_ne!(a.frames, c.frames);
    let summary = FlightSummary::of(&a);
    assert!(
        summary.detections > 500 && summary.share_with_detection > 0.5,
        "{summary:?}"
    );
    // The info names what was flown.
    assert_eq!(
        (
            a.info.phase.as_str(),
            a.info.trajectory,
            a.info.seed,
            a.info.plan.as_str()
        ),
        ("T3", Trajectory::Spn, 42, "none/every-location")
    );
    assert_eq!(a.info.scenario_sha256, s.content_sha256);
    let params: serde_json::Value = serde_json::from_str(&a.info.parameters_json).unwrap();
    assert_eq!(params["flight"]["dropout_prob"], 0.1);
    assert_eq!(params["uav"]["sigma_px"], 1.0);
}

#[test]
fn noise_streams_are_independent_of_detection_settings_and_missing_tags() {
    let (s, plan) = sample_unit(&[]);
    let base = fly(&s, &plan, "T3", Trajectory::Cwk, 9).unwrap();
    let (s2, _) = sample_unit(&[
        "flight.detection=logistic",
        "flight.dropout_prob=0.3",
        "flight.missing_tags=[3, 20]",
    ]);
    let other = fly(&s2, &plan, "T3", Trajectory::Cwk, 9).unwrap();
    assert_eq!(
        base.odometry, other.odometry,
        "odometry noise must not depend on the camera settings"
    );
    assert!(other
        .tag_map
        .iter()
        .all(|t| t.tag_id != 3 && t.tag_id != 20));
    assert_eq!(other.tag_map.len() + 2, base.tag_map.len());
    // Every tag detected in both flights has the same noisy corners (same (frame, tag) draw).
    let mut same = 0;
    for (x, y) in base.frames.iter().zip(&other.frames) {
        assert!(
            y.detections.iter().all(|d| d.tag_id != 3 && d.tag_id != 20),
            "a missing tag was detected"
        );
        for d in &y.detections {
            if let Some(e) = x.detections.iter().find(|e| e.tag_id == d.tag_id) {
                assert_eq!(d.corners_px, e.corners_px);
                same += 1;
            }
        }
    }
    assert!(same > 1000, "{same}");
    // Dropout removed detections.
    let count = |f: &Flight| f.frames.iter().map(|x| x.detections.len()).sum::<usize>();
    assert!((count(&other) as Real) < 0.85 * count(&base) as Real);
}

#[test]
fn mistakes_are_refused_with_what_to_change() {
    let (s, plan) = sample_unit(&[]);
    let e = fly(&s, &plan, "T9", Trajectory::Cwk, 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("T9") && e.contains("T1, T2, T3"), "{e}");
    let (s2, _) = sample_unit(&["flight.missing_tags=[9999]"]);
    let e = fly(&s2, &plan, "T3", Trajectory::Cwk, 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("9999") && e.contains("missing_tags"), "{e}");
    let (s3, _) = sample_unit(&["flight.margin_m=4.0"]);
    let e = fly(&s3, &plan, "T3", Trajectory::Cwk, 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("LIVING") && e.contains("margin_m"), "{e}");
    let mut dup = plan.clone();
    let last = dup.phases[2].tags.len() - 1;
    dup.phases[2].tags[last].tag_id = dup.phases[2].tags[0].tag_id;
    let e = fly(&s, &dup, "T3", Trajectory::Cwk, 0)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("uses twice (also at `") && e.contains("needs its own id"),
        "{e}"
    );
    let (s4, _) = sample_unit(&["uav.odometry_rate_hz=0.2"]);
    let e = fly(&s4, &plan, "T3", Trajectory::Spn, 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("odometry_rate_hz"), "{e}");
    // A flight that would take days is refused before it is sampled.
    let (s5, _) = sample_unit(&["flight.speed_mps=1e-6"]);
    let e = fly(&s5, &plan, "T3", Trajectory::Cwk, 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("3600 s") && e.contains("speed_mps"), "{e}");
    // A plan of another project is named as such, also when its phase is not in this one.
    let mut foreign = plan.clone();
    foreign.scenario.name = "large-project".into();
    for phase in ["T3", "T5"] {
        let e = fly(&s, &foreign, phase, Trajectory::Cwk, 0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("made for scenario `large-project`"),
            "{phase}: {e}"
        );
    }
}

#[test]
fn both_projects_fly_every_trajectory_in_every_phase() {
    // The sample unit's derived loop passes its T2 scaffold; SPN's yawed body reaches 0.25 m
    // (the half-diagonal) from the path, which a scaffold 0.25 m from the loop once stopped.
    for s in [
        Scenario::sample_unit(&[]).unwrap(),
        Scenario::large_project(&[]).unwrap(),
    ] {
        let plan = plan_every_location(&s);
        for phase in &s.phases {
            for trajectory in Trajectory::ALL {
                let sim = Simulation::new(&s, &plan, &phase.name, trajectory, 0);
                assert!(
                    sim.is_ok(),
                    "{} {} {trajectory:?}: {}",
                    s.name,
                    phase.name,
                    sim.err().unwrap()
                );
            }
        }
    }
    let s = Scenario::large_project(&[]).unwrap();
    let plan = plan_every_location(&s);
    // The control: without its loops, the ROI's rectangle runs into the partitions (or, in
    // T1, the hoist) in every phase, so the test above could fail.
    let mut derived = s.clone();
    derived.flight.phase_waypoints.clear();
    for phase in &derived.phases {
        let err = Simulation::new(&derived, &plan, &phase.name, Trajectory::Cwk, 0)
            .err()
            .unwrap_or_else(|| panic!("{}: the derived loop flies", phase.name));
        assert!(
            matches!(err, SimError::Path { .. }),
            "{}: {err}",
            phase.name
        );
    }
}

#[test]
fn waypoints_for_every_phase_override_a_phase_loop() {
    use sim::trajectory::loop_corners;
    let s = Scenario::large_project(&[]).unwrap();
    let t2 = s.phase_index("T2").unwrap();
    let corners = loop_corners(&s, t2).unwrap();
    assert_eq!(corners[2], Pt2::new(8.75, 12.75), "T2 flies its phase loop");
    let o =
        Scenario::large_project(&["flight.waypoints=[[2.0, 2.0], [3.0, 2.0], [3.0, 3.0]]".into()])
            .unwrap();
    for p in 0..o.phases.len() {
        assert_eq!(
            loop_corners(&o, p).unwrap().len(),
            3,
            "phase {p}: [flight] waypoints"
        );
    }
    let e =
        Scenario::large_project(&["flight.phase_waypoints={T7=[[1.0, 1.0], [2.0, 2.0]]}".into()])
            .unwrap_err()
            .to_string();
    assert!(
        e.contains("`T7`") && e.contains("T1, T2, T3, T4, T5"),
        "{e}"
    );
}

#[test]
fn a_plan_flies_in_an_edited_model_only_where_its_tags_still_have_their_spots() {
    let text = planner::scenario::SAMPLE_UNIT_TOML;
    let (s, plan) = sample_unit(&[]);
    assert!(plan
        .phase("T3")
        .unwrap()
        .tags
        .iter()
        .any(|t| t.location.starts_with("W-W/")));
    // A comment changes the text (and its hash) but no spot: the plan flies.
    let commented =
        Scenario::parse(&format!("# as built, week 12\n{text}"), "edited", &[]).unwrap();
    assert_ne!(commented.content_sha256, s.content_sha256);
    fly(&commented, &plan, "T3", Trajectory::Cwk, 0).unwrap();
    // The west wall 0.5 m further west: its tags have no spot any more.
    let moved = text.replace(
        "footprint = [[-0.2, 0.0], [0.0, 0.0], [0.0, 8.0], [-0.2, 8.0]]",
        "footprint = [[-0.7, 0.0], [-0.5, 0.0], [-0.5, 8.0], [-0.7, 8.0]]",
    );
    assert_ne!(moved, text);
    let moved = Scenario::parse(&moved, "edited", &[]).unwrap();
    let err = fly(&moved, &plan, "T3", Trajectory::Cwk, 0).unwrap_err();
    assert!(matches!(err, SimError::PlanDoesNotFit { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("of the plan stands at `W-W/")
            && (msg.contains("does not exist") || msg.contains("has moved by 0.500 m")),
        "{msg}"
    );
    // The plan's own scenario, but a tag moved into the room: a hand-made plan may do that
    // (it flies), one the planner's GA wrote may not (its file was edited).
    let mut edited = plan.clone();
    let t3 = edited.phases.iter_mut().find(|p| p.name == "T3").unwrap();
    t3.tags[0].center = [4.0, 4.0, 1.5];
    fly(&s, &edited, "T3", Trajectory::Cwk, 0).unwrap();
    edited.parameters.optimizer = "ga".into();
    let err = fly(&s, &edited, "T3", Trajectory::Cwk, 0).unwrap_err();
    assert!(matches!(err, SimError::PlanEdited { .. }), "{err}");
    assert!(
        err.to_string().contains("the plan file was edited"),
        "{err}"
    );
}

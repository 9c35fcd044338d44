//! The sim's camera against the planner's rule: exact noise-free corners, occlusion by walls,
//! and agreement of the 3D colliders with the planner's 2D slices.

use planner::camera::TagGeometry;
use planner::detect::{self, DetectionLimits, Visibility};
use planner::geometry::contains_closed;
use planner::math::{world_from_vehicle_planar, Iso3, Pt2, Pt3, Real, Vec2, Vec3};
use planner::plan::{Plan, PlannedTag};
use planner::scenario::Scenario;
use planner::scene::{Scene, Slice};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim::fly::Simulation;
use sim::world::World;
use sim::Trajectory;

/// A plan with a tag of the first size on every location of every phase; tag id = location
/// index in the scene.
fn plan_every_location(s: &Scenario) -> Plan {
    Plan::every_location(s, &Scene::build(s))
}

fn limits(s: &Scenario) -> DetectionLimits {
    DetectionLimits {
        dov_m: s.uav.dov_m,
        sl_min_px: s.uav.sl_min_px,
    }
}

#[test]
fn noise_free_detections_are_the_exact_projection_of_the_true_corners() {
    let s = Scenario::sample_unit(&[
        "tags.sizes_m=[0.23]".into(),
        "tags.accessibility=[1.0]".into(),
    ])
    .unwrap();
    let plan = plan_every_location(&s);
    let mut sim = Simulation::new(&s, &plan, "T3", Trajectory::Cwk, 3).unwrap();
    sim.camera.sigma_px = 0.0;
    sim.camera.sigma_px_per_m = 0.0;
    let flight = sim.run();
    let rig = flight.camera;
    let mut checked = 0;
    for frame in &flight.frames {
        let vehicle_from_world = sim.path.world_from_vehicle_at(frame.t_s).inverse();
        for d in &frame.detections {
            let tag = flight
                .tag_map
                .iter()
                .find(|t| t.tag_id == d.tag_id)
                .unwrap();
            let geometry = TagGeometry {
                center: tag.center.into(),
                normal: Vec3::from(tag.normal),
                size_m: tag.size_m,
            };
            let corners = geometry.corners();
            let projected = rig.project_corners(&vehicle_from_world, &corners).unwrap();
            let (measured, _) = rig.measure(&vehicle_from_world, &corners).unwrap();
            for k in 0..4 {
                assert!(
                    (d.corners_px[k] - projected[k]).norm() <= 1e-9,
                    "frame {} tag {} corner {k}",
                    frame.t_s,
                    d.tag_id
                );
                assert!(
                    (d.corners_px[k].x - measured[2 * k]).abs() <= 1e-9
                        && (d.corners_px[k].y - measured[2 * k + 1]).abs() <= 1e-9
                );
            }
            checked += 1;
        }
    }
    assert!(checked > 1000, "only {checked} detections checked");

    // With the default noise (σ = 1 px) the same flight's corners are off by about σ.
    let noisy = Simulation::new(&s, &plan, "T3", Trajectory::Cwk, 3)
        .unwrap()
        .run();
    let mut sum_sq = 0.0;
    let mut n = 0;
    for (a, b) in flight.frames.iter().zip(&noisy.frames) {
        assert_eq!(
            a.detections.len(),
            b.detections.len(),
            "noise must not change what is detected"
        );
        for (da, db) in a.detections.iter().zip(&b.detections) {
            for k in 0..4 {
                sum_sq += (db.corners_px[k] - da.corners_px[k]).norm_squared();
                n += 2;
            }
        }
    }
    let rms = (sum_sq / n as Real).sqrt();
    assert!(
        (rms - 1.0).abs() < 0.05,
        "corner noise RMS {rms} px, expected 1 px"
    );
}

/// A wall W at x = 4 with two tags on its west face, a screen at x ∈ [2, 2.1], y ∈ [1, 3] in
/// front of one of them, and a far wall to close the room.
const SCREENED: &str = r#"
[project]
name = "screened"
[[phase]]
name = "T1"
[[element]]
id = "W"
kind = "wall"
footprint = [[4.0, -3.0], [4.2, -3.0], [4.2, 3.0], [4.0, 3.0]]
z = [0.0, 3.0]
[[element]]
id = "SCREEN"
kind = "partition"
footprint = [[2.0, 1.0], [2.1, 1.0], [2.1, 3.0], [2.0, 3.0]]
z = [0.0, 3.0]
installable = false
[[element]]
id = "W2"
kind = "wall"
footprint = [[-6.2, -3.0], [-6.0, -3.0], [-6.0, 3.0], [-6.2, 3.0]]
z = [0.0, 3.0]
[[roi]]
id = "R"
polygon = [[-2.0, -2.0], [3.5, -2.0], [3.5, 2.5], [-2.0, 2.5]]
[tags]
sizes_m = [0.23]
[flight]
waypoints = [[-1.0, 1.4], [1.0, 1.4], [1.0, 2.6], [-1.0, 2.6]]
"#;

fn screened_plan(s: &Scenario) -> Plan {
    let mut plan = plan_every_location(s);
    let tag = |id: u32, y: Real| PlannedTag {
        location: format!("W/e3/y{y}"),
        tag_id: id,
        center: [4.0 - 1e-4, y, 1.5],
        normal: [-1.0, 0.0, 0.0],
        height_m: 1.5,
        size_m: 0.23,
    };
    plan.phases[0].tags = vec![tag(7, 2.0), tag(8, -1.0)];
    plan
}

#[test]
fn a_tag_behind_a_wall_is_never_detected_and_one_in_plain_view_at_2m_is() {
    let s = Scenario::parse(SCREENED, "screened", &[]).unwrap();
    let plan = screened_plan(&s);
    let sim = Simulation::new(&s, &plan, "T1", Trajectory::Lsa, 11).unwrap();
    let (hidden, open) = (&sim.world.tags()[0], &sim.world.tags()[1]);
    assert_eq!((hidden.tag_id, open.tag_id), (7, 8));
    let lim = limits(&s);
    let rig = sim.camera.rig;

    // In plain view: camera centre 2 m west of the tag, facing it.
    let facing = |x: Real, y: Real, yaw: Real| {
        world_from_vehicle_planar(&Pt3::new(x, y, 1.5), yaw).inverse()
    };
    let at_2m = facing(4.0 - 1e-4 - 2.0 - 0.10, -1.0, 0.0);
    assert!(((rig.center_in_world(&at_2m) - open.geometry.center).norm() - 2.0).abs() < 1e-12);
    assert!(sim
        .world
        .visibility(&rig, &lim, &at_2m, &open.geometry)
        .is_detected());
    assert!(sim
        .camera
        .detect_tag(
            &sim.world,
            &sim.streams,
            0,
            &at_2m,
            open.tag_id,
            &open.geometry
        )
        .is_some());

    // Behind the screen: from every sampled pose west of it, looking at the tag, the tag is in
    // the image and large enough, but hidden; the ray names the screen.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut in_view = 0;
    for _ in 0..500 {
        let (x, y) = (rng.random_range(-1.5..1.5), rng.random_range(1.4..2.6));
        let c = hidden.geometry.center;
        let yaw = (c.y - y).atan2(c.x - x) + rng.random_range(-0.3..0.3);
        let pose = facing(x, y, yaw);
        if detect::check_geometry(&rig, &lim, &pose, &hidden.geometry).is_ok() {
            in_view += 1;
        }
        assert!(!sim
            .world
            .visibility(&rig, &lim, &pose, &hidden.geometry)
            .is_detected());
        assert!(sim
            .camera
            .detect_tag(
                &sim.world,
                &sim.streams,
                0,
                &pose,
                hidden.tag_id,
                &hidden.geometry
            )
            .is_none());
        let hit = sim
            .world
            .first_hit(&rig.center_in_world(&pose), &hidden.geometry.corners()[0])
            .unwrap();
        assert_eq!(sim.world.element_id(hit.element), "SCREEN");
    }
    assert!(
        in_view > 300,
        "only {in_view} poses had the hidden tag in view: the test would not test occlusion"
    );

    // A whole flight behind the screen sees the open tag and never the hidden one.
    let flight = sim.run();
    let seen = |id: u32| {
        flight
            .frames
            .iter()
            .filter(|f| f.detections.iter().any(|d| d.tag_id == id))
            .count()
    };
    assert_eq!(seen(7), 0);
    assert!(seen(8) > 30, "open tag seen in {} frames", seen(8));
}

/// Why the planner's 2D test and the sim's 3D test may disagree on one (pose, tag).
#[derive(Debug, PartialEq)]
enum Disagreement {
    /// A corner ray lies on an obstacle's boundary in plan view (it touches a vertex or runs
    /// along a face): moving it sideways by `GRAZE_M` changes the planner's verdict. The planner
    /// counts touching (within 1e-9 m) as blocked; the ray cast against the prism's edge or face
    /// may go either way.
    Grazing,
    /// Not explained.
    Unexplained,
}

const GRAZE_M: Real = 1e-6;

fn classify(slice: &Slice, camera: &Pt3, tag: &TagGeometry) -> Disagreement {
    let cam = Pt2::new(camera.x, camera.y);
    let on_boundary = tag.corners().iter().any(|k| {
        let corner = Pt2::new(k.x, k.y);
        let d = corner - cam;
        let side = Vec2::new(-d.y, d.x).normalize() * GRAZE_M;
        let verdicts = [
            slice.blocked(&cam, &corner),
            slice.blocked(&(cam + side), &(corner + side)),
            slice.blocked(&(cam - side), &(corner - side)),
        ];
        verdicts.iter().any(|v| *v != verdicts[0])
    });
    if on_boundary {
        Disagreement::Grazing
    } else {
        Disagreement::Unexplained
    }
}

#[test]
fn planner_2d_and_sim_3d_agree_on_detectability_of_the_sample_unit() {
    let s = Scenario::sample_unit(&[]).unwrap();
    let plan = plan_every_location(&s);
    let lim = limits(&s);
    let rig = s.uav.camera_rig();
    let altitude = s.planning.altitudes_m[0];
    let worlds = phase_worlds(&s, &plan);

    let mut poses: Vec<(usize, Iso3)> = Vec::new();
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    while poses.len() < 1500 {
        let p = Pt2::new(rng.random_range(0.0..8.0), rng.random_range(0.0..8.0));
        if !s.rois.iter().any(|r| contains_closed(&r.polygon, &p)) {
            continue;
        }
        let yaw = rng.random_range(0.0..std::f64::consts::TAU);
        poses.push((
            poses.len() % s.phases.len(),
            world_from_vehicle_planar(&Pt3::new(p.x, p.y, altitude), yaw).inverse(),
        ));
    }
    // Constructed grazing poses: the camera on the line through a tag corner and a vertex of
    // the column C1, beyond the vertex, looking at the tag, so that one corner ray touches the
    // column exactly. These exercise the classification below.
    let t3 = s.phase_index("T3").unwrap();
    let c1 = s.elements.iter().find(|e| e.id == "C1").unwrap();
    let mut grazing = Vec::new();
    for tag in &worlds[t3].2 {
        let f = &c1.footprint;
        for (i, v) in f.iter().enumerate() {
            let corner = tag.corners()[0];
            let dir = Pt2::new(v.x, v.y) - Pt2::new(corner.x, corner.y);
            // Only silhouette vertices (the column on one side of the line) make a tangent ray.
            let side = |q: &Pt2| dir.perp(&(q - v));
            if side(&f[(i + 1) % f.len()]) * side(&f[(i + f.len() - 1) % f.len()]) <= 0.0 {
                continue;
            }
            let cam = Pt2::new(v.x, v.y) + dir.normalize() * 0.7;
            let yaw = (tag.center.y - cam.y).atan2(tag.center.x - cam.x);
            // Place the vehicle so that its camera centre (0.10 m ahead) lands on `cam`.
            let vehicle = Pt3::new(cam.x - 0.10 * yaw.cos(), cam.y - 0.10 * yaw.sin(), altitude);
            let pose = world_from_vehicle_planar(&vehicle, yaw).inverse();
            if grazing.len() < 10 && detect::check_geometry(&rig, &lim, &pose, tag).is_ok() {
                poses.push((t3, pose));
                grazing.push((pose, *tag));
            }
        }
    }
    assert_eq!(grazing.len(), 10, "could not construct the grazing poses");
    // The classification recognizes them (so a disagreement there would be explained) ...
    for (pose, tag) in &grazing {
        assert_eq!(
            classify(&worlds[t3].1, &rig.center_in_world(pose), tag),
            Disagreement::Grazing
        );
    }

    let grazing_poses: Vec<Iso3> = grazing.iter().map(|(g, _)| *g).collect();
    assert_agreement(&s, &worlds, &poses, &grazing_poses, (1000, 500));
}

/// Each phase's sim world, planner slice at the first altitude, and the plan's tags.
type PhaseWorlds = Vec<(World, Slice, Vec<TagGeometry>)>;

fn phase_worlds(s: &Scenario, plan: &Plan) -> PhaseWorlds {
    let altitude = s.planning.altitudes_m[0];
    (0..s.phases.len())
        .map(|p| {
            let tags = &plan.phases[p].tags;
            (
                World::new(s, p, tags).unwrap(),
                Slice::new(s, p, altitude),
                tags.iter().map(|t| t.geometry()).collect(),
            )
        })
        .collect()
}

/// Compares the planner's 2D detectability with the sim's 3D one for every tag from every
/// `(phase, pose)`: at least `min_pairs.0` detected and `min_pairs.1` occluded pairs, 99 % of
/// the poses seeing the same tags in both, and every disagreement a grazing ray. A detected
/// pair is also checked not to be called grazing (up to 200, other than `grazing`).
fn assert_agreement(
    s: &Scenario,
    worlds: &PhaseWorlds,
    poses: &[(usize, Iso3)],
    grazing: &[Iso3],
    min_pairs: (usize, usize),
) {
    let rig = s.uav.camera_rig();
    let lim = limits(s);
    let (mut pairs, mut detected, mut occluded, mut poses_agreeing) =
        (0usize, 0usize, 0usize, 0usize);
    let mut disagreements = Vec::new();
    let mut clear_checked = 0;
    for (p, pose) in poses {
        let (world, slice, tags) = &worlds[*p];
        let mut pose_agrees = true;
        for tag in tags {
            let planner_view =
                detect::visibility(&rig, &lim, pose, tag, detect::slice_occlusion(slice));
            let sim_view = world.visibility(&rig, &lim, pose, tag);
            pairs += 1;
            if planner_view.is_detected() == sim_view.is_detected() {
                detected += usize::from(sim_view.is_detected());
                // ... and does not call a clear line of sight grazing.
                if sim_view.is_detected() && clear_checked < 200 && !grazing.contains(pose) {
                    assert_eq!(
                        classify(slice, &rig.center_in_world(pose), tag),
                        Disagreement::Unexplained
                    );
                    clear_checked += 1;
                }
                occluded += usize::from(planner_view == Visibility::Occluded);
            } else {
                pose_agrees = false;
                disagreements.push((
                    planner_view,
                    sim_view,
                    classify(slice, &rig.center_in_world(pose), tag),
                ));
            }
        }
        poses_agreeing += usize::from(pose_agrees);
    }
    eprintln!(
        "{} poses ({} agree on every tag), {pairs} (pose, tag) pairs: {detected} detected and {occluded} occluded by both, {} disagree: {:?}",
        poses.len(),
        poses_agreeing,
        disagreements.len(),
        disagreements.iter().map(|d| (&d.0, &d.1, &d.2)).collect::<Vec<_>>()
    );
    assert!(
        detected > min_pairs.0 && occluded > min_pairs.1,
        "too few detected ({detected}) or occluded ({occluded}) pairs to compare"
    );
    // A pose agrees when the planner and the sim detect the same set of tags from it.
    let share = poses_agreeing as Real / poses.len() as Real;
    assert!(
        share >= 0.99,
        "the planner and the sim agree on {share} of the poses"
    );
    for (planner_view, sim_view, why) in &disagreements {
        assert_eq!(
            *why,
            Disagreement::Grazing,
            "unexplained disagreement: planner {planner_view:?}, sim {sim_view:?}"
        );
        // The geometric checks are the same code; only the line of sight can differ.
        assert!(*planner_view == Visibility::Occluded || *sim_view == Visibility::Occluded);
    }
}

#[test]
fn planner_2d_and_sim_3d_agree_on_detectability_along_the_large_projects_loops() {
    // Its glazed partitions, hoarding and wall-to-wall partitions, from where the sim flies:
    // poses along each phase's loop, at random yaws.
    let s = Scenario::large_project(&[]).unwrap();
    let plan = plan_every_location(&s);
    let worlds = phase_worlds(&s, &plan);
    let altitude = s.planning.altitudes_m[0];
    let mut rng = ChaCha8Rng::seed_from_u64(2025);
    let mut poses: Vec<(usize, Iso3)> = Vec::new();
    for p in 0..s.phases.len() {
        let corners = sim::trajectory::loop_corners(&s, p).unwrap();
        for _ in 0..300 {
            let i = rng.random_range(0..corners.len());
            let (a, b) = (corners[i], corners[(i + 1) % corners.len()]);
            let at = a + (b - a) * rng.random_range(0.0..1.0);
            let yaw = rng.random_range(0.0..std::f64::consts::TAU);
            poses.push((
                p,
                world_from_vehicle_planar(&Pt3::new(at.x, at.y, altitude), yaw).inverse(),
            ));
        }
    }
    assert_agreement(&s, &worlds, &poses, &[], (1000, 100));
}

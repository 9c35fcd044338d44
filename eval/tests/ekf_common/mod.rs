//! Synthetic flights for the estimator tests, built from the planner's camera model and
//! detectability rule (the simulator has its own tests): a 8 m × 8 m room with 16 tags of
//! 23 cm at 1.5 m on its walls, a vehicle that hovers or flies a crab-walk circle with its
//! camera towards the walls, 5 Hz odometry (zero-order hold), 30 Hz frames, 100 Hz ground truth
//! plus a ground-truth sample at every frame time.
#![allow(dead_code)]

use planner::camera::{CameraRig, TagGeometry};
use planner::detect::{check_geometry, DetectionLimits};
use planner::math::{se3_exp, world_from_vehicle_planar, Iso3, Pt3, Real, Vec2, Vec3, Vec6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim::flight::{
    CameraFrame, Flight, FlightInfo, GroundTruth, MapTag, Odometry, SensorNoise, TagDetection,
    Trajectory,
};

/// Side of the square room, metres.
pub const ROOM_M: Real = 8.0;
/// Camera, odometry and ground-truth rates, Hz.
pub const CAMERA_HZ: u32 = 30;
pub const ODOMETRY_HZ: u32 = 5;
pub const GROUND_TRUTH_HZ: u32 = 100;

/// The 16 wall tags: four a wall at 1.6, 3.2, 4.8, 6.4 m, facing into the room.
pub fn room_tags() -> Vec<MapTag> {
    let mut tags = Vec::new();
    let mut id = 0;
    for s in [1.6, 3.2, 4.8, 6.4] {
        let walls: [([Real; 3], [Real; 3]); 4] = [
            ([0.0, s, 1.5], [1.0, 0.0, 0.0]),
            ([ROOM_M, s, 1.5], [-1.0, 0.0, 0.0]),
            ([s, 0.0, 1.5], [0.0, 1.0, 0.0]),
            ([s, ROOM_M, 1.5], [0.0, -1.0, 0.0]),
        ];
        for (center, normal) in walls {
            tags.push(MapTag {
                tag_id: id,
                location: format!("T{id}"),
                center,
                normal,
                size_m: 0.23,
            });
            id += 1;
        }
    }
    tags
}

/// The geometry of a map tag.
pub fn geometry(t: &MapTag) -> TagGeometry {
    TagGeometry {
        center: Pt3::from(t.center),
        normal: Vec3::from(t.normal),
        size_m: t.size_m,
    }
}

/// The planner's detection limits (Bebop 2: DoV 8 m, SL_min 20 px).
pub fn limits() -> DetectionLimits {
    DetectionLimits {
        dov_m: 8.0,
        sl_min_px: 20.0,
    }
}

/// How the vehicle moves.
#[derive(Clone, Copy, Debug)]
pub enum Motion {
    /// Holds `world_from_vehicle`.
    Hover(Iso3),
    /// Crab walk on a circle of about 1.5 m around the room centre, camera outwards, with a
    /// slowly varying yaw rate, a gentle climb-and-sink and a small roll/pitch wobble.
    Circle,
}

/// Everything a synthetic flight depends on.
#[derive(Clone, Debug)]
pub struct Spec {
    pub duration_s: Real,
    pub motion: Motion,
    /// Corner noise, pixels per coordinate.
    pub sigma_px: Real,
    pub odometry_sigma_mps: Real,
    pub odometry_sigma_radps: Real,
    /// A constant error added to the linear odometry (not in SensorNoise), m/s.
    pub odometry_bias_mps: Vec3,
    /// Probability that a corner is replaced by a gross outlier (20-60 px off).
    pub outlier_corner_probability: Real,
    /// No detections in `[start, end)`, seconds.
    pub blackout_s: Option<(Real, Real)>,
    pub seed: u64,
}

impl Spec {
    /// A noisy crab-walk flight (σ = 1 px, 0.05 m/s, 0.02 rad/s).
    pub fn noisy(duration_s: Real, seed: u64) -> Spec {
        Spec {
            duration_s,
            motion: Motion::Circle,
            sigma_px: 1.0,
            odometry_sigma_mps: 0.05,
            odometry_sigma_radps: 0.02,
            odometry_bias_mps: Vec3::zeros(),
            outlier_corner_probability: 0.0,
            blackout_s: None,
            seed,
        }
    }

    /// The same without any noise.
    pub fn noise_free(duration_s: Real) -> Spec {
        Spec {
            sigma_px: 0.0,
            odometry_sigma_mps: 0.0,
            odometry_sigma_radps: 0.0,
            ..Spec::noisy(duration_s, 0)
        }
    }
}

/// One standard normal draw (Box-Muller).
pub fn normal(rng: &mut ChaCha8Rng) -> Real {
    let u1: Real = rng.random::<Real>().max(1e-300);
    let u2: Real = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// The true body twist `[v; ω]` held over odometry interval `k` (starting at `t_s`).
fn true_twist(motion: &Motion, t_s: Real) -> (Vec3, Vec3) {
    match motion {
        Motion::Hover(_) => (Vec3::zeros(), Vec3::zeros()),
        Motion::Circle => (
            Vec3::new(0.0, 0.3, 0.05 * (0.7 * t_s).sin()),
            Vec3::new(
                0.02 * (1.1 * t_s).sin(),
                0.02 * (0.9 * t_s).cos(),
                0.2 + 0.03 * (0.5 * t_s).sin(),
            ),
        ),
    }
}

fn start_pose(motion: &Motion) -> Iso3 {
    match motion {
        Motion::Hover(p) => *p,
        // The turn centre is v_y/ω_z ≈ 1.5 m behind the vehicle: the room centre.
        Motion::Circle => {
            world_from_vehicle_planar(&Pt3::new(ROOM_M / 2.0 + 1.5, ROOM_M / 2.0, 1.5), 0.0)
        }
    }
}

/// The true `world_from_vehicle` at `t_s` given the odometry intervals' start poses and twists.
fn pose_at(starts: &[(Real, Iso3, Vec6)], t_s: Real) -> Iso3 {
    let k = starts.partition_point(|s| s.0 <= t_s).saturating_sub(1);
    let (t0, pose, xi) = &starts[k];
    pose * se3_exp(&(xi * (t_s - t0)))
}

/// Detected tags at a pose, noise-free: `(tag_id, corners_px)`.
pub fn detect(
    rig: &CameraRig,
    tags: &[MapTag],
    vehicle_from_world: &Iso3,
) -> Vec<(u32, [Vec2; 4])> {
    tags.iter()
        .filter_map(|t| {
            check_geometry(rig, &limits(), vehicle_from_world, &geometry(t))
                .ok()
                .map(|px| (t.tag_id, px))
        })
        .collect()
}

/// Builds the flight.
pub fn make_flight(spec: &Spec) -> Flight {
    let rig = CameraRig::bebop2();
    let tags = room_tags();
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let mut outlier_rng = ChaCha8Rng::seed_from_u64(spec.seed ^ 0x5eed_0f07_7e57);

    // Odometry intervals: start time, start pose, body twist [v; ω].
    let n_odo = (spec.duration_s * ODOMETRY_HZ as Real).ceil() as usize + 1;
    let mut starts = Vec::with_capacity(n_odo);
    let mut odometry = Vec::with_capacity(n_odo);
    let mut pose = start_pose(&spec.motion);
    for k in 0..n_odo {
        let t = k as Real / ODOMETRY_HZ as Real;
        let (v, w) = true_twist(&spec.motion, t);
        let xi = Vec6::new(v.x, v.y, v.z, w.x, w.y, w.z);
        starts.push((t, pose, xi));
        let noise_v = Vec3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng))
            * spec.odometry_sigma_mps;
        let noise_w = Vec3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng))
            * spec.odometry_sigma_radps;
        odometry.push(Odometry {
            t_s: t,
            linear_mps: v + noise_v + spec.odometry_bias_mps,
            angular_radps: w + noise_w,
        });
        pose *= se3_exp(&(xi / ODOMETRY_HZ as Real));
    }
    // Keep only odometry inside the flight.
    odometry.retain(|o| o.t_s <= spec.duration_s + 1e-9);

    let n_frames = (spec.duration_s * CAMERA_HZ as Real).floor() as usize + 1;
    let frame_times: Vec<Real> = (0..n_frames)
        .map(|k| k as Real / CAMERA_HZ as Real)
        .collect();
    let n_gt = (spec.duration_s * GROUND_TRUTH_HZ as Real).floor() as usize + 1;
    let mut gt_times: Vec<Real> = (0..n_gt)
        .map(|j| j as Real / GROUND_TRUTH_HZ as Real)
        .collect();
    gt_times.extend(&frame_times);
    gt_times.sort_by(|a, b| a.total_cmp(b));
    // Merge the frame times with 100 Hz samples that are the same instant (multiples of 0.1 s),
    // keeping the frame's stamp.
    let mut merged: Vec<Real> = Vec::with_capacity(gt_times.len());
    for t in gt_times {
        match merged.last_mut() {
            Some(last) if (t - *last).abs() < 1e-9 => {
                if frame_times.binary_search_by(|f| f.total_cmp(&t)).is_ok() {
                    *last = t;
                }
            }
            _ => merged.push(t),
        }
    }
    let ground_truth: Vec<GroundTruth> = merged
        .iter()
        .map(|&t| GroundTruth {
            t_s: t,
            world_from_vehicle: pose_at(&starts, t),
        })
        .collect();
    for g in &ground_truth {
        let p = g.world_from_vehicle.translation.vector;
        assert!(
            p.x > 1.0 && p.x < ROOM_M - 1.0 && p.y > 1.0 && p.y < ROOM_M - 1.0,
            "the test flight leaves the room: {p:?}"
        );
    }

    let mut frames = Vec::with_capacity(n_frames);
    for &t in &frame_times {
        let t_vw = pose_at(&starts, t).inverse();
        let dark = spec.blackout_s.is_some_and(|(a, b)| t >= a && t < b);
        let mut detections = Vec::new();
        if !dark {
            for (tag_id, mut corners_px) in detect(&rig, &tags, &t_vw) {
                for c in corners_px.iter_mut() {
                    *c += Vec2::new(normal(&mut rng), normal(&mut rng)) * spec.sigma_px;
                    if spec.outlier_corner_probability > 0.0
                        && outlier_rng.random::<Real>() < spec.outlier_corner_probability
                    {
                        let angle = outlier_rng.random::<Real>() * std::f64::consts::TAU;
                        let size = outlier_rng.random_range(20.0..60.0);
                        *c += Vec2::new(angle.cos(), angle.sin()) * size;
                    }
                }
                detections.push(TagDetection { tag_id, corners_px });
            }
        }
        frames.push(CameraFrame { t_s: t, detections });
    }

    Flight {
        info: FlightInfo {
            scenario: "synthetic-room".into(),
            scenario_sha256: String::new(),
            phase: "T1".into(),
            trajectory: Trajectory::Cwk,
            seed: spec.seed,
            altitude_m: 1.5,
            plan: "test".into(),
            parameters_json: "{}".into(),
        },
        camera: rig,
        camera_rate_hz: CAMERA_HZ as Real,
        noise: SensorNoise {
            sigma_px: spec.sigma_px,
            sigma_px_per_m: 0.0,
            odometry_sigma_mps: spec.odometry_sigma_mps,
            odometry_sigma_radps: spec.odometry_sigma_radps,
        },
        tag_map: tags,
        ground_truth,
        odometry,
        frames,
    }
}

/// Position error of every estimate sample against the ground truth at the same time.
pub fn position_errors(flight: &Flight, estimate: &eval::estimate::Estimate) -> Vec<(Real, Real)> {
    estimate
        .samples
        .iter()
        .map(|s| {
            let g = eval::score::ground_truth_at(&flight.ground_truth, s.t_s)
                .expect("ground truth covers the estimate");
            (
                s.t_s,
                (g.translation.vector - s.world_from_vehicle.translation.vector).norm(),
            )
        })
        .collect()
}

/// RMS of the errors with `t` in `[a, b)`.
pub fn rms_between(errors: &[(Real, Real)], a: Real, b: Real) -> Real {
    let v: Vec<Real> = errors
        .iter()
        .filter(|(t, _)| *t >= a && *t < b)
        .map(|(_, e)| *e)
        .collect();
    assert!(!v.is_empty(), "no samples in [{a}, {b})");
    (v.iter().map(|e| e * e).sum::<Real>() / v.len() as Real).sqrt()
}

/// Largest error with `t` in `[a, b)`.
pub fn max_between(errors: &[(Real, Real)], a: Real, b: Real) -> Real {
    errors
        .iter()
        .filter(|(t, _)| *t >= a && *t < b)
        .map(|(_, e)| *e)
        .fold(0.0, Real::max)
}

/// SE(3) log with the rotation angle from `2 atan2(‖q_v‖, q_w)`, accurate near zero (the
/// planner's `se3_log` goes through nalgebra's `acos`-based angle, which loses about half the
/// digits of a 1e-6 rad rotation), for finite differences.
pub fn accurate_log(t: &Iso3) -> Vec6 {
    let q = t.rotation.quaternion();
    let (v, w) = (q.imag(), q.w);
    let (v, w) = if w < 0.0 { (-v, -w) } else { (v, w) };
    let n = v.norm();
    let phi = if n < 1e-300 {
        Vec3::zeros()
    } else {
        v * (2.0 * n.atan2(w) / n)
    };
    let rho = planner::math::so3_left_jacobian_inv(&phi) * t.translation.vector;
    Vec6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z)
}

/// SE(3) exponential by the series of the 4×4 matrix (an independent, full-precision
/// computation for finite differences: the planner's closed form loses digits for rotations
/// just above its small-angle switch).
pub fn accurate_exp(xi: &Vec6) -> Iso3 {
    let mut x = nalgebra::Matrix4::<Real>::zeros();
    x.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&planner::math::skew(&Vec3::new(xi[3], xi[4], xi[5])));
    x.fixed_view_mut::<3, 1>(0, 3)
        .copy_from(&Vec3::new(xi[0], xi[1], xi[2]));
    let mut term = nalgebra::Matrix4::<Real>::identity();
    let mut sum = term;
    for k in 1..80 {
        term = term * x / k as Real;
        sum += term;
    }
    let r = nalgebra::Rotation3::from_matrix(&sum.fixed_view::<3, 3>(0, 0).into_owned());
    Iso3::from_parts(
        nalgebra::Translation3::from(sum.fixed_view::<3, 1>(0, 3).into_owned()),
        nalgebra::UnitQuaternion::from_rotation_matrix(&r),
    )
}

//! The simulated sensors: the front camera with an AprilTag detector, and the body-frame
//! velocity odometry. Both use the planner's camera model and SE(3) maths, nothing of their own.
//!
//! Camera (frames at `[uav] camera_rate_hz`, `t_i = i / rate`):
//!
//! ```text
//! in view     planner::detect::visibility with the world's 3D line of sight (World::visibility):
//!             DoV, facing, every corner in front and inside [0, W) × [0, H), occlusion;
//!             threshold: smallest projected side > [uav] sl_min_px (the planner's rule)
//!             logistic:  the side cut is replaced by a draw with
//!                        P(side) = 1 / (1 + exp(−(side − L50) / w))   (DESIGN.md, AprilTag 3)
//! dropout     a detected tag is dropped with probability [flight] dropout_prob (per tag, frame)
//! pixels      g_k = the projection of corner k (CameraRig, Eq. 6-7) + n_k,
//!             n_k ~ N(0, σ² 1),  σ = sigma_px + sigma_px_per_m · ‖c_cam − c_tag‖
//! outliers    with probability [flight] outlier_prob per corner, n_k ~ U(−outlier_px, outlier_px)²
//!             instead; corners may then fall outside the image (a detector's wrong corner)
//! missing     [flight] missing_tags are not on site: they are neither in the world nor the map
//! ```
//!
//! Odometry (`[uav] odometry_rate_hz`, `t_k = k / rate` for `k = 0 … ⌊T · rate⌋`):
//!
//! ```text
//! true twist  [v; ω]_k = se3_log(T_wv(t_k)⁻¹ T_wv(t_{k+1})) / Δt      (vehicle frame, Δt = 1/rate)
//!             so T_wv(t_{k+1}) = T_wv(t_k) exp(Δt [v; ω]^): zero-order-hold dead reckoning
//!             T_vw(k+1) = exp(−Δt [v; ω]^) T_vw(k) reproduces the ground truth at every t_k
//! measured    v_m = (1 + odometry_scale_error) v + odometry_bias_mps + σ_v n,   σ_v = odometry_sigma_mps
//!             ω_m = ω + [0, 0, odometry_bias_yaw_radps] + σ_ω n,               σ_ω = odometry_sigma_radps
//!             n ~ N(0, 1) per component
//! defaults    5 Hz, σ_v = 0.03 m/s, σ_ω = 0.01 rad/s, no bias, no scale error ([uav], Bebop 2)
//! ```
//!
//! Randomness: one ChaCha8 generator seeded with the flight's seed, split into independent
//! streams (ChaCha's 64-bit stream number), one per kind of draw ([`Stream`]); within a stream
//! every (frame, tag id) or odometry sample owns a fixed block of the key stream (its word
//! position). So a draw depends only on (seed, stream, frame, tag) and never on what other
//! settings consumed: odometry noise does not change when the detection model changes, and a
//! tag's corner noise does not change when another tag goes missing.

use planner::camera::{CameraRig, CornerNoise, TagGeometry};
use planner::detect::{DetectionLimits, Visibility};
use planner::math::{se3_log, Iso3, Real, Vec2, Vec3};
use planner::scenario::{DetectionModel, Scenario};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::flight::{CameraFrame, Odometry, SensorNoise, TagDetection};
use crate::trajectory::Path;
use crate::world::World;

/// 32-bit words of the key stream owned by one slot (one tag in one frame, one odometry
/// sample): 2⁸ = 256 words, far more than the ≤ 16 normal draws of a slot use.
const SLOT_WORD_BITS: u32 = 8;

/// The independent random streams of a flight.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum Stream {
    /// Detection draws: the logistic model's and the dropout's uniforms.
    Detection = 1,
    /// Gaussian corner noise.
    CornerNoise = 2,
    /// Outlier draws.
    Outliers = 3,
    /// Odometry noise.
    Odometry = 4,
}

/// Seeded random streams with random access by slot.
#[derive(Clone, Debug)]
pub struct NoiseStreams {
    base: ChaCha8Rng,
}

impl NoiseStreams {
    /// The streams of seed `seed`.
    pub fn new(seed: u64) -> NoiseStreams {
        NoiseStreams {
            base: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// The generator of `slot` in `stream`, positioned at the start of the slot's block.
    pub fn rng(&self, stream: Stream, slot: u128) -> ChaCha8Rng {
        let mut r = self.base.clone();
        r.set_stream(stream as u64);
        r.set_word_pos(slot << SLOT_WORD_BITS);
        r
    }
}

/// The slot of tag `tag_id` in frame `frame`.
pub fn frame_tag_slot(frame: u64, tag_id: u32) -> u128 {
    (u128::from(frame) << 32) | u128::from(tag_id)
}

/// The camera and its detector.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraSensor {
    /// Intrinsics and `T_cv`.
    pub rig: CameraRig,
    /// Frame rate, Hz.
    pub rate_hz: Real,
    /// Depth of view, metres.
    pub dov_m: Real,
    /// SL_min of the threshold model, pixels.
    pub sl_min_px: Real,
    /// Detection model.
    pub model: DetectionModel,
    /// L50 of the logistic model, pixels.
    pub logistic_l50_px: Real,
    /// Width of the logistic model, pixels.
    pub logistic_width_px: Real,
    /// Corner noise per coordinate, pixels (0 gives exact corners here; a scenario's
    /// `[uav] sigma_px` must be positive, since the filter's corner covariance is built from it).
    pub sigma_px: Real,
    /// Extra corner noise per metre of distance, pixels/m.
    pub sigma_px_per_m: Real,
    /// Probability that a detected tag is dropped in a frame.
    pub dropout_prob: Real,
    /// Probability that a corner is an outlier.
    pub outlier_prob: Real,
    /// Half-width of an outlier's uniform offset, pixels.
    pub outlier_px: Real,
}

impl CameraSensor {
    /// From `[uav]` and `[flight]`, whose numbers [`Scenario::load`] has checked.
    pub fn from_scenario(s: &Scenario) -> CameraSensor {
        let (u, f) = (&s.uav, &s.flight);
        CameraSensor {
            rig: u.camera_rig(),
            rate_hz: u.camera_rate_hz,
            dov_m: u.dov_m,
            sl_min_px: u.sl_min_px,
            model: f.detection,
            logistic_l50_px: f.logistic_l50_px,
            logistic_width_px: f.logistic_width_px,
            sigma_px: u.sigma_px,
            sigma_px_per_m: u.sigma_px_per_m,
            dropout_prob: f.dropout_prob,
            outlier_prob: f.outlier_prob,
            outlier_px: f.outlier_px,
        }
    }

    /// The limits of the geometric checks: the planner's for `threshold`; for `logistic` the
    /// side cut is left to [`CameraSensor::detection_probability`] (any positive side passes).
    pub fn geometric_limits(&self) -> DetectionLimits {
        match self.model {
            DetectionModel::Threshold => DetectionLimits {
                dov_m: self.dov_m,
                sl_min_px: self.sl_min_px,
            },
            DetectionModel::Logistic => DetectionLimits {
                dov_m: self.dov_m,
                sl_min_px: 0.0,
            },
        }
    }

    /// Probability that a tag in view with smallest projected side `min_side_px` is detected.
    pub fn detection_probability(&self, min_side_px: Real) -> Real {
        match self.model {
            DetectionModel::Threshold => {
                if min_side_px > self.sl_min_px {
                    1.0
                } else {
                    0.0
                }
            }
            DetectionModel::Logistic => {
                1.0 / (1.0 + (-(min_side_px - self.logistic_l50_px) / self.logistic_width_px).exp())
            }
        }
    }

    /// Corner noise per coordinate for a tag `distance_m` from the camera, pixels.
    pub fn sigma_at(&self, distance_m: Real) -> Real {
        CornerNoise {
            sigma_px: self.sigma_px,
            sigma_px_per_m: self.sigma_px_per_m,
        }
        .sigma_at(distance_m)
    }

    /// The frame times over a flight of `duration_s`: `(i, i / rate)` for `i = 0 … ⌊T · rate⌋`.
    pub fn frame_times(&self, duration_s: Real) -> impl Iterator<Item = (u64, Real)> + '_ {
        let n = (duration_s * self.rate_hz + 1e-9).floor() as u64;
        (0..=n).map(move |i| (i, i as Real / self.rate_hz))
    }

    /// What the detector reports for `tag` (id `tag_id`) in frame `frame` at
    /// `vehicle_from_world`: the noisy corners, or `None` when it is not detected.
    pub fn detect_tag(
        &self,
        world: &World,
        streams: &NoiseStreams,
        frame: u64,
        vehicle_from_world: &Iso3,
        tag_id: u32,
        tag: &TagGeometry,
    ) -> Option<[Vec2; 4]> {
        let Visibility::Detected {
            corners_px,
            min_side_px,
        } = world.visibility(&self.rig, &self.geometric_limits(), vehicle_from_world, tag)
        else {
            return None;
        };
        let slot = frame_tag_slot(frame, tag_id);
        let mut draws = streams.rng(Stream::Detection, slot);
        let u_detect: Real = draws.random();
        let u_drop: Real = draws.random();
        if u_detect >= self.detection_probability(min_side_px) || u_drop < self.dropout_prob {
            return None;
        }
        let distance_m = (self.rig.center_in_world(vehicle_from_world) - tag.center).norm();
        let sigma = self.sigma_at(distance_m);
        let mut noise = streams.rng(Stream::CornerNoise, slot);
        let mut outliers = streams.rng(Stream::Outliers, slot);
        let mut out = corners_px;
        for corner in out.iter_mut() {
            let gaussian = Vec2::new(
                noise.sample::<Real, _>(StandardNormal),
                noise.sample::<Real, _>(StandardNormal),
            ) * sigma;
            let (u_out, a, b): (Real, Real, Real) =
                (outliers.random(), outliers.random(), outliers.random());
            *corner += if u_out < self.outlier_prob {
                Vec2::new(2.0 * a - 1.0, 2.0 * b - 1.0) * self.outlier_px
            } else {
                gaussian
            };
        }
        Some(out)
    }

    /// One camera frame: every tag of the world the detector reports, in plan order.
    pub fn frame(
        &self,
        world: &World,
        streams: &NoiseStreams,
        frame: u64,
        t_s: Real,
        world_from_vehicle: &Iso3,
    ) -> CameraFrame {
        let vehicle_from_world = world_from_vehicle.inverse();
        let detections = world
            .tags()
            .iter()
            .filter_map(|t| {
                self.detect_tag(
                    world,
                    streams,
                    frame,
                    &vehicle_from_world,
                    t.tag_id,
                    &t.geometry,
                )
                .map(|corners_px| TagDetection {
                    tag_id: t.tag_id,
                    corners_px,
                })
            })
            .collect();
        CameraFrame { t_s, detections }
    }
}

/// The body-frame velocity odometry.
#[derive(Clone, Debug, PartialEq)]
pub struct OdometrySensor {
    /// Rate, Hz.
    pub rate_hz: Real,
    /// White noise per linear component, m/s (0: exact).
    pub sigma_mps: Real,
    /// White noise per angular component, rad/s (0: exact).
    pub sigma_radps: Real,
    /// Constant bias of the linear velocity, vehicle frame, m/s.
    pub bias_mps: Vec3,
    /// Constant bias of the yaw rate, rad/s.
    pub bias_yaw_radps: Real,
    /// Scale error of the linear velocity (measured = (1 + scale) · true).
    pub scale_error: Real,
}

impl OdometrySensor {
    /// From `[uav]`, whose numbers [`Scenario::load`] has checked.
    pub fn from_scenario(s: &Scenario) -> OdometrySensor {
        let u = &s.uav;
        let b = u.odometry_bias_mps;
        OdometrySensor {
            rate_hz: u.odometry_rate_hz,
            sigma_mps: u.odometry_sigma_mps,
            sigma_radps: u.odometry_sigma_radps,
            bias_mps: Vec3::new(b[0], b[1], b[2]),
            bias_yaw_radps: u.odometry_bias_yaw_radps,
            scale_error: u.odometry_scale_error,
        }
    }

    /// The true body twist `[v; ω]` carrying `path` from `t0_s` to `t1_s` (module doc).
    pub fn true_twist(path: &Path, t0_s: Real, t1_s: Real) -> (Vec3, Vec3) {
        let a = path.world_from_vehicle_at(t0_s);
        let b = path.world_from_vehicle_at(t1_s);
        let xi = se3_log(&(a.inverse() * b)) / (t1_s - t0_s);
        (
            Vec3::new(xi[0], xi[1], xi[2]),
            Vec3::new(xi[3], xi[4], xi[5]),
        )
    }

    /// The odometry of a whole flight along `path`.
    pub fn measure(&self, path: &Path, streams: &NoiseStreams) -> Vec<Odometry> {
        let n = (path.duration_s * self.rate_hz + 1e-9).floor() as u64;
        (0..=n)
            .map(|k| {
                let t_s = k as Real / self.rate_hz;
                let (v, w) = Self::true_twist(path, t_s, (k + 1) as Real / self.rate_hz);
                let mut rng = streams.rng(Stream::Odometry, u128::from(k));
                let mut normal3 = || {
                    Vec3::new(
                        rng.sample(StandardNormal),
                        rng.sample(StandardNormal),
                        rng.sample(StandardNormal),
                    )
                };
                let linear_mps =
                    v * (1.0 + self.scale_error) + self.bias_mps + normal3() * self.sigma_mps;
                let angular_radps =
                    w + Vec3::new(0.0, 0.0, self.bias_yaw_radps) + normal3() * self.sigma_radps;
                Odometry {
                    t_s,
                    linear_mps,
                    angular_radps,
                }
            })
            .collect()
    }
}

/// The noise a flight's sensors were made with (for the estimator).
pub fn sensor_noise(camera: &CameraSensor, odometry: &OdometrySensor) -> SensorNoise {
    SensorNoise {
        sigma_px: camera.sigma_px,
        sigma_px_per_m: camera.sigma_px_per_m,
        odometry_sigma_mps: odometry.sigma_mps,
        odometry_sigma_radps: odometry.sigma_radps,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_are_reproducible_and_distinct() {
        let s = NoiseStreams::new(7);
        let draw = |stream, slot| -> Real { s.rng(stream, slot).random() };
        assert_eq!(draw(Stream::CornerNoise, 5), draw(Stream::CornerNoise, 5));
        assert_ne!(draw(Stream::CornerNoise, 5), draw(Stream::CornerNoise, 6));
        assert_ne!(draw(Stream::CornerNoise, 5), draw(Stream::Odometry, 5));
        assert_ne!(frame_tag_slot(1, 0), frame_tag_slot(0, 1));
    }

    #[test]
    fn logistic_is_half_at_l50() {
        let s = Scenario::sample_unit(&["flight.detection=logistic".into()]).unwrap();
        let c = CameraSensor::from_scenario(&s);
        assert!((c.detection_probability(c.logistic_l50_px) - 0.5).abs() < 1e-12);
        assert!(c.detection_probability(30.0) > 0.999);
        assert!(c.detection_probability(5.0) < 0.01);
        assert_eq!(c.geometric_limits().sl_min_px, 0.0);
    }
}

//! The parameter sections of a scenario (`[tags]`, `[planning]`, `[uav]`, `[cost]`, `[ga]`,
//! `[flight]`): each as written in TOML, with the paper's defaults (Table 2, Table 3, DESIGN.md),
//! and each echoed verbatim into the plan file so a result names every parameter it used.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::camera::{CameraRig, CornerNoise, Pinhole};
use crate::math::{Real, Vec3};

/// `[tags]`: the tags that may be installed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TagParams {
    /// Available side lengths, metres (gene value `k` means `sizes_m[k-1]`).
    pub sizes_m: Vec<Real>,
    /// Accessibility α_i of each size, Eq. 18 (1.0 = the reference tag); one per size.
    pub accessibility: Vec<Real>,
    /// Installation heights of tag centres, metres.
    pub heights_m: Vec<Real>,
    /// Most tags installed in one phase.
    pub max_per_phase: usize,
    /// Placement discretization resolution, metres (Table 2).
    pub spacing_m: Real,
    /// First AprilTag id (tag36h11) handed out; ids follow location order.
    pub first_tag_id: u32,
}

impl Default for TagParams {
    fn default() -> Self {
        TagParams {
            sizes_m: vec![0.165],
            accessibility: vec![1.0],
            heights_m: vec![1.5],
            max_per_phase: 32,
            spacing_m: 0.3,
            first_tag_id: 0,
        }
    }
}

/// `[planning]`: the discretization of the navigable space (Table 2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanningParams {
    /// Flight altitudes, metres (one 2D slice each).
    pub altitudes_m: Vec<Real>,
    /// Grid cell side, metres.
    pub cell_m: Real,
    /// Yaw discretization step, degrees.
    pub yaw_step_deg: Real,
}

impl Default for PlanningParams {
    fn default() -> Self {
        PlanningParams {
            altitudes_m: vec![1.5],
            cell_m: 0.5,
            yaw_step_deg: 20.0,
        }
    }
}

impl PlanningParams {
    /// The yaws `θ_k = k·Δθ`, k = 0 … 360°/Δθ − 1, radians.
    pub fn yaws_rad(&self) -> Vec<Real> {
        let n = (360.0 / self.yaw_step_deg + 1e-9).floor() as usize;
        (0..n)
            .map(|k| (k as Real * self.yaw_step_deg).to_radians())
            .collect()
    }
}

/// How the sim decides that a tag in view is detected.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DetectionModel {
    /// The planner's rule: detected iff the smallest projected side exceeds `sl_min_px`.
    Threshold,
    /// The AprilTag 3 measurement (DESIGN.md): `P = 1/(1+exp(−(side − l50_px)/width_px))`.
    Logistic,
}

/// `[uav]`: the vehicle, its camera and its sensors (Parrot Bebop 2 defaults, DESIGN.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UavParams {
    /// Intrinsics: focal length u, pixels.
    pub fu_px: Real,
    /// Intrinsics: focal length v, pixels.
    pub fv_px: Real,
    /// Principal point u, pixels.
    pub cu_px: Real,
    /// Principal point v, pixels.
    pub cv_px: Real,
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Camera centre in the vehicle frame (x forward, y left, z up), metres.
    #[serde(deserialize_with = "super::fixed::array")]
    pub camera_offset_m: [Real; 3],
    /// Camera tilt below the horizon, degrees.
    pub camera_tilt_deg: Real,
    /// Camera frame rate, Hz.
    pub camera_rate_hz: Real,
    /// Depth of view, metres (Table 2).
    pub dov_m: Real,
    /// Minimum projected tag side for detection, pixels.
    pub sl_min_px: Real,
    /// Corner noise, standard deviation per pixel coordinate.
    pub sigma_px: Real,
    /// Extra corner noise per metre of distance (σ = sigma_px + sigma_px_per_m · d, d from the
    /// camera centre to the tag centre; the planner's FIMs use it as the sim and filter do).
    pub sigma_px_per_m: Real,
    /// Odometry (body-frame velocity) rate, Hz.
    pub odometry_rate_hz: Real,
    /// Odometry white noise on each linear velocity component, m/s.
    pub odometry_sigma_mps: Real,
    /// Odometry white noise on each angular velocity component, rad/s.
    pub odometry_sigma_radps: Real,
    /// Constant bias on each linear velocity component, m/s (x, y, z).
    #[serde(deserialize_with = "super::fixed::array")]
    pub odometry_bias_mps: [Real; 3],
    /// Constant bias on the yaw rate, rad/s.
    pub odometry_bias_yaw_radps: Real,
    /// Scale error of the linear velocity (measured = (1 + scale) · true).
    pub odometry_scale_error: Real,
    /// Collision box of the vehicle (length x, width y, height z), metres.
    #[serde(deserialize_with = "super::fixed::array")]
    pub body_size_m: [Real; 3],
}

impl Default for UavParams {
    fn default() -> Self {
        let p = Pinhole::BEBOP2;
        UavParams {
            fu_px: p.fu_px,
            fv_px: p.fv_px,
            cu_px: p.cu_px,
            cv_px: p.cv_px,
            width_px: p.width_px,
            height_px: p.height_px,
            camera_offset_m: [0.10, 0.0, 0.0],
            camera_tilt_deg: 0.0,
            camera_rate_hz: 30.0,
            dov_m: 8.0,
            sl_min_px: 20.0,
            sigma_px: 1.0,
            sigma_px_per_m: 0.0,
            odometry_rate_hz: 5.0,
            odometry_sigma_mps: 0.03,
            odometry_sigma_radps: 0.01,
            odometry_bias_mps: [0.0, 0.0, 0.0],
            odometry_bias_yaw_radps: 0.0,
            odometry_scale_error: 0.0,
            body_size_m: [0.33, 0.38, 0.09],
        }
    }
}

impl UavParams {
    /// The pinhole intrinsics.
    pub fn pinhole(&self) -> Pinhole {
        Pinhole {
            fu_px: self.fu_px,
            fv_px: self.fv_px,
            cu_px: self.cu_px,
            cv_px: self.cv_px,
            width_px: self.width_px,
            height_px: self.height_px,
        }
    }

    /// The corner noise of the measurement model.
    pub fn corner_noise(&self) -> CornerNoise {
        CornerNoise {
            sigma_px: self.sigma_px,
            sigma_px_per_m: self.sigma_px_per_m,
        }
    }

    /// The camera rig: intrinsics and `T_cv`.
    pub fn camera_rig(&self) -> CameraRig {
        let o = self.camera_offset_m;
        CameraRig::forward(
            self.pinhole(),
            Vec3::new(o[0], o[1], o[2]),
            self.camera_tilt_deg.to_radians(),
        )
    }
}

/// `[cost]`: the installation cost of Eq. 18-19. Defaults: Table 3, "with cost".
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostParams {
    /// Whether the cost enters the fitness (`false`: J = 0, only `max_per_phase` limits tags).
    pub enabled: bool,
    /// S_min: the normalized utility a tag is expected to add to P_c of the cells (Eq. 19).
    pub s_min: Real,
    /// P_c: the share of the cells (Eq. 19).
    pub p_c: Real,
    /// λ_rmv, relative weight of removals (Eq. 18), in (0, 1].
    pub lambda_rmv: Real,
    /// λ_rpl, relative weight of replacements (Eq. 18), in [0, 1].
    pub lambda_rpl: Real,
    /// k: a tag kept this many phases in a row must be replaced (0 = never).
    pub replace_every: usize,
}

impl Default for CostParams {
    fn default() -> Self {
        CostParams {
            enabled: true,
            s_min: 0.06,
            p_c: 0.02,
            lambda_rmv: 0.1,
            lambda_rpl: 0.0,
            replace_every: 0,
        }
    }
}

/// `[ga]`: the GA engine (Table 2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GaParams {
    /// Population size.
    pub population: usize,
    /// Maximum number of iterations (generations).
    pub iterations: usize,
    /// Expected number of flipped genes per child (flip mutation).
    pub mutation_genes: Real,
    /// Probability that a selected pair is crossed over (single point); else the child is a
    /// copy of its first parent.
    pub crossover_prob: Real,
    /// Stop when the best fitness has not improved for this many iterations (0 = never;
    /// default 500, a tenth of the iteration limit: our documented stagnation rule).
    pub stall_iterations: usize,
    /// Seed of the GA's random stream.
    pub seed: u64,
}

impl Default for GaParams {
    fn default() -> Self {
        GaParams {
            population: 50,
            iterations: 5000,
            mutation_genes: 1.0,
            crossover_prob: 0.9,
            stall_iterations: 500,
            seed: 1,
        }
    }
}

/// `[flight]`: the sim's trajectories (Figure 9) and its detection and fault models.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlightParams {
    /// Flight altitude, metres (default: the first planning altitude).
    pub altitude_m: Option<Real>,
    /// Loop corners in plan view, metres, flown in every phase (default: the phase's
    /// `phase_waypoints`, else the first active ROI's bounding box shrunk by `margin_m`).
    #[serde(deserialize_with = "super::fixed::option_points")]
    pub waypoints: Option<Vec<[Real; 2]>>,
    /// Loop corners of single phases, by phase name, for sites whose rooms and partitions no
    /// one loop clears in every phase; `waypoints`, when given, overrides them.
    #[serde(deserialize_with = "super::fixed::points_by_name")]
    pub phase_waypoints: BTreeMap<String, Vec<[Real; 2]>>,
    /// Clearance from the loop to the ROI boundary when the loop is derived, metres.
    pub margin_m: Real,
    /// Cruise speed, m/s.
    pub speed_mps: Real,
    /// Acceleration limit, m/s².
    pub accel_mps2: Real,
    /// Yaw rate limit for turns in place, degrees per second.
    pub yaw_rate_dps: Real,
    /// Continuous yaw rate of SPN, degrees per second.
    pub spin_rate_dps: Real,
    /// Hover at the start and at the end, seconds.
    pub hover_s: Real,
    /// Ground-truth sample rate, Hz (≥ 100; default 120, a multiple of the 30 Hz camera, so
    /// that every frame time is a ground-truth stamp and scoring needs no interpolation).
    pub ground_truth_rate_hz: Real,
    /// Detection model: `threshold` (the planner's rule) or `logistic` (AprilTag 3).
    pub detection: DetectionModel,
    /// L50 of the logistic model, pixels.
    pub logistic_l50_px: Real,
    /// Width of the logistic model, pixels.
    pub logistic_width_px: Real,
    /// Probability that a detectable tag is dropped in a frame.
    pub dropout_prob: Real,
    /// Probability that a detected corner is an outlier.
    pub outlier_prob: Real,
    /// Spread of an outlier corner, pixels (uniform in ±this).
    pub outlier_px: Real,
    /// AprilTag ids of the plan that are missing on site.
    pub missing_tags: Vec<u32>,
}

impl Default for FlightParams {
    fn default() -> Self {
        FlightParams {
            altitude_m: None,
            waypoints: None,
            phase_waypoints: BTreeMap::new(),
            margin_m: 0.75,
            speed_mps: 0.5,
            accel_mps2: 0.5,
            yaw_rate_dps: 45.0,
            spin_rate_dps: 30.0,
            hover_s: 2.0,
            ground_truth_rate_hz: 120.0,
            detection: DetectionModel::Threshold,
            logistic_l50_px: 13.4,
            logistic_width_px: 1.3,
            dropout_prob: 0.0,
            outlier_prob: 0.0,
            outlier_px: 30.0,
            missing_tags: Vec::new(),
        }
    }
}

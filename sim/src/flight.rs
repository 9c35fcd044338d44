//! A simulated flight in memory: what the sim produces, what the MCAP recording holds, and
//! what the EKF in `eval` consumes.
//!
//! ```text
//! ground truth   world_from_vehicle(t)            (the pose T_vw is its inverse), ≥ 100 Hz
//! odometry       [v; ω] in the vehicle frame, the constant body twist that carries the true
//!                pose from t_k to t_{k+1} (T_wv(t_{k+1}) = T_wv(t_k) exp(Δt [v; ω]^)), plus
//!                noise, bias and scale error; stamped at t_k (zero-order hold until t_{k+1})
//! detections     per camera frame, each tag's id and four corner pixels
//!                (bottom-left, bottom-right, top-right, top-left), with pixel noise
//! ```
//!
//! Kinematics (DESIGN.md): `Ṫ_vw = ϖ^ T_vw`, `ϖ = −[v; ω]`, so the EKF's prediction is
//! `T_vw(k+1) = exp(−Δt [v; ω]^) T_vw(k)`.

use planner::camera::{CameraRig, CornerNoise};
use planner::math::{Iso3, Real, Vec2, Vec3};
use serde::{Deserialize, Serialize};

/// The three trajectories of Figure 9.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Trajectory {
    /// Crab walk: camera sideways towards the wall being passed; 90° turns in place.
    Cwk,
    /// Look straight ahead: camera along the direction of travel; 90° turns in place.
    Lsa,
    /// Spinning: the same loop while yawing continuously.
    Spn,
}

impl Trajectory {
    /// All three, in the paper's order.
    pub const ALL: [Trajectory; 3] = [Trajectory::Cwk, Trajectory::Lsa, Trajectory::Spn];

    /// Upper-case short name (CWK, LSA, SPN).
    pub fn label(&self) -> &'static str {
        match self {
            Trajectory::Cwk => "CWK",
            Trajectory::Lsa => "LSA",
            Trajectory::Spn => "SPN",
        }
    }

    /// Lower-case id (cwk, lsa, spn): as in JSON, on the command line and in file names.
    pub fn id(&self) -> &'static str {
        match self {
            Trajectory::Cwk => "cwk",
            Trajectory::Lsa => "lsa",
            Trajectory::Spn => "spn",
        }
    }
}

impl std::str::FromStr for Trajectory {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let s_lower = s.to_ascii_lowercase();
        Trajectory::ALL
            .into_iter()
            .find(|t| t.id() == s_lower)
            .ok_or_else(|| format!("unknown trajectory `{s}`: use cwk, lsa or spn"))
    }
}

/// One ground-truth sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    /// Time since the start of the flight, seconds.
    pub t_s: Real,
    /// The true pose, `world_from_vehicle` (T_vw⁻¹).
    pub world_from_vehicle: Iso3,
}

/// One odometry sample: body-frame velocities.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Time, seconds.
    pub t_s: Real,
    /// Linear velocity of the vehicle origin in the vehicle frame, m/s.
    pub linear_mps: Vec3,
    /// Angular velocity in the vehicle frame, rad/s.
    pub angular_radps: Vec3,
}

/// One detected tag in one frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TagDetection {
    /// AprilTag id.
    pub tag_id: u32,
    /// Corner pixels: bottom-left, bottom-right, top-right, top-left.
    pub corners_px: [Vec2; 4],
}

/// One camera frame and what was detected in it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraFrame {
    /// Time, seconds.
    pub t_s: Real,
    /// Detections (possibly none).
    pub detections: Vec<TagDetection>,
}

/// A tag of the map the vehicle localizes against.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapTag {
    /// AprilTag id.
    pub tag_id: u32,
    /// Location key in the plan.
    pub location: String,
    /// Centre, world frame, metres.
    pub center: [Real; 3],
    /// Outward unit normal.
    pub normal: [Real; 3],
    /// Side, metres.
    pub size_m: Real,
}

/// The sensor noise the flight was made with, for the estimator's noise model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorNoise {
    /// Corner noise per pixel coordinate, pixels.
    pub sigma_px: Real,
    /// Extra corner noise per metre of distance, pixels/m.
    pub sigma_px_per_m: Real,
    /// Linear velocity white noise, m/s per component.
    pub odometry_sigma_mps: Real,
    /// Angular velocity white noise, rad/s per component.
    pub odometry_sigma_radps: Real,
}

impl SensorNoise {
    /// The corner noise of the measurement model (the planner's `CornerNoise`).
    pub fn corner_noise(&self) -> CornerNoise {
        CornerNoise {
            sigma_px: self.sigma_px,
            sigma_px_per_m: self.sigma_px_per_m,
        }
    }
}

/// Identity and parameters of a flight (stored as MCAP metadata).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlightInfo {
    /// Scenario name.
    pub scenario: String,
    /// SHA-256 of the scenario text.
    pub scenario_sha256: String,
    /// Phase flown.
    pub phase: String,
    /// Trajectory.
    pub trajectory: Trajectory,
    /// Seed of the noise.
    pub seed: u64,
    /// Flight altitude, metres.
    pub altitude_m: Real,
    /// Metric and optimizer of the plan, as `metric/optimizer` (free text).
    pub plan: String,
    /// All `[uav]` and `[flight]` parameters, as JSON.
    pub parameters_json: String,
}

/// A whole flight.
#[derive(Clone, Debug, PartialEq)]
pub struct Flight {
    /// Identity and parameters.
    pub info: FlightInfo,
    /// The camera (intrinsics and T_cv).
    pub camera: CameraRig,
    /// Camera frame rate, Hz.
    pub camera_rate_hz: Real,
    /// Noise the sensors were simulated with.
    pub noise: SensorNoise,
    /// The tags on site (the plan's tags of the phase, less any missing).
    pub tag_map: Vec<MapTag>,
    /// Ground truth, in time order; the first sample is the known start pose.
    pub ground_truth: Vec<GroundTruth>,
    /// Odometry, in time order.
    pub odometry: Vec<Odometry>,
    /// Camera frames, in time order.
    pub frames: Vec<CameraFrame>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trajectory_id_is_its_json_name_and_parses_back() {
        for t in Trajectory::ALL {
            assert_eq!(
                serde_json::to_string(&t).unwrap(),
                format!("\"{}\"", t.id())
            );
            assert_eq!(t.id().parse::<Trajectory>(), Ok(t));
            assert_eq!(t.label().parse::<Trajectory>(), Ok(t));
        }
        assert!("cw".parse::<Trajectory>().is_err());
    }
}

//! The estimator's output: what the EKF produces, what is scored, written to MCAP and TUM, and
//! logged to Rerun.

use planner::math::{Iso3, Mat6, Real};

/// The filter's state after processing everything up to `t_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimateSample {
    /// Time, seconds since the start of the flight.
    pub t_s: Real,
    /// Estimated pose as `world_from_vehicle` (the state T_vw is its inverse).
    pub world_from_vehicle: Iso3,
    /// Covariance of the left perturbation ε = [ρ; φ] of T_vw (vehicle frame), 6×6.
    pub covariance: Mat6,
}

/// Counters of what the filter did with its inputs.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FilterStats {
    /// Odometry samples used for prediction.
    pub predictions: usize,
    /// Camera frames processed.
    pub frames: usize,
    /// Frames with at least one tag detection.
    pub frames_with_detection: usize,
    /// Tag measurements (8-dimensional) fused.
    pub updates: usize,
    /// Tag measurements rejected by the χ² gate.
    pub rejected_outliers: usize,
    /// Tag measurements skipped as unusable (unknown tag id, corner behind the camera,
    /// non-finite values, singular innovation covariance).
    pub skipped: usize,
    /// Odometry samples skipped as unusable (non-finite values); the previous twist is held.
    #[serde(default)]
    pub skipped_odometry: usize,
    /// Re-initializations by PnP after the gate had rejected every tag of several consecutive
    /// frames (the estimate had drifted beyond its covariance).
    #[serde(default)]
    pub reinitializations: usize,
}

/// A whole estimated trajectory: one sample per camera frame (after its correction).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Estimate {
    /// Samples in time order.
    pub samples: Vec<EstimateSample>,
    /// Counters.
    pub stats: FilterStats,
}

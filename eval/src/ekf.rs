//! The on-manifold SE(3) extended Kalman filter of the paper's Background section (Eq. 1-2):
//! odometry prediction, tag-corner correction, left perturbations after Barfoot (State
//! Estimation for Robotics, §7.3.4 and §9.2).
//!
//! # State and conventions (DESIGN.md)
//!
//! ```text
//! state          T̄ = T_vw = vehicle_from_world ∈ SE(3),  covariance P (6×6)
//! perturbation   T_vw = exp(ε^) T̄,  ε = [ρ; φ] ~ N(0, P)     (translation first, left)
//! kinematics     Ṫ_vw = ϖ^ T_vw,  ϖ = −[v; ω]                (v, ω: body-frame velocities)
//! ```
//!
//! # Prediction (Eq. 1), zero-order hold on the odometry
//!
//! An odometry sample `[v; ω]` is held until the next one (the sim's odometry is the constant
//! twist that carries the true pose from `t_k` to `t_{k+1}`); the filter steps to every odometry
//! time and every camera-frame time with the held twist `ϖ̄ = −[v; ω]`:
//!
//! ```text
//! Ξ      = exp(Δt ϖ̄^),   T̄ ← Ξ T̄
//! ε'     ≈ Ad(Ξ) ε + Δt J_l(Δt ϖ̄) w                   (w: the error of the held twist)
//! F      = Ad(Ξ),   L = Δt J_l(Δt ϖ̄)                   (motion_jacobians)
//! ```
//!
//! `J_l` is the left Jacobian of SE(3), `exp((ξ + δ)^) ≈ exp((J_l(ξ) δ)^) exp(ξ^)`. The error
//! `w` of one sample is a single draw, the same for the whole hold (not white noise), so the
//! filter carries it with the pose until the next sample, as the augmented error `[ε; w]`:
//!
//! ```text
//! cov [ε; w] = [P  C; Cᵀ  W]
//! new sample     ϖ̄ = −[v; ω],   C = 0,   W = κ_Q Σ_ϖ,   Σ_ϖ = diag(σ_v² 1₃, σ_ω² 1₃)
//! propagate Δt   P ← F P Fᵀ + F C Lᵀ + L Cᵀ Fᵀ + L W Lᵀ,   C ← F C + L W,   W ← W
//! ```
//!
//! which is exact for a held error however the hold is split into steps (`F`, `L` compose:
//! `L_{a+b} = L_b + Ad(Ξ_b) L_a`). The state
//! the filter reports is still `T̄` with the 6×6 `P`; `C` and `W` are internal. `κ_Q`
//! ([`EkfConfig::process_noise_inflation`]) scales `Σ_ϖ`, e.g. to cover the sim's odometry bias
//! and scale error, which the filter does not model. [`Ekf::predict`] is one sample held for
//! `Δt`: `P ← F P Fᵀ + L κ_Q Σ_ϖ Lᵀ`.
//!
//! The true motion is smooth, not a constant twist: between two samples it departs from the
//! held twist by up to `|a| τ²/8` (for an acceleration `a` over the hold `τ`: 2.5 mm at
//! 0.5 m/s², 7.8 mrad at the sim's yaw acceleration of 1.57 rad/s², far more than a tag's
//! error). Manoeuvre noise covers it, from the change of the twist between samples:
//!
//! ```text
//! Δ      = ϖ_k − ϖ_{k−1}
//! q_i    = κ_a² Δ_i² (t_k − t_{k−1})   if |Δ_i| > 3 √2 σ_i (more than two samples' noise), else 0
//! P      ← P + Δt J_l diag(q) J_lᵀ    at every step of hold k (white noise on the twist)
//! ```
//!
//! With `κ_a = 1/8` ([`EkfConfig::manoeuvre_noise`]) the added standard deviation over a hold,
//! `κ_a |Δ| τ`, equals that largest departure `|a| τ²/8`.
//!
//! # Correction (Eq. 2, Eq. 6-13)
//!
//! Each detected tag's four corners are one 8-dimensional measurement; the model and its
//! Jacobian are the planner's `CameraRig::measure` (`g` of Eq. 6-7, `G = S Z` of Eq. 9-13), the
//! same function the Fisher information of Eq. 4 uses, so the filter's information gain per
//! tag is exactly the planner's `tag_information`.
//!
//! ```text
//! y      = z − g(T̄)                               (8: u1 v1 … u4 v4, pixels)
//! σ      = σ_px + σ_px/m · ‖c_camera − c_tag‖;   R = κ_R σ² 1₈   (the sim's noise model)
//! S      = G P Gᵀ + R
//! d²     = yᵀ S⁻¹ y;   rejected as an outlier if d² > χ²₈(p_gate)   (p_gate = 0.999: 26.12)
//! H      = [G 0],  K = [K_ε; 0],  K_ε = (P_a Hᵀ S⁻¹)_ε = P Gᵀ S⁻¹,   δ = K_ε y
//! P_a    ← (1 − K H) P_a (1 − K H)ᵀ + K R Kᵀ       (Joseph form: C ← (1 − K_ε G) C, W ← W)
//! T̄      ← exp(δ^) T̄
//! P      ← J_l(δ) P J_l(δ)ᵀ,   C ← J_l(δ) C        (re-expressed about the new mean)
//! ```
//!
//! The last line follows from `exp(ε^) T̄⁻ = exp(ε'^) exp(δ^) T̄⁻ ⇒ ε' ≈ J_l(δ)(ε − δ)`; it is the
//! identity when `δ = 0`. Without odometry noise (`W = 0`, `C = 0`) this is the plain 6-state
//! EKF update `K = P Gᵀ S⁻¹`, `P ← (1 − K G) P (1 − K G)ᵀ + K R Kᵀ`.
//!
//! ## Iterated correction
//!
//! `δ = K_ε y` linearizes `g` once, at the prior mean. After a long stretch without tags the
//! prior is some 15 cm and 1° off, with a covariance of that size, and one linearization there
//! moves the estimate most of the way but not onto the measurement's answer, while `P` shrinks
//! to millimetres: on the large project's CWK loop the NEES on meeting the tags again exceeded
//! 200 in 11 of 12 seeds (in 9 at the first tag after 20 s in the dark), up to 66,000. The
//! correction therefore iterates (the iterated EKF: Gauss-Newton on the MAP cost
//! `½ ξᵀ P⁻¹ ξ + ½ ‖z − g(exp(ξ^) T̄)‖²_R`), in the prior's coordinates `ξ` (`T = exp(ξ^) T̄`),
//! from `ξ_0 = 0`:
//!
//! ```text
//! y_i    = z − g(exp(ξ_i^) T̄),   G_i = G(exp(ξ_i^) T̄) J_l(ξ_i)    (∂g/∂ξ at ξ_i)
//! K_i    = P G_iᵀ (G_i P G_iᵀ + R)⁻¹
//! ξ_{i+1} = K_i (y_i + G_i ξ_i)
//! ```
//!
//! while the last step moved a component by [`UPDATE_CONVERGED_STEP`] or more, at most
//! [`EkfConfig::update_iterations`] times (1 gives the plain update: `ξ_1 = K_0 y_0`). Then `δ = ξ`,
//! and the Joseph form and the reset above take the last `K_i` and `G_i`. The gate and the
//! reported NIS use the prior's innovation `y_0`. With a tight prior the iterates agree with the
//! plain update to second order; the large project's Monte Carlo peak falls from 9,245 to 9.7
//! (tests: the gradient of the MAP cost, by finite differences, vanishes at the result;
//! `tests/integration/end_to_end.rs` runs the large project's flight).
//!
//! The held twist is a *consider* state (Schmidt-Kalman): its error stays in the covariance,
//! so that the pose's covariance accounts for it, but the tags do not correct it (`K_w = 0`;
//! the Joseph form is exact for any gain). Corrected, the held twist would be fitted to how the
//! vehicle moved so far in the hold, and the true motion is not a constant twist: where the
//! acceleration changes within a hold (a turn that starts or a ramp that ends between two
//! samples), the filter then carried a wrong twist with a covariance `W` that the tags had made
//! small, and the seed-averaged NEES of the Monte Carlo test peaked at 73 (CWK) and 221 (LSA)
//! against a band ending at 8.1, with the gate rejecting about twice its nominal share of tags.
//! As a consider state: peaks 30 and 11; the cells of the localizability table moved by −6 to
//! +4 % (median −0.1 %), 42 of 78 down.
//!
//! # Robustness
//!
//! Every covariance is symmetrized and checked by Cholesky. A measurement the filter cannot use
//! (unknown tag id, a corner behind the camera at the estimate, non-finite pixels, a singular
//! innovation covariance, an update that would leave P not positive definite) is skipped and
//! counted; odometry with non-finite values is skipped and counted; nothing is fatal. If every
//! tag of [`EkfConfig::reinit_after_rejected_frames`] consecutive frames is rejected by the
//! gate (the estimate has drifted beyond its covariance, e.g. on biased odometry during a long
//! stretch without tags), the filter re-initializes from a PnP solve of the current frame when
//! that solve fits the corners ([`EkfConfig::reinit_max_rms_sigma`]).
//!
//! # Initialization
//!
//! From the known start pose (`Flight.ground_truth[0]`, the paper's extra tag) with the prior
//! `P0 = diag(σ_r² 1₃, σ_φ² 1₃)` (defaults 1 cm and 0.5°), or from the first frame with a
//! detection by PnP ([`crate::pnp`]), `P0 = κ_0 (Σ Gᵀ R⁻¹ G)⁻¹`.

use std::collections::HashMap;

use nalgebra::{SMatrix, SVector};
use planner::camera::{CameraRig, TagGeometry, TagJacobian};
use planner::math::{
    adjoint, se3_exp, skew, so3_left_jacobian, symmetrize, Iso3, Mat6, Pt3, Real, Vec2, Vec3, Vec6,
};
use serde::{Deserialize, Serialize};
use sim::flight::{Flight, Odometry, SensorNoise};

use crate::estimate::{Estimate, EstimateSample, FilterStats};
use crate::pnp::{self, TagObservation};
use crate::score::chi2_quantile;

/// Degrees of freedom of one tag measurement (four corners × two pixel coordinates).
pub const TAG_MEASUREMENT_DOF: usize = 8;

/// Below this rotation angle [`se3_left_jacobian`] sums the series of `ad(ξ)` instead of the
/// closed form, whose coefficients cancel catastrophically near zero.
pub const LEFT_JACOBIAN_SERIES_BELOW_RAD: Real = 0.1;

/// An iterated correction linearizes again only after a step that moved a component of `ξ` by
/// this much or more (metres or radians). What a new linearization would change is of the
/// order of the last step squared times the model's curvature (about one over the tag's
/// distance): after a step under a millimetre, well under a micrometre. Measured: a tracked
/// pose's corrections linearize again 0.3 times each on average (a 52 s CWK flight past all 81
/// options of the sample unit), and that flight's RMSE lies 2 µm from iterating every update to
/// 10⁻¹⁰; on the large project's flights, with their stretches without tags, 0.7 times.
pub const UPDATE_CONVERGED_STEP: Real = 1e-3;

/// How the filter starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Initialization {
    /// At the known start pose `Flight.ground_truth[0]` with the prior of the config.
    StartPose,
    /// At the PnP pose of the first frame with a usable detection; frames before it produce
    /// no samples. Falls back to nothing else: a flight without detections gives no estimate.
    FirstDetectionPnp,
}

/// Tuning of the filter. `Default` is what the paper's experiments use.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EkfConfig {
    /// How the filter starts.
    pub initialization: Initialization,
    /// Prior standard deviation of each position component at the start pose, metres.
    pub prior_sigma_position_m: Real,
    /// Prior standard deviation of each rotation component at the start pose, radians.
    pub prior_sigma_rotation_rad: Real,
    /// Factor on the odometry noise variances (`κ_Q`, ≥ 0).
    pub process_noise_inflation: Real,
    /// Manoeuvre noise factor `κ_a`: the true twist may deviate from the held sample by
    /// `κ_a |ϖ_k − ϖ_{k−1}|` per component during hold k (white, over the hold's length); 0
    /// turns it off. Covers the true motion's acceleration between 5 Hz samples.
    pub manoeuvre_noise: Real,
    /// Factor on the corner-noise variance (`κ_R`, > 0).
    pub measurement_noise_inflation: Real,
    /// Probability of the χ² gate (8 dof); `None` disables the gate.
    pub gate_probability: Option<Real>,
    /// Noise model to use instead of the flight's `SensorNoise`.
    pub sensor_noise: Option<SensorNoise>,
    /// Re-initialize by PnP after this many consecutive frames whose tags were all rejected by
    /// the gate; 0 never does.
    pub reinit_after_rejected_frames: usize,
    /// A PnP re-initialization is accepted when its RMS reprojection error is at most this
    /// many corner sigmas.
    pub reinit_max_rms_sigma: Real,
    /// Factor on the PnP covariance `(Σ Gᵀ R⁻¹ G)⁻¹` when (re-)initializing from PnP (`κ_0`).
    pub pnp_covariance_inflation: Real,
    /// Linearizations of a tag's correction at most (the iterated EKF, see the module docs;
    /// fewer when the steps converge); 1 (or 0) is the plain EKF update.
    pub update_iterations: usize,
}

impl Default for EkfConfig {
    fn default() -> Self {
        EkfConfig {
            initialization: Initialization::StartPose,
            prior_sigma_position_m: 0.01,
            prior_sigma_rotation_rad: 0.5_f64.to_radians(),
            process_noise_inflation: 1.0,
            manoeuvre_noise: 0.125,
            measurement_noise_inflation: 1.0,
            gate_probability: Some(0.999),
            sensor_noise: None,
            reinit_after_rejected_frames: 10,
            reinit_max_rms_sigma: 2.0,
            pnp_covariance_inflation: 4.0,
            update_iterations: 10,
        }
    }
}

impl EkfConfig {
    /// The prior covariance at the start pose, `diag(σ_r² 1₃, σ_φ² 1₃)`.
    pub fn prior_covariance(&self) -> Mat6 {
        let r2 = self.prior_sigma_position_m.powi(2);
        let f2 = self.prior_sigma_rotation_rad.powi(2);
        Mat6::from_diagonal(&Vec6::new(r2, r2, r2, f2, f2, f2))
    }
}

/// Why an input was not used.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SkipReason {
    /// The tag id is not in the map.
    #[error("unknown tag id")]
    UnknownTag,
    /// A corner of the tag is behind the camera at the estimated pose.
    #[error("a tag corner is behind the camera at the estimated pose")]
    BehindCamera,
    /// The input (pixels, twist, time step) has NaN or infinite values.
    #[error("non-finite input")]
    NonFinite,
    /// The innovation covariance `S` is not positive definite.
    #[error("singular innovation covariance")]
    SingularInnovation,
    /// The update would leave the covariance not symmetric positive definite.
    #[error("the update would break the covariance")]
    Numerical,
}

/// What a correction did with one tag measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CorrectionOutcome {
    /// Fused; `nis` is the innovation's squared Mahalanobis distance `yᵀ S⁻¹ y`.
    Fused {
        /// Normalized innovation squared (8 dof).
        nis: Real,
    },
    /// Rejected by the χ² gate.
    Rejected {
        /// Normalized innovation squared (8 dof).
        nis: Real,
    },
    /// Not usable.
    Skipped(SkipReason),
}

/// Errors of [`Ekf::new`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum EkfError {
    /// The initial pose has non-finite values.
    #[error("the initial pose has non-finite values")]
    NonFinitePose,
    /// The initial covariance is not symmetric positive definite.
    #[error("the initial covariance is not symmetric positive definite")]
    CovarianceNotSpd,
}

type Mat8 = SMatrix<Real, 8, 8>;
type Vec8 = SVector<Real, 8>;
type Mat12 = SMatrix<Real, 12, 12>;
type Mat12x8 = SMatrix<Real, 12, 8>;
type Mat8x12 = SMatrix<Real, 8, 12>;

/// The SE(3) `ad` (curly hat) of `ξ = [ρ; φ]`: `[φ^ ρ^; 0 φ^]`, with `Ad(exp(ξ^)) = exp(ad ξ)`.
pub fn se3_ad(xi: &Vec6) -> Mat6 {
    let rho = Vec3::new(xi[0], xi[1], xi[2]);
    let phi = Vec3::new(xi[3], xi[4], xi[5]);
    let mut m = Mat6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(&phi));
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(&rho));
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&skew(&phi));
    m
}

/// The left Jacobian of SE(3) (Barfoot eq. 7.85-7.86):
///
/// ```text
/// J_l(ξ) = Σₙ (ad ξ)ⁿ / (n+1)!  = [J  Q; 0  J],   J = J_l,SO(3)(φ)
/// Q = ½ρ^ + (θ − sin θ)/θ³ (φ^ρ^ + ρ^φ^ + φ^ρ^φ^)
///       + (θ² + 2 cos θ − 2)/(2θ⁴) (φ^φ^ρ^ + ρ^φ^φ^ − 3 φ^ρ^φ^)
///       + (2θ − 3 sin θ + θ cos θ)/(2θ⁵) (φ^ρ^φ^φ^ + φ^φ^ρ^φ^),   θ = ‖φ‖
/// ```
///
/// Small-angle branch: for `θ <` [`LEFT_JACOBIAN_SERIES_BELOW_RAD`] the coefficients of `Q`
/// lose up to half their digits to cancellation, so the series is summed instead (it converges
/// like `θⁿ/n!` there, and is linear in ρ, so it is accurate for any translation).
pub fn se3_left_jacobian(xi: &Vec6) -> Mat6 {
    let rho = Vec3::new(xi[0], xi[1], xi[2]);
    let phi = Vec3::new(xi[3], xi[4], xi[5]);
    let theta = phi.norm();
    if theta < LEFT_JACOBIAN_SERIES_BELOW_RAD {
        let ad = se3_ad(xi);
        let mut term = Mat6::identity();
        let mut sum = Mat6::identity();
        for n in 1..40 {
            term = term * ad / (n + 1) as Real;
            sum += term;
            if term.abs().max() < 1e-18 * (1.0 + sum.abs().max()) {
                break;
            }
        }
        return sum;
    }
    let p = skew(&phi);
    let r = skew(&rho);
    let (s, c) = theta.sin_cos();
    let t2 = theta * theta;
    let q = r * 0.5
        + (p * r + r * p + p * r * p) * ((theta - s) / (t2 * theta))
        + (p * p * r + r * p * p - p * r * p * 3.0) * ((t2 + 2.0 * c - 2.0) / (2.0 * t2 * t2))
        + (p * r * p * p + p * p * r * p)
            * ((2.0 * theta - 3.0 * s + theta * c) / (2.0 * t2 * t2 * theta));
    let j = so3_left_jacobian(&phi);
    let mut m = Mat6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&j);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&q);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&j);
    m
}

/// The increment `ϖ Δt = −Δt [v; ω]` of the kinematics `Ṫ_vw = ϖ^ T_vw` for body velocities.
pub fn twist_increment(dt_s: Real, linear_mps: &Vec3, angular_radps: &Vec3) -> Vec6 {
    -Vec6::new(
        linear_mps.x,
        linear_mps.y,
        linear_mps.z,
        angular_radps.x,
        angular_radps.y,
        angular_radps.z,
    ) * dt_s
}

/// The motion model's Jacobians for a step of `dt_s` at constant body velocities: `F = Ad(Ξ)`
/// with respect to the prior perturbation and `L = Δt J_l(Δt ϖ)` with respect to an error
/// `δϖ` of the twist `ϖ = −[v; ω]` (see the module docs).
pub fn motion_jacobians(dt_s: Real, linear_mps: &Vec3, angular_radps: &Vec3) -> (Mat6, Mat6) {
    let xi = twist_increment(dt_s, linear_mps, angular_radps);
    (adjoint(&se3_exp(&xi)), se3_left_jacobian(&xi) * dt_s)
}

/// Whether a symmetric matrix is finite and positive definite (Cholesky succeeds).
pub fn is_spd(m: &Mat6) -> bool {
    m.iter().all(|x| x.is_finite())
        && (m - m.transpose()).abs().max() <= 1e-9 * m.abs().max().max(1e-300)
        && m.cholesky().is_some()
}

/// The step-wise filter: one pose, its covariance, the held odometry and its error, the
/// camera, and the noise model.
#[derive(Clone, Debug)]
pub struct Ekf {
    rig: CameraRig,
    noise: SensorNoise,
    process_noise_inflation: Real,
    measurement_noise_inflation: Real,
    gate_threshold: Option<Real>,
    update_iterations: usize,
    vehicle_from_world: Iso3,
    /// `P = cov(ε)`.
    covariance: Mat6,
    /// The held twist `ϖ̄ = −[v; ω]` of the last odometry sample (not corrected by the tags,
    /// see the module docs).
    held_twist: Vec6,
    /// `C = cov(ε, w)`, `w` the error of the held twist.
    cross_covariance: Mat6,
    /// `W = cov(w)`.
    twist_covariance: Mat6,
    /// White-noise spectral density of the true twist's deviation from the held one during
    /// this hold (manoeuvre noise), per component of `ϖ`.
    manoeuvre_psd: Vec6,
}

impl Ekf {
    /// A filter at `vehicle_from_world` with `covariance` (of the left perturbation), for the
    /// camera `rig` and the noise model `noise` (the config's `sensor_noise` wins over it). It
    /// holds a zero twist with the odometry noise until [`Ekf::hold_odometry`].
    pub fn new(
        rig: CameraRig,
        noise: SensorNoise,
        config: &EkfConfig,
        vehicle_from_world: Iso3,
        covariance: Mat6,
    ) -> Result<Ekf, EkfError> {
        let covariance = checked_state(&vehicle_from_world, covariance)?;
        let gate_threshold = config
            .gate_probability
            .map(|p| chi2_quantile(p, TAG_MEASUREMENT_DOF as Real));
        let mut ekf = Ekf {
            rig,
            noise: config.sensor_noise.unwrap_or(noise),
            process_noise_inflation: if config.process_noise_inflation >= 0.0 {
                config.process_noise_inflation
            } else {
                1.0
            },
            measurement_noise_inflation: if config.measurement_noise_inflation > 0.0 {
                config.measurement_noise_inflation
            } else {
                1.0
            },
            gate_threshold,
            update_iterations: config.update_iterations,
            vehicle_from_world,
            covariance,
            held_twist: Vec6::zeros(),
            cross_covariance: Mat6::zeros(),
            twist_covariance: Mat6::zeros(),
            manoeuvre_psd: Vec6::zeros(),
        };
        ekf.twist_covariance = ekf.odometry_covariance();
        Ok(ekf)
    }

    /// The estimate `T_vw`.
    pub fn vehicle_from_world(&self) -> Iso3 {
        self.vehicle_from_world
    }

    /// The estimate as `world_from_vehicle`.
    pub fn world_from_vehicle(&self) -> Iso3 {
        self.vehicle_from_world.inverse()
    }

    /// Covariance of the left perturbation ε of `T_vw`.
    pub fn covariance(&self) -> &Mat6 {
        &self.covariance
    }

    /// The held body velocities `(v, ω)`: the last odometry sample, m/s and rad/s.
    pub fn held_velocities(&self) -> (Vec3, Vec3) {
        let t = -self.held_twist;
        (Vec3::new(t[0], t[1], t[2]), Vec3::new(t[3], t[4], t[5]))
    }

    /// The χ² gate threshold on `yᵀ S⁻¹ y` (8 dof), if gating.
    pub fn gate_threshold(&self) -> Option<Real> {
        self.gate_threshold
    }

    /// The noise model in use.
    pub fn noise(&self) -> &SensorNoise {
        &self.noise
    }

    /// The camera.
    pub fn rig(&self) -> &CameraRig {
        &self.rig
    }

    /// `Σ_ϖ κ_Q`: the covariance of one odometry sample's error.
    pub fn odometry_covariance(&self) -> Mat6 {
        let sv2 = self.noise.odometry_sigma_mps.powi(2);
        let sw2 = self.noise.odometry_sigma_radps.powi(2);
        Mat6::from_diagonal(&Vec6::new(sv2, sv2, sv2, sw2, sw2, sw2)) * self.process_noise_inflation
    }

    /// Replaces the pose and its covariance (re-initialization); the held twist's error is
    /// kept and made independent of the new pose. Refuses a non-finite pose or a covariance
    /// that is not SPD, leaving the filter as it was.
    pub fn reset(&mut self, vehicle_from_world: Iso3, covariance: Mat6) -> Result<(), EkfError> {
        let covariance = checked_state(&vehicle_from_world, covariance)?;
        self.vehicle_from_world = vehicle_from_world;
        self.covariance = covariance;
        self.cross_covariance = Mat6::zeros();
        Ok(())
    }

    /// Starts holding a new odometry sample: `ϖ̄ = −[v; ω]`, its error `w ~ N(0, κ_Q Σ_ϖ)`,
    /// independent of everything so far. A non-finite sample is refused and changes nothing.
    pub fn hold_odometry(
        &mut self,
        linear_mps: &Vec3,
        angular_radps: &Vec3,
    ) -> Result<(), SkipReason> {
        if !linear_mps
            .iter()
            .chain(angular_radps.iter())
            .all(|x| x.is_finite())
        {
            return Err(SkipReason::NonFinite);
        }
        self.held_twist = twist_increment(1.0, linear_mps, angular_radps);
        self.cross_covariance = Mat6::zeros();
        self.twist_covariance = self.odometry_covariance();
        self.manoeuvre_psd = Vec6::zeros();
        Ok(())
    }

    /// Sets the manoeuvre noise of the current hold: white noise of spectral density `psd`
    /// (per component of `ϖ`, (m/s)²·s and (rad/s)²·s) on the twist, for the true motion's
    /// deviation from a constant twist between two odometry samples; each propagation then adds
    /// `Δt J_l diag(psd) J_lᵀ`. Reset to zero by [`Ekf::hold_odometry`]. Negative or non-finite
    /// components count as zero.
    pub fn set_manoeuvre_psd(&mut self, psd: &Vec6) {
        self.manoeuvre_psd = psd.map(|x| if x.is_finite() && x > 0.0 { x } else { 0.0 });
    }

    /// Predicts `dt_s` ahead with the held twist: `T̄ ← Ξ T̄` and the covariances of the module
    /// docs. A step of zero does nothing; a negative or non-finite step is refused and
    /// changes nothing.
    pub fn propagate(&mut self, dt_s: Real) -> Result<(), SkipReason> {
        if !(dt_s.is_finite() && dt_s >= 0.0) {
            return Err(SkipReason::NonFinite);
        }
        if dt_s == 0.0 {
            return Ok(());
        }
        let xi = self.held_twist * dt_s;
        let step = se3_exp(&xi);
        let f = adjoint(&step);
        let l = se3_left_jacobian(&xi) * dt_s;
        let (p, c, w) = (
            &self.covariance,
            &self.cross_covariance,
            &self.twist_covariance,
        );
        let fc_lt = f * c * l.transpose();
        let mut p_new = f * p * f.transpose() + fc_lt + fc_lt.transpose() + l * w * l.transpose();
        if self.manoeuvre_psd.iter().any(|&x| x > 0.0) {
            p_new += l * Mat6::from_diagonal(&self.manoeuvre_psd) * l.transpose() / dt_s;
        }
        symmetrize(&mut p_new);
        let c_new = f * c + l * w;
        let pose = step * self.vehicle_from_world;
        if !iso_is_finite(&pose) || !is_spd(&p_new) || !c_new.iter().all(|x| x.is_finite()) {
            return Err(SkipReason::Numerical);
        }
        self.vehicle_from_world = renormalized(pose);
        self.covariance = p_new;
        self.cross_covariance = c_new;
        Ok(())
    }

    /// One odometry sample held for `dt_s`: [`Ekf::hold_odometry`] then [`Ekf::propagate`], so
    /// `P ← F P Fᵀ + L κ_Q Σ_ϖ Lᵀ` (with no earlier hold to correlate with).
    pub fn predict(
        &mut self,
        dt_s: Real,
        linear_mps: &Vec3,
        angular_radps: &Vec3,
    ) -> Result<(), SkipReason> {
        if !(dt_s.is_finite() && dt_s >= 0.0) {
            return Err(SkipReason::NonFinite);
        }
        self.hold_odometry(linear_mps, angular_radps)?;
        self.propagate(dt_s)
    }

    /// The corner-noise standard deviation for a tag centred at `center_in_world`, pixels.
    pub fn corner_sigma_px(&self, center_in_world: &Pt3) -> Real {
        let cam = self.rig.center_in_world(&self.vehicle_from_world);
        self.noise
            .corner_noise()
            .sigma_at((cam - center_in_world).norm())
    }

    /// Fuses one tag's four corners (pixels, in the order of `TagGeometry::corners`) given its
    /// world corners; gates, and never leaves the filter in a bad state.
    pub fn correct(
        &mut self,
        corners_in_world: &[Pt3; 4],
        corners_px: &[Vec2; 4],
    ) -> CorrectionOutcome {
        if !corners_px
            .iter()
            .all(|c| c.x.is_finite() && c.y.is_finite())
            || !corners_in_world
                .iter()
                .all(|c| c.coords.iter().all(|x| x.is_finite()))
        {
            return CorrectionOutcome::Skipped(SkipReason::NonFinite);
        }
        let Some((y, g)) = self.innovation(&self.vehicle_from_world, corners_in_world, corners_px)
        else {
            return CorrectionOutcome::Skipped(SkipReason::BehindCamera);
        };
        let center = Pt3::from(corners_in_world.iter().map(|c| c.coords).sum::<Vec3>() / 4.0);
        let sigma = self.corner_sigma_px(&center);
        let r_var = self.measurement_noise_inflation * sigma * sigma;
        if !(r_var.is_finite()
            && r_var > 0.0
            && y.iter().all(|x| x.is_finite())
            && g.iter().all(|x| x.is_finite()))
        {
            return CorrectionOutcome::Skipped(SkipReason::NonFinite);
        }
        let r = Mat8::identity() * r_var;
        let p = self.covariance;
        // S = G P Gᵀ + R and the gain K_ε = P Gᵀ S⁻¹ (⇔ S K_εᵀ = G P) of a linearization G.
        let gain = |g: &TagJacobian| {
            let pgt = p * g.transpose();
            let mut s = g * pgt + r;
            s = (s + s.transpose()) * 0.5;
            let chol = s.cholesky()?;
            Some((chol.solve(&pgt.transpose()).transpose(), chol))
        };
        let Some((mut k_pose, chol)) = gain(&g) else {
            return CorrectionOutcome::Skipped(SkipReason::SingularInnovation);
        };
        let nis = y.dot(&chol.solve(&y));
        if !nis.is_finite() {
            return CorrectionOutcome::Skipped(SkipReason::SingularInnovation);
        }
        if let Some(threshold) = self.gate_threshold {
            if nis > threshold {
                return CorrectionOutcome::Rejected { nis };
            }
        }
        // The iterated update (see the module docs): ξ_1 = K_0 y_0 is the EKF's; each further
        // iterate linearizes again at exp(ξ_i^) T̄.
        let mut g_xi = g;
        let mut xi: Vec6 = k_pose * y;
        let mut step = xi.abs().max();
        for _ in 1..self.update_iterations {
            if step < UPDATE_CONVERGED_STEP {
                break;
            }
            let pose_i = se3_exp(&xi) * self.vehicle_from_world;
            let Some((y_i, g_i)) = self.innovation(&pose_i, corners_in_world, corners_px) else {
                break;
            };
            let g_i: TagJacobian = g_i * se3_left_jacobian(&xi);
            let Some((k_i, _)) = gain(&g_i) else { break };
            let next: Vec6 = k_i * (y_i + g_i * xi);
            if !next.iter().all(|x| x.is_finite()) {
                break;
            }
            step = (next - xi).abs().max();
            (xi, k_pose, g_xi) = (next, k_i, g_i);
        }
        // The augmented error [ε; w] (12), measured through H = [G_ξ 0], with the gain's twist
        // rows zero (a consider state: see the module docs); the Joseph form is exact for any
        // gain.
        let mut p_aug = Mat12::zeros();
        p_aug.fixed_view_mut::<6, 6>(0, 0).copy_from(&p);
        p_aug
            .fixed_view_mut::<6, 6>(0, 6)
            .copy_from(&self.cross_covariance);
        p_aug
            .fixed_view_mut::<6, 6>(6, 0)
            .copy_from(&self.cross_covariance.transpose());
        p_aug
            .fixed_view_mut::<6, 6>(6, 6)
            .copy_from(&self.twist_covariance);
        let mut h = Mat8x12::zeros();
        h.fixed_view_mut::<8, 6>(0, 0).copy_from(&g_xi);
        let mut k = Mat12x8::zeros();
        k.fixed_view_mut::<6, 8>(0, 0).copy_from(&k_pose);
        let i_kh = Mat12::identity() - k * h;
        let mut p_new = i_kh * p_aug * i_kh.transpose() + k * r * k.transpose();
        p_new = (p_new + p_new.transpose()) * 0.5;
        let reset = se3_left_jacobian(&xi);
        let mut p_pose = reset * p_new.fixed_view::<6, 6>(0, 0) * reset.transpose();
        symmetrize(&mut p_pose);
        let cross = reset * p_new.fixed_view::<6, 6>(0, 6);
        let mut twist_cov: Mat6 = p_new.fixed_view::<6, 6>(6, 6).into_owned();
        symmetrize(&mut twist_cov);
        let pose = se3_exp(&xi) * self.vehicle_from_world;
        if !iso_is_finite(&pose)
            || !is_spd(&p_pose)
            || !(cross.iter().chain(twist_cov.iter()).all(|x| x.is_finite()))
        {
            return CorrectionOutcome::Skipped(SkipReason::Numerical);
        }
        self.vehicle_from_world = renormalized(pose);
        self.covariance = p_pose;
        self.cross_covariance = cross;
        self.twist_covariance = twist_cov;
        CorrectionOutcome::Fused { nis }
    }

    /// The innovation `y = z − g(T)` of a tag's corners at the pose `T` and the model's
    /// Jacobian `G` there, or `None` if a corner is behind the camera.
    fn innovation(
        &self,
        vehicle_from_world: &Iso3,
        corners_in_world: &[Pt3; 4],
        corners_px: &[Vec2; 4],
    ) -> Option<(Vec8, TagJacobian)> {
        let (predicted, g) = self.rig.measure(vehicle_from_world, corners_in_world)?;
        let mut y = Vec8::zeros();
        for (c, px) in corners_px.iter().enumerate() {
            y[2 * c] = px.x - predicted[2 * c];
            y[2 * c + 1] = px.y - predicted[2 * c + 1];
        }
        Some((y, g))
    }
}

/// The symmetrized covariance if the pose is finite and the covariance SPD.
fn checked_state(vehicle_from_world: &Iso3, mut covariance: Mat6) -> Result<Mat6, EkfError> {
    if !iso_is_finite(vehicle_from_world) {
        return Err(EkfError::NonFinitePose);
    }
    symmetrize(&mut covariance);
    if !is_spd(&covariance) {
        return Err(EkfError::CovarianceNotSpd);
    }
    Ok(covariance)
}

fn iso_is_finite(t: &Iso3) -> bool {
    t.translation.vector.iter().all(|x| x.is_finite())
        && t.rotation.coords.iter().all(|x| x.is_finite())
}

fn renormalized(mut t: Iso3) -> Iso3 {
    t.rotation.renormalize();
    t
}

/// The tag map as world corners by id (order of `TagGeometry::corners`); tags whose corners
/// are not finite (e.g. a horizontal tag, for which `TagGeometry` has no "right" axis) are
/// left out, so their detections count as unknown.
pub fn tag_corners_by_id(flight: &Flight) -> HashMap<u32, [Pt3; 4]> {
    let mut map = HashMap::new();
    for t in &flight.tag_map {
        let geometry = TagGeometry {
            center: Pt3::from(t.center),
            normal: Vec3::from(t.normal),
            size_m: t.size_m,
        };
        let corners = geometry.corners();
        if corners
            .iter()
            .all(|c| c.coords.iter().all(|x| x.is_finite()))
        {
            map.insert(t.tag_id, corners);
        }
    }
    map
}

/// The observations of one frame's detections of known tags.
fn frame_observations(
    detections: &[sim::flight::TagDetection],
    tags: &HashMap<u32, [Pt3; 4]>,
) -> Vec<TagObservation> {
    detections
        .iter()
        .filter(|d| {
            d.corners_px
                .iter()
                .all(|c| c.x.is_finite() && c.y.is_finite())
        })
        .filter_map(|d| {
            tags.get(&d.tag_id).map(|w| TagObservation {
                corners_in_world: *w,
                corners_px: d.corners_px,
            })
        })
        .collect()
}

/// PnP pose and covariance `κ_0 (Σ Gᵀ R⁻¹ G)⁻¹` for (re-)initialization, if the solve fits the
/// corners within `max_rms_sigma` corner sigmas.
fn pnp_state(
    rig: &CameraRig,
    noise: &SensorNoise,
    config: &EkfConfig,
    observations: &[TagObservation],
    guess: Option<Iso3>,
    max_rms_sigma: Real,
) -> Option<(Iso3, Mat6)> {
    let solution = match guess {
        Some(g) => {
            let from_guess = pnp::refine(rig, observations, g).ok();
            let from_scratch = pnp::solve(rig, observations).ok();
            match (from_guess, from_scratch) {
                (Some(a), Some(b)) => Some(if a.rms_px <= b.rms_px { a } else { b }),
                (a, b) => a.or(b),
            }
        }
        None => pnp::solve(rig, observations).ok(),
    }?;
    // A representative sigma: the mean over the tags at the solved pose.
    let cam = rig.center_in_world(&solution.vehicle_from_world);
    let sigma = observations
        .iter()
        .map(|o| {
            let c = Pt3::from(o.corners_in_world.iter().map(|p| p.coords).sum::<Vec3>() / 4.0);
            noise.corner_noise().sigma_at((cam - c).norm())
        })
        .sum::<Real>()
        / observations.len() as Real;
    let sigma = (sigma * config.measurement_noise_inflation.max(1e-12).sqrt()).max(1e-9);
    if solution.rms_px > max_rms_sigma * sigma {
        return None;
    }
    let information = solution.information_px2 / (sigma * sigma);
    let mut covariance = information.try_inverse()? * config.pnp_covariance_inflation.max(1.0);
    symmetrize(&mut covariance);
    is_spd(&covariance).then_some((solution.vehicle_from_world, covariance))
}

/// Runs the filter over a whole flight: one [`EstimateSample`] per camera frame (from the
/// initialization on), stamped at the frame time, after that frame's corrections.
///
/// Events are processed in time order: at every odometry time the filter predicts to it with
/// the previous twist and then holds the new one; at every frame time it predicts to it and
/// fuses the frame's tags one by one. Before the first odometry sample the twist is zero (the
/// vehicle hovers at the start pose) with the odometry noise. Frames before the start time are
/// ignored; a frame stamped before the previous event (out of order) or with a non-finite time
/// gives no sample and its tags count as skipped. With
/// [`Initialization::FirstDetectionPnp`] the initializing frame's tags are not fused again.
/// A flight the filter cannot start on (no ground truth for [`Initialization::StartPose`], no
/// usable detection for PnP) gives an empty estimate.
pub fn run_ekf(flight: &Flight, config: &EkfConfig) -> Estimate {
    let tags = tag_corners_by_id(flight);
    let noise = config.sensor_noise.unwrap_or(flight.noise);
    let mut stats = FilterStats::default();
    let mut samples = Vec::with_capacity(flight.frames.len());
    let Some(start) = initialize(flight, config, &tags, noise) else {
        return Estimate { samples, stats };
    };
    let mut ekf = start.ekf;
    let mut t_now = start.t_s;

    let mut odometry = flight.odometry.iter().peekable();
    let mut previous: Option<&Odometry> = None;
    // Odometry up to the start time only sets the held twist.
    while let Some(&o) = odometry.peek() {
        if o.t_s.is_nan() || o.t_s > t_now {
            break;
        }
        odometry.next();
        match hold(&mut ekf, o, &mut previous, config) {
            Ok(()) => stats.predictions += 1,
            Err(_) => stats.skipped_odometry += 1,
        }
    }
    let mut rejected_frames = 0usize;

    for (i, frame) in flight.frames.iter().enumerate().skip(start.first_frame) {
        if samples.is_empty() && frame.t_s < start.t_s {
            continue; // before the start
        }
        if frame.t_s.is_nan() || frame.t_s < t_now - 1e-9 {
            // Out of order or without a time: not processed, its tags counted as skipped.
            stats.skipped += frame.detections.len();
            continue;
        }
        while let Some(&o) = odometry.peek() {
            if o.t_s.is_nan() {
                odometry.next();
                stats.skipped_odometry += 1;
                continue;
            }
            if o.t_s > frame.t_s {
                break;
            }
            odometry.next();
            if o.t_s > t_now && ekf.propagate(o.t_s - t_now).is_ok() {
                t_now = o.t_s;
            }
            match hold(&mut ekf, o, &mut previous, config) {
                Ok(()) => stats.predictions += 1,
                Err(_) => stats.skipped_odometry += 1,
            }
        }
        if frame.t_s > t_now && ekf.propagate(frame.t_s - t_now).is_ok() {
            t_now = frame.t_s;
        }

        stats.frames += 1;
        if !frame.detections.is_empty() {
            stats.frames_with_detection += 1;
        }
        let consumed = start.frame_consumed && i == start.first_frame;
        let (mut fused, mut rejected) = (0usize, 0usize);
        for d in frame.detections.iter().filter(|_| !consumed) {
            let Some(corners) = tags.get(&d.tag_id) else {
                stats.skipped += 1;
                continue;
            };
            match ekf.correct(corners, &d.corners_px) {
                CorrectionOutcome::Fused { .. } => {
                    stats.updates += 1;
                    fused += 1;
                }
                CorrectionOutcome::Rejected { .. } => {
                    stats.rejected_outliers += 1;
                    rejected += 1;
                }
                CorrectionOutcome::Skipped(_) => stats.skipped += 1,
            }
        }
        if fused > 0 {
            rejected_frames = 0;
        } else if rejected > 0 {
            rejected_frames += 1;
            if config.reinit_after_rejected_frames > 0
                && rejected_frames >= config.reinit_after_rejected_frames
            {
                let observations = frame_observations(&frame.detections, &tags);
                let guess = Some(ekf.vehicle_from_world());
                if let Some((pose, cov)) = pnp_state(
                    &flight.camera,
                    ekf.noise(),
                    config,
                    &observations,
                    guess,
                    config.reinit_max_rms_sigma,
                ) {
                    if ekf.reset(pose, cov).is_ok() {
                        stats.reinitializations += 1;
                        rejected_frames = 0;
                    }
                }
            }
        }
        samples.push(EstimateSample {
            t_s: frame.t_s,
            world_from_vehicle: ekf.world_from_vehicle(),
            covariance: *ekf.covariance(),
        });
    }
    Estimate { samples, stats }
}

/// Holds odometry sample `o` with the manoeuvre noise from its change `Δ = ϖ_k − ϖ_{k−1}`
/// since `previous`: `psd_i = κ_a² Δ_i² (t_k − t_{k−1})` where `|Δ_i| > 3 √2 σ_i` (more than
/// the noise of two samples explains), else 0.
fn hold<'a>(
    ekf: &mut Ekf,
    o: &'a Odometry,
    previous: &mut Option<&'a Odometry>,
    config: &EkfConfig,
) -> Result<(), SkipReason> {
    ekf.hold_odometry(&o.linear_mps, &o.angular_radps)?;
    if let Some(p) = previous.filter(|p| p.t_s < o.t_s && o.t_s - p.t_s <= MANOEUVRE_MAX_GAP_S) {
        let change = twist_increment(1.0, &o.linear_mps, &o.angular_radps)
            - twist_increment(1.0, &p.linear_mps, &p.angular_radps);
        // The change of two noisy samples has the variance 2σ² of their noise: a change within
        // 3 of its sigmas is noise, not a manoeuvre.
        let sigma = ekf.odometry_covariance();
        let psd = Vec6::from_fn(|i, _| {
            let c2 = change[i].powi(2);
            if c2 > MANOEUVRE_NOISE_SIGMAS.powi(2) * 2.0 * sigma[(i, i)] {
                c2 * config.manoeuvre_noise.powi(2) * (o.t_s - p.t_s)
            } else {
                0.0
            }
        });
        ekf.set_manoeuvre_psd(&psd);
    }
    *previous = Some(o);
    Ok(())
}

/// A twist change within this many sigmas of two samples' noise is not a manoeuvre.
pub const MANOEUVRE_NOISE_SIGMAS: Real = 3.0;

/// Consecutive odometry samples further apart than this do not estimate a manoeuvre, seconds.
pub const MANOEUVRE_MAX_GAP_S: Real = 1.0;

/// Where the filter starts.
struct Start {
    ekf: Ekf,
    t_s: Real,
    first_frame: usize,
    /// The first frame's tags were used by the PnP initialization.
    frame_consumed: bool,
}

/// The filter at its start (see [`Initialization`]).
fn initialize(
    flight: &Flight,
    config: &EkfConfig,
    tags: &HashMap<u32, [Pt3; 4]>,
    noise: SensorNoise,
) -> Option<Start> {
    match config.initialization {
        Initialization::StartPose => {
            let start = flight.ground_truth.first()?;
            let ekf = Ekf::new(
                flight.camera,
                noise,
                config,
                start.world_from_vehicle.inverse(),
                config.prior_covariance(),
            )
            .ok()?;
            Some(Start {
                ekf,
                t_s: start.t_s,
                first_frame: 0,
                frame_consumed: false,
            })
        }
        Initialization::FirstDetectionPnp => {
            for (i, frame) in flight.frames.iter().enumerate() {
                let observations = frame_observations(&frame.detections, tags);
                if observations.is_empty() || !frame.t_s.is_finite() {
                    continue;
                }
                if let Some((pose, cov)) = pnp_state(
                    &flight.camera,
                    &noise,
                    config,
                    &observations,
                    None,
                    Real::INFINITY,
                ) {
                    if let Ok(ekf) = Ekf::new(flight.camera, noise, config, pose, cov) {
                        return Some(Start {
                            ekf,
                            t_s: frame.t_s,
                            first_frame: i,
                            frame_consumed: true,
                        });
                    }
                }
            }
            None
        }
    }
}

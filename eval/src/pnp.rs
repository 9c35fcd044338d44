//! Pose from tag corners (PnP): a homography DLT on one tag's four corners, refined by
//! Levenberg-Marquardt (Gauss-Newton with damping) on the reprojection error of every tag of a
//! frame, with the planner's measurement model and Jacobian (`CameraRig::measure`, Eq. 6-13).
//!
//! ```text
//! tag plane       p_w = c + a e_a + b e_b       e_a: bottom-left → bottom-right, e_b: → top,
//!                                               e_n = e_a × e_b, c the centre (from the corners)
//! normalized px   x̃ = ((u − c_u)/f_u, (v − c_v)/f_v, 1) ∝ C_ct [a; b; 0] + t = H [a; b; 1]
//! DLT             [X Y 1 0 0 0 −xX −xY −x; 0 0 0 X Y 1 −yX −yY −y] h = 0  for each corner
//!                 (X, Y = a/s, b/s, s the half side, for conditioning); h the null vector
//! decomposition   H = μ [s r₁, s r₂, t],  μ = ±(‖H₁‖ + ‖H₂‖)/(2s), sign so that t_z > 0;
//!                 C_ct = polar([r₁, r₂, r₁ × r₂]);  C_cw = C_ct [e_a e_b e_n]ᵀ,
//!                 r_cw = t − C_cw c;  T_vw = T_cv⁻¹ T_cw
//! refinement      r = z − g(T),  (GᵀG + λ diag GᵀG) δ = Gᵀ r,  T ← exp(δ^) T   (left, as the EKF)
//! ```
//!
//! The refinement's `Σ GᵀG` at the solution is the Fisher information of the frame for unit
//! pixel noise (Eq. 4, 14), returned for the filter's initial covariance.

use nalgebra::{Matrix3, SMatrix, Vector3};
use planner::camera::CameraRig;
use planner::math::{se3_exp, symmetrize, Iso3, Mat6, Pt3, Real, Vec2, Vec3, Vec6};

/// One tag seen in one image: its world corners and their pixels, in the order of
/// `TagGeometry::corners` (bottom-left, bottom-right, top-right, top-left).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TagObservation {
    /// Corners in the world frame, metres.
    pub corners_in_world: [Pt3; 4],
    /// Their pixels.
    pub corners_px: [Vec2; 4],
}

/// A solved pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PnpSolution {
    /// The pose `T_vw`.
    pub vehicle_from_world: Iso3,
    /// RMS reprojection error per pixel coordinate, pixels.
    pub rms_px: Real,
    /// Iterations of the refinement.
    pub iterations: usize,
    /// `Σ GᵀG` at the solution (the information for σ = 1 px), px²/m² and px²/rad² blocks.
    pub information_px2: Mat6,
}

/// Why a pose could not be solved.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PnpError {
    /// No observation given.
    #[error("no tag observations")]
    NoObservations,
    /// Non-finite input, collinear corners or a homography that is not a plane's view.
    #[error("degenerate tag observation (non-finite, collinear or not a planar view)")]
    Degenerate,
    /// A tag corner is behind the camera at the initial pose.
    #[error("a tag corner is behind the camera at the initial pose")]
    BehindCamera,
    /// The refinement did not converge; `estimate` is its best pose.
    #[error("the refinement did not converge in {iterations} iterations (rms {rms_px:.3} px)", iterations = estimate.iterations, rms_px = estimate.rms_px)]
    NotConverged {
        /// The best pose found.
        estimate: Box<PnpSolution>,
    },
}

/// Most refinement iterations.
pub const MAX_ITERATIONS: usize = 100;

/// The refinement stops when the step is below this norm (metres and radians).
pub const STEP_TOLERANCE: Real = 1e-12;

/// The pose of a single tag's homography (DLT), not refined.
pub fn homography_pose(rig: &CameraRig, observation: &TagObservation) -> Result<Iso3, PnpError> {
    let w = &observation.corners_in_world;
    if !w.iter().all(|p| p.coords.iter().all(|x| x.is_finite()))
        || !observation
            .corners_px
            .iter()
            .all(|p| p.iter().all(|x| x.is_finite()))
    {
        return Err(PnpError::Degenerate);
    }
    let center = Pt3::from(w.iter().map(|p| p.coords).sum::<Vec3>() / 4.0);
    let e_a = ((w[1] - w[0]) + (w[2] - w[3]))
        .try_normalize(1e-12)
        .ok_or(PnpError::Degenerate)?;
    let up = (w[3] - w[0]) + (w[2] - w[1]);
    let e_b = (up - e_a * up.dot(&e_a))
        .try_normalize(1e-12)
        .ok_or(PnpError::Degenerate)?;
    let e_n = e_a.cross(&e_b);
    let local: Vec<(Real, Real)> = w
        .iter()
        .map(|p| ((p - center).dot(&e_a), (p - center).dot(&e_b)))
        .collect();
    let s = local
        .iter()
        .map(|(a, b)| a.abs().max(b.abs()))
        .fold(0.0, Real::max);
    if s.is_nan() || s <= 0.0 {
        return Err(PnpError::Degenerate);
    }
    let k = &rig.pinhole;
    let mut a = SMatrix::<Real, 9, 9>::zeros(); // 8 equations, padded with a zero row
    for (i, ((la, lb), px)) in local.iter().zip(observation.corners_px.iter()).enumerate() {
        let (x_, y_) = (la / s, lb / s);
        let x = (px.x - k.cu_px) / k.fu_px;
        let y = (px.y - k.cv_px) / k.fv_px;
        let r1 = [x_, y_, 1.0, 0.0, 0.0, 0.0, -x * x_, -x * y_, -x];
        let r2 = [0.0, 0.0, 0.0, x_, y_, 1.0, -y * x_, -y * y_, -y];
        for j in 0..9 {
            a[(2 * i, j)] = r1[j];
            a[(2 * i + 1, j)] = r2[j];
        }
    }
    let svd = a.svd(false, true);
    let v_t = svd.v_t.ok_or(PnpError::Degenerate)?;
    let (i_min, _) =
        svd.singular_values
            .iter()
            .enumerate()
            .fold(
                (0, Real::INFINITY),
                |b, (i, &v)| if v < b.1 { (i, v) } else { b },
            );
    let h_row = v_t.row(i_min);
    let h = Matrix3::new(
        h_row[0], h_row[1], h_row[2], h_row[3], h_row[4], h_row[5], h_row[6], h_row[7], h_row[8],
    );
    let (h1, h2, h3) = (
        h.column(0).into_owned(),
        h.column(1).into_owned(),
        h.column(2).into_owned(),
    );
    let scale = 0.5 * (h1.norm() + h2.norm()) / s;
    if !(scale > 0.0 && scale.is_finite()) {
        return Err(PnpError::Degenerate);
    }
    let mu = if h3.z >= 0.0 { scale } else { -scale };
    let r1 = h1 / (mu * s);
    let r2 = h2 / (mu * s);
    let t: Vector3<Real> = h3 / mu;
    let m = Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]);
    let c_ct = nearest_rotation(&m).ok_or(PnpError::Degenerate)?;
    let r_wt = Matrix3::from_columns(&[e_a, e_b, e_n]);
    let c_cw = c_ct * r_wt.transpose();
    let r_cw = t - c_cw * center.coords;
    let rotation = nalgebra::UnitQuaternion::from_matrix(&c_cw);
    let camera_from_world = Iso3::from_parts(nalgebra::Translation3::from(r_cw), rotation);
    let pose = rig.camera_from_vehicle.inverse() * camera_from_world;
    if !(pose.translation.vector.iter().all(|x| x.is_finite())
        && pose.rotation.coords.iter().all(|x| x.is_finite()))
    {
        return Err(PnpError::Degenerate);
    }
    Ok(pose)
}

/// The rotation nearest to `m` in the Frobenius norm (polar decomposition by SVD).
fn nearest_rotation(m: &Matrix3<Real>) -> Option<Matrix3<Real>> {
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * v_t;
    r.iter().all(|x| x.is_finite()).then_some(r)
}

/// Sum of squared residuals and the normal equations at `pose`, or `None` if a corner is
/// behind the camera.
fn normal_equations(
    rig: &CameraRig,
    observations: &[TagObservation],
    pose: &Iso3,
) -> Option<(Real, Mat6, Vec6)> {
    let mut cost = 0.0;
    let mut jtj = Mat6::zeros();
    let mut jtr = Vec6::zeros();
    for o in observations {
        let (g, jac) = rig.measure(pose, &o.corners_in_world)?;
        let mut r = SMatrix::<Real, 8, 1>::zeros();
        for k in 0..4 {
            r[2 * k] = o.corners_px[k].x - g[2 * k];
            r[2 * k + 1] = o.corners_px[k].y - g[2 * k + 1];
        }
        cost += r.norm_squared();
        jtj += jac.transpose() * jac;
        jtr += jac.transpose() * r;
    }
    cost.is_finite().then_some((cost, jtj, jtr))
}

/// Refines `initial` by Levenberg-Marquardt on the reprojection error of all `observations`.
pub fn refine(
    rig: &CameraRig,
    observations: &[TagObservation],
    initial: Iso3,
) -> Result<PnpSolution, PnpError> {
    if observations.is_empty() {
        return Err(PnpError::NoObservations);
    }
    let n = (8 * observations.len()) as Real;
    let mut pose = initial;
    let (mut cost, mut jtj, mut jtr) =
        normal_equations(rig, observations, &pose).ok_or(PnpError::BehindCamera)?;
    let mut lambda = 1e-6;
    let solution = |pose: Iso3, cost: Real, jtj: Mat6, iterations: usize| {
        let mut information_px2 = jtj;
        symmetrize(&mut information_px2);
        PnpSolution {
            vehicle_from_world: pose,
            rms_px: (cost / n).sqrt(),
            iterations,
            information_px2,
        }
    };
    for iteration in 1..=MAX_ITERATIONS {
        let mut damped = jtj;
        for i in 0..6 {
            damped[(i, i)] += lambda * jtj[(i, i)].max(1e-12);
        }
        let Some(delta) = damped.cholesky().map(|c| c.solve(&jtr)) else {
            lambda = (lambda * 10.0).max(1e-9);
            continue;
        };
        let candidate = se3_exp(&delta) * pose;
        match normal_equations(rig, observations, &candidate) {
            Some((c, j, r)) if c <= cost => {
                pose = candidate;
                pose.rotation.renormalize();
                (cost, jtj, jtr) = (c, j, r);
                lambda = (lambda * 0.1).max(1e-12);
                if delta.norm() < STEP_TOLERANCE || cost <= 1e-24 * n {
                    return Ok(solution(pose, cost, jtj, iteration));
                }
            }
            _ => {
                lambda *= 10.0;
                if lambda > 1e12 {
                    // No step lowers the cost: a minimum to machine precision.
                    return Ok(solution(pose, cost, jtj, iteration));
                }
            }
        }
    }
    Err(PnpError::NotConverged {
        estimate: Box::new(solution(pose, cost, jtj, MAX_ITERATIONS)),
    })
}

/// Solves the pose from all tags of one frame: the homography of each tag (largest in the image
/// first, at most four) refined on all of them; the lowest reprojection error wins.
pub fn solve(rig: &CameraRig, observations: &[TagObservation]) -> Result<PnpSolution, PnpError> {
    if observations.is_empty() {
        return Err(PnpError::NoObservations);
    }
    let mut order: Vec<usize> = (0..observations.len()).collect();
    let area = |o: &TagObservation| {
        let c = &o.corners_px;
        let mut a2 = 0.0;
        for k in 0..4 {
            a2 += c[k].x * c[(k + 1) % 4].y - c[(k + 1) % 4].x * c[k].y;
        }
        let a = 0.5 * a2.abs();
        if a.is_finite() {
            a
        } else {
            -1.0
        }
    };
    order.sort_by(|&i, &j| area(&observations[j]).total_cmp(&area(&observations[i])));
    let mut best: Option<PnpSolution> = None;
    let mut first_error = None;
    for &i in order.iter().take(4) {
        let attempt =
            homography_pose(rig, &observations[i]).and_then(|p| refine(rig, observations, p));
        match attempt {
            Ok(s) => {
                if best.is_none_or(|b| s.rms_px < b.rms_px) {
                    best = Some(s);
                }
            }
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    best.ok_or_else(|| first_error.unwrap_or(PnpError::Degenerate))
}

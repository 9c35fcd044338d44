//! Type aliases and the SE(3) operations every crate shares.
//!
//! Conventions (DESIGN.md, "Frames and conventions"):
//!
//! ```text
//! pose            T_vw = vehicle_from_world ∈ SE(3), maps world points into the vehicle frame
//! perturbation    T = exp(ε^) T̄,  ε = [ρ; φ] ∈ R⁶ (translation first), left perturbation
//! skew            ε^ of a 3-vector (Eq. 13)
//! point odot      p^⊙ = [η·1  −ε^; 0ᵀ 0ᵀ] for p = [ε; η] (Eq. 12), so that (ξ^) p = p^⊙ ξ
//! ```
//!
//! The exponential uses Barfoot's closed form with the left Jacobian of SO(3); near zero
//! rotation it switches to the Taylor series (see [`NEAR_ZERO_RAD`]).

use nalgebra::{
    Isometry3, Matrix3, Matrix4x6, Matrix6, Point2, Point3, Rotation3, Translation3,
    UnitQuaternion, Vector2, Vector3, Vector4, Vector6,
};

/// Scalar type of the whole project (no precision feature flags).
pub type Real = f64;
/// 2D vector in the plan view (world x east, y north), metres.
pub type Vec2 = Vector2<Real>;
/// 2D point in the plan view, metres.
pub type Pt2 = Point2<Real>;
/// 3D vector.
pub type Vec3 = Vector3<Real>;
/// 3D point.
pub type Pt3 = Point3<Real>;
/// 6-vector of an SE(3) perturbation `[ρ; φ]`.
pub type Vec6 = Vector6<Real>;
/// 6×6 matrix (Fisher information, covariance, adjoint).
pub type Mat6 = Matrix6<Real>;
/// Rigid transform `a_from_b`.
pub type Iso3 = Isometry3<Real>;

/// Below this rotation angle the closed forms of exp/log switch to their Taylor series.
pub const NEAR_ZERO_RAD: Real = 1e-6;

/// The skew-symmetric matrix of Eq. 13: `skew(a) * b == a × b`.
pub fn skew(v: &Vec3) -> Matrix3<Real> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The `⊙` operator of Eq. 12 on a homogeneous point `p = [ε; η]`: a 4×6 matrix with
/// `(ξ^) p = p^⊙ ξ` for every `ξ = [ρ; φ]`.
pub fn odot(p: &Vector4<Real>) -> Matrix4x6<Real> {
    let mut m = Matrix4x6::zeros();
    let eps = Vec3::new(p.x, p.y, p.z);
    m.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(Matrix3::identity() * p.w));
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-skew(&eps)));
    m
}

/// The 3×6 upper block of `odot` for a Euclidean point (η = 1): `[1  −p^]`.
pub fn odot3(p: &Vec3) -> nalgebra::Matrix3x6<Real> {
    let mut m = nalgebra::Matrix3x6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&Matrix3::identity());
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-skew(p)));
    m
}

/// The left Jacobian of SO(3), `J(φ)`, with its Taylor branch near zero.
pub fn so3_left_jacobian(phi: &Vec3) -> Matrix3<Real> {
    let theta = phi.norm();
    let k = skew(phi);
    if theta < NEAR_ZERO_RAD {
        // J ≈ 1 + φ^/2 + (φ^)²/6
        Matrix3::identity() + k * 0.5 + k * k / 6.0
    } else {
        let t2 = theta * theta;
        Matrix3::identity()
            + k * ((1.0 - theta.cos()) / t2)
            + k * k * ((theta - theta.sin()) / (t2 * theta))
    }
}

/// Inverse of the left Jacobian of SO(3).
pub fn so3_left_jacobian_inv(phi: &Vec3) -> Matrix3<Real> {
    let theta = phi.norm();
    let k = skew(phi);
    if theta < NEAR_ZERO_RAD {
        Matrix3::identity() - k * 0.5 + k * k / 12.0
    } else {
        let half = 0.5 * theta;
        let cot = half.cos() / half.sin();
        Matrix3::identity() - k * 0.5 + k * k * ((1.0 - half * cot) / (theta * theta))
    }
}

/// SE(3) exponential of `ξ = [ρ; φ]`: rotation `exp(φ^)`, translation `J(φ) ρ`.
pub fn se3_exp(xi: &Vec6) -> Iso3 {
    let rho = Vec3::new(xi[0], xi[1], xi[2]);
    let phi = Vec3::new(xi[3], xi[4], xi[5]);
    let rotation = UnitQuaternion::from_scaled_axis(phi);
    let t = so3_left_jacobian(&phi) * rho;
    Iso3::from_parts(Translation3::from(t), rotation)
}

/// SE(3) logarithm, the inverse of [`se3_exp`] for rotation angles below π.
pub fn se3_log(t: &Iso3) -> Vec6 {
    let phi = t.rotation.scaled_axis();
    let rho = so3_left_jacobian_inv(&phi) * t.translation.vector;
    Vec6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z)
}

/// The adjoint `Ad(T) = [C  r^C; 0  C]` of `T = {C, r}`, so that
/// `T exp(ξ^) = exp((Ad(T) ξ)^) T`: it moves a right perturbation to the left.
pub fn adjoint(t: &Iso3) -> Mat6 {
    let c = t.rotation.to_rotation_matrix().into_inner();
    let r = t.translation.vector;
    let mut a = Mat6::zeros();
    a.fixed_view_mut::<3, 3>(0, 0).copy_from(&c);
    a.fixed_view_mut::<3, 3>(0, 3).copy_from(&(skew(&r) * c));
    a.fixed_view_mut::<3, 3>(3, 3).copy_from(&c);
    a
}

/// A pose at `position` with yaw `yaw_rad` about +z (roll = pitch = 0), as `world_from_vehicle`.
pub fn world_from_vehicle_planar(position: &Pt3, yaw_rad: Real) -> Iso3 {
    Iso3::from_parts(
        Translation3::from(position.coords),
        UnitQuaternion::from_axis_angle(&Vec3::z_axis(), yaw_rad),
    )
}

/// Rotation of the optical camera frame (x right, y down, z forward) in a body frame
/// (x forward, y left, z up): `body_from_optical`.
pub fn body_from_optical_rotation() -> Rotation3<Real> {
    // Columns are the optical axes in body coordinates: x_opt = −y_body, y_opt = −z_body,
    // z_opt = +x_body.
    Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    ))
}

/// Symmetrizes a square matrix in place: `(A + Aᵀ)/2`.
pub fn symmetrize(m: &mut Mat6) {
    *m = (*m + m.transpose()) * 0.5;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn examples() -> Vec<Vec6> {
        vec![
            Vec6::new(0.1, -0.2, 0.3, 0.0, 0.0, 0.0),
            Vec6::new(0.0, 0.0, 0.0, 1e-9, -2e-9, 1e-9),
            Vec6::new(1.0, 2.0, -0.5, 0.3, -0.1, 0.7),
            Vec6::new(-0.4, 0.2, 0.1, 0.0, 0.0, 3.1),
            Vec6::new(0.3, 0.0, 2.0, 1.5, 1.0, -0.5),
        ]
    }

    #[test]
    fn exp_log_round_trip_on_examples_including_near_zero_and_near_pi() {
        let ex = examples();
        assert!(ex.len() >= 5);
        for xi in ex {
            let back = se3_log(&se3_exp(&xi));
            assert!((back - xi).norm() < 1e-9, "{xi:?} -> {back:?}");
        }
    }

    #[test]
    fn exp_matches_matrix_exponential_series() {
        for xi in examples() {
            // 4×4 matrix exponential by series, an independent computation.
            let rho = Vec3::new(xi[0], xi[1], xi[2]);
            let phi = Vec3::new(xi[3], xi[4], xi[5]);
            let mut x = nalgebra::Matrix4::<f64>::zeros();
            x.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(&phi));
            x.fixed_view_mut::<3, 1>(0, 3).copy_from(&rho);
            let mut term = nalgebra::Matrix4::<f64>::identity();
            let mut sum = term;
            for k in 1..60 {
                term = term * x / k as f64;
                sum += term;
            }
            let t = se3_exp(&xi).to_homogeneous();
            assert!((t - sum).norm() < 1e-9, "{xi:?}");
        }
    }

    #[test]
    fn odot_satisfies_its_defining_identity() {
        let p = Vector4::new(0.3, -1.2, 2.5, 1.0);
        for xi in examples() {
            let rho = Vec3::new(xi[0], xi[1], xi[2]);
            let phi = Vec3::new(xi[3], xi[4], xi[5]);
            let mut hat = nalgebra::Matrix4::<f64>::zeros();
            hat.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(&phi));
            hat.fixed_view_mut::<3, 1>(0, 3).copy_from(&rho);
            assert!((hat * p - odot(&p) * xi).norm() < 1e-12);
        }
    }

    #[test]
    fn adjoint_moves_perturbations_from_right_to_left() {
        let t = se3_exp(&Vec6::new(0.5, -0.3, 1.0, 0.2, 0.4, -0.6));
        for xi in examples() {
            let lhs = t * se3_exp(&xi);
            let rhs = se3_exp(&(adjoint(&t) * xi)) * t;
            assert!((lhs.to_homogeneous() - rhs.to_homogeneous()).norm() < 1e-9);
        }
    }

    #[test]
    fn optical_frame_looks_along_body_x() {
        let r = body_from_optical_rotation();
        assert!((r * Vec3::z() - Vec3::x()).norm() < 1e-15);
        assert!((r * Vec3::x() + Vec3::y()).norm() < 1e-15);
        assert!((r * Vec3::y() + Vec3::z()).norm() < 1e-15);
        assert!((r.matrix().determinant() - 1.0).abs() < 1e-15);
    }
}

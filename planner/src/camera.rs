//! Camera and measurement model: pinhole projection, tag corners, and the measurement
//! Jacobian `G = S Z` shared by the planner's Fisher information and the EKF's correction.
//!
//! ```text
//! corner in camera   z = Dᵀ T_cv T_vw p_w = [X Y Z]ᵀ                         (Eq. 6)
//! pixel              g = [f_u X/Z + c_u,  f_v Y/Z + c_v]ᵀ                    (Eq. 7)
//! Jacobian           G = ∂g/∂ε = S Z                                         (Eq. 9)
//!                    S = [f_u/Z  0  −f_u X/Z²;  0  f_v/Z  −f_v Y/Z²]          (Eq. 10)
//!                    Z = Dᵀ T_cv (T_vw p_w)^⊙ = C_cv [1  −(p_v)^]             (Eq. 11-13)
//! Fisher information I = Gᵀ Σ⁻¹ G, Σ = σ² 1 per pixel coordinate              (Eq. 4)
//! ```
//!
//! `ε` is a left perturbation of `T_vw` (translation first): `T_vw = exp(ε^) T̄_vw`.
//! Pixels: u right, v down, origin at the top-left corner of the image; the image covers
//! `[0, width) × [0, height)`. FIM units: px²/m² for the ρ block, px²/rad² for the φ block.

use nalgebra::{Matrix2x3, SMatrix, SVector, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::math::{body_from_optical_rotation, odot3, Iso3, Mat6, Pt3, Real, Vec2, Vec3};

/// The four pixel coordinates of a tag, stacked `[u1 v1 u2 v2 u3 v3 u4 v4]`.
pub type TagPixels = SVector<Real, 8>;
/// The 8×6 Jacobian of a tag's four corners with respect to a left perturbation of `T_vw`.
pub type TagJacobian = SMatrix<Real, 8, 6>;

/// A rectified pinhole camera (Eq. 7).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pinhole {
    /// Focal length along u, pixels.
    pub fu_px: Real,
    /// Focal length along v, pixels.
    pub fv_px: Real,
    /// Principal point u, pixels.
    pub cu_px: Real,
    /// Principal point v, pixels.
    pub cv_px: Real,
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
}

impl Pinhole {
    /// The Parrot Bebop 2 front camera of its public ROS driver calibration (DESIGN.md).
    pub const BEBOP2: Pinhole = Pinhole {
        fu_px: 537.29,
        fv_px: 527.00,
        cu_px: 427.33,
        cv_px: 240.23,
        width_px: 856,
        height_px: 480,
    };

    /// Projects a point in the optical frame to pixels; `None` unless it is in front (Z > 0).
    pub fn project(&self, p_in_camera: &Vec3) -> Option<Vec2> {
        if p_in_camera.z <= 0.0 {
            return None;
        }
        let inv_z = 1.0 / p_in_camera.z;
        Some(Vec2::new(
            self.fu_px * p_in_camera.x * inv_z + self.cu_px,
            self.fv_px * p_in_camera.y * inv_z + self.cv_px,
        ))
    }

    /// `S` of Eq. 10: the 2×3 Jacobian of [`Pinhole::project`] at a point with Z > 0.
    pub fn projection_jacobian(&self, p_in_camera: &Vec3) -> Matrix2x3<Real> {
        let inv_z = 1.0 / p_in_camera.z;
        let inv_z2 = inv_z * inv_z;
        Matrix2x3::new(
            self.fu_px * inv_z,
            0.0,
            -self.fu_px * p_in_camera.x * inv_z2,
            0.0,
            self.fv_px * inv_z,
            -self.fv_px * p_in_camera.y * inv_z2,
        )
    }

    /// Whether a pixel lies in `[0, width) × [0, height)`.
    pub fn contains(&self, uv: &Vec2) -> bool {
        uv.x >= 0.0 && uv.y >= 0.0 && uv.x < self.width_px as Real && uv.y < self.height_px as Real
    }

    /// Horizontal field of view, radians.
    pub fn hfov_rad(&self) -> Real {
        2.0 * (self.width_px as Real / (2.0 * self.fu_px)).atan()
    }

    /// Vertical field of view, radians.
    pub fn vfov_rad(&self) -> Real {
        2.0 * (self.height_px as Real / (2.0 * self.fv_px)).atan()
    }
}

/// A camera mounted on the vehicle: intrinsics and `T_cv = camera_from_vehicle`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraRig {
    /// Intrinsics.
    pub pinhole: Pinhole,
    /// `T_cv`: maps vehicle-frame points into the optical camera frame.
    pub camera_from_vehicle: Iso3,
}

impl CameraRig {
    /// A forward-looking camera at `offset_in_vehicle` (metres, vehicle frame) tilted down by
    /// `tilt_down_rad` about the vehicle's y axis (0 for the Bebop 2 default).
    pub fn forward(pinhole: Pinhole, offset_in_vehicle: Vec3, tilt_down_rad: Real) -> Self {
        let tilt = UnitQuaternion::from_axis_angle(&Vec3::y_axis(), tilt_down_rad);
        let vehicle_from_camera = Iso3::from_parts(
            Translation3::from(offset_in_vehicle),
            tilt * UnitQuaternion::from_rotation_matrix(&body_from_optical_rotation()),
        );
        CameraRig {
            pinhole,
            camera_from_vehicle: vehicle_from_camera.inverse(),
        }
    }

    /// The Bebop 2 default: the camera 0.10 m ahead of the vehicle origin, no tilt.
    pub fn bebop2() -> Self {
        Self::forward(Pinhole::BEBOP2, Vec3::new(0.10, 0.0, 0.0), 0.0)
    }

    /// `T_cw = T_cv T_vw`.
    pub fn camera_from_world(&self, vehicle_from_world: &Iso3) -> Iso3 {
        self.camera_from_vehicle * vehicle_from_world
    }

    /// The camera centre in the world frame.
    pub fn center_in_world(&self, vehicle_from_world: &Iso3) -> Pt3 {
        self.camera_from_world(vehicle_from_world).inverse() * Pt3::origin()
    }

    /// Eq. 6-7 for the four corners: the pixels, or `None` if a corner is not in front of the
    /// camera. Image bounds are not checked here.
    pub fn project_corners(
        &self,
        vehicle_from_world: &Iso3,
        corners: &[Pt3; 4],
    ) -> Option<[Vec2; 4]> {
        let camera_from_world = self.camera_from_world(vehicle_from_world);
        let mut uv = [Vec2::zeros(); 4];
        for (k, c) in corners.iter().enumerate() {
            uv[k] = self.pinhole.project(&(camera_from_world * c).coords)?;
        }
        Some(uv)
    }

    /// The measurement model of a tag and its Jacobian `G = S Z` (Eq. 9-13), or `None` if a
    /// corner is not in front of the camera.
    pub fn measure(
        &self,
        vehicle_from_world: &Iso3,
        corners: &[Pt3; 4],
    ) -> Option<(TagPixels, TagJacobian)> {
        let c_cv = self
            .camera_from_vehicle
            .rotation
            .to_rotation_matrix()
            .into_inner();
        let mut g = TagPixels::zeros();
        let mut jac = TagJacobian::zeros();
        for (k, corner) in corners.iter().enumerate() {
            let p_in_vehicle = vehicle_from_world * corner;
            let p_in_camera = (self.camera_from_vehicle * p_in_vehicle).coords;
            let uv = self.pinhole.project(&p_in_camera)?;
            let s = self.pinhole.projection_jacobian(&p_in_camera);
            let z = c_cv * odot3(&p_in_vehicle.coords);
            g[2 * k] = uv.x;
            g[2 * k + 1] = uv.y;
            jac.fixed_view_mut::<2, 6>(2 * k, 0).copy_from(&(s * z));
        }
        Some((g, jac))
    }
}

/// The corner noise of the measurement model: isotropic, per pixel coordinate, growing with the
/// distance from the camera centre to the tag centre, `σ(d) = sigma_px + sigma_px_per_m · d`
/// (the paper's constant Σ when `sigma_px_per_m` is 0, the default). The planner's FIMs, the
/// sim's corner noise and the filter's R all take σ from here.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CornerNoise {
    /// Standard deviation at zero distance, pixels.
    pub sigma_px: Real,
    /// Growth of the standard deviation with distance, pixels per metre.
    pub sigma_px_per_m: Real,
}

impl CornerNoise {
    /// σ for a tag centred `distance_m` from the camera centre, pixels.
    pub fn sigma_at(&self, distance_m: Real) -> Real {
        self.sigma_px + self.sigma_px_per_m * distance_m
    }
}

/// Fisher information of one tag's corners (Eq. 4): `Gᵀ G / σ²` for isotropic pixel noise.
pub fn tag_information(jacobian: &TagJacobian, sigma_px: Real) -> Mat6 {
    let mut fim = jacobian.transpose() * jacobian / (sigma_px * sigma_px);
    crate::math::symmetrize(&mut fim);
    fim
}

/// A square tag in the world: centre, outward unit normal (horizontal for wall tags), side.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TagGeometry {
    /// Centre of the printed square, world frame, metres.
    pub center: Pt3,
    /// Outward unit normal of the face it is on (the tag faces along it).
    pub normal: Vec3,
    /// Side length of the square, metres.
    pub size_m: Real,
}

impl TagGeometry {
    /// The four corners, as a viewer facing the tag sees them: bottom-left, bottom-right,
    /// top-right, top-left (counter-clockwise in the viewer's picture, as AprilTag 3 orders
    /// them). "Right" is `z × n`, "up" is `+z`.
    pub fn corners(&self) -> [Pt3; 4] {
        let up = Vec3::z();
        let right = up.cross(&self.normal).normalize();
        let h = 0.5 * self.size_m;
        let c = self.center;
        [
            c - right * h - up * h,
            c + right * h - up * h,
            c + right * h + up * h,
            c - right * h + up * h,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{se3_exp, world_from_vehicle_planar, Vec6};

    fn wall_tag(size_m: Real) -> TagGeometry {
        // A tag on a wall at x = 4 facing west (−x), at 1.5 m.
        TagGeometry {
            center: Pt3::new(4.0, 0.3, 1.5),
            normal: -Vec3::x(),
            size_m,
        }
    }

    fn poses() -> Vec<Iso3> {
        vec![
            world_from_vehicle_planar(&Pt3::new(0.0, 0.0, 1.5), 0.0).inverse(),
            world_from_vehicle_planar(&Pt3::new(1.0, -0.5, 1.3), 0.2).inverse(),
            world_from_vehicle_planar(&Pt3::new(2.5, 1.0, 1.8), -0.3).inverse(),
            (world_from_vehicle_planar(&Pt3::new(0.5, 0.2, 1.4), 0.1)
                * se3_exp(&Vec6::new(0.0, 0.0, 0.0, 0.05, -0.08, 0.0)))
            .inverse(),
        ]
    }

    #[test]
    fn jacobian_matches_central_finite_differences() {
        let rig = CameraRig::bebop2();
        let tags = [
            wall_tag(0.23),
            wall_tag(0.12),
            TagGeometry {
                center: Pt3::new(3.0, 1.5, 1.0),
                normal: -Vec3::x(),
                size_m: 0.165,
            },
        ];
        let mut checked = 0;
        for t_vw in poses() {
            for tag in &tags {
                let corners = tag.corners();
                let Some((_, jac)) = rig.measure(&t_vw, &corners) else {
                    continue;
                };
                let h = 1e-6;
                for j in 0..6 {
                    let mut d = Vec6::zeros();
                    d[j] = h;
                    let (gp, _) = rig.measure(&(se3_exp(&d) * t_vw), &corners).unwrap();
                    let (gm, _) = rig.measure(&(se3_exp(&-d) * t_vw), &corners).unwrap();
                    let fd = (gp - gm) / (2.0 * h);
                    let err = (fd - jac.column(j)).norm();
                    // Central differences are O(h²) accurate; pixels are O(100).
                    assert!(err < 1e-4 * (1.0 + fd.norm()), "column {j}: {err}");
                }
                checked += 1;
            }
        }
        assert!(checked >= 8, "too few pose/tag pairs checked: {checked}");
    }

    #[test]
    fn projection_of_a_point_ahead_lands_at_the_principal_point() {
        let rig = CameraRig::bebop2();
        let t_vw = Iso3::identity();
        let p = Pt3::new(3.0, 0.0, 0.0); // 3 m ahead of the vehicle, on the optical axis
        let uv = rig
            .pinhole
            .project(&(rig.camera_from_world(&t_vw) * p).coords)
            .unwrap();
        assert!((uv - Vec2::new(427.33, 240.23)).norm() < 1e-12);
        // A point to the left of the vehicle appears left in the image (smaller u).
        let uv_left = rig
            .pinhole
            .project(&(rig.camera_from_world(&t_vw) * Pt3::new(3.0, 0.5, 0.0)).coords)
            .unwrap();
        assert!(uv_left.x < uv.x);
        // A point above appears higher (smaller v).
        let uv_up = rig
            .pinhole
            .project(&(rig.camera_from_world(&t_vw) * Pt3::new(3.0, 0.0, 0.5)).coords)
            .unwrap();
        assert!(uv_up.y < uv.y);
    }

    #[test]
    fn information_is_symmetric_psd_and_grows_when_nearer() {
        let rig = CameraRig::bebop2();
        let tag = wall_tag(0.23);
        // Same line of sight: the vehicle slides along −x towards the tag, facing it.
        let far = world_from_vehicle_planar(&Pt3::new(-2.0, 0.3, 1.5), 0.0).inverse();
        let near = world_from_vehicle_planar(&Pt3::new(1.5, 0.3, 1.5), 0.0).inverse();
        let f_far = tag_information(&rig.measure(&far, &tag.corners()).unwrap().1, 1.0);
        let f_near = tag_information(&rig.measure(&near, &tag.corners()).unwrap().1, 1.0);
        for f in [&f_far, &f_near] {
            assert!((f - f.transpose()).norm() < 1e-9 * f.norm());
            let eig = f.symmetric_eigen().eigenvalues;
            assert!(eig.min() > -1e-9 * eig.max(), "{eig:?}");
        }
        let tr_rho = |f: &Mat6| f[(0, 0)] + f[(1, 1)] + f[(2, 2)];
        assert!(tr_rho(&f_near) > 2.0 * tr_rho(&f_far));
    }

    #[test]
    fn corners_are_ordered_counter_clockwise_for_the_viewer() {
        let rig = CameraRig::bebop2();
        let tag = wall_tag(0.5);
        let t_vw = world_from_vehicle_planar(&Pt3::new(1.0, 0.3, 1.5), 0.0).inverse();
        let uv = rig.project_corners(&t_vw, &tag.corners()).unwrap();
        // bottom-left has the largest v and smallest u, top-right the smallest v, largest u
        assert!(uv[0].x < uv[1].x && uv[0].y > uv[3].y);
        assert!(uv[2].x > uv[3].x && uv[2].y < uv[1].y);
    }
}

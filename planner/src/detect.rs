//! Tag detectability (Algorithm 2), one rule for the planner and the sim.
//!
//! ```text
//! detected  ⇔  ‖c_cam − c_tag‖ < DoV                       (3D, camera centre to tag centre)
//!           ∧  n_tag · (c_cam − c_tag) > 0                   (the tag faces the camera)
//!           ∧  every corner has Z > 0 and its pixel in [0, W) × [0, H)   (Eq. 7-8)
//!           ∧  min over the 4 projected sides > SL_min       (pixels)
//!           ∧  no corner is occluded                         (line of sight)
//! ```
//!
//! The line-of-sight test is the caller's: the planner tests the 2D segment from the camera to
//! each corner against the slice's obstacle edges ([`Slice::blocked`]), the sim casts 3D rays
//! through rapier3d colliders. Everything else is here, once.

use serde::{Deserialize, Serialize};

use crate::camera::{CameraRig, TagGeometry};
use crate::math::{Iso3, Pt2, Pt3, Real, Vec2};
use crate::scene::Slice;

/// The limits of detection (from `[uav]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectionLimits {
    /// Depth of view, metres.
    pub dov_m: Real,
    /// Minimum projected side, pixels.
    pub sl_min_px: Real,
}

/// Why a tag is or is not detected, in the order the checks run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Visibility {
    /// Detected: its four corner pixels and its smallest projected side.
    Detected {
        /// Corner pixels (bottom-left, bottom-right, top-right, top-left).
        corners_px: [Vec2; 4],
        /// Smallest projected side, pixels.
        min_side_px: Real,
    },
    /// Farther than the depth of view.
    TooFar,
    /// Its face points away from the camera.
    FacingAway,
    /// A corner is behind the camera.
    BehindCamera,
    /// A corner projects outside the image.
    OutsideImage,
    /// Smallest projected side not above SL_min; carries that side.
    TooSmall(Real),
    /// A corner is hidden.
    Occluded,
}

impl Visibility {
    /// Whether the tag is detected.
    pub fn is_detected(&self) -> bool {
        matches!(self, Visibility::Detected { .. })
    }
}

/// The smallest side of the projected quadrilateral, pixels.
pub fn min_projected_side(corners_px: &[Vec2; 4]) -> Real {
    (0..4)
        .map(|k| (corners_px[(k + 1) % 4] - corners_px[k]).norm())
        .fold(Real::INFINITY, Real::min)
}

/// A camera pose, `T_cw = T_cv T_vw` and the camera centre in the world, computed once for
/// the many tags checked from one vehicle pose.
#[derive(Clone, Copy, Debug)]
pub struct CameraView {
    /// `T_cw`.
    pub camera_from_world: Iso3,
    /// The camera centre in the world frame.
    pub center_in_world: Pt3,
}

impl CameraView {
    /// The camera of `rig` on the vehicle at `vehicle_from_world`.
    pub fn new(rig: &CameraRig, vehicle_from_world: &Iso3) -> CameraView {
        let camera_from_world = rig.camera_from_world(vehicle_from_world);
        CameraView {
            camera_from_world,
            center_in_world: camera_from_world.inverse() * Pt3::origin(),
        }
    }
}

/// Every check of Algorithm 2 but line of sight; `None` when they all pass, with the pixels.
pub fn check_geometry(
    rig: &CameraRig,
    limits: &DetectionLimits,
    vehicle_from_world: &Iso3,
    tag: &TagGeometry,
) -> Result<[Vec2; 4], Visibility> {
    check_geometry_from(
        rig,
        limits,
        &CameraView::new(rig, vehicle_from_world),
        tag,
        &tag.corners(),
    )
}

/// [`check_geometry`] from a camera view and the tag's corners computed once by the caller.
pub fn check_geometry_from(
    rig: &CameraRig,
    limits: &DetectionLimits,
    view: &CameraView,
    tag: &TagGeometry,
    corners: &[Pt3; 4],
) -> Result<[Vec2; 4], Visibility> {
    let to_cam = view.center_in_world - tag.center;
    if to_cam.norm() >= limits.dov_m {
        return Err(Visibility::TooFar);
    }
    if tag.normal.dot(&to_cam) <= 0.0 {
        return Err(Visibility::FacingAway);
    }
    let mut px = [Vec2::zeros(); 4];
    for (k, c) in corners.iter().enumerate() {
        let p = (view.camera_from_world * c).coords;
        let Some(uv) = rig.pinhole.project(&p) else {
            return Err(Visibility::BehindCamera);
        };
        if !rig.pinhole.contains(&uv) {
            return Err(Visibility::OutsideImage);
        }
        px[k] = uv;
    }
    let side = min_projected_side(&px);
    if side <= limits.sl_min_px {
        return Err(Visibility::TooSmall(side));
    }
    Ok(px)
}

/// Algorithm 2 with a caller's occlusion test: `occluded(camera_centre, corner)`.
pub fn visibility(
    rig: &CameraRig,
    limits: &DetectionLimits,
    vehicle_from_world: &Iso3,
    tag: &TagGeometry,
    occluded: impl FnMut(&Pt3, &Pt3) -> bool,
) -> Visibility {
    let view = CameraView::new(rig, vehicle_from_world);
    visibility_from(rig, limits, &view, tag, &tag.corners(), occluded)
}

/// [`visibility`] from a camera view and the tag's corners computed once by the caller.
pub fn visibility_from(
    rig: &CameraRig,
    limits: &DetectionLimits,
    view: &CameraView,
    tag: &TagGeometry,
    corners: &[Pt3; 4],
    mut occluded: impl FnMut(&Pt3, &Pt3) -> bool,
) -> Visibility {
    let px = match check_geometry_from(rig, limits, view, tag, corners) {
        Ok(px) => px,
        Err(v) => return v,
    };
    if corners.iter().any(|c| occluded(&view.center_in_world, c)) {
        return Visibility::Occluded;
    }
    Visibility::Detected {
        min_side_px: min_projected_side(&px),
        corners_px: px,
    }
}

/// The planner's occlusion test: the 2D segment from the camera to the corner crosses or
/// touches an obstacle edge of the slice.
pub fn slice_occlusion(slice: &Slice) -> impl FnMut(&Pt3, &Pt3) -> bool + '_ {
    move |cam, corner| slice.blocked(&Pt2::new(cam.x, cam.y), &Pt2::new(corner.x, corner.y))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{world_from_vehicle_planar, Vec3};
    use crate::scenario::Scenario;
    use crate::scene::Slice;

    const BOX: &str = r#"
[project]
name = "box"
[[phase]]
name = "T1"
[[element]]
id = "W"
kind = "wall"
footprint = [[4.0, -3.0], [4.2, -3.0], [4.2, 3.0], [4.0, 3.0]]
z = [0.0, 3.0]
[[element]]
id = "BLOCK"
kind = "partition"
footprint = [[2.0, 1.5], [2.1, 1.5], [2.1, 3.0], [2.0, 3.0]]
z = [0.0, 3.0]
[[element]]
id = "W2"
kind = "wall"
footprint = [[-6.2, -3.0], [-6.0, -3.0], [-6.0, 3.0], [-6.2, 3.0]]
z = [0.0, 3.0]
[[roi]]
id = "R"
polygon = [[-2.0, -2.0], [3.5, -2.0], [3.5, 2.0], [-2.0, 2.0]]
"#;

    fn setup() -> (Scenario, Slice, CameraRig, DetectionLimits) {
        let s = Scenario::parse(BOX, "box", &[]).unwrap();
        let slice = Slice::new(&s, 0, 1.5);
        let limits = DetectionLimits {
            dov_m: s.uav.dov_m,
            sl_min_px: s.uav.sl_min_px,
        };
        (s, slice, CameraRig::bebop2(), limits)
    }

    fn west_face_tag(y: Real, size: Real) -> TagGeometry {
        TagGeometry {
            center: Pt3::new(4.0 - 1e-4, y, 1.5),
            normal: -Vec3::x(),
            size_m: size,
        }
    }

    fn facing_east_at(x: Real, y: Real) -> Iso3 {
        world_from_vehicle_planar(&Pt3::new(x, y, 1.5), 0.0).inverse()
    }

    #[test]
    fn plainly_visible_tag_is_detected() {
        let (_, slice, rig, lim) = setup();
        let v = visibility(
            &rig,
            &lim,
            &facing_east_at(2.0, 0.0),
            &west_face_tag(0.0, 0.23),
            slice_occlusion(&slice),
        );
        assert!(v.is_detected(), "{v:?}");
    }

    #[test]
    fn each_failure_is_reported() {
        let (_, slice, rig, lim) = setup();
        let tag = west_face_tag(0.0, 0.23);
        // Behind the wall: the camera east of the wall, looking west at the tag's back.
        let behind =
            world_from_vehicle_planar(&Pt3::new(6.0, 0.0, 1.5), std::f64::consts::PI).inverse();
        assert_eq!(
            visibility(&rig, &lim, &behind, &tag, slice_occlusion(&slice)),
            Visibility::FacingAway
        );
        // A tag on the far face of the partition is hidden by it.
        let hidden = west_face_tag(2.5, 0.23);
        let v = visibility(
            &rig,
            &lim,
            &facing_east_at(1.0, 2.5),
            &hidden,
            slice_occlusion(&slice),
        );
        assert_eq!(v, Visibility::Occluded);
        // Facing away from the tag: behind the camera.
        let away =
            world_from_vehicle_planar(&Pt3::new(2.0, 0.0, 1.5), std::f64::consts::PI).inverse();
        assert_eq!(
            visibility(&rig, &lim, &away, &tag, slice_occlusion(&slice)),
            Visibility::BehindCamera
        );
        // Looking north: the tag is outside the image.
        let side = world_from_vehicle_planar(&Pt3::new(2.0, 0.0, 1.5), 1.2).inverse();
        assert_eq!(
            visibility(&rig, &lim, &side, &tag, slice_occlusion(&slice)),
            Visibility::OutsideImage
        );
        // A 3 cm tag at 3.5 m projects to about 4.6 px.
        let tiny = west_face_tag(0.0, 0.03);
        assert!(matches!(
            visibility(
                &rig,
                &lim,
                &facing_east_at(0.5, 0.0),
                &tiny,
                slice_occlusion(&slice)
            ),
            Visibility::TooSmall(_)
        ));
        // Beyond the depth of view.
        let far = facing_east_at(-4.5, 0.0);
        assert_eq!(
            visibility(&rig, &lim, &far, &tag, slice_occlusion(&slice)),
            Visibility::TooFar
        );
    }
}

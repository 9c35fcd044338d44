//! The site in one phase as rapier3d colliders: the standing elements as solids, the plan's
//! tags as thin sensor squares, the active no-fly zones as sensor volumes, and the Bebop 2 as a
//! kinematic position-based body with a cuboid collider.
//!
//! ```text
//! element      footprint (a simple polygon) × [z0, z1]: one convex prism if the footprint is
//!              convex, else a compound of the prisms of its ear-clipping triangles (solid
//!              everywhere, so rays and sweeps starting inside still hit); built from its faces
//! tag          a sensor cuboid  size × size × 20 µm  centred on the tag (0.1 mm in front of its
//!              face), x along "right" = z × n, y up, z along the outward normal n
//! no-fly zone  polygon × z-range (all altitudes: ±1 km), sensor prisms like elements
//! vehicle      cuboid of [uav] body_size_m centred on the vehicle origin, axes of the vehicle
//! ```
//!
//! Line of sight (DESIGN.md, "Detectability"): a corner is hidden when the segment from the
//! camera centre to it hits a solid (an element) before the corner:
//! `origin + dir · t`, `dir` the unit vector towards the corner, `t < ‖corner − camera‖`.
//! Sensors (tags, no-fly zones) and the vehicle never block. A tag's own face is 0.1 mm behind
//! its corners, so it never hides them.
//!
//! A path is tested by sweeping the vehicle's cuboid between consecutive ground-truth samples
//! (rapier's nonlinear shape cast: the constant linear and angular velocity between the two
//! poses); touching counts. A collision with an element or an intrusion into an active no-fly
//! zone refuses the path with the time, the vehicle position and the element or zone id.
//!
//! rapier3d 0.36 uses glam-based math (`glamx`); conversions from the project's nalgebra types
//! happen only in this module (`to_vector`, `to_pose`).

use planner::camera::{CameraRig, TagGeometry};
use planner::detect::{self, DetectionLimits, Visibility};
use planner::geometry::signed_area2;
use planner::math::{Iso3, Pt2, Pt3, Real, Vec3};
use planner::plan::PlannedTag;
use planner::scenario::Scenario;
use rapier3d_f64::math::{Pose, Rotation, Vector};
use rapier3d_f64::parry::query::NonlinearRigidMotion;
use rapier3d_f64::prelude::{
    Collider, ColliderBuilder, ColliderHandle, PhysicsWorld, QueryFilter, Ray, RigidBodyBuilder,
    RigidBodyHandle, SharedShape,
};

use crate::flight::GroundTruth;

/// Half the thickness of a tag's sensor square, metres (the tag itself is a plane).
const TAG_HALF_THICKNESS_M: Real = 1e-5;
/// Beyond this distance the clearance of a path sample is not measured, metres.
const CLEARANCE_RANGE_M: Real = 10.0;
/// Vertical half-extent of a no-fly zone that covers every altitude, metres.
const ALL_ALTITUDES_HALF_M: Real = 1e3;

/// What a collider stands for, kept in its `user_data`: kind in the high 64 bits, index in the
/// low 64 bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Body {
    /// `scenario.elements[i]`.
    Element(usize),
    /// `World::tags()[i]`.
    Tag(usize),
    /// `scenario.no_fly[i]`.
    NoFly(usize),
    /// The vehicle.
    Vehicle,
}

impl Body {
    fn encode(self) -> u128 {
        let (kind, index) = match self {
            Body::Element(i) => (1u128, i),
            Body::Tag(i) => (2, i),
            Body::NoFly(i) => (3, i),
            Body::Vehicle => (4, 0),
        };
        (kind << 64) | index as u128
    }

    fn decode(data: u128) -> Option<Body> {
        let index = (data & u128::from(u64::MAX)) as usize;
        match data >> 64 {
            1 => Some(Body::Element(index)),
            2 => Some(Body::Tag(index)),
            3 => Some(Body::NoFly(index)),
            4 => Some(Body::Vehicle),
            _ => None,
        }
    }

    /// The body a collider stands for.
    pub fn of(collider: &Collider) -> Option<Body> {
        Body::decode(collider.user_data)
    }
}

/// A world that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldError {
    /// An element footprint (or no-fly polygon) that cannot be turned into convex prisms.
    #[error("{what} `{id}`: {reason}; check that its footprint is a simple polygon with distinct vertices")]
    Polygon {
        /// `element` or `no-fly zone`.
        what: &'static str,
        /// Its id.
        id: String,
        /// What failed.
        reason: String,
    },
    /// A planned tag with an unusable geometry.
    #[error("tag {tag_id} at `{location}`: {reason}; fix the plan file")]
    Tag {
        /// AprilTag id.
        tag_id: u32,
        /// Location key.
        location: String,
        /// What is wrong.
        reason: String,
    },
    /// `[uav] body_size_m` not positive.
    #[error("[uav] body_size_m = {0:?}: give the vehicle's length, width and height in metres, all positive")]
    BodySize([Real; 3]),
}

/// A path the vehicle cannot fly, with where and what to change.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    /// The vehicle's body touches an element.
    #[error(
        "the path collides with element `{element}` at t = {t_s:.2} s, vehicle at ({:.3}, {:.3}, {:.3}) m: move [flight] waypoints away from it, change [flight] margin_m or altitude_m",
        position_m[0], position_m[1], position_m[2]
    )]
    Collision {
        /// Time of first contact, seconds.
        t_s: Real,
        /// Vehicle origin then, world frame, metres.
        position_m: [Real; 3],
        /// Element id.
        element: String,
    },
    /// The vehicle's body enters an active no-fly zone.
    #[error(
        "the path enters no-fly zone `{zone}` at t = {t_s:.2} s, vehicle at ({:.3}, {:.3}, {:.3}) m: move [flight] waypoints out of it or change [flight] margin_m",
        position_m[0], position_m[1], position_m[2]
    )]
    NoFly {
        /// Time of entry, seconds.
        t_s: Real,
        /// Vehicle origin then, world frame, metres.
        position_m: [Real; 3],
        /// No-fly zone id.
        zone: String,
    },
}

/// A tag standing on site.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldTag {
    /// AprilTag id.
    pub tag_id: u32,
    /// Location key in the plan.
    pub location: String,
    /// Its square.
    pub geometry: TagGeometry,
    /// Its sensor collider.
    pub collider: ColliderHandle,
}

/// The first solid a segment hits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Index of the element in `scenario.elements`.
    pub element: usize,
    /// Distance from the segment's start, metres.
    pub distance_m: Real,
}

/// The site of one phase in rapier3d.
pub struct World {
    /// The rapier state (bodies, colliders, broad phase for scene queries).
    pub physics: PhysicsWorld,
    /// Phase index.
    pub phase: usize,
    /// Ids of the scenario's elements (by index), for messages.
    element_ids: Vec<String>,
    /// Ids of the scenario's no-fly zones (by index).
    no_fly_ids: Vec<String>,
    /// Colliders of the standing elements.
    pub element_colliders: Vec<(usize, ColliderHandle)>,
    /// Colliders of the active no-fly zones.
    pub no_fly_colliders: Vec<(usize, ColliderHandle)>,
    tags: Vec<WorldTag>,
    /// The vehicle's kinematic body.
    pub vehicle: RigidBodyHandle,
    /// The vehicle's cuboid collider.
    pub vehicle_collider: ColliderHandle,
    /// Radius of the sphere around the vehicle origin that contains its cuboid, metres.
    pub vehicle_radius_m: Real,
}

/// A nalgebra vector or point as a rapier (glam) vector.
pub fn to_vector(v: &Vec3) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// A nalgebra rigid transform as a rapier (glam) pose.
pub fn to_pose(iso: &Iso3) -> Pose {
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        to_vector(&iso.translation.vector),
        Rotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

fn is_convex_ccw(poly: &[Pt2]) -> bool {
    let n = poly.len();
    (0..n).all(|i| {
        let (a, b, c) = (poly[i], poly[(i + 1) % n], poly[(i + 2) % n]);
        (b - a).perp(&(c - b)) >= -1e-12
    })
}

fn in_triangle(p: &Pt2, a: &Pt2, b: &Pt2, c: &Pt2) -> bool {
    let s1 = (b - a).perp(&(p - a));
    let s2 = (c - b).perp(&(p - b));
    let s3 = (a - c).perp(&(p - c));
    s1 >= 0.0 && s2 >= 0.0 && s3 >= 0.0
}

/// Ear-clipping triangulation of a simple polygon (any orientation): triangles as vertex
/// indices, counter-clockwise. `None` if no ear is found (not a simple polygon).
pub fn triangulate(poly: &[Pt2]) -> Option<Vec<[usize; 3]>> {
    let mut idx: Vec<usize> = (0..poly.len()).collect();
    if signed_area2(poly) < 0.0 {
        idx.reverse();
    }
    let mut out = Vec::new();
    while idx.len() > 3 {
        let m = idx.len();
        let ear = (0..m).find(|&k| {
            let (ia, ib, ic) = (idx[(k + m - 1) % m], idx[k], idx[(k + 1) % m]);
            let (a, b, c) = (poly[ia], poly[ib], poly[ic]);
            if (b - a).perp(&(c - b)) <= 1e-12 {
                return false; // reflex or flat: not an ear
            }
            idx.iter()
                .all(|&j| j == ia || j == ib || j == ic || !in_triangle(&poly[j], &a, &b, &c))
        })?;
        out.push([idx[(ear + m - 1) % m], idx[ear], idx[(ear + 1) % m]]);
        idx.remove(ear);
    }
    out.push([idx[0], idx[1], idx[2]]);
    Some(out)
}

/// `poly` without the vertices that lie on the line through their neighbours.
fn without_collinear(poly: &[Pt2]) -> Vec<Pt2> {
    let n = poly.len();
    let scale = poly.iter().map(|p| p.coords.amax()).fold(1.0, Real::max);
    (0..n)
        .filter(|&i| {
            let (a, b, c) = (poly[(i + n - 1) % n], poly[i], poly[(i + 1) % n]);
            (b - a).perp(&(c - b)).abs() > 1e-12 * scale * scale
        })
        .map(|i| poly[i])
        .collect()
}

/// The convex prism `polygon × [z0, z1]` of a convex counter-clockwise polygon, from its
/// faces (exact: no convex-hull computation, so thin or tall prisms are fine).
fn convex_prism(polygon: &[Pt2], z: [Real; 2]) -> Option<SharedShape> {
    let n = polygon.len() as u32;
    let mut points: Vec<Vector> = polygon
        .iter()
        .map(|p| Vector::new(p.x, p.y, z[0]))
        .collect();
    points.extend(polygon.iter().map(|p| Vector::new(p.x, p.y, z[1])));
    let mut faces: Vec<[u32; 3]> = Vec::new();
    for i in 1..n - 1 {
        faces.push([0, i + 1, i]); // bottom, facing −z
        faces.push([n, n + i, n + i + 1]); // top, facing +z
    }
    for i in 0..n {
        let j = (i + 1) % n;
        faces.push([i, j, n + j]); // side i → j, facing outward (right of travel)
        faces.push([i, n + j, n + i]);
    }
    SharedShape::convex_mesh(points, &faces)
}

/// The solid `polygon × [z0, z1]` as one convex prism, or a compound of triangle prisms.
fn prism_shape(polygon: &[Pt2], z: [Real; 2]) -> Result<SharedShape, String> {
    let mut poly = without_collinear(polygon);
    if poly.len() < 3 {
        return Err("its vertices are collinear".into());
    }
    if signed_area2(&poly) < 0.0 {
        poly.reverse();
    }
    if is_convex_ccw(&poly) {
        return convex_prism(&poly, z).ok_or_else(|| "its prism is degenerate".to_string());
    }
    let triangles = triangulate(&poly).ok_or_else(|| "it cannot be triangulated".to_string())?;
    let parts = triangles
        .iter()
        .map(|t| {
            convex_prism(&[poly[t[0]], poly[t[1]], poly[t[2]]], z)
                .map(|s| (Pose::IDENTITY, s))
                .ok_or_else(|| "a prism of its triangulation is degenerate".to_string())
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(SharedShape::compound(parts))
}

impl World {
    /// The site of phase `phase` with the tags `tags` installed.
    pub fn new(
        scenario: &Scenario,
        phase: usize,
        tags: &[PlannedTag],
    ) -> Result<World, WorldError> {
        let mut physics = PhysicsWorld::new();
        let mut element_colliders = Vec::new();
        for (i, e) in scenario
            .elements
            .iter()
            .enumerate()
            .filter(|(_, e)| e.stands_in(phase))
        {
            let shape = prism_shape(&e.footprint, e.z_m).map_err(|reason| WorldError::Polygon {
                what: "element",
                id: e.id.clone(),
                reason,
            })?;
            let h = physics.insert_collider(
                ColliderBuilder::new(shape).user_data(Body::Element(i).encode()),
                None,
            );
            element_colliders.push((i, h));
        }
        let mut no_fly_colliders = Vec::new();
        for (i, n) in scenario
            .no_fly
            .iter()
            .enumerate()
            .filter(|(_, n)| n.phases.contains(&phase))
        {
            let z = n
                .z_m
                .unwrap_or([-ALL_ALTITUDES_HALF_M, ALL_ALTITUDES_HALF_M]);
            let shape = prism_shape(&n.polygon, z).map_err(|reason| WorldError::Polygon {
                what: "no-fly zone",
                id: n.id.clone(),
                reason,
            })?;
            let h = physics.insert_collider(
                ColliderBuilder::new(shape)
                    .sensor(true)
                    .user_data(Body::NoFly(i).encode()),
                None,
            );
            no_fly_colliders.push((i, h));
        }
        let mut world_tags = Vec::new();
        for t in tags {
            let g = t.geometry();
            let bad = |reason: &str| WorldError::Tag {
                tag_id: t.tag_id,
                location: t.location.clone(),
                reason: reason.to_string(),
            };
            if !(g.size_m.is_finite() && g.size_m > 0.0) {
                return Err(bad("its size is not a positive number"));
            }
            if !(g.center.coords.iter().all(|c| c.is_finite())
                && (g.normal.norm() - 1.0).abs() < 1e-6
                && g.normal.z.abs() < 1e-6)
            {
                return Err(bad(
                    "its centre is not finite or its normal is not a horizontal unit vector",
                ));
            }
            let right = Vec3::z().cross(&g.normal).normalize();
            let rotation = nalgebra::Rotation3::from_basis_unchecked(&[right, Vec3::z(), g.normal]);
            let iso = Iso3::from_parts(
                nalgebra::Translation3::from(g.center.coords),
                nalgebra::UnitQuaternion::from_rotation_matrix(&rotation),
            );
            let h = 0.5 * g.size_m;
            let collider = ColliderBuilder::cuboid(h, h, TAG_HALF_THICKNESS_M)
                .position(to_pose(&iso))
                .sensor(true)
                .user_data(Body::Tag(world_tags.len()).encode());
            let handle = physics.insert_collider(collider, None);
            world_tags.push(WorldTag {
                tag_id: t.tag_id,
                location: t.location.clone(),
                geometry: g,
                collider: handle,
            });
        }
        let size = scenario.uav.body_size_m;
        if !size.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(WorldError::BodySize(size));
        }
        let (vehicle, vehicle_collider) = physics.insert(
            RigidBodyBuilder::kinematic_position_based().user_data(Body::Vehicle.encode()),
            ColliderBuilder::cuboid(0.5 * size[0], 0.5 * size[1], 0.5 * size[2])
                .user_data(Body::Vehicle.encode()),
        );
        // Fill the broad phase (the BVH scene queries use) without stepping the simulation.
        physics.detect_collisions(&(), &());
        Ok(World {
            physics,
            phase,
            element_ids: scenario.elements.iter().map(|e| e.id.clone()).collect(),
            no_fly_ids: scenario.no_fly.iter().map(|n| n.id.clone()).collect(),
            element_colliders,
            no_fly_colliders,
            tags: world_tags,
            vehicle,
            vehicle_collider,
            vehicle_radius_m: 0.5 * Vec3::from(size).norm(),
        })
    }

    /// The tags on site, in plan order.
    pub fn tags(&self) -> &[WorldTag] {
        &self.tags
    }

    /// Id of `scenario.elements[index]`.
    pub fn element_id(&self, index: usize) -> &str {
        &self.element_ids[index]
    }

    /// The first element the segment `from → to` hits before reaching `to`, if any.
    pub fn first_hit(&self, from: &Pt3, to: &Pt3) -> Option<Hit> {
        let d = to - from;
        let length = d.norm();
        if length <= 0.0 {
            return None;
        }
        let ray = Ray::new(to_vector(&from.coords), to_vector(&(d / length)));
        let filter = QueryFilter::default()
            .exclude_sensors()
            .exclude_rigid_body(self.vehicle);
        let (handle, toi) = self.physics.cast_ray(&ray, length, true, filter)?;
        if toi >= length {
            return None;
        }
        match Body::of(&self.physics.colliders[handle]) {
            Some(Body::Element(element)) => Some(Hit {
                element,
                distance_m: toi,
            }),
            _ => None,
        }
    }

    /// Whether an element hides `to` from `from` (the sim's line-of-sight test).
    pub fn occluded(&self, from: &Pt3, to: &Pt3) -> bool {
        self.first_hit(from, to).is_some()
    }

    /// Algorithm 2 with the 3D line-of-sight test: the planner's rule
    /// ([`planner::detect::visibility`]) with rays through the colliders.
    pub fn visibility(
        &self,
        rig: &CameraRig,
        limits: &DetectionLimits,
        vehicle_from_world: &Iso3,
        tag: &TagGeometry,
    ) -> Visibility {
        detect::visibility(rig, limits, vehicle_from_world, tag, |cam, corner| {
            self.occluded(cam, corner)
        })
    }

    /// Sweeps the vehicle's cuboid along consecutive ground-truth samples; the first collision
    /// with an element or entry into an active no-fly zone refuses the path.
    ///
    /// Conservative advancement keeps it fast: from a sample whose distance to the nearest
    /// element and zone exceeds the radius of the body's bounding sphere by `free`, every
    /// sample reached within a path length `free` is safe whatever the orientation, and is
    /// skipped; the other segments are swept exactly.
    pub fn check_path(&self, samples: &[GroundTruth]) -> Result<(), PathError> {
        let solids = QueryFilter::default()
            .exclude_sensors()
            .exclude_rigid_body(self.vehicle);
        let is_no_fly =
            |_: ColliderHandle, c: &Collider| matches!(Body::of(c), Some(Body::NoFly(_)));
        let zones = QueryFilter::default()
            .exclude_solids()
            .predicate(&is_no_fly);
        let position = |g: &GroundTruth| g.world_from_vehicle.translation.vector;
        let clearance = |p: &Vec3| {
            let v = to_vector(p);
            [solids, zones]
                .into_iter()
                .map(|f| {
                    self.physics
                        .project_point(v, CLEARANCE_RANGE_M, true, f)
                        .map_or(CLEARANCE_RANGE_M, |(_, pr)| (pr.point - v).length())
                })
                .fold(Real::INFINITY, Real::min)
        };
        if samples.len() == 1 {
            return self.sweep(&samples[0], &samples[0], solids, zones);
        }
        let mut i = 0;
        while i + 1 < samples.len() {
            let free = clearance(&position(&samples[i])) - self.vehicle_radius_m;
            let mut j = i;
            let mut travelled = 0.0;
            while j + 1 < samples.len() {
                let step = (position(&samples[j + 1]) - position(&samples[j])).norm();
                if travelled + step >= free {
                    break;
                }
                travelled += step;
                j += 1;
            }
            if j > i {
                i = j;
            } else {
                self.sweep(&samples[i], &samples[i + 1], solids, zones)?;
                i += 1;
            }
        }
        Ok(())
    }

    /// The exact sweep of the body from sample `a` to sample `b`: constant world-frame linear
    /// velocity of the origin and constant angular velocity (rapier's nonlinear shape cast).
    fn sweep(
        &self,
        a: &GroundTruth,
        b: &GroundTruth,
        solids: QueryFilter,
        zones: QueryFilter,
    ) -> Result<(), PathError> {
        let shape = self.physics.colliders[self.vehicle_collider].shape();
        let dt = (b.t_s - a.t_s).max(0.0);
        let (linvel, angvel) = if dt > 0.0 {
            let dp =
                b.world_from_vehicle.translation.vector - a.world_from_vehicle.translation.vector;
            let rel = b.world_from_vehicle.rotation * a.world_from_vehicle.rotation.inverse();
            (dp / dt, rel.scaled_axis() / dt)
        } else {
            (Vec3::zeros(), Vec3::zeros())
        };
        let motion = NonlinearRigidMotion::new(
            to_pose(&a.world_from_vehicle),
            Vector::ZERO,
            to_vector(&linvel),
            to_vector(&angvel),
        );
        let at = |toi: Real| {
            let p = a.world_from_vehicle.translation.vector + linvel * toi;
            (a.t_s + toi, [p.x, p.y, p.z])
        };
        let solid_hit = self
            .physics
            .cast_shape_nonlinear(&motion, shape, 0.0, dt, true, solids);
        let zone_hit = self
            .physics
            .cast_shape_nonlinear(&motion, shape, 0.0, dt, true, zones);
        let toi = |h: &Option<(ColliderHandle, rapier3d_f64::prelude::ShapeCastHit)>| {
            h.as_ref().map_or(Real::INFINITY, |(_, x)| x.time_of_impact)
        };
        if let Some((handle, hit)) = solid_hit.filter(|_| toi(&solid_hit) <= toi(&zone_hit)) {
            let (t_s, position_m) = at(hit.time_of_impact);
            let element = match Body::of(&self.physics.colliders[handle]) {
                Some(Body::Element(i)) => self.element_ids[i].clone(),
                other => format!("{other:?}"),
            };
            return Err(PathError::Collision {
                t_s,
                position_m,
                element,
            });
        }
        if let Some((handle, hit)) = zone_hit {
            let (t_s, position_m) = at(hit.time_of_impact);
            let zone = match Body::of(&self.physics.colliders[handle]) {
                Some(Body::NoFly(i)) => self.no_fly_ids[i].clone(),
                other => format!("{other:?}"),
            };
            return Err(PathError::NoFly {
                t_s,
                position_m,
                zone,
            });
        }
        Ok(())
    }

    /// Moves the vehicle's kinematic body (and its collider) to `world_from_vehicle`.
    pub fn place_vehicle(&mut self, world_from_vehicle: &Iso3) {
        let pose = to_pose(world_from_vehicle);
        if let Some(body) = self.physics.bodies.get_mut(self.vehicle) {
            body.set_position(pose, false);
            body.set_next_kinematic_position(pose);
        }
        self.physics.detect_collisions(&(), &());
    }

    /// The vehicle's pose as its rigid body holds it, `world_from_vehicle`.
    pub fn vehicle_pose(&self) -> Iso3 {
        let p = self.physics.bodies[self.vehicle].position();
        let q = p.rotation;
        Iso3::from_parts(
            nalgebra::Translation3::new(p.translation.x, p.translation.y, p.translation.z),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                q.w, q.x, q.y, q.z,
            )),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn user_data_round_trips() {
        for b in [
            Body::Element(0),
            Body::Element(17),
            Body::Tag(3),
            Body::NoFly(2),
            Body::Vehicle,
        ] {
            assert_eq!(Body::decode(b.encode()), Some(b));
        }
        assert_eq!(Body::decode(0), None);
    }

    #[test]
    fn ear_clipping_covers_an_l_shape_and_a_u_shape() {
        let l = [
            (0.0, 0.0),
            (2.0, 0.0),
            (2.0, 0.5),
            (0.5, 0.5),
            (0.5, 2.0),
            (0.0, 2.0),
        ];
        let u = [
            (0.0, 0.0),
            (3.0, 0.0),
            (3.0, 2.0),
            (2.0, 2.0),
            (2.0, 1.0),
            (1.0, 1.0),
            (1.0, 2.0),
            (0.0, 2.0),
        ];
        for shape in [&l[..], &u[..]] {
            let poly: Vec<Pt2> = shape.iter().map(|&(x, y)| Pt2::new(x, y)).collect();
            assert!(!is_convex_ccw(&poly));
            let tris = triangulate(&poly).unwrap();
            assert_eq!(tris.len(), poly.len() - 2);
            let area: Real = tris
                .iter()
                .map(|t| 0.5 * signed_area2(&[poly[t[0]], poly[t[1]], poly[t[2]]]))
                .sum();
            assert!((area - 0.5 * signed_area2(&poly)).abs() < 1e-12, "{area}");
            // Clockwise input gives the same area.
            let mut cw = poly.clone();
            cw.reverse();
            let tris = triangulate(&cw).unwrap();
            let area_cw: Real = tris
                .iter()
                .map(|t| 0.5 * signed_area2(&[cw[t[0]], cw[t[1]], cw[t[2]]]))
                .sum();
            assert!((area_cw - area).abs() < 1e-12);
        }
    }

    #[test]
    fn a_non_convex_element_is_solid_where_it_stands_and_nowhere_else() {
        let text = r#"
[project]
name = "ell"
[[phase]]
name = "T1"
[[element]]
id = "L"
kind = "wall"
footprint = [[0.0, 0.0], [2.0, 0.0], [2.0, 0.5], [0.5, 0.5], [0.5, 2.0], [0.0, 2.0]]
z = [0.0, 3.0]
[[roi]]
id = "R"
polygon = [[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]]
"#;
        let s = Scenario::parse(text, "ell", &[]).unwrap();
        let w = World::new(&s, 0, &[]).unwrap();
        let hit = |a: [Real; 3], b: [Real; 3]| {
            w.first_hit(&Pt3::from(a), &Pt3::from(b))
                .map(|h| h.distance_m)
        };
        let d = hit([1.5, 1.5, 1.5], [1.5, -1.0, 1.5]).unwrap();
        assert!((d - 1.0).abs() < 1e-9, "{d}");
        let d = hit([1.5, 1.5, 1.5], [-1.0, 1.5, 1.5]).unwrap();
        assert!((d - 1.0).abs() < 1e-9, "{d}");
        assert_eq!(
            hit([1.0, 1.0, 1.5], [3.0, 3.0, 1.5]),
            None,
            "the notch is empty"
        );
        assert_eq!(
            hit([1.5, 1.5, 3.5], [-1.0, 1.5, 3.5]),
            None,
            "above the top"
        );
        assert_eq!(
            hit([0.25, 1.0, 1.5], [0.25, 1.5, 1.5]),
            Some(0.0),
            "solid inside"
        );
        assert_eq!(
            hit([1.5, 1.5, 1.5], [1.5, 0.6, 1.5]),
            None,
            "stops before the face"
        );
    }

    #[test]
    fn the_vehicle_is_a_kinematic_body_that_can_be_placed() {
        let s = Scenario::sample_unit(&[]).unwrap();
        let mut w = World::new(&s, 0, &[]).unwrap();
        assert!(w.physics.bodies[w.vehicle].is_kinematic());
        let pose = planner::math::world_from_vehicle_planar(&Pt3::new(2.0, 3.0, 1.5), 0.7);
        w.place_vehicle(&pose);
        let back = w.vehicle_pose();
        assert!((back.translation.vector - pose.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&pose.rotation) < 1e-12);
        // The vehicle never hides anything from the camera inside it.
        assert!(!w.occluded(&Pt3::new(2.05, 3.0, 1.5), &Pt3::new(2.05, 1.0, 1.5)));
        let half = 0.5 * Vec3::from(s.uav.body_size_m);
        assert!((w.vehicle_radius_m - half.norm()).abs() < 1e-12);
    }
}

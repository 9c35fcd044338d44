//! Plan-view (2D) geometry: polygons, containment with boundaries counting as inside, and
//! segment crossing tests for line of sight.
//!
//! Segment intersection is parry2d's `segments_intersection2d` (touching counts); containment
//! is the even-odd rule (parry2d's `point_in_poly2d`) plus an explicit boundary test, because
//! DESIGN.md counts a point on a boundary as inside.

use parry2d_f64::math::Vector2 as PVec2;
use parry2d_f64::utils::{point_in_poly2d, segments_intersection2d};

use crate::math::{Pt2, Real};

/// Tolerance of the boundary and touching tests, metres.
pub const GEOM_EPS_M: Real = 1e-9;

fn pv(p: &Pt2) -> PVec2 {
    PVec2::new(p.x, p.y)
}

/// Twice the signed area (positive when counter-clockwise).
pub fn signed_area2(poly: &[Pt2]) -> Real {
    let n = poly.len();
    (0..n)
        .map(|i| {
            let a = poly[i];
            let b = poly[(i + 1) % n];
            a.x * b.y - b.x * a.y
        })
        .sum()
}

/// Area of a simple polygon, square metres.
pub fn area(poly: &[Pt2]) -> Real {
    0.5 * signed_area2(poly).abs()
}

/// Distance from `p` to the segment `ab`.
pub fn distance_to_segment(p: &Pt2, a: &Pt2, b: &Pt2) -> Real {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(&ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm()
}

/// Whether `p` lies on the boundary of `poly` (within [`GEOM_EPS_M`]).
pub fn on_boundary(p: &Pt2, poly: &[Pt2]) -> bool {
    let n = poly.len();
    (0..n).any(|i| distance_to_segment(p, &poly[i], &poly[(i + 1) % n]) <= GEOM_EPS_M)
}

/// Whether `p` is inside `poly` or on its boundary.
pub fn contains_closed(poly: &[Pt2], p: &Pt2) -> bool {
    let pts: Vec<PVec2> = poly.iter().map(pv).collect();
    point_in_poly2d(pv(p), &pts) || on_boundary(p, poly)
}

/// Whether `p` is strictly inside `poly` (not on its boundary).
pub fn contains_open(poly: &[Pt2], p: &Pt2) -> bool {
    let pts: Vec<PVec2> = poly.iter().map(pv).collect();
    point_in_poly2d(pv(p), &pts) && !on_boundary(p, poly)
}

/// Whether the closed segments `ab` and `cd` share a point (crossing or touching).
pub fn segments_touch(a: &Pt2, b: &Pt2, c: &Pt2, d: &Pt2) -> bool {
    segments_intersection2d(pv(a), pv(b), pv(c), pv(d), GEOM_EPS_M).is_some()
}

/// The first pair of non-adjacent edges of `poly` that cross or touch, if any (a simple
/// polygon has none). Edge `i` runs from vertex `i` to vertex `i+1`.
pub fn self_crossing(poly: &[Pt2]) -> Option<(usize, usize)> {
    let n = poly.len();
    for i in 0..n {
        for j in (i + 1)..n {
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            if adjacent {
                continue;
            }
            if segments_touch(&poly[i], &poly[(i + 1) % n], &poly[j], &poly[(j + 1) % n]) {
                return Some((i, j));
            }
        }
    }
    None
}

/// An axis-aligned box in plan view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb2 {
    /// Lower corner.
    pub min: Pt2,
    /// Upper corner.
    pub max: Pt2,
}

impl Aabb2 {
    /// The bounding box of points.
    pub fn of(points: impl IntoIterator<Item = Pt2>) -> Aabb2 {
        let mut b = Aabb2 {
            min: Pt2::new(Real::INFINITY, Real::INFINITY),
            max: Pt2::new(Real::NEG_INFINITY, Real::NEG_INFINITY),
        };
        for p in points {
            b.min.x = b.min.x.min(p.x);
            b.min.y = b.min.y.min(p.y);
            b.max.x = b.max.x.max(p.x);
            b.max.y = b.max.y.max(p.y);
        }
        b
    }

    /// Whether the box contains `p` (closed), grown by `pad` on every side.
    pub fn contains(&self, p: &Pt2, pad: Real) -> bool {
        p.x >= self.min.x - pad
            && p.x <= self.max.x + pad
            && p.y >= self.min.y - pad
            && p.y <= self.max.y + pad
    }

    /// Whether the box of segment `ab` overlaps this box.
    pub fn overlaps_segment(&self, a: &Pt2, b: &Pt2) -> bool {
        a.x.max(b.x) >= self.min.x - GEOM_EPS_M
            && a.x.min(b.x) <= self.max.x + GEOM_EPS_M
            && a.y.max(b.y) >= self.min.y - GEOM_EPS_M
            && a.y.min(b.y) <= self.max.y + GEOM_EPS_M
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Vec<Pt2> {
        vec![
            Pt2::new(0.0, 0.0),
            Pt2::new(2.0, 0.0),
            Pt2::new(2.0, 2.0),
            Pt2::new(0.0, 2.0),
        ]
    }

    #[test]
    fn boundary_counts_as_inside_only_for_closed_containment() {
        let s = square();
        assert!(contains_closed(&s, &Pt2::new(1.0, 1.0)));
        assert!(contains_closed(&s, &Pt2::new(2.0, 1.0)));
        assert!(contains_closed(&s, &Pt2::new(0.0, 0.0)));
        assert!(!contains_open(&s, &Pt2::new(2.0, 1.0)));
        assert!(!contains_closed(&s, &Pt2::new(2.1, 1.0)));
    }

    #[test]
    fn bow_tie_crosses_itself_and_square_does_not() {
        assert_eq!(self_crossing(&square()), None);
        let bow = vec![
            Pt2::new(0.0, 0.0),
            Pt2::new(2.0, 2.0),
            Pt2::new(2.0, 0.0),
            Pt2::new(0.0, 2.0),
        ];
        assert!(self_crossing(&bow).is_some());
        assert!(signed_area2(&square()) > 0.0);
    }

    #[test]
    fn touching_segments_count() {
        let (a, b) = (Pt2::new(0.0, 0.0), Pt2::new(1.0, 0.0));
        assert!(segments_touch(
            &a,
            &b,
            &Pt2::new(1.0, 0.0),
            &Pt2::new(1.0, 1.0)
        ));
        assert!(segments_touch(
            &a,
            &b,
            &Pt2::new(0.5, -1.0),
            &Pt2::new(0.5, 1.0)
        ));
        assert!(!segments_touch(
            &a,
            &b,
            &Pt2::new(0.5, 0.1),
            &Pt2::new(0.5, 1.0)
        ));
    }
}

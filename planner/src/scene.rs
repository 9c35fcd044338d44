//! Scene modeling (Figures 2-3, Algorithm 1): per phase and altitude a 2D slice of obstacles,
//! the navigable grid cells of the modified ROIs, and the tag placement options.
//!
//! Conventions (DESIGN.md, "Discretization conventions"):
//!
//! ```text
//! slice (p, a)      obstacles = elements standing in p (built ≤ p < removed) with z0 ≤ a ≤ z1
//! cell (i, j)       [i·c, (i+1)·c] × [j·c, (j+1)·c], query point at its centre; navigable at
//!                   (p, a) when the centre is inside an active ROI and outside every active
//!                   no-fly zone covering a and every obstacle of the slice (boundaries inside)
//! options (Alg. 1)  d = max(spacing_m, largest size); on an installable edge of length L,
//!                   n = floor(L/d) positions t_j = (L − (n−1)d)/2 + j·d from its first vertex,
//!                   moved 0.1 mm along the outward normal, at every installation height h with
//!                   [h − s_max/2, h + s_max/2] ⊂ [z0, z1]; infeasible in a phase where the
//!                   element does not stand or the largest tag would run into another standing
//!                   element (its width on the face, [c − s_max/2, c + s_max/2], meets the
//!                   other's footprint and their z-ranges overlap); never offered where that
//!                   width reaches another face of its own element (an inner corner).
//!                   DESIGN.md drops only spots whose centre falls inside another element; a
//!                   tag half inside a window frame cannot be installed, and a corner inside
//!                   another element is hidden from every pose, so such a spot is no option
//! ```
//!
//! A [`Location`] names one physical spot (element id, edge, position, height) in every phase.

use serde::{Deserialize, Serialize};

use crate::geometry::{self, Aabb2};
use crate::math::{Pt2, Pt3, Real, Vec2, Vec3};
use crate::scenario::Scenario;

/// How far an option is moved off its face along the outward normal, metres (Algorithm 1's ε).
pub const OPTION_OFFSET_M: Real = 1e-4;

/// One obstacle edge of a slice, with its box for quick rejection.
#[derive(Clone, Debug)]
pub struct Edge {
    /// First vertex.
    pub a: Pt2,
    /// Second vertex.
    pub b: Pt2,
    /// Index of the element it belongs to.
    pub element: usize,
}

/// The 2D scene at one phase and altitude.
#[derive(Clone, Debug)]
pub struct Slice {
    /// Phase index.
    pub phase: usize,
    /// Altitude, metres.
    pub altitude_m: Real,
    /// Indices of the obstacle elements.
    pub obstacles: Vec<usize>,
    /// Their edges.
    pub edges: Vec<Edge>,
    boxes: Vec<Aabb2>,
}

impl Slice {
    /// The slice of `scenario` at phase `phase`, altitude `altitude_m`.
    pub fn new(scenario: &Scenario, phase: usize, altitude_m: Real) -> Slice {
        let obstacles: Vec<usize> = (0..scenario.elements.len())
            .filter(|&e| scenario.elements[e].obstructs(phase, altitude_m))
            .collect();
        let mut edges = Vec::new();
        for &e in &obstacles {
            let f = &scenario.elements[e].footprint;
            for i in 0..f.len() {
                edges.push(Edge {
                    a: f[i],
                    b: f[(i + 1) % f.len()],
                    element: e,
                });
            }
        }
        let boxes = edges.iter().map(|e| Aabb2::of([e.a, e.b])).collect();
        Slice {
            phase,
            altitude_m,
            obstacles,
            edges,
            boxes,
        }
    }

    /// Whether the closed segment `from → to` crosses or touches an obstacle edge.
    pub fn blocked(&self, from: &Pt2, to: &Pt2) -> bool {
        self.edges.iter().zip(&self.boxes).any(|(e, bx)| {
            bx.overlaps_segment(from, to) && geometry::segments_touch(from, to, &e.a, &e.b)
        })
    }

    /// Whether `p` is inside (or on) an obstacle of the slice.
    pub fn in_obstacle(&self, scenario: &Scenario, p: &Pt2) -> bool {
        self.obstacles
            .iter()
            .any(|&e| geometry::contains_closed(&scenario.elements[e].footprint, p))
    }
}

/// A navigable grid cell at one phase and altitude.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Column index: the cell covers `[i·c, (i+1)·c]` in x.
    pub i: i32,
    /// Row index: the cell covers `[j·c, (j+1)·c]` in y.
    pub j: i32,
    /// Query point (the centre), metres.
    pub center: [Real; 2],
    /// Indices of the active ROIs containing the centre.
    pub rois: Vec<usize>,
    /// Σ I_roi over those ROIs (Eq. 17 weight of the cell).
    pub importance: Real,
}

/// The navigable cells of phase `phase` at `altitude_m`, row-major by (j, i).
pub fn navigable_cells(scenario: &Scenario, slice: &Slice) -> Vec<Cell> {
    let c = scenario.planning.cell_m;
    let phase = slice.phase;
    let rois: Vec<usize> = (0..scenario.rois.len())
        .filter(|&r| scenario.rois[r].phases.contains(&phase))
        .collect();
    if rois.is_empty() {
        return Vec::new();
    }
    let bx = Aabb2::of(
        rois.iter()
            .flat_map(|&r| scenario.rois[r].polygon.iter().copied()),
    );
    let (i0, i1) = (
        (bx.min.x / c).floor() as i32 - 1,
        (bx.max.x / c).ceil() as i32 + 1,
    );
    let (j0, j1) = (
        (bx.min.y / c).floor() as i32 - 1,
        (bx.max.y / c).ceil() as i32 + 1,
    );
    let mut cells = Vec::new();
    for j in j0..=j1 {
        for i in i0..=i1 {
            let p = Pt2::new((i as Real + 0.5) * c, (j as Real + 0.5) * c);
            let inside: Vec<usize> = rois
                .iter()
                .copied()
                .filter(|&r| geometry::contains_closed(&scenario.rois[r].polygon, &p))
                .collect();
            if inside.is_empty() {
                continue;
            }
            let in_no_fly = scenario.no_fly.iter().any(|n| {
                n.covers(phase, slice.altitude_m) && geometry::contains_closed(&n.polygon, &p)
            });
            if in_no_fly || slice.in_obstacle(scenario, &p) {
                continue;
            }
            let importance = inside.iter().map(|&r| scenario.rois[r].importance).sum();
            cells.push(Cell {
                i,
                j,
                center: [p.x, p.y],
                rois: inside,
                importance,
            });
        }
    }
    cells
}

/// A physical tag placement spot (Algorithm 1), the same in every phase.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Location {
    /// Stable name: `<element>/e<edge>/p<position>/h<height index>`.
    pub key: String,
    /// Element id.
    pub element: String,
    /// Edge index in the (counter-clockwise) footprint.
    pub edge: usize,
    /// Position index along the edge.
    pub position: usize,
    /// Index into `[tags] heights_m`.
    pub height_index: usize,
    /// Centre of the tag, metres (on the face, moved 0.1 mm outward).
    pub center: [Real; 3],
    /// Outward unit normal of the face (horizontal).
    pub normal: [Real; 3],
    /// Phases in which the spot exists (its element stands and nothing covers it).
    pub phases: Vec<usize>,
}

impl Location {
    /// Centre as a point.
    pub fn center_pt(&self) -> Pt3 {
        Pt3::new(self.center[0], self.center[1], self.center[2])
    }

    /// Normal as a vector.
    pub fn normal_vec(&self) -> Vec3 {
        Vec3::new(self.normal[0], self.normal[1], self.normal[2])
    }

    /// The tag of side `size_m` at this spot.
    pub fn tag(&self, size_m: Real) -> crate::camera::TagGeometry {
        crate::camera::TagGeometry {
            center: self.center_pt(),
            normal: self.normal_vec(),
            size_m,
        }
    }
}

/// Algorithm 1 over every installable element of the scenario, in file order.
pub fn tag_locations(scenario: &Scenario) -> Vec<Location> {
    let t = &scenario.tags;
    let s_max = t.sizes_m.iter().cloned().fold(0.0, Real::max);
    let d = t.spacing_m.max(s_max);
    let mut out = Vec::new();
    for (ei, el) in scenario.elements.iter().enumerate() {
        if !el.installable {
            continue;
        }
        let f = &el.footprint;
        for edge in 0..f.len() {
            let (a, b) = (f[edge], f[(edge + 1) % f.len()]);
            let dir: Vec2 = b - a;
            let len = dir.norm();
            let n = (len / d + 1e-9).floor() as usize;
            if n == 0 {
                continue;
            }
            let u = dir / len;
            // Counter-clockwise footprint: the outward normal is the direction rotated by −90°.
            // (`+ 0.0` writes an axis-aligned normal's zero as 0, not −0, in plans and CSVs.)
            let normal = Vec2::new(u.y + 0.0, -u.x + 0.0);
            for pos in 0..n {
                let tpos = (len - (n as Real - 1.0) * d) / 2.0 + pos as Real * d;
                let c2 = a + u * tpos + normal * OPTION_OFFSET_M;
                for (hi, &h) in t.heights_m.iter().enumerate() {
                    if h - s_max / 2.0 < el.z_m[0] - 1e-9 || h + s_max / 2.0 > el.z_m[1] + 1e-9 {
                        continue;
                    }
                    // The largest tag's horizontal extent on the face. It lies 0.1 mm off its
                    // own face, so it meets its own footprint only where it reaches another
                    // face, at an inner corner: no tag fits there.
                    let (left, right) = (c2 - u * (s_max / 2.0), c2 + u * (s_max / 2.0));
                    if segment_meets_polygon(&left, &right, f) {
                        continue;
                    }
                    let phases: Vec<usize> = (0..scenario.phases.len())
                        .filter(|&p| el.stands_in(p))
                        .filter(|&p| {
                            !scenario.elements.iter().enumerate().any(|(oi, o)| {
                                oi != ei
                                    && o.stands_in(p)
                                    && o.z_m[0] < h + s_max / 2.0
                                    && o.z_m[1] > h - s_max / 2.0
                                    && segment_meets_polygon(&left, &right, &o.footprint)
                            })
                        })
                        .collect();
                    if phases.is_empty() {
                        continue;
                    }
                    out.push(Location {
                        key: format!("{}/e{}/p{}/h{}", el.id, edge, pos, hi),
                        element: el.id.clone(),
                        edge,
                        position: pos,
                        height_index: hi,
                        center: [c2.x, c2.y, h],
                        normal: [normal.x, normal.y, 0.0],
                        phases,
                    });
                }
            }
        }
    }
    out
}

/// Whether the closed segment `ab` shares a point with the closed polygon `poly`: an end
/// inside it, or a crossing or touch of one of its edges.
fn segment_meets_polygon(a: &Pt2, b: &Pt2, poly: &[Pt2]) -> bool {
    geometry::contains_closed(poly, a)
        || geometry::contains_closed(poly, b)
        || (0..poly.len())
            .any(|i| geometry::segments_touch(a, b, &poly[i], &poly[(i + 1) % poly.len()]))
}

/// Everything the planner derives from a scenario's geometry.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Slices, indexed `[phase][altitude index]`.
    pub slices: Vec<Vec<Slice>>,
    /// Navigable cells, indexed `[phase][altitude index]`.
    pub cells: Vec<Vec<Vec<Cell>>>,
    /// Tag placement spots over all phases.
    pub locations: Vec<Location>,
}

impl Scene {
    /// Builds slices, grids and options for every phase and altitude.
    pub fn build(scenario: &Scenario) -> Scene {
        let slices: Vec<Vec<Slice>> = (0..scenario.phases.len())
            .map(|p| {
                scenario
                    .planning
                    .altitudes_m
                    .iter()
                    .map(|&a| Slice::new(scenario, p, a))
                    .collect()
            })
            .collect();
        let cells = slices
            .iter()
            .map(|row| row.iter().map(|s| navigable_cells(scenario, s)).collect())
            .collect();
        Scene {
            slices,
            cells,
            locations: tag_locations(scenario),
        }
    }

    /// The locations feasible in phase `p`.
    pub fn locations_in(&self, p: usize) -> impl Iterator<Item = (usize, &Location)> {
        self.locations
            .iter()
            .enumerate()
            .filter(move |(_, l)| l.phases.contains(&p))
    }

    /// The slice of phase `p` at altitude `altitude_m` if it is a planning altitude, else a
    /// new one (the sim flies at altitudes the planner may not have sliced).
    pub fn slice_at(&self, scenario: &Scenario, p: usize, altitude_m: Real) -> Slice {
        scenario
            .planning
            .altitudes_m
            .iter()
            .position(|&a| (a - altitude_m).abs() < 1e-12)
            .map(|ai| self.slices[p][ai].clone())
            .unwrap_or_else(|| Slice::new(scenario, p, altitude_m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's localizability setting: T3, one height (1.5 m), 23 cm tags.
    fn localizability_unit() -> Scenario {
        Scenario::sample_unit(&[
            "tags.sizes_m=[0.23]".into(),
            "tags.accessibility=[1.0]".into(),
            "tags.heights_m=[1.5]".into(),
        ])
        .unwrap()
    }

    #[test]
    fn sample_unit_t3_has_85_plus_minus_5_options_at_one_height_with_23cm_tags() {
        let s = localizability_unit();
        let scene = Scene::build(&s);
        let t3 = s.phase_index("T3").unwrap();
        let n = scene.locations_in(t3).count();
        eprintln!(
            "options per phase: {:?}",
            (0..3)
                .map(|p| scene.locations_in(p).count())
                .collect::<Vec<_>>()
        );
        eprintln!(
            "cells per phase: {:?}",
            scene.cells.iter().map(|c| c[0].len()).collect::<Vec<_>>()
        );
        assert!((80..=90).contains(&n), "T3 has {n} options");
    }

    #[test]
    fn options_are_spaced_on_their_faces_and_face_outward() {
        let s = localizability_unit();
        let scene = Scene::build(&s);
        for l in &scene.locations {
            let el = s.elements.iter().find(|e| e.id == l.element).unwrap();
            let c = Pt2::new(l.center[0], l.center[1]);
            // 0.1 mm outside the face, so outside its own element
            assert!(!geometry::contains_closed(&el.footprint, &c), "{}", l.key);
            let back = c - Vec2::new(l.normal[0], l.normal[1]) * (2.0 * OPTION_OFFSET_M);
            assert!(
                geometry::contains_open(&el.footprint, &back),
                "{} normal points inward",
                l.key
            );
        }
        // Neighbours on one edge are exactly d = max(0.3, 0.23) apart.
        let on_edge: Vec<&Location> = scene
            .locations
            .iter()
            .filter(|l| l.element == "W-W" && l.edge == 1)
            .collect();
        assert!(on_edge.len() > 5);
        for w in on_edge.windows(2) {
            let d = ((w[1].center[0] - w[0].center[0]).powi(2)
                + (w[1].center[1] - w[0].center[1]).powi(2))
            .sqrt();
            assert!((d - 0.3).abs() < 1e-9, "{d}");
        }
    }

    #[test]
    fn a_spot_covered_by_a_later_partition_disappears_in_that_phase() {
        // A 3 m wall whose north face (y = 0.2) has 10 spots at x = 0.15, 0.45, …; a partition
        // built in T2 abuts it at x ∈ [1.3, 1.4], covering the spot at x = 1.35 (spots run from x = 3 westwards).
        let text = r#"
[project]
name = "cover"
[[phase]]
name = "T1"
[[phase]]
name = "T2"
[[element]]
id = "W"
kind = "wall"
footprint = [[0.0, 0.0], [3.0, 0.0], [3.0, 0.2], [0.0, 0.2]]
z = [0.0, 3.0]
[[element]]
id = "P"
kind = "partition"
footprint = [[1.3, 0.2], [1.4, 0.2], [1.4, 2.0], [1.3, 2.0]]
z = [0.0, 3.0]
installable = false
built = "T2"
[[roi]]
id = "R"
polygon = [[0.0, 0.5], [3.0, 0.5], [3.0, 2.0], [0.0, 2.0]]
"#;
        let s = Scenario::parse(text, "cover", &[]).unwrap();
        let scene = Scene::build(&s);
        let north: Vec<&Location> = scene.locations.iter().filter(|l| l.edge == 2).collect();
        assert_eq!(north.len(), 10);
        let covered: Vec<&&Location> = north
            .iter()
            .filter(|l| (l.center[0] - 1.35).abs() < 1e-9)
            .collect();
        assert_eq!(covered.len(), 1);
        assert_eq!(covered[0].phases, vec![0]);
        assert!(north
            .iter()
            .filter(|l| (l.center[0] - 1.35).abs() > 1e-9)
            .all(|l| l.phases == vec![0, 1]));
    }

    #[test]
    fn later_partitions_have_no_options_before_they_are_built() {
        let s = localizability_unit();
        let scene = Scene::build(&s);
        let t3 = s.phase_index("T3").unwrap();
        let pr1: Vec<&Location> = scene
            .locations
            .iter()
            .filter(|l| l.element == "P-R1")
            .collect();
        assert!(!pr1.is_empty());
        assert!(pr1.iter().all(|l| l.phases == vec![t3]));
    }

    #[test]
    fn navigable_cells_avoid_obstacles_and_no_fly_zones() {
        let s = Scenario::sample_unit(&[]).unwrap();
        let scene = Scene::build(&s);
        let t2 = s.phase_index("T2").unwrap();
        let c = s.planning.cell_m;
        for cell in &scene.cells[t2][0] {
            let p = Pt2::new(cell.center[0], cell.center[1]);
            assert!(!geometry::contains_closed(&s.no_fly[0].polygon, &p));
            assert!((cell.center[0] - (cell.i as Real + 0.5) * c).abs() < 1e-12);
        }
        // The scaffold removes cells in T2 only.
        assert!(scene.cells[t2][0].len() < scene.cells[0][0].len());
    }
}

#[cfg(test)]
mod large_project_tests {
    use super::*;

    #[test]
    fn large_project_has_about_1000_options_over_its_five_phases() {
        let s = Scenario::large_project(&[]).unwrap();
        let scene = Scene::build(&s);
        let per_phase: Vec<usize> = (0..s.phases.len())
            .map(|p| scene.locations_in(p).count())
            .collect();
        let total: usize = per_phase.iter().sum();
        eprintln!(
            "large project options per phase {per_phase:?}, total {total}; cells {:?}",
            scene.cells.iter().map(|c| c[0].len()).collect::<Vec<_>>()
        );
        assert_eq!(s.phases.len(), 5);
        assert!((900..=1100).contains(&total), "{total}");
        // Options grow with progress, as in the paper's large project.
        assert!(per_phase[4] > per_phase[0]);
        assert!((interior_area_m2(&s) - 470.0).abs() < 1e-9);
    }

    /// At an inner corner of an L-shaped wall, with tags as wide as the spacing and faces an
    /// exact multiple of it long, the end spots' tags reach the corner and cross each other:
    /// neither is offered, and every other spot of the two faces is.
    #[test]
    fn no_tag_is_offered_into_an_inner_corner_of_its_own_element() {
        let text = r#"
[project]
name = "l-shape"
[[phase]]
name = "T1"
[[element]]
id = "L"
kind = "wall"
footprint = [[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]]
z = [0.0, 3.0]
[[roi]]
id = "R"
polygon = [[1.25, 1.25], [2.0, 1.25], [2.0, 2.0], [1.25, 2.0]]
[tags]
sizes_m = [0.2]
accessibility = [1.0]
spacing_m = 0.2
"#;
        let s = Scenario::parse(text, "l-shape", &[]).unwrap();
        let keys: Vec<String> = tag_locations(&s).into_iter().map(|l| l.key).collect();
        // Edges 2 (2,1)→(1,1) and 3 (1,1)→(1,2) meet at the inner corner (1, 1), five spots
        // each: the last of edge 2 and the first of edge 3 are the ones at the corner.
        for gone in ["L/e2/p4/h0", "L/e3/p0/h0"] {
            assert!(!keys.iter().any(|k| k == gone), "{gone} offered: {keys:?}");
        }
        for kept in ["L/e2/p3/h0", "L/e3/p1/h0", "L/e0/p0/h0", "L/e0/p9/h0"] {
            assert!(keys.iter().any(|k| k == kept), "{kept} missing: {keys:?}");
        }
    }

    /// The floor inside the envelope (walls, windows and doors, 0.2 m thick in both
    /// scenarios; the neighbours' `other` elements lie outside it), from the file.
    fn interior_area_m2(s: &Scenario) -> f64 {
        use crate::scenario::ElementKind::{Door, Wall, Window};
        let e = Aabb2::of(
            s.elements
                .iter()
                .filter(|e| matches!(e.kind, Wall | Window | Door))
                .flat_map(|e| e.footprint.iter().copied()),
        );
        (e.max.x - e.min.x - 0.4) * (e.max.y - e.min.y - 0.4)
    }

    #[test]
    fn the_sample_unit_is_64_square_metres() {
        let s = Scenario::sample_unit(&[]).unwrap();
        assert!((interior_area_m2(&s) - 64.0).abs() < 1e-9);
    }

    /// No option's tag runs into another element standing in a phase that offers it: 201
    /// points along the largest tag's width, each outside (and off the boundary of) every
    /// other standing element whose z-range overlaps the tag's. Sampling is a second check of
    /// the exact segment test; the scenarios have spots that the centre rule alone kept (a
    /// face running under a neighbouring wall, a window frame overlapping a wall's end).
    #[test]
    fn no_option_runs_into_another_standing_element() {
        for s in [
            Scenario::sample_unit_full_table(),
            Scenario::large_project(&[]).unwrap(),
        ] {
            let s_max = s.tags.sizes_m.iter().cloned().fold(0.0, f64::max);
            let scene = Scene::build(&s);
            let mut checked = 0;
            for l in &scene.locations {
                let n = Vec2::new(l.normal[0], l.normal[1]);
                let along = Vec2::new(-n.y, n.x);
                let c = Pt2::new(l.center[0], l.center[1]);
                let h = l.center[2];
                for &p in &l.phases {
                    for o in s.elements.iter().filter(|o| {
                        o.id != l.element
                            && o.stands_in(p)
                            && o.z_m[0] < h + s_max / 2.0
                            && o.z_m[1] > h - s_max / 2.0
                    }) {
                        for k in 0..=200 {
                            let q = c + along * (s_max * (k as f64 / 200.0 - 0.5));
                            assert!(
                                !geometry::contains_closed(&o.footprint, &q),
                                "{}: {} in phase {p} runs into `{}` at ({:.4}, {:.4})",
                                s.name,
                                l.key,
                                o.id,
                                q.x,
                                q.y
                            );
                        }
                        checked += 1;
                    }
                }
            }
            assert!(checked > 1000, "{}: only {checked} pairs checked", s.name);
        }
    }
}

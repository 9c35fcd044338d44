//! The lookup table (paper, "GA Engine", decoupled mode): for every query pose and every
//! (gene, size) it detects, the tag's Fisher information (Eq. 4, 9-13), built once before the
//! optimization, in parallel and culled spatially.
//!
//! ```text
//! query pose q = (phase p, altitude z, cell (i, j), yaw θ_k):
//!     T_wv = (x_c, y_c, z) · Rz(θ_k),   θ_k = k·Δθ
//! gene g = (location l, phase p), feasible only (infeasible genes are held at 0 and not stored);
//!     phase-major, and within a phase by bearing around the centroid of its cells
//! entry (q, g, s): tag of size s at l detected from q (Algorithm 2)  →  I_{g,s}(q) = Gᵀ G / σ(d)²
//!     σ(d) = sigma_px + sigma_px_per_m · d,  d = ‖camera centre − tag centre‖ (CornerNoise)
//! ```
//!
//! Storage is pose-major (CSR: `pose_start[q] .. pose_start[q+1]`), with a gene → poses index
//! for incremental evaluation. For the non-linear metrics each entry keeps its FIM packed in
//! 21 f64 (the GA's hot loop sums them, and f64 needs no conversion); for the linear ones (trace, area) only the entry's metric value (a 21× smaller table).
//! Culling: for every (phase, cell) only the locations whose centre lies within DoV plus the
//! camera offset of the cell centre, and whose face is not turned away from the whole cell,
//! are tested, so the cost grows with poses × options in range.

use std::ops::Range;

use rayon::prelude::*;
use serde::Serialize;

use crate::camera::{CameraRig, CornerNoise, TagGeometry};
use crate::detect::{self, DetectionLimits, Visibility};
use crate::math::{world_from_vehicle_planar, Iso3, Pt2, Pt3, Real};
use crate::metric::{pack, quad_area_px2, Metric, PackedFim};
use crate::scenario::Scenario;
use crate::scene::Scene;

/// A gene: a location in a phase where it is feasible.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Gene {
    /// Index into `Scene::locations`.
    pub location: usize,
    /// Phase index (into the scenario's phases).
    pub phase: usize,
}

/// A navigable cell of a phase (the union over altitudes).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TableCell {
    /// Phase index.
    pub phase: usize,
    /// Column index.
    pub i: i32,
    /// Row index.
    pub j: i32,
    /// Centre, metres.
    pub center: [Real; 2],
    /// Σ I_roi of the ROIs containing it.
    pub importance: Real,
    /// Poses of this cell (all altitudes and yaws).
    pub poses: Range<u32>,
}

/// A query pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QueryPose {
    /// Index into `Table::cells`.
    pub cell: u32,
    /// Altitude index into `[planning] altitudes_m`.
    pub altitude_index: u16,
    /// Yaw index k (θ = k·Δθ).
    pub yaw_index: u16,
    /// The vehicle pose T_vw.
    pub vehicle_from_world: Iso3,
}

/// One detection of the table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Entry {
    /// Gene index.
    pub gene: u32,
    /// Gene value of the size: 1 … n_s (`sizes_m[value − 1]`).
    pub value: u8,
    /// The entry's metric value (linear metrics) or its FIM's trace (non-linear ones).
    pub metric: f32,
}

/// The lookup table of a scenario for one metric and a set of phases.
#[derive(Clone, Debug)]
pub struct Table {
    /// The metric the entries are scored with.
    pub metric: Metric,
    /// Phases planned, in order.
    pub phases: Vec<usize>,
    /// Genes, phase-major.
    pub genes: Vec<Gene>,
    /// The genes of each planned phase (same order as `phases`).
    pub phase_genes: Vec<Range<usize>>,
    /// Number of tag sizes n_s.
    pub n_sizes: usize,
    /// Cells, phase-major.
    pub cells: Vec<TableCell>,
    /// Query poses, cell-major.
    pub poses: Vec<QueryPose>,
    /// CSR offsets into `entries`, one per pose plus one.
    pub pose_start: Vec<u32>,
    /// Entries, pose-major.
    pub entries: Vec<Entry>,
    /// Packed FIMs parallel to `entries` (non-linear metrics only; empty otherwise).
    pub fims: Vec<PackedFim>,
    /// CSR offsets into `gene_poses`, one per gene plus one.
    pub gene_pose_start: Vec<u32>,
    /// For each gene, the poses that detect it with some size, ascending.
    pub gene_poses: Vec<u32>,
    /// CSR offsets into `gene_value_poses`, one per (gene, value) plus one.
    pub gene_value_pose_start: Vec<u32>,
    /// For each (gene, value), the poses that detect that tag, ascending.
    pub gene_value_poses: Vec<u32>,
}

/// The camera rig, limits and corner noise of a scenario.
pub fn sensor_model(scenario: &Scenario) -> (CameraRig, DetectionLimits, CornerNoise) {
    let u = &scenario.uav;
    (
        u.camera_rig(),
        DetectionLimits {
            dov_m: u.dov_m,
            sl_min_px: u.sl_min_px,
        },
        u.corner_noise(),
    )
}

impl Table {
    /// Builds the table for `phases` (indices) of `scenario`.
    pub fn build(scenario: &Scenario, scene: &Scene, phases: &[usize], metric: Metric) -> Table {
        let (rig, limits, noise) = sensor_model(scenario);
        let yaws = scenario.planning.yaws_rad();
        let n_sizes = scenario.tags.sizes_m.len();

        // Genes, phase-major; within a phase by bearing around the centroid of the phase's
        // navigable cells, so that the genes one pose sees are mostly contiguous (single-point
        // crossover then splits few poses' tag sets, and keeps spatial blocks together).
        let mut genes = Vec::new();
        let mut phase_genes = Vec::new();
        for &p in phases {
            let start = genes.len();
            let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
            for c in scene.cells[p].iter().flatten() {
                sx += c.center[0];
                sy += c.center[1];
                n += 1;
            }
            let (cx, cy) = if n > 0 {
                (sx / n as Real, sy / n as Real)
            } else {
                (0.0, 0.0)
            };
            let mut here: Vec<(Real, usize)> = scene
                .locations_in(p)
                .map(|(l, loc)| ((loc.center[1] - cy).atan2(loc.center[0] - cx), l))
                .collect();
            here.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            genes.extend(here.into_iter().map(|(_, l)| Gene {
                location: l,
                phase: p,
            }));
            phase_genes.push(start..genes.len());
        }

        // Cells (union over altitudes) and poses, cell-major.
        let mut cells: Vec<TableCell> = Vec::new();
        let mut poses: Vec<QueryPose> = Vec::new();
        for &p in phases {
            let mut keys: Vec<(i32, i32)> = Vec::new();
            let mut info: Vec<(Real, [Real; 2])> = Vec::new();
            let mut seen: std::collections::HashSet<(i32, i32)> = Default::default();
            for alt_cells in &scene.cells[p] {
                for c in alt_cells {
                    if seen.insert((c.i, c.j)) {
                        keys.push((c.i, c.j));
                        info.push((c.importance, c.center));
                    }
                }
            }
            // Which cells each altitude has.
            let at_altitude: Vec<std::collections::HashSet<(i32, i32)>> = scene.cells[p]
                .iter()
                .map(|alt_cells| alt_cells.iter().map(|c| (c.i, c.j)).collect())
                .collect();
            let mut order: Vec<usize> = (0..keys.len()).collect();
            order.sort_by_key(|&k| (keys[k].1, keys[k].0));
            for k in order {
                let (i, j) = keys[k];
                let start = poses.len() as u32;
                let cell_index = cells.len() as u32;
                for (ai, &alt) in scenario.planning.altitudes_m.iter().enumerate() {
                    if !at_altitude[ai].contains(&(i, j)) {
                        continue;
                    }
                    for (yi, &yaw) in yaws.iter().enumerate() {
                        let position = Pt3::new(info[k].1[0], info[k].1[1], alt);
                        poses.push(QueryPose {
                            cell: cell_index,
                            altitude_index: ai as u16,
                            yaw_index: yi as u16,
                            vehicle_from_world: world_from_vehicle_planar(&position, yaw).inverse(),
                        });
                    }
                }
                cells.push(TableCell {
                    phase: p,
                    i,
                    j,
                    center: info[k].1,
                    importance: info[k].0,
                    poses: start..poses.len() as u32,
                });
            }
        }

        // Spatial culling per cell: candidate genes within range and not turned away.
        let offset_m = rig.camera_from_vehicle.inverse().translation.vector.norm();
        let reach = limits.dov_m + offset_m;
        let cell_candidates: Vec<Vec<u32>> = cells
            .par_iter()
            .map(|c| {
                let pi = phases
                    .iter()
                    .position(|&q| q == c.phase)
                    .expect("cell of a planned phase");
                let centre = Pt2::new(c.center[0], c.center[1]);
                phase_genes[pi]
                    .clone()
                    .filter(|&g| {
                        let l = &scene.locations[genes[g].location];
                        let d = Pt2::new(l.center[0], l.center[1]) - centre;
                        let facing = -(l.normal[0] * d.x + l.normal[1] * d.y);
                        d.norm() < reach && facing > -offset_m - 1e-9
                    })
                    .map(|g| g as u32)
                    .collect()
            })
            .collect();

        // Each gene's tag and its corners, at each size, once for every pose.
        let tags: Vec<Vec<(TagGeometry, [Pt3; 4])>> = genes
            .iter()
            .map(|gene| {
                let loc = &scene.locations[gene.location];
                scenario
                    .tags
                    .sizes_m
                    .iter()
                    .map(|&size| {
                        let tag = loc.tag(size);
                        let corners = tag.corners();
                        (tag, corners)
                    })
                    .collect()
            })
            .collect();
        let store_fims = !metric.is_linear();
        let per_pose: Vec<Vec<(Entry, Option<PackedFim>)>> = poses
            .par_iter()
            .map(|q| {
                let cell = &cells[q.cell as usize];
                let slice = &scene.slices[cell.phase][q.altitude_index as usize];
                let mut out = Vec::new();
                // The camera pose once per pose.
                let view = detect::CameraView::new(&rig, &q.vehicle_from_world);
                for &g in &cell_candidates[q.cell as usize] {
                    for (si, (tag, corners)) in tags[g as usize].iter().enumerate() {
                        let vis = detect::visibility_from(
                            &rig,
                            &limits,
                            &view,
                            tag,
                            corners,
                            detect::slice_occlusion(slice),
                        );
                        let Visibility::Detected { corners_px, .. } = vis else {
                            continue;
                        };
                        let value = (si + 1) as u8;
                        if metric == Metric::Area {
                            out.push((
                                Entry {
                                    gene: g,
                                    value,
                                    metric: quad_area_px2(&corners_px) as f32,
                                },
                                None,
                            ));
                            continue;
                        }
                        let (_, jac) = rig
                            .measure(&q.vehicle_from_world, corners)
                            .expect("a detected tag is in front");
                        let distance_m = (view.center_in_world - tag.center).norm();
                        let fim = crate::camera::tag_information(&jac, noise.sigma_at(distance_m));
                        let entry = Entry {
                            gene: g,
                            value,
                            metric: fim.trace() as f32,
                        };
                        out.push((entry, store_fims.then(|| pack(&fim))));
                    }
                }
                out
            })
            .collect();

        let mut pose_start = Vec::with_capacity(poses.len() + 1);
        let total: usize = per_pose.iter().map(|v| v.len()).sum();
        let mut entries = Vec::with_capacity(total);
        let mut fims = Vec::with_capacity(if store_fims { total } else { 0 });
        pose_start.push(0u32);
        for list in per_pose {
            for (e, f) in list {
                entries.push(e);
                if let Some(f) = f {
                    fims.push(f);
                }
            }
            pose_start.push(entries.len() as u32);
        }

        rotate_gene_order(&mut genes, &phase_genes, &pose_start, &mut entries);

        // gene → poses (any size), ascending.
        let mut counts = vec![0u32; genes.len() + 1];
        let mut last_seen = vec![u32::MAX; genes.len()];
        for q in 0..poses.len() {
            for e in &entries[pose_start[q] as usize..pose_start[q + 1] as usize] {
                if last_seen[e.gene as usize] != q as u32 {
                    last_seen[e.gene as usize] = q as u32;
                    counts[e.gene as usize + 1] += 1;
                }
            }
        }
        for g in 0..genes.len() {
            counts[g + 1] += counts[g];
        }
        let gene_pose_start = counts.clone();
        let mut fill = counts;
        let mut gene_poses = vec![0u32; *gene_pose_start.last().unwrap() as usize];
        last_seen.iter_mut().for_each(|v| *v = u32::MAX);
        for q in 0..poses.len() {
            for e in &entries[pose_start[q] as usize..pose_start[q + 1] as usize] {
                let g = e.gene as usize;
                if last_seen[g] != q as u32 {
                    last_seen[g] = q as u32;
                    gene_poses[fill[g] as usize] = q as u32;
                    fill[g] += 1;
                }
            }
        }

        // (gene, value) → poses that detect that tag: a pose whose tags change only in sizes it
        // cannot see keeps its value.
        let stride = n_sizes + 1;
        let mut gv_start = vec![0u32; genes.len() * stride + 1];
        for e in &entries {
            gv_start[e.gene as usize * stride + e.value as usize + 1] += 1;
        }
        for k in 0..genes.len() * stride {
            gv_start[k + 1] += gv_start[k];
        }
        let mut gv_fill = gv_start.clone();
        let mut gene_value_poses = vec![0u32; entries.len()];
        for q in 0..poses.len() {
            for e in &entries[pose_start[q] as usize..pose_start[q + 1] as usize] {
                let k = e.gene as usize * stride + e.value as usize;
                gene_value_poses[gv_fill[k] as usize] = q as u32;
                gv_fill[k] += 1;
            }
        }

        Table {
            metric,
            phases: phases.to_vec(),
            genes,
            phase_genes,
            n_sizes,
            cells,
            poses,
            pose_start,
            entries,
            fims,
            gene_pose_start,
            gene_poses,
            gene_value_pose_start: gv_start,
            gene_value_poses,
        }
    }

    /// The poses that detect gene `g` with value `v` (none for `v = 0`), ascending.
    pub fn poses_of_gene_value(&self, g: usize, v: u8) -> &[u32] {
        if v == 0 {
            return &[];
        }
        let k = g * (self.n_sizes + 1) + v as usize;
        &self.gene_value_poses
            [self.gene_value_pose_start[k] as usize..self.gene_value_pose_start[k + 1] as usize]
    }

    /// The entries of pose `q`, with their packed FIMs if stored.
    pub fn pose_entries(&self, q: usize) -> Range<usize> {
        self.pose_start[q] as usize..self.pose_start[q + 1] as usize
    }

    /// The poses that detect gene `g`.
    pub fn poses_of_gene(&self, g: usize) -> &[u32] {
        &self.gene_poses[self.gene_pose_start[g] as usize..self.gene_pose_start[g + 1] as usize]
    }

    /// Position of phase index `p` in `phases`.
    pub fn phase_slot(&self, p: usize) -> usize {
        self.phases
            .iter()
            .position(|&q| q == p)
            .expect("a planned phase")
    }

    /// Approximate memory of the table, bytes.
    pub fn memory_bytes(&self) -> usize {
        self.entries.len() * std::mem::size_of::<Entry>()
            + self.fims.len() * std::mem::size_of::<PackedFim>()
            + self.poses.len() * std::mem::size_of::<QueryPose>()
            + self.gene_poses.len() * 4
            + self.gene_value_poses.len() * 4
    }
}

/// Rotates each phase's circular (bearing) gene order so that it starts where the fewest
/// poses see tags on both sides of the start, and relabels the entries.
///
/// A pose whose seen genes lie in positions P ⊂ [0, n) of its phase, with the order started at
/// r, spans `n − gap(r)` positions, where gap(r) is the length of the circular gap between
/// consecutive seen positions that contains r. Single-point crossover recomputes a pose when
/// the cut falls inside its span, so r is chosen to minimize Σ_q span_q(r), found with a
/// difference array over r in O(entries).
fn rotate_gene_order(
    genes: &mut [Gene],
    phase_genes: &[Range<usize>],
    pose_start: &[u32],
    entries: &mut [Entry],
) {
    let n_poses = pose_start.len() - 1;
    let mut new_index: Vec<u32> = (0..genes.len() as u32).collect();
    for range in phase_genes {
        let n = range.len();
        if n < 3 {
            continue;
        }
        // gain[r] = Σ_q gap_q(r): the larger, the fewer positions spanned.
        let mut diff = vec![0i64; n + 1];
        let mut seen: Vec<usize> = Vec::new();
        for q in 0..n_poses {
            seen.clear();
            seen.extend(
                entries[pose_start[q] as usize..pose_start[q + 1] as usize]
                    .iter()
                    .map(|e| e.gene as usize)
                    .filter(|g| range.contains(g))
                    .map(|g| g - range.start),
            );
            if seen.is_empty() {
                continue;
            }
            seen.sort_unstable();
            seen.dedup();
            // Gaps between consecutive seen positions a < b: starting at r ∈ (a, b] puts b first
            // and a last, leaving out b − a − 1 positions.
            for w in 0..seen.len() {
                let a = seen[w];
                let b = if w + 1 < seen.len() {
                    seen[w + 1]
                } else {
                    seen[0] + n
                };
                let gap = (b - a - 1) as i64;
                if gap == 0 {
                    continue;
                }
                let (lo, hi) = (a + 1, b + 1); // r in [lo, hi) modulo n
                if hi <= n {
                    diff[lo] += gap;
                    diff[hi] -= gap;
                } else {
                    diff[lo.min(n)] += gap;
                    diff[n] -= gap;
                    diff[0] += gap;
                    diff[hi - n] -= gap;
                }
            }
        }
        let mut best = (i64::MIN, 0usize);
        let mut acc = 0i64;
        for r in 0..n {
            acc += diff[r];
            if acc > best.0 {
                best = (acc, r);
            }
        }
        let r = best.1;
        if r == 0 {
            continue;
        }
        let old: Vec<Gene> = genes[range.clone()].to_vec();
        for k in 0..n {
            // old position (r + k) mod n becomes position k
            let from = (r + k) % n;
            genes[range.start + k] = old[from];
            new_index[range.start + from] = (range.start + k) as u32;
        }
    }
    for e in entries.iter_mut() {
        e.gene = new_index[e.gene as usize];
    }
}

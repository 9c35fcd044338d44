//! The installation cost (Eq. 18-19).
//!
//! ```text
//! J     = w_plc [ Σ_i n_plc,i / α_i  +  n_rmv / λ_rmv  +  λ_rpl n_rpl ]      (Eq. 18)
//! w_plc = S_min × P_c × n_cells                                             (Eq. 19)
//! ```
//!
//! Counting over the planned phases in order, for every location with gene values v_1 … v_m
//! (0 where no tag or infeasible):
//! - a placement of size v_p when v_p > 0 and (p is the first phase or v_{p−1} ≠ v_p);
//! - a removal when v_{p−1} > 0 and v_p ≠ v_{p−1} (a size change is a removal and a placement;
//!   a tag whose wall is demolished counts as removed);
//! - with k = `replace_every` > 0, a run of r consecutive phases with the same tag needs
//!   ⌊(r − 1)/k⌋ replacements.
//!
//! `n_cells` is the mean number of navigable cells per planned phase, so that w_plc is the
//! utility S_min gained in P_c of the cells of one phase: the least a reference tag must add.

use crate::plan::CostTerms;
use crate::scenario::{CostParams, TagParams};
use crate::table::Table;

/// The cost model of a table: which genes belong to each location, in phase order.
#[derive(Clone, Debug)]
pub struct CostModel {
    /// For each location that has a gene, its gene per planned phase (`u32::MAX` if none).
    location_genes: Vec<Vec<u32>>,
    alpha: Vec<f64>,
    lambda_rmv: f64,
    lambda_rpl: f64,
    replace_every: usize,
    /// w_plc of Eq. 19 (0 when the cost is disabled).
    pub w_plc: f64,
}

impl CostModel {
    /// The model for `table` with `[cost]` and `[tags]`.
    pub fn new(table: &Table, cost: &CostParams, tags: &TagParams) -> CostModel {
        let n_phases = table.phases.len();
        let mut by_location: std::collections::BTreeMap<usize, Vec<u32>> = Default::default();
        for (g, gene) in table.genes.iter().enumerate() {
            let slot = table.phase_slot(gene.phase);
            by_location
                .entry(gene.location)
                .or_insert_with(|| vec![u32::MAX; n_phases])[slot] = g as u32;
        }
        let mut cells_per_phase = vec![0usize; n_phases];
        for c in &table.cells {
            cells_per_phase[table.phase_slot(c.phase)] += 1;
        }
        let n_cells = cells_per_phase.iter().sum::<usize>() as f64 / n_phases.max(1) as f64;
        let w_plc = if cost.enabled {
            cost.s_min * cost.p_c * n_cells
        } else {
            0.0
        };
        CostModel {
            location_genes: by_location.into_values().collect(),
            alpha: tags.accessibility.clone(),
            lambda_rmv: cost.lambda_rmv,
            lambda_rpl: cost.lambda_rpl,
            replace_every: cost.replace_every,
            w_plc,
        }
    }

    /// The counts and J of a chromosome.
    pub fn terms(&self, chromosome: &[u8]) -> CostTerms {
        let mut placements = vec![0usize; self.alpha.len()];
        let (mut removals, mut replacements) = (0usize, 0usize);
        for genes in &self.location_genes {
            let mut prev = 0u8;
            let mut run = 0usize;
            for &g in genes {
                let v = if g == u32::MAX {
                    0
                } else {
                    chromosome[g as usize]
                };
                if v > 0 && v != prev {
                    placements[v as usize - 1] += 1;
                }
                if prev > 0 && v != prev {
                    removals += 1;
                }
                run = if v > 0 && v == prev {
                    run + 1
                } else if v > 0 {
                    1
                } else {
                    0
                };
                if self.replace_every > 0 && run > 1 && (run - 1) % self.replace_every == 0 {
                    replacements += 1;
                }
                prev = v;
            }
        }
        let cost = if self.w_plc == 0.0 {
            0.0
        } else {
            let plc: f64 = placements
                .iter()
                .zip(&self.alpha)
                .map(|(&n, &a)| n as f64 / a)
                .sum();
            self.w_plc
                * (plc + removals as f64 / self.lambda_rmv + self.lambda_rpl * replacements as f64)
        };
        CostTerms {
            placements_by_size: placements,
            removals,
            replacements,
            w_plc: self.w_plc,
            cost,
        }
    }

    /// J alone.
    pub fn cost(&self, chromosome: &[u8]) -> f64 {
        if self.w_plc == 0.0 {
            0.0
        } else {
            self.terms(chromosome).cost
        }
    }
}

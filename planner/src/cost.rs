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
use crate::scenario::{CostParams, TagParams, MAX_TAG_SIZES};
use crate::table::Table;

/// The counts J is made of (Eq. 18). Integers, so the counts of a child follow exactly from
/// its parent's and the locations in which they differ ([`CostModel::counts_after`]), and J
/// of them has the same bits as J counted from scratch.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CostCounts {
    /// Placements per size (index: gene value − 1).
    placements: [i32; MAX_TAG_SIZES],
    removals: i32,
    replacements: i32,
}

/// The cost model of a table: which genes belong to each location, in phase order.
#[derive(Clone, Debug)]
pub struct CostModel {
    /// Phases planned: the stride of `location_genes`.
    n_phases: usize,
    /// For each location that has a gene, its gene per planned phase (`u32::MAX` if none),
    /// `n_phases` a location.
    location_genes: Vec<u32>,
    /// The location (index into `location_genes / n_phases`) of each gene.
    gene_location: Vec<u32>,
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
        let location_genes: Vec<u32> = by_location.into_values().flatten().collect();
        let mut gene_location = vec![u32::MAX; table.genes.len()];
        for (k, &g) in location_genes.iter().enumerate() {
            if g != u32::MAX {
                gene_location[g as usize] = (k / n_phases) as u32;
            }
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
            n_phases,
            location_genes,
            gene_location,
            alpha: tags.accessibility.clone(),
            lambda_rmv: cost.lambda_rmv,
            lambda_rpl: cost.lambda_rpl,
            replace_every: cost.replace_every,
            w_plc,
        }
    }

    /// The genes of gene `g`'s location over the planned phases, `g` among them: the genes
    /// whose cost terms `g` shares (J is a sum over locations).
    pub fn genes_at_location_of(&self, g: usize) -> impl Iterator<Item = usize> + '_ {
        let l = self.gene_location[g] as usize;
        self.location_genes[l * self.n_phases..(l + 1) * self.n_phases]
            .iter()
            .filter(|&&h| h != u32::MAX)
            .map(|&h| h as usize)
    }

    /// Adds `sign` × the counts of location `l` under `chromosome` to `counts`.
    fn count_location(&self, chromosome: &[u8], l: usize, sign: i32, counts: &mut CostCounts) {
        let mut prev = 0u8;
        let mut run = 0usize;
        for &g in &self.location_genes[l * self.n_phases..(l + 1) * self.n_phases] {
            let v = if g == u32::MAX {
                0
            } else {
                chromosome[g as usize]
            };
            if v > 0 && v != prev {
                counts.placements[v as usize - 1] += sign;
            }
            if prev > 0 && v != prev {
                counts.removals += sign;
            }
            run = if v > 0 && v == prev {
                run + 1
            } else if v > 0 {
                1
            } else {
                0
            };
            if self.replace_every > 0 && run > 1 && (run - 1).is_multiple_of(self.replace_every) {
                counts.replacements += sign;
            }
            prev = v;
        }
    }

    /// The counts of a chromosome.
    pub fn counts(&self, chromosome: &[u8]) -> CostCounts {
        let mut counts = CostCounts::default();
        let locations = self
            .location_genes
            .len()
            .checked_div(self.n_phases)
            .unwrap_or(0);
        for l in 0..locations {
            self.count_location(chromosome, l, 1, &mut counts);
        }
        counts
    }

    /// The counts of `child` from those of `parent` (`parent_counts`), where the two differ
    /// only in the genes `changed` (ascending): each location with a changed gene is counted
    /// again.
    pub fn counts_after(
        &self,
        parent_counts: &CostCounts,
        parent: &[u8],
        child: &[u8],
        changed: &[usize],
    ) -> CostCounts {
        debug_assert!(changed.windows(2).all(|w| w[0] < w[1]));
        let mut counts = *parent_counts;
        for &g in changed {
            if parent[g] == child[g] {
                continue;
            }
            // Each location once, at its first gene that differs: genes are phase-major, so
            // the location's genes of earlier phases are the smaller ones (a missing gene,
            // u32::MAX, is never smaller).
            let l = self.gene_location[g] as usize;
            let genes = &self.location_genes[l * self.n_phases..(l + 1) * self.n_phases];
            let counted = genes
                .iter()
                .any(|&h| (h as usize) < g && parent[h as usize] != child[h as usize]);
            if !counted {
                self.count_location(parent, l, -1, &mut counts);
                self.count_location(child, l, 1, &mut counts);
            }
        }
        counts
    }

    /// J of `counts` (Eq. 18).
    pub fn cost_of(&self, counts: &CostCounts) -> f64 {
        if self.w_plc == 0.0 {
            return 0.0;
        }
        let plc: f64 = counts
            .placements
            .iter()
            .zip(&self.alpha)
            .map(|(&n, &a)| n as f64 / a)
            .sum();
        self.w_plc
            * (plc
                + counts.removals as f64 / self.lambda_rmv
                + self.lambda_rpl * counts.replacements as f64)
    }

    /// The counts and J of a chromosome.
    pub fn terms(&self, chromosome: &[u8]) -> CostTerms {
        let counts = self.counts(chromosome);
        CostTerms {
            placements_by_size: counts.placements[..self.alpha.len()]
                .iter()
                .map(|&n| n as usize)
                .collect(),
            removals: counts.removals as usize,
            replacements: counts.replacements as usize,
            w_plc: self.w_plc,
            cost: self.cost_of(&counts),
        }
    }

    /// J alone.
    pub fn cost(&self, chromosome: &[u8]) -> f64 {
        if self.w_plc == 0.0 {
            0.0
        } else {
            self.cost_of(&self.counts(chromosome))
        }
    }
}

//! The optimizers that share the GA's fitness: `ga`, `random`, `all`, `greedy`.
//!
//! - `random` (the paper's baseline): 100 random feasible configurations (the GA's initial
//!   population generator), the fittest kept.
//! - `all`: every location occupied with the largest size, ignoring `max_per_phase`: the RMSE
//!   lower bound of the localizability experiment.
//! - `greedy`: from no tags, repeatedly set the single gene (0 → size) with the largest fitness
//!   gain while that gain is positive and the phase has room. Lazy evaluation: gains are kept in
//!   a max-heap and only the top is re-evaluated, which picks the same gene as evaluating every
//!   gain as long as every stale gain in the heap is an upper bound of its present one. A gain
//!   can grow after a step in two ways, and those gains are evaluated again at once: the cost of
//!   Eq. 18 couples the genes of one location over the phases (a tag kept into the next phase
//!   saves a removal and a placement), so the other genes of the location just set are
//!   refreshed; and the smallest eigenvalue is not submodular (a tag that fills another's weak
//!   direction gains more once that one is up), so with `mineig` every gene seen from a pose
//!   that sees the gene just set is refreshed. The utilities of logdet (a concave function of
//!   summed FIMs), trace and area (linear) only lose gain as tags are added, and phases share
//!   no poses. A test checks the result against a greedy that evaluates every gain at every
//!   step. Without cost, greedy is exact for the linear metrics (trace, area): it takes the
//!   heaviest genes of each phase.

use std::collections::BinaryHeap;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use rayon::prelude::*;

use crate::fitness::Fitness;
use crate::ga::{self, Member};
use crate::metric::Metric;

/// Which optimizer makes the plan.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Optimizer {
    /// The GA engine.
    Ga,
    /// Lazy greedy.
    Greedy,
    /// Best of 100 random configurations.
    Random,
    /// Every location, largest size.
    All,
}

impl Optimizer {
    /// Lower-case name.
    pub fn name(&self) -> &'static str {
        match self {
            Optimizer::Ga => "ga",
            Optimizer::Greedy => "greedy",
            Optimizer::Random => "random",
            Optimizer::All => "all",
        }
    }
}

impl std::str::FromStr for Optimizer {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "ga" => Ok(Optimizer::Ga),
            "greedy" => Ok(Optimizer::Greedy),
            "random" => Ok(Optimizer::Random),
            "all" => Ok(Optimizer::All),
            _ => Err(format!(
                "unknown optimizer `{s}`: use ga, greedy, random or all"
            )),
        }
    }
}

impl std::fmt::Display for Optimizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Number of configurations the `random` baseline draws (the paper's 100).
pub const RANDOM_DRAWS: usize = 100;

/// The `random` baseline.
pub fn random(fit: &Fitness, max_per_phase: usize, seed: u64) -> Member {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut best: Option<Member> = None;
    for _ in 0..RANDOM_DRAWS {
        let m = Member::score(fit, ga::random_chromosome(fit, max_per_phase, &mut rng));
        if best.as_ref().is_none_or(|b| m.fitness > b.fitness) {
            best = Some(m);
        }
    }
    best.expect("at least one draw")
}

/// The `all` bound: every gene set to `largest_value`.
pub fn all(fit: &Fitness, largest_value: u8) -> Member {
    Member::score(fit, vec![largest_value; fit.table.genes.len()])
}

#[derive(PartialEq)]
struct Candidate {
    gain: f64,
    gene: usize,
    value: u8,
    stamp: usize,
}

impl Eq for Candidate {}

impl PartialOrd for Candidate {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Candidate {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        // Largest gain first; ties: lowest gene, then lowest value (deterministic).
        self.gain
            .total_cmp(&other.gain)
            .then_with(|| other.gene.cmp(&self.gene))
            .then_with(|| other.value.cmp(&self.value))
    }
}

/// Lazy greedy (see the module doc for why it picks what a full evaluation would).
pub fn greedy(fit: &Fitness, max_per_phase: usize) -> Member {
    let t = fit.table;
    let n_sizes = t.n_sizes as u8;
    let mut current = Member::score(fit, fit.empty());
    let mut per_phase = vec![0usize; t.phases.len()];
    let gain_of = |cur: &Member, g: usize, v: u8| -> f64 {
        let mut x = cur.genes.clone();
        x[g] = v;
        Member::score_from(fit, cur, x).fitness - cur.fitness
    };
    // Every candidate's gain, evaluated in parallel against `cur` (each gain alone, so the
    // bits do not depend on the thread count), in candidate order.
    let evaluate = |cur: &Member, genes: &[usize], stamp: usize| -> Vec<Candidate> {
        let pairs: Vec<(usize, u8)> = genes
            .iter()
            .filter(|&&g| cur.genes[g] == 0)
            .flat_map(|&g| (1..=n_sizes).map(move |v| (g, v)))
            .collect();
        pairs
            .par_iter()
            .map(|&(gene, value)| Candidate {
                gain: gain_of(cur, gene, value),
                gene,
                value,
                stamp,
            })
            .collect()
    };
    let all_genes: Vec<usize> = (0..t.genes.len()).collect();
    let mut heap: BinaryHeap<Candidate> = evaluate(&current, &all_genes, 0).into();
    // The stamp of each candidate's newest entry: older entries of it are dropped.
    let mut newest = vec![0usize; t.genes.len() * (n_sizes as usize + 1)];
    let mut step = 0usize;
    while let Some(c) = heap.pop() {
        let key = c.gene * (n_sizes as usize + 1) + c.value as usize;
        let slot = t.phase_slot(t.genes[c.gene].phase);
        if c.stamp < newest[key] || current.genes[c.gene] != 0 || per_phase[slot] >= max_per_phase {
            continue;
        }
        if c.stamp != step {
            newest[key] = step;
            heap.push(Candidate {
                gain: gain_of(&current, c.gene, c.value),
                stamp: step,
                ..c
            });
            continue;
        }
        if c.gain.is_nan() || c.gain <= 0.0 {
            break;
        }
        let mut x = current.genes.clone();
        x[c.gene] = c.value;
        current = Member::score_from(fit, &current, x);
        per_phase[slot] += 1;
        step += 1;
        // The gains that may have grown.
        let mut grown: Vec<usize> = Vec::new();
        if t.metric == Metric::Mineig {
            // The genes seen from a pose that sees the one just set: no other gain moved.
            for &q in t.poses_of_gene(c.gene) {
                grown.extend(
                    t.pose_entries(q as usize)
                        .map(|e| t.entries[e].gene as usize),
                );
            }
        }
        if fit.cost.w_plc > 0.0 {
            grown.extend(fit.cost.genes_at_location_of(c.gene));
        }
        grown.sort_unstable();
        grown.dedup();
        for fresh in evaluate(&current, &grown, step) {
            newest[fresh.gene * (n_sizes as usize + 1) + fresh.value as usize] = step;
            heap.push(fresh);
        }
    }
    current
}

//! The optimizers that share the GA's fitness: `ga`, `random`, `all`, `greedy`.
//!
//! - `random` (the paper's baseline): 100 random feasible configurations (the GA's initial
//!   population generator), the fittest kept.
//! - `all`: every location occupied with the largest size, ignoring `max_per_phase`: the RMSE
//!   lower bound of the localizability experiment.
//! - `greedy`: from no tags, repeatedly set the single gene (0 → size) with the largest fitness
//!   gain while that gain is positive and the phase has room. Lazy evaluation: gains are kept in
//!   a max-heap and only the top is re-evaluated, which is exact when gains only shrink as tags
//!   are added (submodular utility, no cost coupling between phases); otherwise a heuristic.
//!   Without cost, greedy is exact for the linear metrics (trace, area): it takes the heaviest
//!   genes of each phase.

use std::collections::BinaryHeap;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::fitness::Fitness;
use crate::ga::{self, Member};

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

/// Lazy greedy.
pub fn greedy(fit: &Fitness, max_per_phase: usize) -> Member {
    let t = fit.table;
    let mut current = Member::score(fit, fit.empty());
    let mut per_phase = vec![0usize; t.phases.len()];
    let gain_of = |cur: &Member, g: usize, v: u8| -> f64 {
        let mut x = cur.genes.clone();
        x[g] = v;
        Member::score_from(fit, cur, x).fitness - cur.fitness
    };
    let mut heap = BinaryHeap::new();
    for g in 0..t.genes.len() {
        for v in 1..=t.n_sizes as u8 {
            heap.push(Candidate {
                gain: gain_of(&current, g, v),
                gene: g,
                value: v,
                stamp: 0,
            });
        }
    }
    let mut step = 0usize;
    while let Some(c) = heap.pop() {
        let slot = t.phase_slot(t.genes[c.gene].phase);
        if current.genes[c.gene] != 0 || per_phase[slot] >= max_per_phase {
            continue;
        }
        if c.stamp != step {
            let gain = gain_of(&current, c.gene, c.value);
            heap.push(Candidate {
                gain,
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
    }
    current
}

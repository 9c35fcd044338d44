//! The GA engine (Figures 6-7, Table 2).
//!
//! ```text
//! chromosome   one gene per feasible (location, phase), phase-major (Figure 6), value 0 … n_s
//!              (0: no tag; s: sizes_m[s−1]); infeasible genes are held at 0 by not existing
//! fitness      U − J (Eq. 15), see `fitness`
//! generation   the fittest pair is carried over; the other P − 2 children each come from a
//!              pair drawn with probability ∝ (fitness − min fitness) (uniform if all equal),
//!              single-point crossover with probability `crossover_prob` (else a copy of the
//!              first parent), flip mutation of ⌊m⌋ genes plus one more with probability
//!              frac(m) (m = `mutation_genes`; a flip sets a random gene to a random other
//!              value), then repair: a phase with more than `max_per_phase` tags loses random
//!              tags until it has `max_per_phase`
//! stop         after `iterations` generations, or when the best fitness has not improved
//!              for `stall_iterations` generations (0: never)
//! ```
//!
//! Determinism: every random draw happens on one thread in a fixed order from one ChaCha8
//! stream seeded by `seed`; children are scored by a pure function, in parallel for the
//! non-linear metrics (logdet, mineig; a trace or area child is a sum of a few gene weights,
//! cheaper than handing it to another thread), so the result is the same whatever the thread
//! count. The parallel steps run on a [`team`](crate::team) of threads that spin between them
//! when the GA is called from outside rayon's pool, and on rayon's pool from within it. A child's cost counts follow from its first
//! parent's at the locations it changed (`CostModel::counts_after`: integers, so exactly). Its
//! utility is scored from that parent by the genes in which it differs (see
//! `Fitness::utility_delta`), or for non-linear metrics from
//! the position values and keys of both parents (see `fitness::PoseOrder`: a position groups
//! the poses that see the same genes; a member keeps them in chunks it shares with its parents,
//! `pose_values::ChunkStore`, filled and swept between generations) and a
//! cache of position values by local configuration
//! (`fitness::PoseCache`, read while children are scored and filled after in child order); a
//! child equal to a member of the population is that member again. The cache holds exact values
//! only (a score depends on the genes alone), so it changes no result.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, RwLock};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::cost::CostCounts;
use crate::fitness::{CacheMiss, Fitness, LocalKey, PoseCache, PoseOrder};
use crate::metric::Metric;
use crate::pose_values::{ChildValues, ChunkStore, PoseValues};
use crate::scenario::GaParams;
use crate::team;

/// A scored chromosome.
#[derive(Clone, Debug, PartialEq)]
pub struct Member {
    /// Gene values.
    pub genes: Vec<u8>,
    /// Utility U.
    pub utility: f64,
    /// Fitness U − J.
    pub fitness: f64,
    /// Non-linear metrics in the GA: the values and keys of its [`PoseOrder`] positions
    /// (their shared chunks in the GA's [`ChunkStore`]).
    pub values: Option<PoseValues>,
    /// What its cost J counts, so that a child's follows from the locations it changed.
    pub cost_counts: CostCounts,
}

impl Member {
    /// Scores `genes` from scratch.
    pub fn score(fit: &Fitness, genes: Vec<u8>) -> Member {
        let utility = fit.utility(&genes);
        let cost_counts = fit.cost.counts(&genes);
        Member::from_terms(fit, genes, utility, None, cost_counts)
    }

    /// The member of `genes` whose utility is `utility`, with the cost its `cost_counts` give.
    fn from_terms(
        fit: &Fitness,
        genes: Vec<u8>,
        utility: f64,
        values: Option<PoseValues>,
        cost_counts: CostCounts,
    ) -> Member {
        Member {
            fitness: utility - fit.cost.cost_of(&cost_counts),
            genes,
            utility,
            values,
            cost_counts,
        }
    }

    /// The member of `genes` whose pose values (in `order`'s positions) are `values` and
    /// whose cost counts are `cost_counts`.
    fn from_values(
        fit: &Fitness,
        genes: Vec<u8>,
        values: PoseValues,
        cost_counts: CostCounts,
    ) -> Member {
        Member::from_terms(fit, genes, values.utility(), Some(values), cost_counts)
    }

    /// Scores `genes` from scratch and keeps its position values for crossover.
    pub fn score_cached(fit: &Fitness, order: &PoseOrder, genes: Vec<u8>) -> Member {
        let values = PoseValues::new(&fit.ordered_slots_by_runs(order, &genes));
        let cost_counts = fit.cost.counts(&genes);
        Member::from_values(fit, genes, values, cost_counts)
    }

    /// Scores a crossover child `A[..cut] ++ B[cut..]` (then mutated into `genes`) from the
    /// position values and keys of its parents (their chunks in `store`): see [`PoseOrder`].
    /// A position that may have changed keeps a parent's value if it shows the same key as
    /// that parent, else takes the value `cache` holds for its key, else is computed (each of
    /// its poses); computed values are pushed to `misses` as `(position, key, value)`.
    pub fn score_child(
        fit: &Fitness,
        order: &PoseOrder,
        store: &ChunkStore,
        cache: &PoseCache,
        a: &Member,
        b: &Member,
        cut: Option<usize>,
        genes: Vec<u8>,
        misses: &mut Vec<CacheMiss>,
    ) -> Member {
        let pa = a.values.as_ref().expect("parents carry pose values");
        let pb = b.values.as_ref().expect("parents carry pose values");
        // Positions that may differ from the slot taken from a parent, as bitsets (sorted and
        // without repeats for free): straddling the cut, and seeing a mutated gene.
        let words = order.len().div_ceil(64);
        let mut scratch = SCRATCH.take();
        let mut straddling = scratch.take_bits(0, words);
        let mut mark = |i: u32| straddling[i as usize / 64] |= 1 << (i % 64);
        // Whether the straddling poses' slots hold their crossed keys already.
        let mut straddlers_keyed = true;
        let (mut values, crossed): (ChildValues, Vec<u8>) = match cut {
            Some(cut) => {
                let k = order.min_gene.partition_point(|&g| (g as usize) < cut);
                let mut v = PoseValues::crossed(store, pa, pb, k);
                let mut crossed = std::mem::take(&mut scratch.crossed);
                crossed.clear();
                crossed.extend_from_slice(&a.genes[..cut]);
                crossed.extend_from_slice(&b.genes[cut..]);
                // A prefix pose keeps A's slot unless it sees a gene at or after the cut in
                // which A and B differ (it straddles the cut). When the parents differ in few
                // genes, those genes' key deltas find exactly such poses and turn A's key into
                // the crossed one; else every prefix pose that may see such a gene (whose last
                // gene is at or after the first one) is marked, and its key computed afresh.
                let mut differ = std::mem::take(&mut scratch.differ);
                differing_into(&a.genes[cut..], &b.genes[cut..], &mut differ);
                // A gene's deltas ascend in position: those of prefix poses come first.
                let in_prefix = |g: usize| {
                    let deltas = order.key_deltas_of(g);
                    &deltas[..deltas.partition_point(|d| (d.position as usize) < k)]
                };
                let listed: usize = differ.iter().map(|&g| in_prefix(cut + g).len()).sum();
                if listed <= k {
                    for g in differ.iter().map(|&g| cut + g) {
                        for d in in_prefix(g) {
                            if let Some(change) = d.change(a.genes[g], b.genes[g]) {
                                mark(d.position);
                                v.add_to_key(d.position as usize, change);
                            }
                        }
                    }
                } else if let Some(&first_diff) = differ.first() {
                    straddlers_keyed = false;
                    for i in 0..k {
                        if order.max_gene[i] as usize >= cut + first_diff {
                            mark(i as u32);
                        }
                    }
                }
                scratch.differ = differ;
                (v, crossed)
            }
            None => {
                let mut crossed = std::mem::take(&mut scratch.crossed);
                crossed.clear();
                crossed.extend_from_slice(&a.genes);
                (PoseValues::copied(store, pa), crossed)
            }
        };
        // Every slot now holds its crossed key (but straddlers marked without deltas), so a
        // mutated gene changes a key by one digit: the slot's key is updated by that alone.
        let mut mutated = scratch.take_bits(1, words);
        let mut differ = std::mem::take(&mut scratch.differ);
        differing_into(&crossed, &genes, &mut differ);
        for &g in &differ {
            for d in order.key_deltas_of(g) {
                if let Some(change) = d.change(crossed[g], genes[g]) {
                    let p = d.position as usize;
                    mutated[p / 64] |= 1 << (p % 64);
                    values.add_to_key(p, change);
                }
            }
        }
        let candidates = (0..words).flat_map(|w| {
            let mut bits = straddling[w] | mutated[w];
            std::iter::from_fn(move || {
                (bits != 0).then(|| {
                    let b = bits.trailing_zeros();
                    bits &= bits - 1;
                    (w * 64) as u32 + b
                })
            })
        });
        // Values to compute: the FIM entries of each, gathered first and summed in one pass so
        // that the loads of many poses are in flight together.
        let mut compute = std::mem::take(&mut scratch.compute);
        let mut fims = std::mem::take(&mut scratch.fims);
        let mut fim_start = std::mem::take(&mut scratch.fim_start);
        let mut occupied = std::mem::take(&mut scratch.occupied);
        compute.clear();
        fims.clear();
        fim_start.clear();
        fim_start.push(0);
        // Every key first, then every probe in one tight pass, so that many of the cache's
        // lines are in flight at once (a probe is one memory access to a table far larger than
        // the processor's caches), then the values. `None`: no key (too wide), computed.
        let mut keyed = std::mem::take(&mut scratch.keyed);
        keyed.clear();
        for i in candidates {
            let i = i as usize;
            if !order.has_key[i] {
                keyed.push((i as u32, None));
                continue;
            }
            let key = if straddling[i / 64] & (1 << (i % 64)) == 0 {
                // Only a mutation changed what this pose sees, and its key with it.
                values.slot(i).key
            } else {
                let key = if straddlers_keyed {
                    values.slot(i).key
                } else {
                    let key = order.local_key(&genes, i).expect("a keyed position");
                    values.set_key(i, key);
                    key
                };
                let (sa, sb) = (pa.slot(store, i), pb.slot(store, i));
                if key == sa.key {
                    values.set_value(i, sa.value);
                    continue;
                }
                if key == sb.key {
                    values.set_value(i, sb.value);
                    continue;
                }
                key
            };
            if key == 0 {
                values.set_value(i, 0.0); // no tag it can see
            } else {
                keyed.push((i as u32, Some(key)));
            }
        }
        let mut found = std::mem::take(&mut scratch.found);
        found.clear();
        found.extend(
            keyed
                .iter()
                .map(|&(i, key)| key.and_then(|key| cache.get(i as usize, key))),
        );
        for (&(i, key), &found) in keyed.iter().zip(&found) {
            let i = i as usize;
            if let Some(v) = found {
                values.set_value(i, v);
                continue;
            }
            compute.push((i as u32, key));
            order.members_entries(&genes, i, key, &mut occupied, &mut fims, &mut fim_start);
        }
        // The members' metrics follow one another in the order of `compute`.
        let mut member_values = std::mem::take(&mut scratch.member_values);
        member_values.clear();
        if fit.table.metric.is_linear() {
            for &(i, _) in &compute {
                let members = order.members_of(i as usize);
                member_values.extend(
                    members
                        .iter()
                        .map(|m| fit.pose_value(&genes, m.pose as usize)),
                );
            }
        } else {
            fit.group_metrics(&fims, &fim_start, &mut member_values);
        }
        let mut member_value = member_values.iter();
        for &(i, key) in &compute {
            let v = order.weighted(i as usize, |_| {
                *member_value.next().expect("a value for each member")
            });
            values.set_value(i as usize, v);
            if let Some(key) = key {
                misses.push((i, key, v));
            }
        }
        differing_into(&a.genes, &genes, &mut differ);
        let cost_counts = fit
            .cost
            .counts_after(&a.cost_counts, &a.genes, &genes, &differ);
        scratch.bits = [straddling, mutated];
        (scratch.keyed, scratch.found, scratch.compute) = (keyed, found, compute);
        (scratch.fims, scratch.fim_start, scratch.occupied) = (fims, fim_start, occupied);
        (scratch.differ, scratch.crossed, scratch.member_values) = (differ, crossed, member_values);
        SCRATCH.set(scratch);
        Member::from_values(fit, genes, values.finish(), cost_counts)
    }

    /// Scores a child from its parent by the genes in which they differ.
    pub fn score_from(fit: &Fitness, parent: &Member, genes: Vec<u8>) -> Member {
        // The differing genes go into the thread's buffer, not a new vector for each child.
        let mut scratch = SCRATCH.take();
        let diff = &mut scratch.differ;
        differing_into(&parent.genes, &genes, diff);
        let member = if diff.is_empty() {
            Member {
                genes,
                ..parent.clone()
            }
        } else {
            // Linear metrics: a sum of per-gene weights over the differing genes; non-linear:
            // the poses that see them.
            let utility = parent.utility + fit.utility_delta(&parent.genes, &genes, diff);
            let cost_counts =
                fit.cost
                    .counts_after(&parent.cost_counts, &parent.genes, &genes, diff);
            Member::from_terms(fit, genes, utility, None, cost_counts)
        };
        SCRATCH.set(scratch);
        member
    }
}

/// The genes in which `a` and `b` differ, ascending, into `out` (cleared first).
fn differing_into(a: &[u8], b: &[u8], out: &mut Vec<usize>) {
    out.clear();
    for_each_nonzero_byte(a, Some(b), |g| out.push(g));
}

/// The number of genes in `x` that hold a tag.
fn tags_in(x: &[u8]) -> usize {
    let mut words = x.chunks_exact(8);
    let mut n = 0;
    for w in &mut words {
        n += nonzero_byte_mask(word(w)).count_ones() as usize;
    }
    n + words.remainder().iter().filter(|&&v| v > 0).count()
}

/// Calls `f(i)`, ascending, for every `i` where `a[i]` differs from `b[i]` (from 0 if `b` is
/// `None`), eight genes at a time: scoring and repairing a child scan whole chromosomes, and
/// gene by gene those scans were most of a trace child's work.
fn for_each_nonzero_byte(a: &[u8], b: Option<&[u8]>, mut f: impl FnMut(usize)) {
    let full = a.len() - a.len() % 8;
    match b {
        Some(b) => {
            assert_eq!(a.len(), b.len());
            let words = a.chunks_exact(8).zip(b.chunks_exact(8));
            for_each_set_byte(words.map(|(x, y)| word(x) ^ word(y)), &mut f);
            (full..a.len()).filter(|&i| a[i] != b[i]).for_each(f);
        }
        None => {
            for_each_set_byte(a.chunks_exact(8).map(word), &mut f);
            (full..a.len()).filter(|&i| a[i] != 0).for_each(f);
        }
    }
}

/// Calls `f(8 k + j)` for every non-zero byte j of every word k of `words`, ascending.
fn for_each_set_byte(words: impl Iterator<Item = u64>, f: &mut impl FnMut(usize)) {
    for (k, w) in words.enumerate() {
        let mut m = nonzero_byte_mask(w);
        while m != 0 {
            f(8 * k + (m.trailing_zeros() / 8) as usize);
            m &= m - 1;
        }
    }
}

/// Eight genes as one little-endian word (`bytes` is 8 long).
fn word(bytes: &[u8]) -> u64 {
    u64::from_le_bytes(bytes.try_into().expect("8 bytes"))
}

/// The high bit of every byte of `w` that is not zero. No carry crosses a byte: a byte's low
/// seven bits plus 0x7f stay below 0x100, and reach 0x80 exactly when they are not all zero.
fn nonzero_byte_mask(w: u64) -> u64 {
    const LOW7: u64 = 0x7f7f_7f7f_7f7f_7f7f;
    (((w & LOW7) + LOW7) | w) & !LOW7
}

/// Buffers a thread reuses from child to child in [`Member::score_child`]: allocating them
/// for each child cost more than filling them.
#[derive(Debug, Default)]
struct Scratch {
    bits: [Vec<u64>; 2],
    keyed: Vec<(u32, Option<LocalKey>)>,
    found: Vec<Option<f64>>,
    compute: Vec<(u32, Option<LocalKey>)>,
    fims: Vec<u32>,
    fim_start: Vec<u32>,
    occupied: Vec<(u32, u8)>,
    differ: Vec<usize>,
    crossed: Vec<u8>,
    member_values: Vec<f64>,
}

impl Scratch {
    /// Bitset `k`, `words` long and cleared.
    fn take_bits(&mut self, k: usize, words: usize) -> Vec<u64> {
        let mut bits = std::mem::take(&mut self.bits[k]);
        bits.clear();
        bits.resize(words, 0);
        bits
    }
}

thread_local! {
    static SCRATCH: std::cell::Cell<Scratch> = std::cell::Cell::new(Scratch::default());
}

/// What a GA run found.
#[derive(Clone, Debug)]
pub struct GaResult {
    /// The fittest chromosome.
    pub best: Member,
    /// Best fitness after each generation (index 0: the initial population).
    pub trace: Vec<f64>,
    /// Generations run.
    pub iterations: usize,
    /// Whether the stall rule stopped it.
    pub stalled: bool,
    /// Children equal to a member of the population they were drawn from, taken as that member
    /// instead of being scored (non-linear metrics; see [`Tuning::reuse_members`]).
    pub children_reused: usize,
}

/// How a GA run does its work, not what it finds: every setting gives the same result, bit for
/// bit, only the time differs (the tests compare them).
#[derive(Clone, Copy, Debug)]
pub struct Tuning {
    /// Values the [`PoseCache`] holds per position (0: none; `None`: [`pose_cache_ways`]).
    pub cache_ways: Option<usize>,
    /// Whether a child equal to a member of the population it was drawn from (found by gene
    /// hash, then compared gene by gene) is that member again rather than scored afresh.
    pub reuse_members: bool,
    /// Threads of the [`team`] that scores a non-linear metric's children when the GA is called
    /// from outside rayon's pool, the calling thread included (`None`: as many as the pool
    /// has; 0 or 1: the calling thread alone).
    pub team_threads: Option<usize>,
}

impl Default for Tuning {
    fn default() -> Tuning {
        Tuning {
            cache_ways: None,
            reuse_members: true,
            team_threads: None,
        }
    }
}

/// A 64-bit hash of a chromosome, to find a child among the population's members before the
/// genes are compared: eight genes a step.
fn gene_hash(genes: &[u8]) -> u64 {
    let (words, rest) = genes.as_chunks::<8>();
    let mix = |h: u64, w: u64| (h.rotate_left(5) ^ w).wrapping_mul(0x517c_c1b7_2722_0a95);
    let h = words
        .iter()
        .fold(genes.len() as u64, |h, w| mix(h, u64::from_le_bytes(*w)));
    rest.iter().fold(h, |h, &g| mix(h, g as u64))
}

/// `m` without its position values (which live in the GA's [`ChunkStore`]).
fn without_values(m: &Member) -> Member {
    Member {
        genes: m.genes.clone(),
        utility: m.utility,
        fitness: m.fitness,
        values: None,
        cost_counts: m.cost_counts,
    }
}

/// A random feasible chromosome: in each phase a uniform number of tags in
/// `0 ..= min(max_per_phase, genes)` on distinct random genes, each of a random size.
pub fn random_chromosome(fit: &Fitness, max_per_phase: usize, rng: &mut ChaCha8Rng) -> Vec<u8> {
    let t = fit.table;
    let mut x = fit.empty();
    for range in &t.phase_genes {
        let n = range.len();
        if n == 0 {
            continue;
        }
        let k = rng.random_range(0..=max_per_phase.min(n));
        let mut idx: Vec<usize> = range.clone().collect();
        for i in 0..k {
            let j = rng.random_range(i..n);
            idx.swap(i, j);
            x[idx[i]] = rng.random_range(1..=t.n_sizes as u8);
        }
    }
    x
}

/// Removes random tags from every phase that has more than `max_per_phase`.
pub fn repair(fit: &Fitness, x: &mut [u8], max_per_phase: usize, rng: &mut ChaCha8Rng) {
    for range in &fit.table.phase_genes {
        let tags = tags_in(&x[range.clone()]);
        if tags <= max_per_phase {
            continue;
        }
        let mut active: Vec<usize> = Vec::with_capacity(tags);
        for_each_nonzero_byte(&x[range.clone()], None, |i| active.push(range.start + i));
        while active.len() > max_per_phase {
            let k = rng.random_range(0..active.len());
            x[active.swap_remove(k)] = 0;
        }
    }
}

/// Flips genes of `x`; returns the smallest gene it flipped (`x.len()` if none).
fn mutate(fit: &Fitness, x: &mut [u8], mutation_genes: f64, rng: &mut ChaCha8Rng) -> usize {
    let n = x.len();
    if n == 0 {
        return n;
    }
    let mut flips = mutation_genes.floor() as usize;
    if rng.random::<f64>() < mutation_genes.fract() {
        flips += 1;
    }
    let n_values = fit.table.n_sizes as u8 + 1;
    let mut smallest = n;
    for _ in 0..flips {
        let g = rng.random_range(0..n);
        let shift = rng.random_range(1..n_values);
        x[g] = (x[g] + shift) % n_values;
        smallest = smallest.min(g);
    }
    smallest
}

/// A child to score: its first and second parent, the crossover cut (if crossed) and its genes.
type ChildJob = (usize, usize, Option<usize>, Vec<u8>);

/// A child scored: the member, and the position values it computed for the pose cache (`None`:
/// it equals a member of the population and is that member again).
type ScoredChild = (Member, Option<Vec<CacheMiss>>);

/// The children of one generation, before they are scored.
struct Generation {
    jobs: Vec<ChildJob>,
    /// Each child's smallest mutated gene, first parent and job index, so that children that
    /// touch the same positions can be scored one after the other on a thread.
    locality: Vec<(usize, usize, usize)>,
}

/// Draws the P − 2 children of the next generation from `population` (sorted fittest first),
/// every random draw in order from `rng`.
fn draw_generation(
    fit: &Fitness,
    population: &[Member],
    params: &GaParams,
    max_per_phase: usize,
    rng: &mut ChaCha8Rng,
) -> Generation {
    let f_min = population.last().expect("a population").fitness;
    let mut cumulative = Vec::with_capacity(population.len());
    let mut acc = 0.0;
    for m in population {
        acc += m.fitness - f_min;
        cumulative.push(acc);
    }
    let mut jobs: Vec<ChildJob> = Vec::with_capacity(params.population);
    let mut locality = Vec::with_capacity(params.population);
    for _ in 2..params.population {
        let a = pick(&cumulative, rng);
        let b = pick(&cumulative, rng);
        let pa = &population[a].genes;
        let (cut, mut child) = if rng.random::<f64>() < params.crossover_prob && pa.len() > 1 {
            let cut = rng.random_range(1..pa.len());
            let mut c = Vec::with_capacity(pa.len());
            c.extend_from_slice(&pa[..cut]);
            c.extend_from_slice(&population[b].genes[cut..]);
            (Some(cut), c)
        } else {
            (None, pa.clone())
        };
        let flipped = mutate(fit, &mut child, params.mutation_genes, rng);
        repair(fit, &mut child, max_per_phase, rng);
        locality.push((flipped, a, jobs.len()));
        jobs.push((a, b, cut, child));
    }
    Generation { jobs, locality }
}

/// Fittest first.
fn by_fitness(a: &Member, b: &Member) -> std::cmp::Ordering {
    b.fitness.total_cmp(&a.fitness)
}

fn pick(cumulative: &[f64], rng: &mut ChaCha8Rng) -> usize {
    let total = *cumulative.last().expect("a population");
    if total.is_nan() || total <= 0.0 {
        return rng.random_range(0..cumulative.len());
    }
    let r = rng.random::<f64>() * total;
    cumulative
        .partition_point(|&c| c <= r)
        .min(cumulative.len() - 1)
}

/// Memory the pose cache may take, bytes.
const POSE_CACHE_BYTES: usize = 128 << 20;

/// Values the pose cache remembers per position (non-linear metrics). A probe reads one line
/// whatever the size, so more slots cost mostly memory: on the sample unit's full table (Table-2
/// GA with logdet, 5000 generations, mean of two runs, one pose a position) 32 slots took
/// 25.1 s, 64 took 23.7 s, 256 took 21.9 s and 512 took 21.4 s, computing about 127 (64 slots),
/// 62 (256) and 47 (512) values a child. With poses grouped into positions, 512 are still the
/// best (2000 generations, medians of three: 4.86 s with 256, 4.91 s with 512, 5.74 s with
/// 1024, where the table outgrows what the processor's caches hold of it); a child computes
/// about 41 positions. A power-of-two number of [`PoseCache::BUCKET`]s, within 128 MB (0: no
/// cache).
pub fn pose_cache_ways(metric: Metric, positions: usize) -> usize {
    let wanted = match metric {
        Metric::Mineig | Metric::Logdet => 512,
        Metric::Trace | Metric::Area => 0,
    };
    let slot_bytes = std::mem::size_of::<LocalKey>() + std::mem::size_of::<f64>();
    let fits = POSE_CACHE_BYTES / (slot_bytes * positions.max(1));
    let buckets = wanted.min(fits) / PoseCache::BUCKET;
    if buckets == 0 {
        0
    } else {
        PoseCache::BUCKET << buckets.ilog2()
    }
}

/// Runs the GA; `on_generation(i, best)` is called after each generation (progress bars).
pub fn run(
    fit: &Fitness,
    params: &GaParams,
    max_per_phase: usize,
    on_generation: impl FnMut(usize, f64),
) -> GaResult {
    run_tuned(fit, params, max_per_phase, Tuning::default(), on_generation)
}

/// [`run`] with the given [`Tuning`] (the result is the same, only the time differs).
///
/// With a non-linear metric, called from outside rayon's pool (the planner's command line, a
/// benchmark), the children are scored by a [`team`] of as many threads as the pool has,
/// which spin between a generation's steps instead of sleeping (with one thread, the calling
/// thread alone, without handing work to the pool); called from within the pool (`eval` plans
/// several metrics at once), by rayon. All give the same result.
pub fn run_tuned(
    fit: &Fitness,
    params: &GaParams,
    max_per_phase: usize,
    tuning: Tuning,
    mut on_generation: impl FnMut(usize, f64),
) -> GaResult {
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let parallel = !fit.table.metric.is_linear();
    let order = parallel.then(|| fit.pose_order());
    let positions = order.as_ref().map_or(0, |o| o.len());
    let cache_ways = tuning
        .cache_ways
        .unwrap_or_else(|| pose_cache_ways(fit.table.metric, positions));
    let initial: Vec<Vec<u8>> = (0..params.population)
        .map(|_| random_chromosome(fit, max_per_phase, &mut rng))
        .collect();
    // The pose cache's memory (62 MB on the sample unit's full table) is written while the
    // initial population is scored.
    let (cache, mut population): (PoseCache, Vec<Member>) = match &order {
        Some(o) => rayon::join(
            || PoseCache::new(positions, cache_ways),
            || {
                initial
                    .into_par_iter()
                    .map(|g| Member::score_cached(fit, o, g))
                    .collect()
            },
        ),
        None => (
            PoseCache::new(0, 0),
            initial.into_iter().map(|g| Member::score(fit, g)).collect(),
        ),
    };
    // The members' shared chunks of pose values (non-linear metrics).
    let mut store = ChunkStore::new();
    for m in &mut population {
        if let Some(v) = &mut m.values {
            store.adopt(v);
        }
    }
    population.sort_by(by_fitness);
    let mut state = Evolution {
        fit,
        params,
        max_per_phase,
        rng,
        trace: vec![population[0].fitness],
        best: without_values(&population[0]),
        since_improvement: 0,
        iterations: 0,
        stalled: false,
        children_reused: 0,
    };
    let drawn = (params.iterations > 0).then(|| state.draw(&population));
    let Some(order) = &order else {
        state.evolve_linear(population, drawn, &mut on_generation);
        return state.result();
    };
    let shared = Shared {
        population: RwLock::new(population),
        store: RwLock::new(store),
        cache: RwLock::new(cache),
        jobs: RwLock::new(Vec::new()),
        member_hashes: RwLock::new(Vec::new()),
        scored: Mutex::new(Vec::new()),
        misses: Mutex::new(Vec::new()),
        inserting: AtomicBool::new(false),
    };
    let scorer = Scorer {
        fit,
        order,
        tuning,
        shared: &shared,
    };
    let helpers = tuning
        .team_threads
        .unwrap_or_else(rayon::current_num_threads)
        .saturating_sub(1);
    if rayon::current_thread_index().is_none() {
        team::run(
            helpers,
            |signals| state.evolve(&scorer, Some(signals), drawn, &mut on_generation),
            |signals, h| scorer.help(signals, h),
        );
    } else {
        state.evolve(&scorer, None, drawn, &mut on_generation);
    }
    state.result()
}

/// What a GA run carries from one generation to the next, besides the population.
struct Evolution<'f, 't> {
    fit: &'f Fitness<'t>,
    params: &'f GaParams,
    max_per_phase: usize,
    rng: ChaCha8Rng,
    trace: Vec<f64>,
    best: Member,
    since_improvement: usize,
    iterations: usize,
    stalled: bool,
    children_reused: usize,
}

impl Evolution<'_, '_> {
    /// The next generation's children, drawn from `population` (fittest first).
    fn draw(&mut self, population: &[Member]) -> Generation {
        draw_generation(
            self.fit,
            population,
            self.params,
            self.max_per_phase,
            &mut self.rng,
        )
    }

    /// Makes the fittest pair of `population` and `children` (in child order) the next
    /// population, fittest first (their new chunks adopted by `store`, and the dead ones swept),
    /// notes the best, and draws the next generation's children unless the run stops.
    fn advance(
        &mut self,
        population: &mut Vec<Member>,
        children: Vec<Member>,
        mut store: Option<&mut ChunkStore>,
    ) -> Option<Generation> {
        let mut next: Vec<Member> = population.drain(..2).collect();
        next.extend(children);
        if let Some(store) = &mut store {
            for m in &mut next {
                if let Some(v) = &mut m.values {
                    store.adopt(v);
                }
            }
        }
        next.sort_by(by_fitness);
        *population = next;
        if let Some(store) = store {
            // Swept every generation, so that the blocks a child copies into are those of the
            // chunks that died in the last one, whose lines the processor's last-level cache
            // still holds: counted by cachegrind with a 32 MiB last level (the L3 of the
            // 2026-12-24 machine), a logdet child on the sample unit's full table misses 328
            // lines, against 1,063 when dead chunks waited 16 generations and a memo of 1024
            // children kept theirs alive.
            store.sweep(population.iter().filter_map(|m| m.values.as_ref()));
        }
        self.iterations += 1;
        let leader = population[0].fitness;
        if leader > self.best.fitness + 1e-12 * self.best.fitness.abs().max(1.0) {
            self.best = without_values(&population[0]);
            self.since_improvement = 0;
        } else {
            self.since_improvement += 1;
        }
        self.stalled = self.params.stall_iterations > 0
            && self.since_improvement >= self.params.stall_iterations;
        (self.iterations < self.params.iterations && !self.stalled).then(|| self.draw(population))
    }

    /// The generations of a linear metric: each child scored from its first parent, on this
    /// thread.
    fn evolve_linear(
        &mut self,
        mut population: Vec<Member>,
        mut drawn: Option<Generation>,
        on_generation: &mut impl FnMut(usize, f64),
    ) {
        while let Some(Generation { jobs, .. }) = drawn.take() {
            let children = jobs
                .into_iter()
                .map(|(a, _, _, c)| Member::score_from(self.fit, &population[a], c))
                .collect();
            drawn = self.advance(&mut population, children, None);
            self.trace.push(self.best.fitness);
            on_generation(self.iterations, self.best.fitness);
        }
    }

    /// The generations of a non-linear metric, scored by `scorer` on the team of `signals`
    /// (thread 0 and its helpers) or, without one, by rayon.
    fn evolve(
        &mut self,
        scorer: &Scorer,
        signals: Option<&team::Signals>,
        mut drawn: Option<Generation>,
        on_generation: &mut impl FnMut(usize, f64),
    ) {
        let shared = scorer.shared;
        while let Some(Generation { jobs, mut locality }) = drawn.take() {
            // A child equal to a member of the population (a converged population repeats its
            // children) is that member again; the others are scored in parallel, in order of
            // what they touch (the result does not depend on the order: a score is a pure
            // function of the genes, and the pose cache is read while children are scored and
            // filled after in child order, so its contents, and so the time, are the same
            // whatever the threads).
            locality.sort_unstable();
            let mut jobs: Vec<Option<_>> = jobs.into_iter().map(Some).collect();
            *write(&shared.jobs) = locality
                .iter()
                .map(|&(_, _, j)| (j, jobs[j].take().expect("each job once")))
                .collect();
            *write(&shared.member_hashes) = read(&shared.population)
                .iter()
                .map(|m| gene_hash(&m.genes))
                .collect();
            let mut scored = match signals {
                Some(signals) => {
                    shared.inserting.store(false, Ordering::Relaxed);
                    signals.start(read(&shared.jobs).len());
                    let mut scored = scorer.score_claimed(|| signals.claim_front());
                    signals.wait_helpers();
                    scored.append(&mut lock(&shared.scored));
                    scored
                }
                None => scorer.score_all(),
            };
            // Back in child order.
            scored.sort_unstable_by_key(|&(j, _)| j);
            self.children_reused += scored.iter().filter(|(_, (_, m))| m.is_none()).count();
            // Each child's computed values stay in the vector its thread wrote them to.
            let (children, misses): (Vec<Member>, Vec<Vec<CacheMiss>>) = scored
                .into_iter()
                .map(|(_, (m, misses))| (m, misses.unwrap_or_default()))
                .unzip();
            // Between generations, the pose cache takes this generation's values on one thread
            // while the other makes the next population and draws its children (the same draws,
            // in the same order, as if one followed the other).
            let next_generation = || {
                let (mut population, mut store) = (write(&shared.population), write(&shared.store));
                self.advance(&mut population, children, Some(&mut store))
            };
            drawn = match signals {
                _ if misses.iter().all(Vec::is_empty) => next_generation(),
                Some(signals) if signals.helpers() == 0 => {
                    write(&shared.cache).insert_all(misses.iter().map(Vec::as_slice));
                    next_generation()
                }
                Some(signals) => {
                    *lock(&shared.misses) = misses;
                    shared.inserting.store(true, Ordering::Relaxed);
                    signals.start(0);
                    let drawn = next_generation();
                    signals.wait_helpers();
                    drawn
                }
                None => {
                    rayon::join(
                        || write(&shared.cache).insert_all(misses.iter().map(Vec::as_slice)),
                        next_generation,
                    )
                    .1
                }
            };
            self.trace.push(self.best.fitness);
            on_generation(self.iterations, self.best.fitness);
        }
    }

    fn result(self) -> GaResult {
        GaResult {
            best: self.best,
            trace: self.trace,
            iterations: self.iterations,
            stalled: self.stalled,
            children_reused: self.children_reused,
        }
    }
}

/// What the threads that score a generation share. Thread 0 writes it only between the
/// parallel steps (team or rayon), when no other thread reads it, so its locks are never
/// contended.
struct Shared {
    population: RwLock<Vec<Member>>,
    store: RwLock<ChunkStore>,
    cache: RwLock<PoseCache>,
    /// The generation's children in scoring order, with their index in child order.
    jobs: RwLock<Vec<(usize, ChildJob)>>,
    /// [`gene_hash`] of each member of the population.
    member_hashes: RwLock<Vec<u64>>,
    /// The children the team's helpers scored.
    scored: Mutex<Vec<(usize, ScoredChild)>>,
    /// The values computed in the last generation, for the pose cache.
    misses: Mutex<Vec<Vec<CacheMiss>>>,
    /// Whether the team's current step fills the pose cache (else it scores children).
    inserting: AtomicBool,
}

fn read<T>(lock: &RwLock<T>) -> std::sync::RwLockReadGuard<'_, T> {
    lock.read().expect("no thread panicked holding it")
}

fn write<T>(lock: &RwLock<T>) -> std::sync::RwLockWriteGuard<'_, T> {
    lock.write().expect("no thread panicked holding it")
}

fn lock<T>(mutex: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    mutex.lock().expect("no thread panicked holding it")
}

/// Scores a generation's children from [`Shared`].
struct Scorer<'s, 'f, 't> {
    fit: &'f Fitness<'t>,
    order: &'f PoseOrder,
    tuning: Tuning,
    shared: &'s Shared,
}

impl Scorer<'_, '_, '_> {
    /// Scores `job` (a child's index in child order and its draw).
    fn score(
        &self,
        population: &[Member],
        member_hashes: &[u64],
        store: &ChunkStore,
        cache: &PoseCache,
        (j, (a, b, cut, c)): &(usize, ChildJob),
    ) -> (usize, ScoredChild) {
        let same = self
            .tuning
            .reuse_members
            .then(|| {
                let h = gene_hash(c);
                population
                    .iter()
                    .zip(member_hashes)
                    .find(|&(m, &mh)| mh == h && m.genes == *c)
            })
            .flatten();
        let scored = match same {
            Some((m, _)) => (m.clone(), None),
            None => {
                let mut misses = Vec::with_capacity(64);
                let m = Member::score_child(
                    self.fit,
                    self.order,
                    store,
                    cache,
                    &population[*a],
                    &population[*b],
                    *cut,
                    c.clone(),
                    &mut misses,
                );
                (m, Some(misses))
            }
        };
        (*j, scored)
    }

    /// `each(jobs, score)`, with the generation's jobs and a scorer of one job, both read from
    /// [`Shared`] for as long as it runs.
    fn with_jobs(
        &self,
        each: impl FnOnce(
            &[(usize, ChildJob)],
            &(dyn Fn(&(usize, ChildJob)) -> (usize, ScoredChild) + Sync),
        ) -> Vec<(usize, ScoredChild)>,
    ) -> Vec<(usize, ScoredChild)> {
        let s = self.shared;
        let (population, hashes) = (read(&s.population), read(&s.member_hashes));
        let (store, cache, jobs) = (read(&s.store), read(&s.cache), read(&s.jobs));
        each(&jobs, &|job| {
            self.score(&population, &hashes, &store, &cache, job)
        })
    }

    /// Scores the jobs `claim` hands out, until it hands out none.
    fn score_claimed(&self, claim: impl Fn() -> Option<usize>) -> Vec<(usize, ScoredChild)> {
        self.with_jobs(|jobs, score| std::iter::from_fn(claim).map(|k| score(&jobs[k])).collect())
    }

    /// Scores every job with rayon.
    fn score_all(&self) -> Vec<(usize, ScoredChild)> {
        self.with_jobs(|jobs, score| jobs.par_iter().map(score).collect())
    }

    /// A helper of the team: scores the jobs it claims at each scoring step, and (helper 0)
    /// fills the pose cache at each insertion step.
    fn help(&self, signals: &team::Signals, h: usize) {
        let s = self.shared;
        let mut seen = 0;
        while let Some(step) = signals.next_step(seen) {
            seen = step;
            if s.inserting.load(Ordering::Relaxed) {
                if h == 0 {
                    write(&s.cache).insert_all(lock(&s.misses).iter().map(Vec::as_slice));
                }
            } else {
                let mut scored = self.score_claimed(|| signals.claim_back());
                lock(&s.scored).append(&mut scored);
            }
            signals.finish();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn word_scans_find_what_a_gene_by_gene_scan_finds() {
        // Lengths around the 8-gene words, bytes of every value (a set high bit must not hide
        // or invent a neighbour), and runs of equal genes as a converged population has.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for len in (0..40).chain([461, 462, 463]) {
            for trial in 0..20 {
                let a: Vec<u8> = (0..len)
                    .map(|_| match trial % 3 {
                        0 => rng.random::<u8>(),
                        1 => rng.random_range(0..4),
                        _ => [0, 0, 0, 1, 255, 128, 127][rng.random_range(0..7)],
                    })
                    .collect();
                let mut b = a.clone();
                for _ in 0..rng.random_range(0..=len.min(12)) {
                    let g = rng.random_range(0..len);
                    b[g] = rng.random::<u8>();
                }
                let mut differ = vec![99];
                differing_into(&a, &b, &mut differ);
                let naive: Vec<usize> = (0..len).filter(|&g| a[g] != b[g]).collect();
                assert_eq!(differ, naive, "{a:?} against {b:?}");
                let mut nonzero = Vec::new();
                for_each_nonzero_byte(&a, None, |g| nonzero.push(g));
                let naive: Vec<usize> = (0..len).filter(|&g| a[g] != 0).collect();
                assert_eq!(nonzero, naive, "{a:?}");
                assert_eq!(tags_in(&a), naive.len(), "{a:?}");
            }
        }
    }
}

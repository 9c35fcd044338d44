//! Utility and fitness of a tag configuration (Eq. 15-17), full and incremental.
//!
//! ```text
//! pose value      m_q(x)  = M( Σ_{(g,s) detected from q, x_g = s} I_{g,s}(q) )          (Eq. 14)
//! cell utility    u_c(x)  = Σ_{q ∈ c} m_q(x) / B_c,   B_c = Σ_{q ∈ c} M(all options)   (Eq. 16)
//! phase utility   U_T(x)  = Σ_{roi} I_roi Σ_{c ∈ roi} u_c(x) = Σ_c (Σ_{roi ∋ c} I_roi) u_c(x) (Eq. 17)
//! fitness         U(x) − J(x)                                                        (Eq. 15)
//! ```
//!
//! A cell whose bound B_c is 0 contributes 0. With a linear metric (trace, area) the utility
//! is a sum of per-gene weights `w_{g,s} = Σ_q (I_c/B_c) M(I_{g,s}(q))`, so a fitness costs one
//! pass over the genes. With a non-linear one (logdet, mineig) a child is scored from its
//! parents' pose values by looking again only at the poses that see a gene in which it differs
//! from them ([`PoseOrder`]); m_q depends only on what the genes q sees show it, so such a pose
//! takes a parent's value or a remembered one ([`PoseCache`]) when that is the same, and is
//! computed otherwise.

use crate::cost::CostModel;
use crate::math::Real;
use crate::metric::{accumulate, logdet_1p_packed, unpack, Metric};
use crate::pose_values::Slot;
use crate::scenario::Scenario;
use crate::table::{Entry, Table};

/// Scores chromosomes (one value 0 … n_s per gene of the table).
#[derive(Clone, Debug)]
pub struct Fitness<'t> {
    /// The table.
    pub table: &'t Table,
    /// The cost model.
    pub cost: CostModel,
    /// Weight of each pose: I_c / B_c of its cell (0 when B_c = 0).
    pub pose_weight: Vec<f64>,
    /// Linear metrics: `gene_weight[g * (n_s + 1) + s]`, 0 for s = 0.
    gene_weight: Vec<f64>,
    /// Bound B_c of each cell.
    pub cell_bound: Vec<f64>,
}

impl<'t> Fitness<'t> {
    /// The fitness of `table` with the scenario's `[cost]` (disabled if `with_cost` is false).
    pub fn new(table: &'t Table, scenario: &Scenario, with_cost: bool) -> Fitness<'t> {
        let mut cost_params = scenario.cost.clone();
        cost_params.enabled &= with_cost;
        let cost = CostModel::new(table, &cost_params, &scenario.tags);
        // Bounds: every (gene, size) entry at once.
        let all_values: Vec<f64> = (0..table.poses.len())
            .map(|q| pose_value_with(table, q, |_| true))
            .collect();
        let mut cell_bound = vec![0.0; table.cells.len()];
        for (c, cell) in table.cells.iter().enumerate() {
            cell_bound[c] = cell.poses.clone().map(|q| all_values[q as usize]).sum();
        }
        let pose_weight: Vec<f64> = table
            .poses
            .iter()
            .map(|q| {
                let c = q.cell as usize;
                if cell_bound[c] > 0.0 {
                    table.cells[c].importance / cell_bound[c]
                } else {
                    0.0
                }
            })
            .collect();
        let stride = table.n_sizes + 1;
        let mut gene_weight = Vec::new();
        if table.metric.is_linear() {
            gene_weight = vec![0.0; table.genes.len() * stride];
            for q in 0..table.poses.len() {
                for e in &table.entries[table.pose_entries(q)] {
                    gene_weight[e.gene as usize * stride + e.value as usize] +=
                        pose_weight[q] * e.metric as f64;
                }
            }
        }
        Fitness {
            table,
            cost,
            pose_weight,
            gene_weight,
            cell_bound,
        }
    }

    /// An empty chromosome (no tags).
    pub fn empty(&self) -> Vec<u8> {
        vec![0; self.table.genes.len()]
    }

    /// The unnormalized value m_q of pose `q` under `x`.
    pub fn pose_value(&self, x: &[u8], q: usize) -> f64 {
        pose_value_with(self.table, q, |e| x[e.gene as usize] == e.value)
    }

    /// Utility U_T of each planned phase (same order as `table.phases`).
    pub fn phase_utilities(&self, x: &[u8]) -> Vec<f64> {
        let t = self.table;
        let mut out = vec![0.0; t.phases.len()];
        if t.metric.is_linear() {
            let stride = t.n_sizes + 1;
            for (g, &v) in x.iter().enumerate() {
                if v > 0 {
                    out[t.phase_slot(t.genes[g].phase)] +=
                        self.gene_weight[g * stride + v as usize];
                }
            }
        } else {
            for q in 0..t.poses.len() {
                let w = self.pose_weight[q];
                if w > 0.0 {
                    out[t.phase_slot(t.cells[t.poses[q].cell as usize].phase)] +=
                        w * self.pose_value(x, q);
                }
            }
        }
        out
    }

    /// Total utility U (Eq. 17).
    pub fn utility(&self, x: &[u8]) -> f64 {
        self.phase_utilities(x).iter().sum()
    }

    /// Fitness U − J (Eq. 15).
    pub fn fitness(&self, x: &[u8]) -> f64 {
        self.utility(x) - self.cost.cost(x)
    }

    /// U(child) − U(parent), where they differ only in the genes `diff`.
    pub fn utility_delta(&self, parent: &[u8], child: &[u8], diff: &[usize]) -> f64 {
        let t = self.table;
        if t.metric.is_linear() {
            let stride = t.n_sizes + 1;
            return diff
                .iter()
                .map(|&g| {
                    self.gene_weight[g * stride + child[g] as usize]
                        - self.gene_weight[g * stride + parent[g] as usize]
                })
                .sum();
        }
        let mut affected: Vec<u32> = Vec::new();
        for &g in diff {
            affected.extend_from_slice(t.poses_of_gene_value(g, parent[g]));
            affected.extend_from_slice(t.poses_of_gene_value(g, child[g]));
        }
        affected.sort_unstable();
        affected.dedup();
        affected
            .iter()
            .map(|&q| {
                let q = q as usize;
                let w = self.pose_weight[q];
                if w == 0.0 {
                    0.0
                } else {
                    w * (self.pose_value(child, q) - self.pose_value(parent, q))
                }
            })
            .sum()
    }

    /// Normalized utility u_c of every cell (the heatmap of Figure 12), in `table.cells` order.
    pub fn cell_utilities(&self, x: &[u8]) -> Vec<f64> {
        let t = self.table;
        t.cells
            .iter()
            .enumerate()
            .map(|(c, cell)| {
                if self.cell_bound[c] <= 0.0 {
                    0.0
                } else {
                    cell.poses
                        .clone()
                        .map(|q| self.pose_value(x, q as usize))
                        .sum::<f64>()
                        / self.cell_bound[c]
                }
            })
            .collect()
    }

    /// Gene value 1 … n_s of the largest size.
    pub fn largest_size_value(scenario: &Scenario) -> u8 {
        let s = &scenario.tags.sizes_m;
        (0..s.len())
            .max_by(|&a, &b| s[a].total_cmp(&s[b]).then(b.cmp(&a)))
            .map(|i| i as u8 + 1)
            .unwrap_or(1)
    }
}

/// m_q for the entries accepted by `take`.
fn pose_value_with(t: &Table, q: usize, take: impl Fn(&crate::table::Entry) -> bool) -> f64 {
    let range = t.pose_entries(q);
    if t.metric.is_linear() {
        return t.entries[range]
            .iter()
            .filter(|e| take(e))
            .map(|e| e.metric as f64)
            .sum();
    }
    let mut acc = [0.0f64; 21];
    let mut any = false;
    for k in range {
        if take(&t.entries[k]) {
            accumulate(&mut acc, &t.fims[k]);
            any = true;
        }
    }
    metric_of_sum(t.metric, &acc, any)
}

/// A non-linear metric of the summed packed FIM `acc` (0 if nothing was summed).
fn metric_of_sum(metric: Metric, acc: &[f64; 21], any: bool) -> f64 {
    if !any {
        return 0.0;
    }
    match metric {
        Metric::Logdet => logdet_1p_packed(acc),
        Metric::Mineig => metric.of_fim(&unpack(acc)) as Real,
        Metric::Trace | Metric::Area => unreachable!("linear metrics are summed above"),
    }
}

/// A pose value computed for the [`PoseCache`]: `(position, key, value)`.
pub type CacheMiss = (u32, LocalKey, f64);

/// A pose's local configuration: for each gene it sees, in table order, [`GeneRun::digit`] of
/// its value, `PoseOrder::key_bits` each; for a pose that sees more genes than that fits, the
/// ranks ([`GeneRun::rank`]) in mixed radix (each in base [`GeneRun::radix`], which most often
/// is less than `2^key_bits`: far tags are seen in fewer sizes).
pub type LocalKey = u64;

/// A gene a pose sees, and in which sizes: 8 bytes, so that the runs of every pose (read for
/// each key) take half the room they would with their table entries beside them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GeneRun {
    /// Gene index.
    pub gene: u32,
    /// Bit `v` set: the pose sees the tag of value `v` (≥ 1).
    pub visible: u32,
}

impl GeneRun {
    /// What value `v` shows the pose: `v` if it sees that size, else 0 (no tag, or a size too
    /// small to detect). Values with equal digits give the pose equal information.
    #[inline]
    pub fn digit(&self, v: u8) -> u32 {
        let seen = (self.visible >> v) & 1;
        v as u32 & seen.wrapping_neg()
    }

    /// The rank of value `v` among the sizes the pose sees (1 …), 0 if it sees none: a digit
    /// as small as it can be, for mixed-radix keys and for finding `v`'s table entry.
    #[inline]
    pub fn rank(&self, v: u8) -> u32 {
        if (self.visible >> v) & 1 == 0 {
            0
        } else {
            (self.visible & ((2u32 << v) - 1)).count_ones()
        }
    }

    /// The base of the run's ranks: the number of sizes the pose sees, plus one.
    #[inline]
    pub fn radix(&self) -> u64 {
        debug_assert_ne!(self.visible, 0, "a run sees at least one size");
        self.visible.count_ones() as u64 + 1
    }
}

/// Per-pose values of a chromosome in an order that makes single-point crossover cheap.
///
/// Poses that see any gene are sorted by the smallest gene index they see. A crossover child
/// `A[..cut] ++ B[cut..]` then takes the values of A for the prefix of poses whose smallest gene
/// is below `cut` and those of B for the rest; only the prefix poses that may also see a gene at
/// or after `cut` in which A and B differ, and the poses that see a mutated gene, may have
/// changed. Poses that see no gene, or whose cell has no bound, never change and are left out.
///
/// A pose's value depends only on what the genes it sees show it (its local configuration:
/// [`GeneRun::digit`] of each), which [`PoseOrder::local_key`] packs into a [`LocalKey`]; a
/// child gets its poses' keys from its parents' by [`KeyDelta`]s, one addition for each gene it
/// changed that a pose sees. A pose that may have changed but shows a parent's configuration
/// keeps that parent's value, and a [`PoseCache`] keyed by configuration answers most of the
/// others. On the full sample-unit
/// table with logdet (Table-2 GA, 5000 generations) a child has about 740 such poses, of which
/// some 150 straddle the cut and the rest see a mutated gene; see `ga::pose_cache_ways` for
/// how many are computed.
#[derive(Clone, Debug)]
pub struct PoseOrder {
    /// Table pose index of each position.
    pub perm: Vec<u32>,
    /// Position of each table pose (`u32::MAX` if left out).
    pub position: Vec<u32>,
    /// Smallest gene index seen, by position (ascending).
    pub min_gene: Vec<u32>,
    /// Largest gene index seen, by position.
    pub max_gene: Vec<u32>,
    /// Pose weight, by position.
    pub weight: Vec<f64>,
    /// CSR offsets into `runs`, one per position plus one.
    pub run_start: Vec<u32>,
    /// The genes each position sees, in table entry order.
    pub runs: Vec<GeneRun>,
    /// The table entry of each run's smallest visible size (its sizes' entries follow).
    pub run_entry: Vec<u32>,
    /// Bits of one gene value in a local key.
    pub key_bits: u32,
    /// Whether a position too wide for `key_bits` digits has a mixed-radix key.
    pub mixed_fits: Vec<bool>,
    /// Whether each position has a [`LocalKey`].
    pub has_key: Vec<bool>,
    /// CSR offsets into `key_deltas`, one per gene plus one.
    pub delta_start: Vec<u32>,
    /// For each gene, the positions that see it and how their keys change with its value
    /// (place 0 for a position without a key).
    pub key_deltas: Vec<KeyDelta>,
}

/// How the [`LocalKey`] of one position changes with the value of one gene it sees. A key is
/// `Σ digit × place` over the genes the position sees (`place` a power of `2^key_bits`, or
/// the product of the later radices in mixed radix), so a change of one gene's value from `u`
/// to `v` adds `(digit(v) − digit(u)) × place` to it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct KeyDelta {
    /// The position.
    pub position: u32,
    /// The key digit of each value `v`, 4 bits each (bits `4v .. 4v + 4`): [`GeneRun::digit`]
    /// for a key of `key_bits` digits, [`GeneRun::rank`] for a mixed-radix one.
    pub digits: u64,
    /// The weight of the gene's digit in the key.
    pub place: LocalKey,
}

impl KeyDelta {
    /// What a change of the gene's value from `u` to `v` adds (wrapping) to the key, if the
    /// position sees a difference.
    #[inline]
    pub fn change(&self, u: u8, v: u8) -> Option<LocalKey> {
        let digit = |x: u8| (self.digits >> (4 * x as u32)) & 0xF;
        let (du, dv) = (digit(u), digit(v));
        (du != dv).then(|| dv.wrapping_sub(du).wrapping_mul(self.place))
    }
}

impl Fitness<'_> {
    /// The crossover-friendly pose order of this table.
    pub fn pose_order(&self) -> PoseOrder {
        let t = self.table;
        let mut keyed: Vec<(u32, u32, u32)> = Vec::new();
        for q in 0..t.poses.len() {
            let r = t.pose_entries(q);
            if r.is_empty() || self.pose_weight[q] == 0.0 {
                continue;
            }
            let lo = t.entries[r.clone()].iter().map(|e| e.gene).min().unwrap();
            let hi = t.entries[r].iter().map(|e| e.gene).max().unwrap();
            keyed.push((lo, q as u32, hi));
        }
        keyed.sort_unstable();
        let mut position = vec![u32::MAX; t.poses.len()];
        for (i, k) in keyed.iter().enumerate() {
            position[k.1 as usize] = i as u32;
        }
        // A pose's entries of one gene are consecutive (the table writes a location's sizes
        // together), so runs of equal genes are its genes.
        let mut run_start = Vec::with_capacity(keyed.len() + 1);
        let mut runs: Vec<GeneRun> = Vec::new();
        let mut run_entry: Vec<u32> = Vec::new();
        run_start.push(0u32);
        for k in &keyed {
            let first = runs.len();
            for e in t.pose_entries(k.1 as usize) {
                let Entry { gene, value, .. } = t.entries[e];
                let n = runs.len();
                let bit = 1u32 << value;
                match runs.last_mut() {
                    Some(r) if n > first && r.gene == gene => {
                        assert!(r.visible < bit, "a run's entries ascend in value");
                        r.visible |= bit;
                    }
                    _ => {
                        runs.push(GeneRun { gene, visible: bit });
                        run_entry.push(e as u32);
                    }
                }
            }
            debug_assert!({
                let mut g: Vec<u32> = runs[first..].iter().map(|r| r.gene).collect();
                let n = g.len();
                g.sort_unstable();
                g.dedup();
                g.len() == n
            });
            run_start.push(runs.len() as u32);
        }
        let key_bits = u32::BITS - (t.n_sizes as u32).leading_zeros();
        let mixed_fits: Vec<bool> = run_start
            .windows(2)
            .map(|w| {
                let mut radices = runs[w[0] as usize..w[1] as usize]
                    .iter()
                    .map(GeneRun::radix);
                radices
                    .try_fold(1 as LocalKey, |product, r| product.checked_mul(r))
                    .is_some()
            })
            .collect();
        // Key deltas, by gene.
        let n_values = t.n_sizes as u8 + 1;
        let mut by_gene: Vec<(u32, KeyDelta)> = Vec::new();
        for i in 0..keyed.len() {
            let runs = &runs[run_start[i] as usize..run_start[i + 1] as usize];
            let dense = runs.len() * key_bits as usize <= LocalKey::BITS as usize;
            // A position without a key gets deltas of place 0: they only say that it changed.
            let keyless = !dense && !mixed_fits[i];
            let mut place: LocalKey = if keyless { 0 } else { 1 };
            for r in runs.iter().rev() {
                let digit = |v: u8| if dense { r.digit(v) } else { r.rank(v) } as u64;
                let digits = (0..n_values).fold(0u64, |d, v| d | digit(v) << (4 * v as u32));
                by_gene.push((
                    r.gene,
                    KeyDelta {
                        position: i as u32,
                        digits,
                        place,
                    },
                ));
                place = if dense {
                    place.wrapping_shl(key_bits)
                } else {
                    place.wrapping_mul(r.radix())
                };
            }
        }
        by_gene.sort_by_key(|&(g, d)| (g, d.position));
        let mut delta_start = vec![0u32; t.genes.len() + 1];
        for &(g, _) in &by_gene {
            delta_start[g as usize + 1] += 1;
        }
        for g in 0..t.genes.len() {
            delta_start[g + 1] += delta_start[g];
        }
        let key_deltas = by_gene.into_iter().map(|(_, d)| d).collect();
        let has_key = (0..keyed.len())
            .map(|i| {
                let n = (run_start[i + 1] - run_start[i]) as usize;
                n * key_bits as usize <= LocalKey::BITS as usize || mixed_fits[i]
            })
            .collect();
        PoseOrder {
            perm: keyed.iter().map(|k| k.1).collect(),
            min_gene: keyed.iter().map(|k| k.0).collect(),
            max_gene: keyed.iter().map(|k| k.2).collect(),
            weight: keyed
                .iter()
                .map(|k| self.pose_weight[k.1 as usize])
                .collect(),
            position,
            run_start,
            runs,
            run_entry,
            key_bits,
            mixed_fits,
            has_key,
            delta_start,
            key_deltas,
        }
    }

    /// Values m_q of `x` and their local keys (0 where a position has none) in `order`'s
    /// positions.
    pub fn ordered_slots(&self, order: &PoseOrder, x: &[u8]) -> Vec<Slot> {
        order
            .perm
            .iter()
            .enumerate()
            .map(|(i, &q)| Slot {
                key: order.local_key(x, i).unwrap_or(0),
                value: self.pose_value(x, q as usize),
            })
            .collect()
    }

    /// The packed FIM sums of the groups `entries[start[j] .. start[j + 1]]` (table entry
    /// indices, summed in order; `None` for an empty group). Non-linear metrics only.
    pub fn fim_sums(&self, entries: &[u32], start: &[u32]) -> Vec<Option<[f64; 21]>> {
        let fims = &self.table.fims;
        // Touch every line first: independent loads, many in flight.
        let mut touch = 0u64;
        for &k in entries {
            let f = &fims[k as usize];
            touch ^= f[0].to_bits() ^ f[8].to_bits() ^ f[16].to_bits() ^ f[20].to_bits();
        }
        std::hint::black_box(touch);
        start
            .windows(2)
            .map(|w| {
                let group = &entries[w[0] as usize..w[1] as usize];
                (!group.is_empty()).then(|| {
                    let mut acc = [0.0f64; 21];
                    for &k in group {
                        accumulate(&mut acc, &fims[k as usize]);
                    }
                    acc
                })
            })
            .collect()
    }

    /// m_q of a pose from its FIM sum (`None`: nothing detected, 0). Non-linear metrics only.
    pub fn metric_of(&self, sum: &Option<[f64; 21]>) -> f64 {
        match sum {
            Some(acc) => metric_of_sum(self.table.metric, acc, true),
            None => 0.0,
        }
    }
}

impl PoseOrder {
    /// The key deltas of gene `g`.
    pub fn key_deltas_of(&self, g: usize) -> &[KeyDelta] {
        &self.key_deltas[self.delta_start[g] as usize..self.delta_start[g + 1] as usize]
    }

    /// The gene runs of position `i`.
    pub fn runs_of(&self, i: usize) -> &[GeneRun] {
        &self.runs[self.run_start[i] as usize..self.run_start[i + 1] as usize]
    }

    /// The table entry of value `v` (≥ 1) of run `k` (an index into `runs`), if its pose sees
    /// that size.
    #[inline]
    pub fn entry_of(&self, k: usize, v: u8) -> Option<usize> {
        let rank = self.runs[k].rank(v) as usize;
        (rank > 0).then(|| self.run_entry[k] as usize + rank - 1)
    }

    /// The table entries of position `i` that `x` occupies, appended to `out` in table order.
    /// `key`, if given, is `x`'s key at `i`: a key of `key_bits` digits names the occupied
    /// genes itself (a digit is the value the pose sees), so only those runs are read.
    pub fn active_entries(&self, x: &[u8], i: usize, key: Option<LocalKey>, out: &mut Vec<u32>) {
        let (start, end) = (self.run_start[i] as usize, self.run_start[i + 1] as usize);
        let kb = self.key_bits;
        if let Some(key) = key.filter(|_| (end - start) * kb as usize <= LocalKey::BITS as usize) {
            // Non-zero digits from the last run's up, then in table order.
            let first = out.len();
            let mask: LocalKey = (1 << kb) - 1;
            let mut rest = key;
            while rest != 0 {
                let d = rest.trailing_zeros() / kb;
                let v = (rest >> (d * kb)) & mask;
                rest &= !(mask << (d * kb));
                let k = end - 1 - d as usize;
                out.push(
                    self.entry_of(k, v as u8)
                        .expect("a digit is a value it sees") as u32,
                );
            }
            out[first..].reverse();
            return;
        }
        for k in start..end {
            let v = x[self.runs[k].gene as usize];
            if v != 0 {
                if let Some(e) = self.entry_of(k, v) {
                    out.push(e as u32);
                }
            }
        }
    }

    /// The local configuration of `x` at position `i` (its key; `None` if too wide).
    #[inline]
    pub fn local_key(&self, x: &[u8], i: usize) -> Option<LocalKey> {
        let runs = self.runs_of(i);
        if runs.len() * self.key_bits as usize > LocalKey::BITS as usize {
            return self.mixed_key(x, i);
        }
        let mut key = 0 as LocalKey;
        for r in runs {
            key = (key << self.key_bits) | r.digit(x[r.gene as usize]) as LocalKey;
        }
        Some(key)
    }

    /// The mixed-radix key of a wide position, if it fits.
    fn mixed_key(&self, x: &[u8], i: usize) -> Option<LocalKey> {
        self.mixed_fits[i].then(|| {
            self.runs_of(i).iter().fold(0 as LocalKey, |key, r| {
                key * r.radix() + r.rank(x[r.gene as usize]) as LocalKey
            })
        })
    }
}

/// Pose values by local configuration (its [`LocalKey`]), about `ways` per position: sets
/// of [`PoseCache::BUCKET`] slots, one cache line each (four keys and their values), a key in
/// the set its hash picks, newest first within the set. A probe reads one line, so a cache much
/// larger than the processor's caches still costs one memory access a probe.
///
/// It only remembers values computed exactly, so a lookup returns the same bits as a
/// recomputation: results do not depend on what it holds.
#[derive(Clone, Debug)]
pub struct PoseCache {
    /// log2 of the sets per position.
    set_bits: u32,
    sets: Vec<CacheSet>,
}

/// The set of `key` among a position's `2^bits`: Fibonacci hashing, the product's top bits.
#[inline]
fn set_of(key: LocalKey, bits: u32) -> usize {
    if bits == 0 {
        0
    } else {
        (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (LocalKey::BITS - bits)) as usize
    }
}

/// One cache line of [`PoseCache`]: keys (0: empty; key 0 is never stored) and values.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(64))]
struct CacheSet {
    keys: [LocalKey; PoseCache::BUCKET],
    values: [f64; PoseCache::BUCKET],
}

impl PoseCache {
    /// Slots a set.
    pub const BUCKET: usize = 4;

    /// An empty cache of about `ways` values (rounded up to a power-of-two number of sets;
    /// 0: none) for each of `positions` positions.
    pub fn new(positions: usize, ways: usize) -> PoseCache {
        let sets = if ways == 0 {
            0
        } else {
            ways.div_ceil(Self::BUCKET).next_power_of_two()
        };
        PoseCache {
            set_bits: sets.max(1).trailing_zeros(),
            sets: vec![CacheSet::default(); positions * sets],
        }
    }

    /// The set of `key` at position `i`, if the cache has any.
    #[inline]
    fn set(&self, i: usize, key: LocalKey) -> Option<usize> {
        if self.sets.is_empty() {
            return None;
        }
        Some((i << self.set_bits) + set_of(key, self.set_bits))
    }

    /// The remembered value of position `i` in configuration `key`.
    #[inline]
    pub fn get(&self, i: usize, key: LocalKey) -> Option<f64> {
        let set = &self.sets[self.set(i, key)?];
        let mut found = None;
        for s in 0..Self::BUCKET {
            if set.keys[s] == key {
                found = Some(set.values[s]);
            }
        }
        found
    }

    /// Remembers `value` for position `i` in configuration `key` (not 0), dropping the oldest
    /// of its set.
    pub fn insert(&mut self, i: usize, key: LocalKey, value: f64) {
        debug_assert_ne!(key, 0, "key 0 (no tag seen) is never stored");
        if let Some(k) = self.set(i, key) {
            Self::insert_in(&mut self.sets[k], key, value);
        }
    }

    /// Puts `key` first in `set` unless it is there.
    fn insert_in(set: &mut CacheSet, key: LocalKey, value: f64) {
        if set.keys.contains(&key) {
            return;
        }
        set.keys.copy_within(0..Self::BUCKET - 1, 1);
        set.values.copy_within(0..Self::BUCKET - 1, 1);
        set.keys[0] = key;
        set.values[0] = value;
    }

    /// [`PoseCache::insert`] of every miss in order, on two threads, each taking the misses
    /// of half of the positions: a position's misses go in in the same order, so the contents
    /// are the same as one thread's.
    pub fn insert_all(&mut self, misses: &[CacheMiss]) {
        let bits = self.set_bits;
        let positions = self.sets.len() >> bits;
        if positions == 0 {
            return;
        }
        let half = positions / 2;
        let (low, high) = self.sets.split_at_mut(half << bits);
        let fill = |sets: &mut [CacheSet], range: std::ops::Range<usize>| {
            for &(i, key, value) in misses {
                let i = i as usize;
                if range.contains(&i) {
                    let k = ((i - range.start) << bits) + set_of(key, bits);
                    Self::insert_in(&mut sets[k], key, value);
                }
            }
        };
        rayon::join(|| fill(low, 0..half), || fill(high, half..positions));
    }
}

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
//! parents' values by looking again only at the poses that see a gene in which it differs from
//! them, grouped into positions of poses that see the same genes ([`PoseOrder`]); m_q depends
//! only on what the genes q sees show it, so such a position takes a parent's value or a
//! remembered one ([`PoseCache`]) when that is the same, and is computed otherwise.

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

/// A position value computed for the [`PoseCache`]: `(position, key, value)`.
pub type CacheMiss = (u32, LocalKey, f64);

/// A position's local configuration: for each gene it sees, by gene, [`GeneRun::digit`] of its
/// value, `PoseOrder::key_bits` each; for a position that sees more genes than that fits, the
/// ranks ([`GeneRun::rank`]) in mixed radix (each in base [`GeneRun::radix`], which most often
/// is less than `2^key_bits`: far tags are seen in fewer sizes).
pub type LocalKey = u64;

/// A gene a position sees, and in which sizes (any of its members sees): 8 bytes, so that the
/// runs of every position (read for each key) take half the room they would with their table
/// entries beside them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GeneRun {
    /// Gene index.
    pub gene: u32,
    /// Bit `v` set: some pose of the position sees the tag of value `v` (≥ 1).
    pub visible: u32,
}

impl GeneRun {
    /// What value `v` shows the position: `v` if it sees that size, else 0 (no tag, or a size
    /// too small to detect). Values with equal digits give its poses equal information.
    #[inline]
    pub fn digit(&self, v: u8) -> u32 {
        let seen = (self.visible >> v) & 1;
        v as u32 & seen.wrapping_neg()
    }

    /// The rank of value `v` among the sizes the position sees (1 …), 0 if it sees none: a
    /// digit as small as it can be, for mixed-radix keys.
    #[inline]
    pub fn rank(&self, v: u8) -> u32 {
        if (self.visible >> v) & 1 == 0 {
            0
        } else {
            (self.visible & ((2u32 << v) - 1)).count_ones()
        }
    }

    /// The base of the run's ranks: the number of sizes the position sees, plus one.
    #[inline]
    pub fn radix(&self) -> u64 {
        debug_assert_ne!(self.visible, 0, "a run sees at least one size");
        self.visible.count_ones() as u64 + 1
    }
}

/// Per-position values of a chromosome in an order that makes single-point crossover cheap.
///
/// A position is a group of poses that see the same genes (its members): they show the same
/// local configuration under every chromosome, so they share one key, one set of key deltas,
/// one cache entry and one slot, whose value is their weighted sum `Σ_{q ∈ i} w_q m_q`. On the
/// full sample-unit table 17,244 poses make 7,536 positions, and a child has about 40 % fewer
/// positions to look at than it would have poses.
///
/// Positions are sorted by the smallest gene index they see. A crossover child
/// `A[..cut] ++ B[cut..]` then takes the values of A for the prefix of positions whose smallest
/// gene is below `cut` and those of B for the rest; only the prefix positions that may also see
/// a gene at or after `cut` in which A and B differ, and the positions that see a mutated gene,
/// may have changed. Poses that see no gene, or whose cell has no bound, never change and are
/// left out.
///
/// A position's value depends only on what the genes it sees show it (its local configuration:
/// [`GeneRun::digit`] of each), which [`PoseOrder::local_key`] packs into a [`LocalKey`]; a
/// child gets its positions' keys from its parents' by [`KeyDelta`]s, one addition for each
/// gene it changed that a position sees. A position that may have changed but shows a parent's
/// configuration keeps that parent's value, and a [`PoseCache`] keyed by configuration answers
/// most of the others; see `ga::pose_cache_ways` for how many are computed.
#[derive(Clone, Debug)]
pub struct PoseOrder {
    /// CSR offsets into `members`, one per position plus one.
    pub member_start: Vec<u32>,
    /// The poses of each position, ascending.
    pub members: Vec<PoseMember>,
    /// Position of each table pose (`u32::MAX` if left out).
    pub position: Vec<u32>,
    /// Smallest gene index seen, by position (ascending).
    pub min_gene: Vec<u32>,
    /// Largest gene index seen, by position.
    pub max_gene: Vec<u32>,
    /// CSR offsets into `runs`, one per position plus one.
    pub run_start: Vec<u32>,
    /// The genes each position sees, with the sizes any of its members sees, in the table
    /// order of its first member's entries.
    pub runs: Vec<GeneRun>,
    /// Whether every member's entries are in table order in its position's run order (as the
    /// table writes them: every pose in one order of locations), so that a member's occupied
    /// entries need no sort.
    pub in_table_order: Vec<bool>,
    /// For each member, one per run of its position: the sizes it sees and where their
    /// entries are (`members[m].runs ..` of its position's run count).
    pub member_runs: Vec<MemberRun>,
    /// Bits of one gene value in a local key.
    pub key_bits: u32,
    /// Which digit of a key each of its bits is in (`bit / key_bits`, without a division).
    pub digit_of_bit: [u8; LocalKey::BITS as usize],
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

/// A pose of a [`PoseOrder`] position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseMember {
    /// Table pose index.
    pub pose: u32,
    /// Its weight I_c / B_c.
    pub weight: f64,
    /// Index of its first [`MemberRun`].
    pub runs: u32,
}

/// What one member of a position sees of one of its position's genes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemberRun {
    /// The table entry of the smallest size it sees (its other sizes' entries follow).
    pub entry: u32,
    /// Bit `v` set: it sees the tag of value `v` (≥ 1); a subset of the position's run.
    pub visible: u32,
}

impl MemberRun {
    /// The table entry of value `v` (≥ 1), if the member sees that size.
    #[inline]
    pub fn entry_of(&self, v: u8) -> Option<u32> {
        ((self.visible >> v) & 1 == 1)
            .then(|| self.entry + (self.visible & ((1u32 << v) - 1)).count_ones())
    }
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
    /// The crossover-friendly position order of this table.
    pub fn pose_order(&self) -> PoseOrder {
        let t = self.table;
        // Each pose's runs: (gene, visible sizes, entry of the smallest), by gene. A pose's
        // entries of one gene are consecutive (the table writes a location's sizes together).
        type Run = (u32, u32, u32);
        let mut pose_runs: Vec<(u32, Vec<Run>)> = Vec::new();
        for q in 0..t.poses.len() {
            let r = t.pose_entries(q);
            if r.is_empty() || self.pose_weight[q] == 0.0 {
                continue;
            }
            let mut runs: Vec<Run> = Vec::new();
            let first = r.start;
            for e in r {
                let Entry { gene, value, .. } = t.entries[e];
                let bit = 1u32 << value;
                match runs.last_mut() {
                    Some(run) if e > first && run.0 == gene => {
                        assert!(run.1 < bit, "a run's entries ascend in value");
                        run.1 |= bit;
                    }
                    _ => runs.push((gene, bit, e as u32)),
                }
            }
            runs.sort_unstable_by_key(|run| run.0);
            assert!(
                runs.windows(2).all(|w| w[0].0 < w[1].0),
                "a pose's entries of one gene are consecutive"
            );
            pose_runs.push((q as u32, runs));
        }
        // Positions: poses with equal gene lists, in order of their first pose.
        let mut group_of: std::collections::HashMap<Vec<u32>, usize> =
            std::collections::HashMap::new();
        let mut groups: Vec<Vec<usize>> = Vec::new();
        for (k, (_, runs)) in pose_runs.iter().enumerate() {
            let genes: Vec<u32> = runs.iter().map(|r| r.0).collect();
            let n = groups.len();
            let g = *group_of.entry(genes).or_insert(n);
            if g == n {
                groups.push(Vec::new());
            }
            groups[g].push(k);
        }
        // Sorted by smallest gene (then first pose, so that the order is fixed).
        groups.sort_by_key(|members| {
            let (q, runs) = &pose_runs[members[0]];
            (runs[0].0, *q)
        });
        let mut in_table_order = Vec::with_capacity(groups.len());
        let mut position = vec![u32::MAX; t.poses.len()];
        let mut member_start = vec![0u32];
        let mut members = Vec::new();
        let mut member_runs = Vec::new();
        let mut run_start = vec![0u32];
        let mut runs: Vec<GeneRun> = Vec::new();
        for (i, group) in groups.iter().enumerate() {
            // The runs in the first member's table order. Every member's runs are sorted by
            // gene, and the members see the same genes, so run j is the same gene in each.
            let first = &pose_runs[group[0]].1;
            let mut order: Vec<usize> = (0..first.len()).collect();
            order.sort_unstable_by_key(|&j| first[j].2);
            runs.extend(order.iter().map(|&j| GeneRun {
                gene: first[j].0,
                visible: 0,
            }));
            let own = runs.len() - first.len();
            let mut ascending = true;
            for &k in group {
                let (q, pruns) = &pose_runs[k];
                position[*q as usize] = i as u32;
                members.push(PoseMember {
                    pose: *q,
                    weight: self.pose_weight[*q as usize],
                    runs: member_runs.len() as u32,
                });
                for (n, &j) in order.iter().enumerate() {
                    let (_, visible, entry) = pruns[j];
                    runs[own + n].visible |= visible;
                    member_runs.push(MemberRun { entry, visible });
                    ascending &= n == 0 || pruns[order[n - 1]].2 < entry;
                }
            }
            in_table_order.push(ascending);
            member_start.push(members.len() as u32);
            run_start.push(runs.len() as u32);
        }
        let n_positions = groups.len();
        let genes_of = |i: usize| {
            runs[run_start[i] as usize..run_start[i + 1] as usize]
                .iter()
                .map(|r| r.gene)
        };
        let min_gene: Vec<u32> = (0..n_positions)
            .map(|i| genes_of(i).min().expect("a position sees a gene"))
            .collect();
        let max_gene: Vec<u32> = (0..n_positions)
            .map(|i| genes_of(i).max().expect("a position sees a gene"))
            .collect();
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
        for i in 0..n_positions {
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
        let has_key = (0..n_positions)
            .map(|i| {
                let n = (run_start[i + 1] - run_start[i]) as usize;
                n * key_bits as usize <= LocalKey::BITS as usize || mixed_fits[i]
            })
            .collect();
        PoseOrder {
            min_gene,
            max_gene,
            in_table_order,
            member_start,
            members,
            position,
            run_start,
            runs,
            member_runs,
            key_bits,
            digit_of_bit: std::array::from_fn(|bit| (bit as u32 / key_bits) as u8),
            mixed_fits,
            has_key,
            delta_start,
            key_deltas,
        }
    }

    /// Values `Σ_{q ∈ i} w_q m_q` of `x` and their local keys (0 where a position has none) in
    /// `order`'s positions, from [`Fitness::pose_value`] of each member.
    pub fn ordered_slots(&self, order: &PoseOrder, x: &[u8]) -> Vec<Slot> {
        (0..order.len())
            .map(|i| Slot {
                key: order.local_key(x, i).unwrap_or(0),
                value: order.weighted(i, |m| self.pose_value(x, m.pose as usize)),
            })
            .collect()
    }

    /// [`Fitness::ordered_slots`] from each position's member runs, which read only the
    /// entries of the genes `x` occupies instead of testing every entry of every pose, with the
    /// same bits (a test compares them): how the GA scores its initial population. (A linear
    /// metric's slots are [`Fitness::ordered_slots`].)
    pub fn ordered_slots_by_runs(&self, order: &PoseOrder, x: &[u8]) -> Vec<Slot> {
        if self.table.metric.is_linear() {
            return self.ordered_slots(order, x);
        }
        let mut keys = Vec::with_capacity(order.len());
        let (mut occupied, mut entries, mut start) = (Vec::new(), Vec::new(), vec![0u32]);
        for i in 0..order.len() {
            let key = order.local_key(x, i);
            keys.push(key.unwrap_or(0));
            order.members_entries(x, i, key, &mut occupied, &mut entries, &mut start);
        }
        let mut member_values = Vec::with_capacity(start.len() - 1);
        self.group_metrics(&entries, &start, &mut member_values);
        let mut member_value = member_values.iter();
        keys.into_iter()
            .enumerate()
            .map(|(i, key)| Slot {
                key,
                value: order.weighted(i, |_| {
                    *member_value.next().expect("a value for each member")
                }),
            })
            .collect()
    }

    /// Appends to `out` the metric of the packed FIM sum of each group
    /// `entries[start[j] .. start[j + 1]]` (table entry indices, summed in order; 0 for an
    /// empty group). Non-linear metrics only.
    pub fn group_metrics(&self, entries: &[u32], start: &[u32], out: &mut Vec<f64>) {
        let fims = &self.table.fims;
        // Touch every line first: independent loads, many in flight.
        let mut touch = 0u64;
        for &k in entries {
            let f = &fims[k as usize];
            touch ^= f[0].to_bits() ^ f[8].to_bits() ^ f[16].to_bits() ^ f[20].to_bits();
        }
        std::hint::black_box(touch);
        // Each sum by value, so that it stays in registers while it is summed.
        let sum_of = |group: &[u32]| {
            let mut acc = [0.0f64; 21];
            for &k in group {
                accumulate(&mut acc, &fims[k as usize]);
            }
            acc
        };
        for w in start.windows(2) {
            let group = &entries[w[0] as usize..w[1] as usize];
            let acc = sum_of(group);
            out.push(metric_of_sum(self.table.metric, &acc, !group.is_empty()));
        }
    }
}

impl PoseOrder {
    /// Positions.
    pub fn len(&self) -> usize {
        self.min_gene.len()
    }

    /// Whether there are no positions.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The members of position `i`.
    pub fn members_of(&self, i: usize) -> &[PoseMember] {
        &self.members[self.member_start[i] as usize..self.member_start[i + 1] as usize]
    }

    /// `Σ w_q m_q` over the members of position `i`, in member order, with `m_q` by `value`:
    /// the one way a position's value is formed.
    #[inline]
    pub fn weighted(&self, i: usize, mut value: impl FnMut(&PoseMember) -> f64) -> f64 {
        self.members_of(i)
            .iter()
            .fold(0.0, |sum, m| sum + m.weight * value(m))
    }

    /// The key deltas of gene `g`.
    pub fn key_deltas_of(&self, g: usize) -> &[KeyDelta] {
        &self.key_deltas[self.delta_start[g] as usize..self.delta_start[g + 1] as usize]
    }

    /// The gene runs of position `i`.
    pub fn runs_of(&self, i: usize) -> &[GeneRun] {
        &self.runs[self.run_start[i] as usize..self.run_start[i + 1] as usize]
    }

    /// The runs of `member` (of position `i`), one per run of `i`.
    pub fn member_runs_of(&self, i: usize, member: &PoseMember) -> &[MemberRun] {
        let n = (self.run_start[i + 1] - self.run_start[i]) as usize;
        &self.member_runs[member.runs as usize..member.runs as usize + n]
    }

    /// The genes `x` occupies with a size some member of position `i` sees, as (run index
    /// within `i`, value), ascending, appended to `out`. `key`, if given, is `x`'s key at `i`:
    /// a key of `key_bits` digits names them itself (a digit is the value), so only its
    /// non-zero digits are read.
    pub fn occupied(&self, x: &[u8], i: usize, key: Option<LocalKey>, out: &mut Vec<(u32, u8)>) {
        let runs = self.runs_of(i);
        let kb = self.key_bits;
        if let Some(key) = key.filter(|_| runs.len() * kb as usize <= LocalKey::BITS as usize) {
            // Non-zero digits from the last run's up.
            let first = out.len();
            let mask: LocalKey = (1 << kb) - 1;
            let mut rest = key;
            while rest != 0 {
                let d = self.digit_of_bit[rest.trailing_zeros() as usize] as u32;
                let v = (rest >> (d * kb)) & mask;
                rest &= !(mask << (d * kb));
                out.push(((runs.len() - 1 - d as usize) as u32, v as u8));
            }
            out[first..].reverse();
            return;
        }
        for (k, r) in runs.iter().enumerate() {
            let v = r.digit(x[r.gene as usize]);
            if v != 0 {
                out.push((k as u32, v as u8));
            }
        }
    }

    /// For each member of position `i` in turn, the table entries `x` shows it
    /// ([`PoseOrder::member_entries`] of [`PoseOrder::occupied`], with `key` as there), appended
    /// to `entries`, each member's end pushed to `start`; `occupied` is scratch.
    pub fn members_entries(
        &self,
        x: &[u8],
        i: usize,
        key: Option<LocalKey>,
        occupied: &mut Vec<(u32, u8)>,
        entries: &mut Vec<u32>,
        start: &mut Vec<u32>,
    ) {
        occupied.clear();
        self.occupied(x, i, key, occupied);
        for m in self.members_of(i) {
            self.member_entries(i, m, occupied, entries);
            start.push(entries.len() as u32);
        }
    }

    /// The table entries of `member` (of position `i`) that the genes `occupied` (from
    /// [`PoseOrder::occupied`]) show it, appended to `out` in table order.
    #[inline]
    pub fn member_entries(
        &self,
        i: usize,
        member: &PoseMember,
        occupied: &[(u32, u8)],
        out: &mut Vec<u32>,
    ) {
        let runs = self.member_runs_of(i, member);
        let first = out.len();
        out.extend(
            occupied
                .iter()
                .filter_map(|&(k, v)| runs[k as usize].entry_of(v)),
        );
        if !self.in_table_order[i] {
            out[first..].sort_unstable();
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

/// Position values by local configuration (its [`LocalKey`]), about `ways` per position: sets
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

    /// [`PoseCache::insert`] of every miss of every list, in order (the GA runs it on one
    /// thread while the other draws the next generation). Each list's sets are loaded first, in
    /// a pass with no branch on what it loads, so that many of their lines are in flight at
    /// once.
    pub fn insert_all<'m>(&mut self, misses: impl IntoIterator<Item = &'m [CacheMiss]>) {
        for list in misses {
            let mut touch = 0;
            for &(i, key, _) in list {
                touch ^= self
                    .set(i as usize, key)
                    .map_or(0, |k| self.sets[k].keys[0]);
            }
            std::hint::black_box(touch);
            for &(i, key, value) in list {
                self.insert(i as usize, key, value);
            }
        }
    }
}

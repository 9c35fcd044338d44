//! Planner behaviour on the sample unit: utility properties, incremental evaluation against
//! full evaluation, and the GA against the baselines that share its fitness.

use planner::fitness::{Fitness, PoseCache};
use planner::ga::{self, Member};
use planner::metric::Metric;
use planner::optimize;
use planner::pose_values::ChunkStore;
use planner::scenario::Scenario;
use planner::scene::Scene;
use planner::table::Table;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The paper's localizability setting: T3, 1.5 m, one height, 23 cm tags, no cost.
fn localizability() -> Scenario {
    Scenario::sample_unit(&[
        "tags.sizes_m=[0.23]".into(),
        "tags.accessibility=[1.0]".into(),
        "tags.heights_m=[1.5]".into(),
        "cost.enabled=false".into(),
    ])
    .unwrap()
}

#[test]
fn trace_utility_is_additive_over_disjoint_tag_sets() {
    let s = Scenario::sample_unit_full_table();
    let scene = Scene::build(&s);
    let table = Table::build(&s, &scene, &[0, 1, 2], Metric::Trace);
    let fit = Fitness::new(&table, &s, false);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut checked = 0;
    for _ in 0..20 {
        let x = ga::random_chromosome(&fit, 20, &mut rng);
        // Split x into two disjoint halves by gene parity.
        let a: Vec<u8> = x
            .iter()
            .enumerate()
            .map(|(g, &v)| if g % 2 == 0 { v } else { 0 })
            .collect();
        let b: Vec<u8> = x
            .iter()
            .enumerate()
            .map(|(g, &v)| if g % 2 == 1 { v } else { 0 })
            .collect();
        // Full evaluation, pose by pose (not the per-gene weights): an independent sum.
        let full = |y: &[u8]| -> f64 {
            (0..table.poses.len())
                .map(|q| fit.pose_weight[q] * fit.pose_value(y, q))
                .sum()
        };
        let (ua, ub, ux) = (full(&a), full(&b), full(&x));
        assert!(ux > 0.0);
        assert!((ux - ua - ub).abs() < 1e-9 * ux, "{ux} vs {ua} + {ub}");
        assert!(
            (fit.utility(&x) - ux).abs() < 1e-9 * ux,
            "per-gene weights disagree with poses"
        );
        checked += 1;
    }
    assert_eq!(checked, 20);
}

#[test]
fn logdet_is_not_additive_but_monotone_and_bounded_by_all_options() {
    let s = localizability();
    let scene = Scene::build(&s);
    let table = Table::build(&s, &scene, &[2], Metric::Logdet);
    let fit = Fitness::new(&table, &s, false);
    // 30 distinct random options (random_chromosome draws how many, too).
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut x = fit.empty();
    let mut genes: Vec<usize> = table.phase_genes[0].clone().collect();
    for i in 0..30 {
        let j = rng.random_range(i..genes.len());
        genes.swap(i, j);
        x[genes[i]] = 1;
    }
    let cells = fit.cell_utilities(&x);
    assert!(
        cells.iter().all(|&u| (0.0..=1.0 + 1e-9).contains(&u)),
        "normalized cell utilities lie in [0, 1]"
    );
    let all = optimize::all(&fit, 1);
    let all_cells = fit.cell_utilities(&all.genes);
    for (c, &u) in all_cells.iter().enumerate() {
        if fit.cell_bound[c] > 0.0 {
            assert!(
                (u - 1.0).abs() < 1e-9,
                "the all-options configuration is each cell's bound"
            );
        }
    }
    assert!(all.utility >= fit.utility(&x));

    // Split x's tags alternately (in gene order, so neighbours part) into disjoint halves a
    // and b. For PSD F_a, F_b,
    // det(I + F_a + F_b) ≤ det(I + F_a) det(I + F_b) (equality only when one adds nothing in
    // the other's directions), and adding a tag's FIM never lowers ln det: pose by pose,
    // max(v_a, v_b) ≤ v_x ≤ v_a + v_b, with the upper bound strict where a pose sees both.
    let half = |parity: usize| -> Vec<u8> {
        let mut k = 0;
        x.iter()
            .map(|&v| {
                if v == 0 {
                    return 0;
                }
                k += 1;
                if k % 2 == parity {
                    v
                } else {
                    0
                }
            })
            .collect()
    };
    let (a, b) = (half(0), half(1));
    let mut strict = 0;
    for q in 0..table.poses.len() {
        let (va, vb, vx) = (
            fit.pose_value(&a, q),
            fit.pose_value(&b, q),
            fit.pose_value(&x, q),
        );
        let eps = 1e-9 * (1.0 + vx);
        assert!(vx + eps >= va.max(vb), "pose {q}: {vx} < max({va}, {vb})");
        assert!(vx <= va + vb + eps, "pose {q}: {vx} > {va} + {vb}");
        if va > 0.0 && vb > 0.0 && vx < va + vb - 1e-3 * vx {
            strict += 1;
        }
    }
    assert!(
        strict > table.poses.len() / 5,
        "only {strict} of {} poses lose information to overlap",
        table.poses.len()
    );
    let (ua, ub, ux) = (fit.utility(&a), fit.utility(&b), fit.utility(&x));
    assert!(
        ux < 0.99 * (ua + ub) && ux > ua.max(ub),
        "U(x) = {ux}, U(a) = {ua}, U(b) = {ub}: logdet must be sub-additive, not additive"
    );
}

#[test]
fn incremental_scores_equal_full_scores() {
    let s = Scenario::sample_unit_full_table();
    let scene = Scene::build(&s);
    for metric in [Metric::Logdet, Metric::Mineig, Metric::Trace] {
        let table = Table::build(&s, &scene, &[0, 1, 2], metric);
        let fit = Fitness::new(&table, &s, true);
        let order = fit.pose_order();
        let mut cache = PoseCache::new(order.len(), 8);
        let mut store = ChunkStore::new();
        let mut computed = 0;
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for k in 0..12 {
            let mut a =
                Member::score_cached(&fit, &order, ga::random_chromosome(&fit, 32, &mut rng));
            let cut = 1 + (k * 97) % (a.genes.len() - 1);
            // Unrelated parents, and (odd k) parents that differ in three genes past the cut,
            // as in a converged population: the two ways straddling poses are found.
            let b_genes = if k % 2 == 0 {
                ga::random_chromosome(&fit, 32, &mut rng)
            } else {
                let mut g = a.genes.clone();
                for j in 0..3 {
                    let at = cut + (j * 53 + k) % (g.len() - cut);
                    g[at] = (g[at] + 1) % (table.n_sizes as u8 + 1);
                }
                g
            };
            let mut b = Member::score_cached(&fit, &order, b_genes);
            // As in the GA, the parents' chunks are shared through the store.
            for m in [&mut a, &mut b] {
                store.adopt(m.values.as_mut().unwrap());
            }
            let mut child = a.genes[..cut].to_vec();
            child.extend_from_slice(&b.genes[cut..]);
            let m = (k * 31) % child.len();
            child[m] = 1; // a mutation
            let score = |cache: &PoseCache, misses: &mut Vec<_>| {
                Member::score_child(
                    &fit,
                    &order,
                    &store,
                    cache,
                    &a,
                    &b,
                    Some(cut),
                    child.clone(),
                    misses,
                )
            };
            let mut misses = Vec::new();
            let inc = score(&cache, &mut misses);
            // Every position of the child holds its value and key as if computed afresh: the
            // keys of mutated poses came from the parents' by key deltas.
            let fresh = fit.ordered_slots(&order, &child);
            // The initial population's way, from the member runs: the same bits.
            for x in [&a.genes, &b.genes, &child] {
                let bits = |slots: Vec<planner::pose_values::Slot>| {
                    slots
                        .iter()
                        .map(|s| (s.key, s.value.to_bits()))
                        .collect::<Vec<_>>()
                };
                assert!(
                    bits(fit.ordered_slots_by_runs(&order, x))
                        == bits(fit.ordered_slots(&order, x)),
                    "{metric}: slots by member runs differ"
                );
            }
            for (i, slot) in inc.values.as_ref().unwrap().slots(&store).enumerate() {
                // (Equal as numbers: a trace pose that sees nothing sums to −0.0 afresh.)
                assert_eq!(
                    slot.value, fresh[i].value,
                    "{metric}: value of position {i}"
                );
                if order.has_key[i] {
                    assert_eq!(slot.key, fresh[i].key, "{metric}: key of position {i}");
                }
            }
            // Again, with the values it computed remembered: the same bits, none computed.
            computed += misses.len();
            for &(i, key, v) in &misses {
                cache.insert(i as usize, key, v);
            }
            let mut again = Vec::new();
            let cached = score(&cache, &mut again);
            assert!(again.is_empty(), "{metric}: {} misses", again.len());
            assert_eq!(cached.fitness.to_bits(), inc.fitness.to_bits());
            let full = Member::score(&fit, child.clone());
            assert!(
                (inc.fitness - full.fitness).abs() < 1e-9 * full.fitness.abs().max(1.0),
                "{metric}: {} vs {}",
                inc.fitness,
                full.fitness
            );
            let diff: Vec<usize> = (0..child.len())
                .filter(|&g| child[g] != a.genes[g])
                .collect();
            let delta = fit.utility_delta(&a.genes, &child, &diff);
            assert!((a.utility + delta - full.utility).abs() < 1e-9 * full.utility.abs().max(1.0));
        }
        assert!(computed > 0, "{metric}: the children computed no pose");
    }
}

fn ga_vs_baselines(metric: Metric) -> (f64, f64, f64) {
    let s = localizability();
    let scene = Scene::build(&s);
    let table = Table::build(&s, &scene, &[2], metric);
    let fit = Fitness::new(&table, &s, false);
    let ga_best = ga::run(&fit, &s.ga, 30, |_, _| {}).best.fitness;
    let random = optimize::random(&fit, 30, 1).fitness;
    let greedy = optimize::greedy(&fit, 30).fitness;
    (ga_best, random, greedy)
}

#[test]
fn ga_beats_random_and_reaches_98_percent_of_greedy_with_trace() {
    let (ga, random, greedy) = ga_vs_baselines(Metric::Trace);
    eprintln!("trace: ga {ga:.4}, random {random:.4}, greedy {greedy:.4}");
    assert!(ga > random, "GA {ga} does not beat random {random}");
    assert!(ga >= 0.98 * greedy, "GA {ga} below 98% of greedy {greedy}");
}

#[test]
fn ga_is_within_2_percent_of_greedy_with_logdet() {
    let (ga, random, greedy) = ga_vs_baselines(Metric::Logdet);
    eprintln!("logdet: ga {ga:.4}, random {random:.4}, greedy {greedy:.4}");
    assert!(ga > random);
    assert!(
        ga >= 0.98 * greedy,
        "GA {ga} more than 2% below greedy {greedy}"
    );
}

#[test]
fn greedy_with_trace_takes_the_heaviest_genes() {
    // Without cost, trace utility is a sum of per-gene weights, so the best 30 genes are the
    // 30 largest weights: check greedy against a sort.
    let s = localizability();
    let scene = Scene::build(&s);
    let table = Table::build(&s, &scene, &[2], Metric::Trace);
    let fit = Fitness::new(&table, &s, false);
    let mut weights: Vec<f64> = (0..table.genes.len())
        .map(|g| {
            let mut x = fit.empty();
            x[g] = 1;
            fit.utility(&x)
        })
        .collect();
    weights.sort_by(|a, b| b.total_cmp(a));
    let best: f64 = weights.iter().take(30).filter(|w| **w > 0.0).sum();
    let greedy = optimize::greedy(&fit, 30);
    assert!(
        (greedy.fitness - best).abs() < 1e-9 * best,
        "{} vs {best}",
        greedy.fitness
    );
    assert!(greedy.genes.iter().filter(|&&v| v > 0).count() <= 30);
}

/// Greedy as the issue defines it, without laziness: at every step evaluate the gain of every
/// gene that is still 0 at every size, from scratch, and set the best (ties: lowest gene, then
/// lowest size) while it is positive and its phase has room.
fn greedy_evaluating_every_gain(fit: &Fitness, max_per_phase: usize) -> Vec<u8> {
    let t = fit.table;
    let mut genes = fit.empty();
    let mut fitness = Member::score(fit, genes.clone()).fitness;
    let mut per_phase = vec![0usize; t.phases.len()];
    loop {
        let mut best: Option<(f64, usize, u8)> = None;
        for g in 0..genes.len() {
            let slot = t.phase_slot(t.genes[g].phase);
            if genes[g] != 0 || per_phase[slot] >= max_per_phase {
                continue;
            }
            for v in 1..=t.n_sizes as u8 {
                let mut x = genes.clone();
                x[g] = v;
                let gain = Member::score(fit, x).fitness - fitness;
                if best.is_none_or(|(b, _, _)| gain > b) {
                    best = Some((gain, g, v));
                }
            }
        }
        match best {
            Some((gain, g, v)) if gain > 0.0 => {
                genes[g] = v;
                fitness += gain;
                per_phase[t.phase_slot(t.genes[g].phase)] += 1;
            }
            _ => return genes,
        }
    }
}

/// Lazy greedy sets the genes a full evaluation sets where gains grow: the cost couples a
/// location's genes over phases (every metric), and the smallest eigenvalue is not submodular.
#[test]
fn lazy_greedy_picks_what_evaluating_every_gain_picks() {
    // A small table (one altitude, 45° yaw steps, two sizes) so that the full evaluation is
    // quick; cost on over all three phases.
    let s = Scenario::sample_unit(&[
        "tags.sizes_m=[0.165, 0.23]".into(),
        "tags.accessibility=[1.0, 0.8]".into(),
        "tags.heights_m=[1.5]".into(),
        "planning.altitudes_m=[1.5]".into(),
        "planning.yaw_step_deg=45".into(),
    ])
    .unwrap();
    let scene = Scene::build(&s);
    for (metric, phases, max_per_phase) in [
        (Metric::Trace, vec![0, 1, 2], 12),
        (Metric::Logdet, vec![0, 1, 2], 8),
        (Metric::Area, vec![0, 1, 2], 8),
        (Metric::Mineig, vec![2], 8),
        (Metric::Mineig, vec![0, 1, 2], 6),
    ] {
        let table = Table::build(&s, &scene, &phases, metric);
        let fit = Fitness::new(&table, &s, true);
        let lazy = optimize::greedy(&fit, max_per_phase);
        let full = greedy_evaluating_every_gain(&fit, max_per_phase);
        assert!(
            full.iter().any(|&v| v > 0),
            "{metric}: the full evaluation set no gene"
        );
        let fitness_full = Member::score(&fit, full.clone()).fitness;
        assert_eq!(
            lazy.genes, full,
            "{metric} over phases {phases:?}: lazy {} against full {fitness_full}",
            lazy.fitness
        );
        let again = Member::score(&fit, lazy.genes.clone());
        assert!((again.fitness - lazy.fitness).abs() <= 1e-9 * again.fitness.abs().max(1.0));
    }
}

#[test]
fn cost_counts_placements_removals_and_size_changes() {
    let s = Scenario::sample_unit(&[
        "tags.sizes_m=[0.12, 0.23]".into(),
        "tags.accessibility=[0.5, 1.0]".into(),
    ])
    .unwrap();
    let scene = Scene::build(&s);
    let table = Table::build(&s, &scene, &[0, 1, 2], Metric::Trace);
    let fit = Fitness::new(&table, &s, true);
    // A location feasible in all three phases.
    let l = scene
        .locations
        .iter()
        .position(|l| l.phases == vec![0, 1, 2])
        .unwrap();
    let genes: Vec<usize> = (0..table.genes.len())
        .filter(|&g| table.genes[g].location == l)
        .collect();
    assert_eq!(genes.len(), 3);
    let mut x = fit.empty();
    x[genes[0]] = 1; // T1: 12 cm
    x[genes[1]] = 1; // T2: kept
    x[genes[2]] = 2; // T3: replaced by a 23 cm tag
    let c = fit.cost.terms(&x);
    assert_eq!(c.placements_by_size, vec![1, 1]);
    assert_eq!(c.removals, 1);
    let expected = c.w_plc * (1.0 / 0.5 + 1.0 / 1.0 + 1.0 / s.cost.lambda_rmv);
    assert!((c.cost - expected).abs() < 1e-12);
    // w_plc = S_min · P_c · mean cells per phase (Eq. 19).
    let mean_cells = table.cells.len() as f64 / 3.0;
    assert!((c.w_plc - s.cost.s_min * s.cost.p_c * mean_cells).abs() < 1e-12);
}

#[test]
fn cost_counts_of_a_child_follow_from_its_parents() {
    // The GA counts a child's cost terms again only at the locations it changed: the counts and
    // J must equal those counted from scratch, for placements, removals and replacements.
    let s = Scenario::sample_unit(&[
        "tags.sizes_m=[0.12, 0.165, 0.23]".into(),
        "tags.accessibility=[0.5, 1.0, 0.5]".into(),
        "cost.replace_every=1".into(),
    ])
    .unwrap();
    let scene = Scene::build(&s);
    let table = Table::build(&s, &scene, &[0, 1, 2], Metric::Trace);
    let fit = Fitness::new(&table, &s, true);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let n = table.genes.len();
    let mut replacements = 0;
    for k in 0..40 {
        let parent = Member::score(&fit, ga::random_chromosome(&fit, 40, &mut rng));
        let mut child = parent.genes.clone();
        // A few flips (a mutation and its repair), or a crossover with another chromosome.
        if k % 2 == 0 {
            for _ in 0..1 + k % 4 {
                child[rng.random_range(0..n)] = rng.random_range(0..=3);
            }
        } else {
            let other = ga::random_chromosome(&fit, 40, &mut rng);
            let cut = rng.random_range(1..n);
            child[cut..].copy_from_slice(&other[cut..]);
        }
        let changed: Vec<usize> = (0..n).filter(|&g| child[g] != parent.genes[g]).collect();
        let after = fit
            .cost
            .counts_after(&parent.cost_counts, &parent.genes, &child, &changed);
        assert_eq!(after, fit.cost.counts(&child));
        // Genes listed that did not change (every seventh gene besides) change nothing.
        let mut listed: Vec<usize> = changed.iter().copied().chain((k..n).step_by(7)).collect();
        listed.sort_unstable();
        listed.dedup();
        assert_eq!(
            fit.cost
                .counts_after(&parent.cost_counts, &parent.genes, &child, &listed),
            after
        );
        assert_eq!(
            fit.cost.cost_of(&after).to_bits(),
            fit.cost.terms(&child).cost.to_bits()
        );
        replacements += fit.cost.terms(&child).replacements;
        let from = Member::score_from(&fit, &parent, child.clone());
        let full = Member::score(&fit, child);
        assert_eq!(from.cost_counts, full.cost_counts);
    }
    assert!(replacements > 0, "the chromosomes exercise replacements");
}

#[test]
fn gene_runs_find_exactly_the_table_entries_of_each_pose() {
    // Every pose with a weight is in one position, whose members all see its genes; every
    // (gene, value) entry of a member is found by its run, a position's run sees a size if and
    // only if one of its members does, and a digit names each entry: checked against the
    // table's own entry lists.
    let s = Scenario::sample_unit_full_table();
    let scene = Scene::build(&s);
    let table = Table::build(&s, &scene, &[0, 1, 2], Metric::Logdet);
    let fit = Fitness::new(&table, &s, true);
    let order = fit.pose_order();
    let mut checked = 0;
    let mut in_positions = 0;
    for i in 0..order.len() {
        let runs = order.runs_of(i);
        assert_eq!(
            order.min_gene[i],
            runs.iter().map(|r| r.gene).min().unwrap()
        );
        assert_eq!(
            order.max_gene[i],
            runs.iter().map(|r| r.gene).max().unwrap()
        );
        let mut union = vec![0u32; runs.len()];
        for m in order.members_of(i) {
            let q = m.pose as usize;
            in_positions += 1;
            assert_eq!(order.position[q], i as u32);
            assert_eq!(m.weight, fit.pose_weight[q]);
            let entries = table.pose_entries(q);
            let mut found = 0;
            for (k, (r, mr)) in runs.iter().zip(order.member_runs_of(i, m)).enumerate() {
                assert_eq!(mr.entry_of(0), None);
                assert_ne!(
                    mr.visible, 0,
                    "position {i}: a member sees each of its genes"
                );
                union[k] |= mr.visible;
                for v in 1..=table.n_sizes as u8 {
                    let expected = entries
                        .clone()
                        .find(|&e| table.entries[e].gene == r.gene && table.entries[e].value == v);
                    assert_eq!(
                        mr.entry_of(v).map(|e| e as usize),
                        expected,
                        "pose {q} gene {} value {v}",
                        r.gene
                    );
                    found += expected.is_some() as usize;
                    checked += 1;
                }
            }
            assert_eq!(found, entries.len(), "pose {q}: every entry is in a run");
        }
        for (k, r) in runs.iter().enumerate() {
            assert_eq!(
                r.visible, union[k],
                "position {i}: run {k} sees its members' sizes"
            );
            assert_eq!(r.digit(0), 0);
            assert_eq!(r.rank(0), 0);
        }
    }
    let weighted = (0..table.poses.len())
        .filter(|&q| fit.pose_weight[q] > 0.0 && !table.pose_entries(q).is_empty())
        .count();
    assert_eq!(
        in_positions, weighted,
        "every pose that counts has a position"
    );
    assert!(order.len() < weighted, "positions group poses");
    // The table writes every pose's entries in one order of locations: no member needs a sort.
    let ordered = order.in_table_order.iter().filter(|&&o| o).count();
    assert_eq!(ordered, order.len(), "positions in table order");
    assert!(checked > 100_000);
}

#[test]
fn local_keys_are_equal_exactly_when_a_pose_sees_the_same() {
    // Two chromosomes give a position the same key if and only if every gene it sees shows it
    // the same size (or none it can see), for narrow positions (digits of `key_bits`) and wide
    // ones (mixed radix) alike; and a key is 0 exactly when the pose sees no tag.
    let s = Scenario::sample_unit_full_table();
    let scene = Scene::build(&s);
    let table = Table::build(&s, &scene, &[0, 1, 2], Metric::Logdet);
    let fit = Fitness::new(&table, &s, true);
    let order = fit.pose_order();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let n_values = table.n_sizes as u8 + 1;
    let (mut wide, mut equal, mut differ) = (0, 0, 0);
    for _ in 0..40 {
        let x = ga::random_chromosome(&fit, 32, &mut rng);
        // y: x with a few genes changed, so that many positions see the same.
        let mut y = x.clone();
        for _ in 0..20 {
            let g = rng.random_range(0..y.len());
            y[g] = rng.random_range(0..n_values);
        }
        // y's keys from x's by the key deltas of the genes in which they differ, as a GA child
        // gets its keys from its parent's.
        let mut via_deltas: Vec<Option<u64>> =
            (0..order.len()).map(|i| order.local_key(&x, i)).collect();
        for g in (0..x.len()).filter(|&g| x[g] != y[g]) {
            for d in order.key_deltas_of(g) {
                if let Some(change) = d.change(x[g], y[g]) {
                    match via_deltas[d.position as usize].as_mut() {
                        Some(k) => *k = k.wrapping_add(change),
                        None => assert_eq!(change, 0, "a position without a key"),
                    }
                }
            }
        }
        for i in 0..order.len() {
            let runs = order.runs_of(i);
            assert_eq!(order.has_key[i], order.local_key(&x, i).is_some());
            let (Some(kx), Some(ky)) = (order.local_key(&x, i), order.local_key(&y, i)) else {
                continue;
            };
            assert_eq!(via_deltas[i], Some(ky), "position {i}: key by deltas");
            // The occupied genes read off the key are those read off the genes, and give each
            // member the table entries y occupies of its pose.
            let (mut by_key, mut by_genes) = (Vec::new(), Vec::new());
            order.occupied(&y, i, Some(ky), &mut by_key);
            order.occupied(&y, i, None, &mut by_genes);
            assert_eq!(by_key, by_genes, "position {i}: occupied genes");
            for m in order.members_of(i) {
                let mut entries = Vec::new();
                order.member_entries(i, m, &by_key, &mut entries);
                let expected: Vec<u32> = table
                    .pose_entries(m.pose as usize)
                    .filter(|&e| y[table.entries[e].gene as usize] == table.entries[e].value)
                    .map(|e| e as u32)
                    .collect();
                assert_eq!(entries, expected, "pose {}: occupied entries", m.pose);
            }
            let same = runs
                .iter()
                .all(|r| r.digit(x[r.gene as usize]) == r.digit(y[r.gene as usize]));
            assert_eq!(kx == ky, same, "position {i}");
            let sees_none = runs.iter().all(|r| r.digit(x[r.gene as usize]) == 0);
            assert_eq!(kx == 0, sees_none, "position {i}");
            if runs.len() * order.key_bits as usize > 64 {
                wide += 1;
            }
            if same {
                equal += 1;
            } else {
                differ += 1;
            }
        }
    }
    assert!(wide > 1000, "{wide} wide keys checked");
    assert!(
        equal > 1000 && differ > 1000,
        "{equal} equal, {differ} differ"
    );
}

#[test]
fn the_pose_cache_keeps_the_newest_of_a_set() {
    // One set of four slots a position: a fifth key pushes out the oldest, at that position
    // only; a key already held is not stored twice, and values come back bit for bit.
    let mut cache = PoseCache::new(2, PoseCache::BUCKET);
    let value = |k: u64| (k as f64).ln_1p() / 3.0;
    for k in 1..=4 {
        cache.insert(0, k, value(k));
    }
    cache.insert(1, 9, value(9));
    cache.insert(0, 2, value(2)); // held: changes nothing
    for k in 1..=4 {
        assert_eq!(cache.get(0, k).map(f64::to_bits), Some(value(k).to_bits()));
    }
    cache.insert(0, 5, value(5));
    assert_eq!(cache.get(0, 1), None, "the oldest key stays");
    for k in 2..=5 {
        assert_eq!(cache.get(0, k), Some(value(k)), "key {k}");
    }
    assert_eq!(cache.get(1, 9), Some(value(9)));
    assert_eq!(cache.get(1, 5), None);
    let none = PoseCache::new(2, 0);
    assert_eq!(none.get(0, 1), None);

    // Filled on two threads by halves of the positions, in one call: the same contents as one
    // insert after the other (many keys a position, so that sets overflow).
    let misses: Vec<(u32, u64, f64)> = (1..4000u64)
        .map(|k| ((k * 7 % 5) as u32, k * 2654435761 % 1000 + 1, value(k)))
        .collect();
    let (mut one, mut two) = (PoseCache::new(5, 16), PoseCache::new(5, 16));
    for &(i, key, v) in &misses {
        one.insert(i as usize, key, v);
    }
    two.insert_all([misses.as_slice()]);
    let mut held = 0;
    for i in 0..5 {
        for key in 1..=1000 {
            let got = one.get(i, key).map(f64::to_bits);
            assert_eq!(
                got,
                two.get(i, key).map(f64::to_bits),
                "position {i} key {key}"
            );
            held += got.is_some() as usize;
        }
    }
    assert!(held > 0 && held <= 5 * 16, "{held} values held");
}

/// The sample unit's full-table scenario and its table for `metric` (what the GA benchmarks
/// run on).
fn full_table(metric: Metric) -> (Scenario, Table) {
    let s = Scenario::sample_unit_full_table();
    let scene = Scene::build(&s);
    let table = Table::build(&s, &scene, &[0, 1, 2], metric);
    (s, table)
}

/// `s`'s GA parameters for exactly `iterations` generations (no stall rule).
fn all_of(s: &Scenario, iterations: usize) -> planner::scenario::GaParams {
    let mut params = s.ga.clone();
    params.iterations = iterations;
    params.stall_iterations = 0;
    params
}

/// Asserts that runs `a` and `b` went through the same generations, bit for bit, and that
/// `a`'s best fitness (scored incrementally) is that of a full evaluation.
fn assert_same_generations(fit: &Fitness, a: &ga::GaResult, b: &ga::GaResult, what: &str) {
    let bits = |r: &ga::GaResult| r.trace.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(a), bits(b), "{what}: the traces differ");
    assert_eq!(a.best.genes, b.best.genes, "{what}: the best genes differ");
    let full = fit.fitness(&a.best.genes);
    assert!(
        (a.best.fitness - full).abs() < 1e-9 * full.abs().max(1.0),
        "{what}: {} scored, {full} in full",
        a.best.fitness
    );
}

#[test]
fn the_pose_cache_changes_no_result() {
    // The GA with its per-position value cache runs the same generations, bit for bit, as without
    // it: on the full sample-unit table, where a run asks the cache millions of times.
    for metric in [Metric::Logdet, Metric::Mineig] {
        let (s, table) = full_table(metric);
        let fit = Fitness::new(&table, &s, true);
        let params = all_of(&s, 150);
        let tuned = |cache_ways| ga::Tuning {
            cache_ways,
            ..ga::Tuning::default()
        };
        let without = ga::run_tuned(
            &fit,
            &params,
            s.tags.max_per_phase,
            tuned(Some(0)),
            |_, _| {},
        );
        let ways = ga::pose_cache_ways(metric, fit.pose_order().len());
        assert!(ways >= 16, "{metric}: {ways} ways");
        assert!(ways.is_power_of_two() && ways.is_multiple_of(PoseCache::BUCKET));
        let with = ga::run_tuned(&fit, &params, s.tags.max_per_phase, tuned(None), |_, _| {});
        assert_same_generations(&fit, &with, &without, metric.name());
    }
}

#[test]
fn a_child_taken_as_the_member_it_equals_changes_no_result() {
    // A population held to two tags a phase converges, and many children equal a member of the
    // population they were drawn from: the GA takes them as that member instead of scoring
    // them, and runs the same generations, bit for bit, as when it scores every child.
    let (s, table) = full_table(Metric::Logdet);
    let fit = Fitness::new(&table, &s, true);
    let params = all_of(&s, 300);
    let run = |reuse_members| {
        let tuning = ga::Tuning {
            reuse_members,
            ..ga::Tuning::default()
        };
        ga::run_tuned(&fit, &params, 2, tuning, |_, _| {})
    };
    let (reused, scored) = (run(true), run(false));
    let children = params.iterations * (params.population - 2);
    assert_eq!(scored.children_reused, 0);
    assert!(
        reused.children_reused * 20 > children,
        "only {} of {children} children were members again",
        reused.children_reused
    );
    assert_same_generations(&fit, &reused, &scored, "members again");
}

#[test]
fn a_team_and_rayon_run_the_same_generations() {
    // Called from outside rayon's pool, the GA scores a non-linear metric's children on a team
    // of threads that spin between steps; called from within the pool (as `eval` calls it), with
    // rayon. Teams of 1, 2 and 3 threads (3: more than this machine's cores, so that its waits
    // yield) and rayon with 1 and 3 threads run the same generations, bit for bit.
    let (s, table) = full_table(Metric::Logdet);
    let fit = Fitness::new(&table, &s, true);
    let params = all_of(&s, 120);
    let run = |team_threads| {
        let tuning = ga::Tuning {
            team_threads: Some(team_threads),
            ..ga::Tuning::default()
        };
        ga::run_tuned(&fit, &params, s.tags.max_per_phase, tuning, |_, _| {})
    };
    let in_pool = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a thread pool");
        pool.install(|| run(threads))
    };
    let reference = run(2);
    assert_eq!(reference.iterations, params.iterations);
    for (name, other) in [
        ("the calling thread alone", run(1)),
        ("a team of 3", run(3)),
        ("rayon with 1 thread", in_pool(1)),
        ("rayon with 3 threads", in_pool(3)),
    ] {
        assert_same_generations(&fit, &other, &reference, name);
        assert_eq!(other.children_reused, reference.children_reused, "{name}");
    }
}

#[test]
fn fims_use_the_distance_dependent_corner_noise_the_sim_and_filter_use() {
    // σ(d) = sigma_px + sigma_px_per_m · d: with 0.5 px/m every FIM is the constant-noise one
    // divided by σ(d)², d measured here from the pose's camera centre to the tag's centre.
    let base = localizability();
    let mut grown = base.clone();
    grown.uav.sigma_px_per_m = 0.5;
    let scene = Scene::build(&base);
    let a = Table::build(&base, &scene, &[2], Metric::Logdet);
    let b = Table::build(&grown, &scene, &[2], Metric::Logdet);
    assert_eq!(a.entries.len(), b.entries.len());
    assert!(a.entries.len() > 1000);
    let rig = base.uav.camera_rig();
    let sizes = &base.tags.sizes_m;
    let mut far = 0;
    for (q, pose) in a.poses.iter().enumerate() {
        let camera = rig.center_in_world(&pose.vehicle_from_world);
        for k in a.pose_start[q] as usize..a.pose_start[q + 1] as usize {
            let e = a.entries[k];
            assert_eq!((e.gene, e.value), (b.entries[k].gene, b.entries[k].value));
            let location = &scene.locations[a.genes[e.gene as usize].location];
            let tag = location.tag(sizes[e.value as usize - 1]);
            let d = (camera - tag.center).norm();
            let sigma = base.uav.sigma_px + 0.5 * d;
            let (fa, fb) = (
                planner::metric::unpack(&a.fims[k]),
                planner::metric::unpack(&b.fims[k]),
            );
            let scaled = fa / (sigma * sigma);
            assert!(
                (fb - scaled).norm() <= 1e-12 * fa.norm(),
                "pose {q} entry {k}: {fb} vs {scaled}"
            );
            far += (d > 2.0) as usize;
        }
    }
    assert!(
        far > 100,
        "the distances must vary: {far} entries beyond 2 m"
    );
}

/// Whether `p` is inside `poly` (even-odd crossings): the test's own membership, not the
/// planner's `geometry::contains_closed`. Callers check that no query point lies on an edge,
/// where the two could disagree (the design counts boundaries as inside).
fn inside_polygon(poly: &[planner::math::Pt2], p: [f64; 2]) -> bool {
    let mut inside = false;
    for k in 0..poly.len() {
        let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
        if (a.y > p[1]) != (b.y > p[1]) {
            let x = a.x + (p[1] - a.y) / (b.y - a.y) * (b.x - a.x);
            if p[0] < x {
                inside = !inside;
            }
        }
    }
    inside
}

/// The distance from `p` to the closest edge of `poly`.
fn distance_to_edges(poly: &[planner::math::Pt2], p: [f64; 2]) -> f64 {
    let p = planner::math::Pt2::new(p[0], p[1]);
    (0..poly.len())
        .map(|k| {
            let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
            let ab = b - a;
            let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
            (p - (a + ab * t)).norm()
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn phase_utility_weights_each_cell_by_the_importance_of_every_roi_containing_it() {
    // Eq. 17 against a sum written here: U = Σ_roi I_roi Σ_{c ∈ roi} u_c, with roi membership
    // tested here on the scenario's polygons at the cell centres and u_c the planner's
    // normalized cell utilities (which do not involve I_roi). Unequal importances (the sample
    // unit's are all 1), and a third ROI overlapping both, so that some cells are in two ROIs:
    // DESIGN.md, "a cell in two ROIs counts for each, with its importance". Then scaling one
    // ROI's importance by k scales its share by k and leaves the others'. Linear (per-gene
    // weights) and non-linear (per-pose) evaluation both.
    let mut base = localizability();
    base.rois[0].importance = 2.5; // LIVING
    base.rois[1].importance = 0.4; // BEDROOM
    let mut overlap = base.rois[0].clone();
    overlap.id = "OVERLAP".into();
    overlap.polygon = [[3.0, 2.0], [7.0, 2.0], [7.0, 5.0], [3.0, 5.0]]
        .iter()
        .map(|&[x, y]| planner::math::Pt2::new(x, y))
        .collect();
    overlap.importance = 1.5;
    base.rois.push(overlap);
    let (scaled_roi, k) = (1, 3.0);
    let mut scaled = base.clone();
    scaled.rois[scaled_roi].importance *= k;

    for metric in [Metric::Trace, Metric::Logdet] {
        // Per ROI, I_roi Σ_{c ∈ roi} u_c for x, and U(x) by the planner.
        let shares = |s: &Scenario, x: Option<&[u8]>| -> (Vec<f64>, f64, Vec<u8>) {
            let scene = Scene::build(s);
            let table = Table::build(s, &scene, &[2], metric);
            let fit = Fitness::new(&table, s, false);
            let x = x.map(<[u8]>::to_vec).unwrap_or_else(|| {
                let mut rng = ChaCha8Rng::seed_from_u64(5);
                ga::random_chromosome(&fit, 30, &mut rng)
            });
            let u = fit.cell_utilities(&x);
            let mut share = vec![0.0; s.rois.len()];
            let mut in_two = 0;
            for (c, cell) in table.cells.iter().enumerate() {
                let mut rois = 0;
                for (r, roi) in s.rois.iter().enumerate() {
                    assert!(distance_to_edges(&roi.polygon, cell.center) > 1e-6);
                    if inside_polygon(&roi.polygon, cell.center) {
                        share[r] += roi.importance * u[c];
                        rois += 1;
                    }
                }
                assert!(rois > 0, "a navigable cell is in some ROI");
                in_two += (rois == 2 && u[c] > 0.0) as usize;
            }
            assert!(in_two > 10, "{metric}: {in_two} useful cells in two ROIs");
            (share, fit.utility(&x), x)
        };
        let (share, utility, x) = shares(&base, None);
        let expected: f64 = share.iter().sum();
        assert!(share.iter().all(|&v| v > 0.0), "{metric}: {share:?}");
        assert!(
            (utility - expected).abs() <= 1e-9 * expected,
            "{metric}: U = {utility}, Σ I_roi Σ u_c = {expected}"
        );

        let (share_k, utility_k, _) = shares(&scaled, Some(&x));
        for r in 0..share.len() {
            let factor = if r == scaled_roi { k } else { 1.0 };
            assert!(
                (share_k[r] - factor * share[r]).abs() <= 1e-9 * share[r],
                "{metric}: ROI {r}'s share {} for {}",
                share_k[r],
                factor * share[r]
            );
        }
        let expected_k = expected + (k - 1.0) * share[scaled_roi];
        assert!(
            (utility_k - expected_k).abs() <= 1e-9 * expected_k,
            "{metric}: U = {utility_k} with I_roi × {k}, expected {expected_k}"
        );
    }
}

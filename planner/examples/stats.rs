use planner::fitness::{Fitness, PoseCache};
use planner::ga::{self, Member};
use planner::metric::Metric;
use planner::scenario::Scenario;
use planner::scene::Scene;
use planner::table::Table;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::collections::HashMap;

fn pick(cumulative: &[f64], rng: &mut ChaCha8Rng) -> usize {
    let total = *cumulative.last().unwrap();
    if !(total > 0.0) {
        return rng.random_range(0..cumulative.len());
    }
    let r = rng.random::<f64>() * total;
    cumulative
        .partition_point(|&c| c <= r)
        .min(cumulative.len() - 1)
}

fn main() {
    let s = Scenario::sample_unit(&[
        "tags.sizes_m=[0.12, 0.165, 0.23]".into(),
        "tags.accessibility=[0.5, 1.0, 0.5]".into(),
        "tags.heights_m=[1.0, 1.5]".into(),
        "planning.altitudes_m=[1.5, 2.0]".into(),
    ])
    .unwrap();
    let scene = Scene::build(&s);
    let table = Table::build(&s, &scene, &[0, 1, 2], Metric::Logdet);
    let fit = Fitness::new(&table, &s, true);
    let o = fit.pose_order();
    println!(
        "genes {} poses {} positions {} entries {} runs {}",
        table.genes.len(),
        table.poses.len(),
        o.perm.len(),
        table.entries.len(),
        o.runs.len()
    );
    let wide = (0..o.perm.len())
        .filter(|&i| o.runs_of(i).len() > 32)
        .count();
    let mut hist = vec![0usize; 80];
    for i in 0..o.perm.len() {
        hist[o.runs_of(i).len().min(79)] += 1;
    }
    println!("too wide {wide}; runs hist {:?}", hist);
    let mixed = (0..o.perm.len())
        .filter(|&i| {
            let bits: f64 = o
                .runs_of(i)
                .iter()
                .map(|r| {
                    let m = (0..16).filter(|&v| r.digit(v as u8) > 0).count();
                    ((m + 1) as f64).log2()
                })
                .sum();
            bits > 64.0
        })
        .count();
    println!("too wide with mixed radix: {mixed}");
    if std::env::var("ONLY").is_ok() {
        return;
    }
    let light = std::env::var("LIGHT").is_ok();
    let ways: usize = std::env::var("WAYS")
        .ok()
        .and_then(|w| w.parse().ok())
        .unwrap_or(16);
    let params = s.ga.clone();
    let maxp = s.tags.max_per_phase;
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut population: Vec<Member> = (0..params.population)
        .map(|_| ga::random_chromosome(&fit, maxp, &mut rng))
        .map(|g| Member::score_cached(&fit, &o, g))
        .collect();
    population.sort_by(|a, b| b.fitness.total_cmp(&a.fitness));
    let mut cache = PoseCache::new(o.perm.len(), ways);
    let mut seen: HashMap<(u32, u64), u32> = HashMap::new();
    let mut n_miss = 0u64;
    let mut n_new = 0u64;
    let mut hist = [0u64; 8];
    let mut n_children = 0u64;
    let n_values = table.n_sizes as u8 + 1;
    let ng = table.genes.len();
    let mut neighbor: Vec<Vec<u32>> = vec![Vec::new(); ng];
    for g in 0..ng {
        let mut s: Vec<u32> = table
            .poses_of_gene(g)
            .iter()
            .flat_map(|&q| {
                table.entries[table.pose_entries(q as usize)]
                    .iter()
                    .map(|e| e.gene)
            })
            .collect();
        s.sort();
        s.dedup();
        neighbor[g] = s;
    }
    // straddler genes per cut
    let mut strad: Vec<Vec<u32>> = vec![Vec::new(); ng + 1];
    for i in 0..o.perm.len() {
        let (lo, hi) = (o.min_gene[i] as usize, o.max_gene[i] as usize);
        let gs: Vec<u32> = o.runs_of(i).iter().map(|r| r.gene).collect();
        for c in lo + 1..=hi {
            strad[c].extend_from_slice(&gs);
        }
    }
    for s in strad.iter_mut() {
        s.sort();
        s.dedup();
    }
    println!(
        "avg neighbor {:.1} avg strad genes {:.1}",
        neighbor.iter().map(|v| v.len()).sum::<usize>() as f64 / ng as f64,
        strad.iter().map(|v| v.len()).sum::<usize>() as f64 / ng as f64
    );
    let mut mkeys: std::collections::HashSet<Vec<u8>> = Default::default();
    let mut ckeys: std::collections::HashSet<Vec<u8>> = Default::default();
    let (mut n_comp, mut n_comp_new, mut n_cross, mut n_cross_zero, mut n_cross_new) =
        (0u64, 0u64, 0u64, 0u64, 0u64);
    let mut mut_kind = [0u64; 3];
    for it in 0..params.iterations {
        let f_min = population.last().unwrap().fitness;
        let mut cum = Vec::new();
        let mut acc = 0.0;
        for m in &population {
            acc += m.fitness - f_min;
            cum.push(acc);
        }
        let mut jobs = Vec::new();
        for _ in 2..params.population {
            let a = pick(&cum, &mut rng);
            let b = pick(&cum, &mut rng);
            let pa = &population[a].genes;
            let (cut, mut child) = if rng.random::<f64>() < params.crossover_prob {
                let cut = rng.random_range(1..pa.len());
                let mut c = pa[..cut].to_vec();
                c.extend_from_slice(&population[b].genes[cut..]);
                (Some(cut), c)
            } else {
                (None, pa.clone())
            };
            let n = child.len();
            let mut flips = params.mutation_genes.floor() as usize;
            if rng.random::<f64>() < params.mutation_genes.fract() {
                flips += 1;
            }
            for _ in 0..flips {
                let g = rng.random_range(0..n);
                let sh = rng.random_range(1..n_values);
                let old = child[g];
                child[g] = (child[g] + sh) % n_values;
                mut_kind[if old == 0 {
                    0
                } else if child[g] == 0 {
                    1
                } else {
                    2
                }] += 1;
            }
            let crossed = child.clone();
            ga::repair(&fit, &mut child, maxp, &mut rng);
            if !light {
                let d: Vec<usize> = (0..n).filter(|&g| child[g] != crossed[g]).collect();
                let mut comp_of = vec![usize::MAX; d.len()];
                let mut nc = 0;
                for i in 0..d.len() {
                    if comp_of[i] == usize::MAX {
                        comp_of[i] = nc;
                        let mut stack = vec![i];
                        while let Some(j) = stack.pop() {
                            for k in 0..d.len() {
                                if comp_of[k] == usize::MAX
                                    && neighbor[d[j]].binary_search(&(d[k] as u32)).is_ok()
                                {
                                    comp_of[k] = nc;
                                    stack.push(k);
                                }
                            }
                        }
                        nc += 1;
                    }
                }
                for c in 0..nc {
                    let members: Vec<usize> = (0..d.len())
                        .filter(|&k| comp_of[k] == c)
                        .map(|k| d[k])
                        .collect();
                    let mut key: Vec<u8> = Vec::new();
                    for &g in &members {
                        key.extend_from_slice(&(g as u16).to_le_bytes());
                        key.push(crossed[g]);
                        key.push(child[g]);
                    }
                    key.push(255);
                    let mut nb: Vec<u32> = members
                        .iter()
                        .flat_map(|&g| neighbor[g].iter().copied())
                        .collect();
                    nb.sort();
                    nb.dedup();
                    for &g in &nb {
                        if !members.contains(&(g as usize)) {
                            key.push(crossed[g as usize]);
                        }
                    }
                    n_comp += 1;
                    if mkeys.insert(key) {
                        n_comp_new += 1;
                    }
                }
                if let Some(c) = cut {
                    n_cross += 1;
                    let pb = &population[b].genes;
                    let pa = &population[a].genes;
                    if strad[c]
                        .iter()
                        .filter(|&&g| g as usize >= c)
                        .all(|&g| pa[g as usize] == pb[g as usize])
                    {
                        n_cross_zero += 1;
                    } else {
                        let mut key: Vec<u8> = (c as u16).to_le_bytes().to_vec();
                        for &g in &strad[c] {
                            key.push(pa[g as usize]);
                            if g as usize >= c {
                                key.push(pb[g as usize]);
                            }
                        }
                        if ckeys.insert(key) {
                            n_cross_new += 1;
                        }
                    }
                }
            }
            jobs.push((a, b, cut, child));
        }
        let scored: Vec<(Member, Vec<_>)> = jobs
            .par_iter()
            .map(|(a, b, cut, c)| {
                let mut misses = Vec::new();
                let m = Member::score_child(
                    &fit,
                    &o,
                    &cache,
                    &population[*a],
                    &population[*b],
                    *cut,
                    c.clone(),
                    &mut misses,
                );
                (m, misses)
            })
            .collect();
        let mut next: Vec<Member> = population.drain(..2).collect();
        for (m, misses) in scored {
            n_children += 1;
            for (i, key, v) in misses {
                n_miss += 1;
                if light {
                    cache.insert(i as usize, key, v);
                    continue;
                }
                match seen.insert((i, key), it as u32) {
                    None => n_new += 1,
                    Some(last) => {
                        let d = it as u32 - last;
                        let b = (32 - d.leading_zeros()).min(7) as usize;
                        hist[b] += 1;
                    }
                }
                cache.insert(i as usize, key, v);
            }
            next.push(m);
        }
        next.sort_by(|a, b| b.fitness.total_cmp(&a.fitness));
        population = next;
        if it % 1000 == 0 {
            println!(
                "it {it} best {:.4} tags {}",
                population[0].fitness,
                population[0].genes.iter().filter(|&&v| v > 0).count()
            );
        }
    }
    println!(
        "children {n_children} misses/child {:.1} never-seen {:.1}/child",
        n_miss as f64 / n_children as f64,
        n_new as f64 / n_children as f64
    );
    println!(
        "reuse distance (gens) log2 buckets [0,1,2-3,4-7,8-15,16-31,32-63,64+]: {:?}",
        hist.iter()
            .map(|&h| format!("{:.1}", h as f64 / n_children as f64))
            .collect::<Vec<_>>()
    );
    println!("mutation kinds add/remove/resize {:?}", mut_kind);
    println!("distinct (pos,key) {}", seen.len());
    println!("mutation comps {n_comp} new {n_comp_new} ({:.1}%); crossovers {n_cross} zero {n_cross_zero} new {n_cross_new} ({:.1}% of nonzero)", 100.0 * n_comp_new as f64 / n_comp as f64, 100.0 * n_cross_new as f64 / (n_cross - n_cross_zero) as f64);
}
#[allow(dead_code)]
fn _x() {}

//! One Table-2 GA (population 50, no stall rule) on the sample unit's full lookup table, as the
//! `ga_*` benchmarks run it, for a single timing or for counting with cachegrind
//! (`planner/benches/count-ga.sh`):
//!
//! ```text
//! cargo run --release -p planner --example ga_table2 -- [logdet|trace|mineig|area] [GENERATIONS]
//! ```
//!
//! (default: logdet, 5000). Prints the metric, the population, the generations run, the GA's
//! seconds (the table build left out) and the best fitness.

use std::time::Instant;

use anyhow::{bail, Context};
use planner::fitness::Fitness;
use planner::ga;
use planner::metric::Metric;
use planner::scenario::Scenario;
use planner::scene::Scene;
use planner::table::Table;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() > 2 {
        bail!("usage: ga_table2 [logdet|trace|mineig|area] [GENERATIONS]");
    }
    let metric: Metric = args
        .first()
        .map_or("logdet", String::as_str)
        .parse()
        .map_err(anyhow::Error::msg)?;
    let generations: usize = match args.get(1) {
        Some(n) => n
            .parse()
            .ok()
            .filter(|&n| n > 0)
            .with_context(|| format!("GENERATIONS must be a positive integer, not {n:?}"))?,
        None => 5000,
    };
    let s = Scenario::sample_unit_full_table();
    let scene = Scene::build(&s);
    let table = Table::build(&s, &scene, &[0, 1, 2], metric);
    let fit = Fitness::new(&table, &s, true);
    let mut params = s.ga.clone();
    params.iterations = generations;
    params.stall_iterations = 0;
    let start = Instant::now();
    let result = ga::run(&fit, &params, s.tags.max_per_phase, |_, _| {});
    println!(
        "{} population {} generations {} ga_s {:.3} best_fitness {:.12}",
        metric.name(),
        params.population,
        result.iterations,
        start.elapsed().as_secs_f64(),
        result.best.fitness
    );
    Ok(())
}

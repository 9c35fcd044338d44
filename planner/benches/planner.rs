//! Planner benchmarks (divan): `cargo bench -p planner`.
//!
//! - `table_*`: the full lookup table of the sample unit in the cost-function setting (all three
//!   phases, altitudes 1.5 and 2.0 m, heights 1.0 and 1.5 m, sizes 12, 16.5 and 23 cm);
//! - `ga_*`: a Table-2 GA (population 50, 5000 generations) on that table with trace and with
//!   logdet;
//! - `large_project_trace`: the large project end to end (scene, table, GA) with trace.

use divan::black_box;
use planner::fitness::Fitness;
use planner::ga;
use planner::metric::Metric;
use planner::planning::{make_plan, PlanRequest};
use planner::scenario::Scenario;
use planner::scene::Scene;
use planner::table::Table;

fn main() {
    divan::main();
}

#[divan::bench(args = [Metric::Trace, Metric::Logdet], sample_count = 10)]
fn table_sample_unit_full(metric: Metric) -> usize {
    let s = Scenario::sample_unit_full_table();
    let scene = Scene::build(&s);
    black_box(Table::build(black_box(&s), &scene, &[0, 1, 2], metric))
        .entries
        .len()
}

/// A Table-2 GA run, all 5000 generations, on the full table with `metric`.
fn table2_ga(bencher: divan::Bencher, metric: Metric) {
    let s = Scenario::sample_unit_full_table();
    let scene = Scene::build(&s);
    let table = Table::build(&s, &scene, &[0, 1, 2], metric);
    let fit = Fitness::new(&table, &s, true);
    let mut params = s.ga.clone();
    params.stall_iterations = 0; // all 5000 generations
    bencher.bench_local(|| {
        black_box(ga::run(
            black_box(&fit),
            &params,
            s.tags.max_per_phase,
            |_, _| {},
        ))
        .best
        .fitness
    });
}

#[divan::bench(sample_count = 5)]
fn ga_table2_sample_unit_full_trace(bencher: divan::Bencher) {
    table2_ga(bencher, Metric::Trace);
}

/// Logdet: 9-19 s a sample on this machine, with its load (see the README).
#[divan::bench(sample_count = 3)]
fn ga_table2_sample_unit_full_logdet(bencher: divan::Bencher) {
    table2_ga(bencher, Metric::Logdet);
}

#[divan::bench(sample_count = 3)]
fn large_project_trace() -> f64 {
    let s = Scenario::large_project(&[]).expect("embedded");
    black_box(make_plan(black_box(&s), &PlanRequest::default(), |_, _| {}).expect("plannable"))
        .plan
        .fitness
}

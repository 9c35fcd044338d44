use planner::fitness::Fitness;
use planner::ga;
use planner::metric::Metric;
use planner::scenario::Scenario;
use planner::scene::Scene;
use planner::table::Table;
fn main() {
    let s = Scenario::sample_unit(&[
        "tags.sizes_m=[0.12, 0.165, 0.23]".into(),
        "tags.accessibility=[0.5, 1.0, 0.5]".into(),
        "tags.heights_m=[1.0, 1.5]".into(),
        "planning.altitudes_m=[1.5, 2.0]".into(),
    ])
    .unwrap();
    let scene = Scene::build(&s);
    let metric = if std::env::var("METRIC").as_deref() == Ok("mineig") {
        Metric::Mineig
    } else {
        Metric::Logdet
    };
    let table = Table::build(&s, &scene, &[0, 1, 2], metric);
    let fit = Fitness::new(&table, &s, true);
    let mut params = s.ga.clone();
    params.stall_iterations = 0;
    if let Ok(it) = std::env::var("ITERS") {
        params.iterations = it.parse().unwrap();
    }
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().unwrap())
        .collect();
    for &ways in &args {
        let t = std::time::Instant::now();
        let r = ga::run_with_cache(&fit, &params, s.tags.max_per_phase, ways, |_, _| {});
        println!(
            "ways {ways}: {:.2} s  best {:.6}",
            t.elapsed().as_secs_f64(),
            r.best.fitness
        );
    }
}

//! Estimator benchmarks (divan): `cargo bench -p eval`.
//!
//! `ekf_*`: the EKF over one whole flight of the localizability setting (T3, 34 tags planned
//! with trace), per trajectory; `ekf_plain_update_*`: the same with one linearization a
//! correction (`update_iterations = 1`), to compare the iterated correction's cost within one
//! run; `fly_ekf_score_cwk`: one cell of the experiment's work (sim, EKF, scoring).

use divan::black_box;
use eval::ekf::{run_ekf, EkfConfig};
use eval::experiments::{fly_and_score, LOCALIZABILITY_OVERRIDES};
use planner::planning::{make_plan, PlanRequest};
use planner::scenario::Scenario;
use sim::Trajectory;

fn main() {
    divan::main();
}

fn setting() -> (Scenario, planner::plan::Plan) {
    let o: Vec<String> = LOCALIZABILITY_OVERRIDES
        .iter()
        .map(|s| s.to_string())
        .collect();
    let s = Scenario::sample_unit(&o).expect("valid");
    let request = PlanRequest {
        max_tags: Some(34),
        phases: vec!["T3".into()],
        ..Default::default()
    };
    let plan = make_plan(&s, &request, |_, _| {}).expect("plannable").plan;
    (s, plan)
}

#[divan::bench(args = ["cwk", "lsa", "spn"], sample_count = 10)]
fn ekf(bencher: divan::Bencher, trajectory: &str) {
    bench_ekf(bencher, trajectory, &EkfConfig::default());
}

#[divan::bench(args = ["cwk", "lsa", "spn"], sample_count = 10)]
fn ekf_plain_update(bencher: divan::Bencher, trajectory: &str) {
    let plain = EkfConfig {
        update_iterations: 1,
        ..EkfConfig::default()
    };
    bench_ekf(bencher, trajectory, &plain);
}

/// The filter with `config` over the setting's flight on `trajectory`.
fn bench_ekf(bencher: divan::Bencher, trajectory: &str, config: &EkfConfig) {
    let trajectory: Trajectory = trajectory.parse().expect("a trajectory");
    let (s, plan) = setting();
    let flight = sim::fly::fly(&s, &plan, "T3", trajectory, 0).expect("flies");
    bencher.bench_local(|| black_box(run_ekf(black_box(&flight), config)).samples.len());
}

#[divan::bench(sample_count = 10)]
fn fly_ekf_score_cwk(bencher: divan::Bencher) {
    let (s, plan) = setting();
    bencher.bench_local(|| {
        black_box(
            fly_and_score(&s, &plan, "T3", Trajectory::Cwk, 0, &EkfConfig::default())
                .expect("runs"),
        )
        .2
        .position_rmse_m
    });
}

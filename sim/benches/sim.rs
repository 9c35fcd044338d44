//! A 60 s flight past 30 tags: simulated in memory, and simulated then written to MCAP.
//! Target: under 0.5 s.

use divan::{black_box, Bencher};
use planner::plan::{PhasePlan, Plan, PlannedTag};
use planner::scenario::Scenario;
use planner::scene::Scene;
use sim::fly::fly;
use sim::Trajectory;

fn main() {
    divan::main();
}

/// The sample unit flying CWK in T3 for 60 s (the hovers stretched to fill the minute), with
/// 30 of T3's placement options, spread evenly, carrying 23 cm tags.
fn setup() -> (Scenario, Plan) {
    let base = Scenario::sample_unit(&[
        "tags.sizes_m=[0.23]".into(),
        "tags.accessibility=[1.0]".into(),
    ])
    .unwrap();
    let t3 = base.phase_index("T3").unwrap();
    let scene = Scene::build(&base);
    let options: Vec<_> = scene.locations_in(t3).collect();
    let tags: Vec<PlannedTag> = (0..30)
        .map(|k| {
            let (i, l) = options[k * options.len() / 30];
            PlannedTag {
                location: l.key.clone(),
                tag_id: i as u32,
                center: l.center,
                normal: l.normal,
                height_m: l.center[2],
                size_m: 0.23,
            }
        })
        .collect();
    // Stretch the hovers so that the flight lasts 60 s.
    let moving_s = sim::fly::Simulation::new(
        &base,
        &plan_of(&base, tags.clone()),
        "T3",
        Trajectory::Cwk,
        0,
    )
    .unwrap()
    .path
    .duration_s
        - 2.0 * base.flight.hover_s;
    let hover_s = 0.5 * (60.0 - moving_s);
    let s = Scenario::sample_unit(&[
        "tags.sizes_m=[0.23]".into(),
        "tags.accessibility=[1.0]".into(),
        format!("flight.hover_s={hover_s}"),
    ])
    .unwrap();
    let plan = plan_of(&s, tags);
    let flight = fly(&s, &plan, "T3", Trajectory::Cwk, 1).unwrap();
    assert!((flight.ground_truth.last().unwrap().t_s - 60.0).abs() < 0.02);
    assert_eq!(flight.tag_map.len(), 30);
    (s, plan)
}

fn plan_of(s: &Scenario, tags: Vec<PlannedTag>) -> Plan {
    let phases = s
        .phases
        .iter()
        .map(|p| {
            PhasePlan::unscored(
                &p.name,
                if p.name == "T3" {
                    tags.clone()
                } else {
                    Vec::new()
                },
            )
        })
        .collect();
    Plan::unscored(s, phases, "bench")
}

#[divan::bench(sample_count = 10)]
fn fly_60s_past_30_tags(bencher: Bencher) {
    let (s, plan) = setup();
    bencher.bench(|| {
        fly(
            black_box(&s),
            black_box(&plan),
            "T3",
            Trajectory::Cwk,
            black_box(1),
        )
        .unwrap()
    });
}

#[divan::bench(sample_count = 10)]
fn fly_and_record_60s_past_30_tags(bencher: Bencher) {
    let (s, plan) = setup();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("flight.mcap");
    bencher.bench(|| {
        let flight = fly(
            black_box(&s),
            black_box(&plan),
            "T3",
            Trajectory::Cwk,
            black_box(1),
        )
        .unwrap();
        sim::record::write_flight(&flight, black_box(&out)).unwrap();
    });
}

//! The plan views of the two embedded projects (`scenarios/sample-unit.svg`,
//! `scenarios/large-project.svg`) and a Figure 12 heatmap of a real plan of the sample unit's
//! phase T3 (`scenarios/sample-unit-t3-heatmap.svg`), all shown in `scenarios/README.md`.
//! Prints, per phase, what the README quotes: standing elements, options, cells.
//!
//! ```text
//! cargo run --release -p eval --example plan_views                     # plan views + heatmap
//! cargo run --release -p eval --example plan_views -- --no-plan         # plan views only
//! cargo run --release -p eval --example plan_views -- --preview DIR     # also the other figures
//! ```
//!
//! `--preview DIR` writes the remaining figure kinds into DIR from real plans where it can
//! (Figure 13 left: the sample unit's GA with and without cost; Figure 15: the deployment of
//! the large project's plan, planned with fewer GA iterations) and a synthetic Figure 11 table
//! (its data come from flights, which this example does not fly).

use std::path::{Path, PathBuf};

use anyhow::{ensure, Context};
use eval::figures::{
    deployment_svg, enclosed_floor_area_m2, fitness_trace_svg, plan_heatmap_svg, plan_view_svg,
    rmse_vs_tags_svg,
};
use eval::tables::{LocalizabilityTable, RmseCell, RmseRow, TrajectoryBlock};
use planner::plan::Plan;
use planner::planning::{make_plan, PlanRequest};
use planner::scenario::Scenario;
use planner::scene::Scene;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let no_plan = args.iter().any(|a| a == "--no-plan");
    let preview = args
        .iter()
        .position(|a| a == "--preview")
        .map(|i| {
            args.get(i + 1)
                .map(PathBuf::from)
                .context("--preview needs a directory")
        })
        .transpose()?;
    let out = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("scenarios");
    let out = out
        .canonicalize()
        .with_context(|| format!("{} is not a directory", out.display()))?;

    for (name, scenario) in [
        ("sample-unit", Scenario::sample_unit(&[])?),
        ("large-project", Scenario::large_project(&[])?),
    ] {
        let scene = Scene::build(&scenario);
        let path = out.join(format!("{name}.svg"));
        plan_view_svg(&path, &scenario, &scene)?;
        assert_svg(&path)?;
        summarize(&scenario, &scene);
        println!("wrote {}\n", path.display());
    }

    // The paper's cost-function experiment on the sample unit (Table 3): what its options are.
    let s = Scenario::sample_unit_full_table();
    println!(
        "sample-unit with {}",
        planner::scenario::FULL_TABLE_OVERRIDES.join(" ")
    );
    summarize(&s, &Scene::build(&s));
    println!();

    if !no_plan {
        let scenario = Scenario::sample_unit(&[])?;
        let scene = Scene::build(&scenario);
        let t0 = std::time::Instant::now();
        let outcome = make_plan(&scenario, &PlanRequest::default(), |_, _| {})?;
        let t3 = scenario
            .phase_index("T3")
            .context("the sample unit has a T3")?;
        let plan = &outcome.plan;
        let phase = plan.phase("T3").context("the plan has T3")?;
        let path = out.join("sample-unit-t3-heatmap.svg");
        let title = format!(
            "sample-unit, phase T3: trace metric, GA (seed {}), with cost",
            plan.parameters.seed
        );
        plan_heatmap_svg(&path, &scenario, &scene, t3, phase, &title)?;
        assert_svg(&path)?;
        println!(
            "plan ({:.1} s): tags per phase {:?}, placements {:?}, removals {:?}, fitness {:.4}",
            t0.elapsed().as_secs_f64(),
            plan.phases.iter().map(|p| p.tags.len()).collect::<Vec<_>>(),
            plan.phases.iter().map(|p| p.placements).collect::<Vec<_>>(),
            plan.phases.iter().map(|p| p.removals).collect::<Vec<_>>(),
            plan.fitness
        );
        println!("wrote {}", path.display());
        if let Some(dir) = &preview {
            previews(dir, plan)?;
        }
    }
    Ok(())
}

/// The example checks its own output: a complete SVG document.
fn assert_svg(path: &Path) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{} was not written", path.display()))?;
    ensure!(
        text.starts_with("<svg") && text.trim_end().ends_with("</svg>"),
        "{} is not a complete SVG",
        path.display()
    );
    ensure!(
        text.len() > 10_000,
        "{} is suspiciously small",
        path.display()
    );
    Ok(())
}

fn summarize(scenario: &Scenario, scene: &Scene) {
    let area = enclosed_floor_area_m2(scenario)
        .map(|a| format!("{a:.1} m²"))
        .unwrap_or_else(|| "not enclosed".into());
    println!(
        "{}: {} phases, floor area {area}, {} locations over all phases",
        scenario.name,
        scenario.phases.len(),
        scene.locations.len()
    );
    println!("| phase | standing elements | installable | ROIs | no-fly | options | cells |");
    println!("|---|---:|---:|---|---|---:|---:|");
    let mut total = 0;
    for (p, ph) in scenario.phases.iter().enumerate() {
        let standing = scenario.standing(p).count();
        let installable = scenario.standing(p).filter(|e| e.installable).count();
        let rois: Vec<&str> = scenario.active_rois(p).map(|r| r.id.as_str()).collect();
        let nf: Vec<&str> = scenario
            .no_fly
            .iter()
            .filter(|n| n.phases.contains(&p))
            .map(|n| n.id.as_str())
            .collect();
        let options = scene.locations_in(p).count();
        total += options;
        let cells: Vec<usize> = scene.cells[p].iter().map(|c| c.len()).collect();
        println!(
            "| {} | {standing} | {installable} | {} | {} | {options} | {cells:?} |",
            ph.name,
            rois.join(", "),
            if nf.is_empty() {
                "–".into()
            } else {
                nf.join(", ")
            }
        );
    }
    println!("options summed over phases: {total}");
}

fn previews(dir: &Path, with_cost: &Plan) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    // Figure 13 left: with and without cost.
    let no_cost = Scenario::sample_unit(&["cost.enabled=false".into()])?;
    let without = make_plan(&no_cost, &PlanRequest::default(), |_, _| {})?.plan;
    fitness_trace_svg(
        &dir.join("fitness.svg"),
        &[
            ("with cost", &with_cost.fitness_trace),
            ("without cost", &without.fitness_trace),
        ],
        "sample-unit: best fitness per GA iteration",
    )?;
    // Figure 15 from the large project, planned with fewer iterations.
    let large = Scenario::large_project(&["ga.iterations=400".into()])?;
    let plan = make_plan(&large, &PlanRequest::default(), |_, _| {})?.plan;
    let (kept, new) = kept_and_new(&plan);
    let names: Vec<String> = plan.phases.iter().map(|p| p.name.clone()).collect();
    deployment_svg(
        &dir.join("deployment.svg"),
        &names,
        &kept,
        &new,
        "large-project: tag deployment over time (400 GA iterations)",
    )?;
    let large_scene = Scene::build(&large);
    for (p, ph) in plan.phases.iter().enumerate() {
        plan_heatmap_svg(
            &dir.join(format!("large-{}.svg", ph.name)),
            &large,
            &large_scene,
            p,
            ph,
            &format!("large-project, phase {} (400 GA iterations)", ph.name),
        )?;
    }
    // Figure 11 from a synthetic table.
    let cell = |m: f64, s: f64| RmseCell {
        mean_cm: m,
        std_cm: s,
        n: 5,
    };
    let counts = vec![9, 17, 26, 34, 43];
    let blocks = sim::Trajectory::ALL
        .iter()
        .enumerate()
        .map(|(k, &t)| TrajectoryBlock {
            trajectory: t,
            rows: ["logdet", "trace", "mineig", "area", "random"]
                .iter()
                .enumerate()
                .map(|(r, l)| RmseRow {
                    label: l.to_string(),
                    cells: counts
                        .iter()
                        .map(|&n| {
                            cell(
                                (1.0 + 0.4 * k as f64) * (3.0 + (40.0 + 8.0 * r as f64) / n as f64),
                                0.3 + 0.1 * r as f64,
                            )
                        })
                        .collect(),
                    tags: counts.clone(),
                })
                .collect(),
            bound: cell((1.0 + 0.4 * k as f64) * 3.2, 0.25),
        })
        .collect();
    let table = LocalizabilityTable {
        phase: "T3".into(),
        setting: "tags of 23 cm at 1.5 m; flown at 1.5 m".into(),
        options: 85,
        counts,
        seeds: (0..5).collect(),
        blocks,
    };
    rmse_vs_tags_svg(&dir.join("rmse.svg"), &table)?;
    println!("previews in {}", dir.display());
    Ok(())
}

/// Per phase: tags at a spot (same location key and size) that were there in the previous
/// phase, and the others.
fn kept_and_new(plan: &Plan) -> (Vec<usize>, Vec<usize>) {
    let mut kept = Vec::new();
    let mut new = Vec::new();
    for (i, ph) in plan.phases.iter().enumerate() {
        let k = if i == 0 {
            0
        } else {
            ph.tags
                .iter()
                .filter(|t| {
                    plan.phases[i - 1]
                        .tags
                        .iter()
                        .any(|u| u.location == t.location && u.size_m == t.size_m)
                })
                .count()
        };
        kept.push(k);
        new.push(ph.tags.len() - k);
    }
    (kept, new)
}

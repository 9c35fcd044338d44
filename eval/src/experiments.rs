//! The paper's experiments (Validation section), end to end: plan, fly, estimate, score.
//!
//! - [`localizability`] (Figure 11, 12): phase T3 of the sample unit, 1.5 m, one height, 23 cm
//!   tags, no cost; each metric function's GA plan at several maximum tag counts, the `random`
//!   baseline (scored with trace) at the same counts and the all-options bound; every plan flown
//!   on CWK, LSA and SPN with several seeds, estimated by the EKF, and scored.
//! - [`cost`] (Figure 13, Table 3): the sample unit's three phases, altitudes 1.5 and 2.0 m,
//!   heights 1.0 and 1.5 m, sizes 12, 16.5, 23 cm with α = [0.5, 1.0, 0.5], at most 32 tags,
//!   with cost (S_min 6 %, P_c 2 %, λ_rmv 0.1, λ_rpl 0) and without.
//! - [`large`] (Figures 14, 15): the large project with its own cost parameters.
//!
//! Flights use common random numbers: seed k gives every plan the same sensor noise streams,
//! so differences between rows are the plans', not the noise's.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use planner::fitness::Fitness;
use planner::ga::{self, Member};
use planner::metric::Metric;
use planner::optimize::{self, Optimizer};
use planner::plan::{write_atomically, PhasePlan, Plan, PlanParameters};
use planner::planning::assemble;
use planner::scenario::Scenario;
use planner::scene::Scene;
use planner::schedule::Schedule;
use planner::table::Table;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sim::{Flight, Trajectory};

use crate::ekf::{run_ekf, EkfConfig};
use crate::estimate::Estimate;
use crate::figures;
use crate::rrd::{write_rrd, RunLog};
use crate::score::{ros_pose_covariance, score, Score};
use crate::tables::{short, LocalizabilityTable, RmseCell, RmseRow, TrajectoryBlock};

/// Overrides that turn the sample unit into the localizability setting.
pub const LOCALIZABILITY_OVERRIDES: [&str; 5] = [
    "tags.sizes_m=[0.23]",
    "tags.accessibility=[1.0]",
    "tags.heights_m=[1.5]",
    "planning.altitudes_m=[1.5]",
    "cost.enabled=false",
];

/// Overrides that turn the sample unit into the cost-function setting (Table 3).
pub const COST_OVERRIDES: [&str; 9] = [
    "tags.sizes_m=[0.12, 0.165, 0.23]",
    "tags.accessibility=[0.5, 1.0, 0.5]",
    "tags.heights_m=[1.0, 1.5]",
    "tags.max_per_phase=32",
    "planning.altitudes_m=[1.5, 2.0]",
    "cost.s_min=0.06",
    "cost.p_c=0.02",
    "cost.lambda_rmv=0.1",
    "cost.lambda_rpl=0.0",
];

/// Where the time went.
#[derive(Clone, Debug, Default)]
pub struct TimeReport {
    /// Named steps and their durations, in order.
    pub steps: Vec<(String, Duration)>,
}

impl TimeReport {
    fn add(&mut self, name: &str, d: Duration) {
        self.steps.push((name.to_string(), d));
    }

    /// One line per step with its share.
    pub fn render(&self) -> String {
        let total: f64 = self.steps.iter().map(|s| s.1.as_secs_f64()).sum();
        let mut s = format!("time: {total:.1} s\n");
        for (name, d) in &self.steps {
            s += &format!(
                "  {:<28} {:>8.2} s ({:>4.1}%)\n",
                name,
                d.as_secs_f64(),
                100.0 * d.as_secs_f64() / total.max(1e-12)
            );
        }
        s
    }
}

fn bar(len: usize, what: &str, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(len as u64);
    b.set_style(
        ProgressStyle::with_template(&format!(
            "{{spinner}} {what} {{bar:40}} {{pos}}/{{len}} ({{elapsed}}, eta {{eta}})"
        ))
        .expect("valid template"),
    );
    b
}

/// One plan of an experiment.
#[derive(Clone, Debug)]
pub struct NamedPlan {
    /// File-safe name, e.g. `trace-32`, `random-32`, `all`.
    pub name: String,
    /// Row label in the tables (`trace`, `random`, `all`).
    pub row: String,
    /// Maximum tag count (the number of options for `all`).
    pub max_tags: usize,
    /// The plan.
    pub plan: Plan,
}

/// One flown, estimated and scored run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunRecord {
    /// Plan name.
    pub plan: String,
    /// Row label.
    pub row: String,
    /// Maximum tag count.
    pub max_tags: usize,
    /// Tags the plan places in the phase (fewer than `max_tags` where the optimizer chose so).
    pub tags: usize,
    /// Trajectory.
    pub trajectory: Trajectory,
    /// Noise seed.
    pub seed: u64,
    /// Scores.
    pub score: Score,
}

/// Settings of the localizability experiment.
#[derive(Clone, Debug)]
pub struct LocalizabilityConfig {
    /// The scenario in the localizability setting.
    pub scenario: Scenario,
    /// Phase planned and flown.
    pub phase: String,
    /// Metric functions.
    pub metrics: Vec<Metric>,
    /// Maximum tag counts.
    pub counts: Vec<usize>,
    /// Trajectories.
    pub trajectories: Vec<Trajectory>,
    /// Noise seeds of the flights.
    pub seeds: Vec<u64>,
    /// The filter.
    pub ekf: EkfConfig,
    /// Output folder (`results/localizability`).
    pub out_dir: PathBuf,
    /// Keep the flights of every seed (default: the first seed's only).
    pub all_flights: bool,
    /// No progress bars.
    pub quiet: bool,
}

impl LocalizabilityConfig {
    /// The paper's setting: T3, four metrics at 10-50 % of the options, three trajectories,
    /// five seeds; `overrides` go on top of the localizability overrides.
    pub fn paper(overrides: &[String], out_dir: PathBuf) -> Result<LocalizabilityConfig> {
        // The experiment sets these itself: an override of them would be recorded in the
        // plan files but change nothing.
        for o in overrides {
            let (key, value) = planner::scenario::override_parts(o);
            if key == "tags.max_per_phase" {
                bail!("--set {o}: the localizability experiment's tag budgets are its columns: give them with --counts (e.g. --counts 8,16,24), not tags.max_per_phase");
            }
            if key.starts_with("cost.") && !(key == "cost.enabled" && value == "false") {
                bail!("--set {o}: the localizability experiment plans without the installation cost, as the paper's (Eq. 15 with J = 0); the cost function's experiment is `eval cost`, which takes --set cost.…");
            }
        }
        let mut all: Vec<String> = LOCALIZABILITY_OVERRIDES
            .iter()
            .map(|s| s.to_string())
            .collect();
        all.extend_from_slice(overrides);
        let scenario =
            Scenario::sample_unit(&all).context("the localizability setting of the sample unit")?;
        let phase = "T3".to_string();
        let p = scenario
            .phase_index(&phase)
            .context("the sample unit has a phase T3")?;
        let options = Scene::build(&scenario).locations_in(p).count();
        // 10 % … 50 % of the options: up to and beyond the 40 % of the paper's finding.
        // (Few options, e.g. by an override, round some shares to the same count: once each.)
        let mut counts: Vec<usize> = [0.1, 0.2, 0.3, 0.4, 0.5]
            .iter()
            .map(|f| ((f * options as f64).round() as usize).max(1))
            .collect();
        counts.dedup();
        Ok(LocalizabilityConfig {
            scenario,
            phase,
            metrics: Metric::ALL.to_vec(),
            counts,
            trajectories: Trajectory::ALL.to_vec(),
            seeds: (0..5).collect(),
            ekf: EkfConfig::default(),
            out_dir,
            all_flights: false,
            quiet: false,
        })
    }
}

/// What the localizability experiment produced.
#[derive(Clone, Debug)]
pub struct LocalizabilityOutcome {
    /// The table.
    pub table: LocalizabilityTable,
    /// Every run.
    pub runs: Vec<RunRecord>,
    /// The plans.
    pub plans: Vec<NamedPlan>,
    /// Where the time went.
    pub time: TimeReport,
}

/// A table column per count: each at least 1 and given once (two equal counts would merge
/// their runs into one cell and write one plan file over the other).
fn check_counts(counts: &[usize]) -> Result<()> {
    if counts.is_empty() {
        bail!("no tag counts: give at least one (--counts 9,17,26)");
    }
    if counts.contains(&0) {
        bail!("a tag count of 0 plans nothing: give counts of at least 1 (--counts)");
    }
    let mut sorted = counts.to_vec();
    sorted.sort_unstable();
    if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
        bail!(
            "the tag count {} is given twice: give each count once (--counts)",
            w[0]
        );
    }
    Ok(())
}

/// Plans one phase set with a GA per (metric, count), `random` per count and `all` once.
fn localizability_plans(cfg: &LocalizabilityConfig, scene: &Scene, phase: usize) -> Vec<NamedPlan> {
    let s = &cfg.scenario;
    let phases = [phase];
    let tables: Vec<(Metric, Table)> = cfg
        .metrics
        .iter()
        .map(|&m| (m, Table::build(s, scene, &phases, m)))
        .collect();
    // The random baseline and the bound are scored with trace (the paper's chosen metric).
    let trace_table = Table::build(s, scene, &phases, Metric::Trace);
    let mut jobs: Vec<(Option<Metric>, Optimizer, usize)> = Vec::new();
    for &m in &cfg.metrics {
        for &c in &cfg.counts {
            jobs.push((Some(m), Optimizer::Ga, c));
        }
    }
    for &c in &cfg.counts {
        jobs.push((None, Optimizer::Random, c));
    }
    jobs.push((None, Optimizer::All, 0));
    // Longest first (mineig, then logdet, larger budgets first), so that the threads finish
    // together; results go back into job order, so the schedule changes no result.
    let rank = |k: &usize| {
        let (m, _, c) = jobs[*k];
        let r = match m {
            Some(Metric::Mineig) => 0u8,
            Some(Metric::Logdet) => 1,
            _ => 2,
        };
        (r, std::cmp::Reverse(c))
    };
    let mut schedule: Vec<usize> = (0..jobs.len()).collect();
    schedule.sort_by_key(rank);
    let mut done: Vec<(usize, NamedPlan)> = schedule
        .par_iter()
        .map(|&k| {
            let (metric, optimizer, count) = jobs[k];
            let (m, table) = match metric {
                Some(m) => (m, &tables.iter().find(|t| t.0 == m).expect("built").1),
                None => (Metric::Trace, &trace_table),
            };
            let fit = Fitness::new(table, s, false);
            let (best, trace): (Member, Vec<f64>) = match optimizer {
                Optimizer::Ga => {
                    let r = ga::run(&fit, &s.ga, count, |_, _| {});
                    (r.best, r.trace)
                }
                Optimizer::Random => {
                    let b = optimize::random(&fit, count, s.ga.seed);
                    let f = vec![b.fitness];
                    (b, f)
                }
                _ => {
                    let b = optimize::all(&fit, Fitness::largest_size_value(s));
                    let f = vec![b.fitness];
                    (b, f)
                }
            };
            let max_tags = if optimizer == Optimizer::All {
                table.genes.len()
            } else {
                count
            };
            let mut tags = s.tags.clone();
            tags.max_per_phase = max_tags;
            let parameters = PlanParameters {
                metric: m.name().into(),
                optimizer: optimizer.name().into(),
                seed: s.ga.seed,
                phases: vec![s.phases[phase].name.clone()],
                tags,
                planning: s.planning.clone(),
                uav: s.uav.clone(),
                cost: s.cost.clone(),
                ga: s.ga.clone(),
            };
            let plan = assemble(s, scene, &fit, &best, parameters, trace);
            let (name, row) = match optimizer {
                Optimizer::Ga => (format!("{}-{count}", m.name()), m.name().to_string()),
                Optimizer::Random => (format!("random-{count}"), "random".into()),
                _ => ("all".into(), "all".into()),
            };
            (
                k,
                NamedPlan {
                    name,
                    row,
                    max_tags,
                    plan,
                },
            )
        })
        .collect();
    done.sort_by_key(|d| d.0);
    done.into_iter().map(|d| d.1).collect()
}

/// Flies, estimates and scores one plan on one trajectory with one seed.
pub fn fly_and_score(
    scenario: &Scenario,
    plan: &Plan,
    phase: &str,
    trajectory: Trajectory,
    seed: u64,
    ekf: &EkfConfig,
) -> Result<(Flight, Estimate, Score)> {
    let flight = sim::fly::fly(scenario, plan, phase, trajectory, seed).with_context(|| {
        format!(
            "flying {} on {}",
            plan.parameters.metric,
            trajectory.label()
        )
    })?;
    let estimate = run_ekf(&flight, ekf);
    let sc = score(&estimate, &flight.ground_truth).context("scoring the estimate")?;
    Ok((flight, estimate, sc))
}

/// Writes a flight with its estimate (`/ekf/pose`) to MCAP, and both trajectories as TUM, all
/// or none ([`run_files`]).
pub fn write_run_files(dir: &Path, stem: &str, flight: &Flight, estimate: &Estimate) -> Result<()> {
    write_files(&run_files(dir, stem, flight, estimate)?)
}

/// The paths of a run's files: `DIR/STEM.mcap` (the flight with `/ekf/pose`),
/// `DIR/STEM.estimate.tum` and `DIR/STEM.ground_truth.tum`.
pub fn run_file_paths(dir: &Path, stem: &str) -> [PathBuf; 3] {
    ["mcap", "estimate.tum", "ground_truth.tum"].map(|ext| dir.join(format!("{stem}.{ext}")))
}

/// The files of a run ([`run_file_paths`]), not yet written.
pub fn run_files(
    dir: &Path,
    stem: &str,
    flight: &Flight,
    estimate: &Estimate,
) -> Result<Vec<(PathBuf, Vec<u8>)>> {
    let poses: Vec<sim::record::EstimatedPose> = estimate
        .samples
        .iter()
        .map(|s| sim::record::EstimatedPose {
            t_s: s.t_s,
            world_from_vehicle: s.world_from_vehicle,
            covariance: ros_pose_covariance(&s.world_from_vehicle, &s.covariance),
        })
        .collect();
    let mcap = sim::record::encode_flight(flight, Some(&poses))
        .with_context(|| format!("encoding {stem}.mcap"))?;
    let tum_estimate = crate::score::tum_text(
        estimate
            .samples
            .iter()
            .map(|s| (s.t_s, s.world_from_vehicle)),
    );
    let tum_ground_truth = crate::score::tum_text(
        flight
            .ground_truth
            .iter()
            .map(|g| (g.t_s, g.world_from_vehicle)),
    );
    let [mcap_path, estimate_path, ground_truth_path] = run_file_paths(dir, stem);
    Ok(vec![
        (mcap_path, mcap),
        (estimate_path, tum_estimate.into_bytes()),
        (ground_truth_path, tum_ground_truth.into_bytes()),
    ])
}

/// Writes files all or none ([`planner::plan::write_all_atomically`]).
pub fn write_files(files: &[(PathBuf, Vec<u8>)]) -> Result<()> {
    let refs: Vec<(&Path, &[u8])> = files
        .iter()
        .map(|(p, b)| (p.as_path(), b.as_slice()))
        .collect();
    planner::plan::write_all_atomically(&refs).context("writing the run's files")
}

/// How a plan was made, for titles: `logdet / ga`, `random (best of 100 by trace)`, `all
/// options` (the last two use a metric only to pick or score, not to place).
pub fn plan_label(plan: &Plan) -> String {
    let (metric, optimizer) = (&plan.parameters.metric, &plan.parameters.optimizer);
    match optimizer.as_str() {
        "all" => "all options".to_string(),
        "random" => format!("random (best of 100 by {metric})"),
        _ => format!("{metric} / {optimizer}"),
    }
}

/// The Markdown summary of one run for the Rerun text view; `plan` says how the plan was made
/// ([`plan_label`], or the flight's own `metric/optimizer`).
pub fn run_summary(name: &str, plan: &str, flight: &Flight, sc: &Score, ekf: &EkfConfig) -> String {
    format!(
        // The scores first, so that they show without scrolling; then what was flown.
        "# {name}\n\n| | |\n|---|---|\n| position RMSE | {:.2} cm |\n| mean / median / max | {:.2} / {:.2} / {:.2} cm |\n| rotation RMSE | {:.3}° |\n| NEES (6 dof) | {:.2} over {} samples |\n| frames with a detection | {:.1} % |\n| plan | {}, {} tags in {} |\n| trajectory, seed | {}, {} |\n| duration | {:.1} s, {} frames |\n| updates / outliers rejected / skipped | {} / {} / {} |\n| filter | {} |\n| scenario | {} ({}) |\n",
        100.0 * sc.position_rmse_m,
        100.0 * sc.position_mean_m,
        100.0 * sc.position_median_m,
        100.0 * sc.position_max_m,
        sc.rotation_rmse_deg,
        sc.nees_mean,
        sc.nees_samples,
        100.0 * sc.detection_share,
        plan,
        flight.tag_map.len(),
        flight.info.phase,
        flight.info.trajectory.label(),
        flight.info.seed,
        flight.ground_truth.last().map(|g| g.t_s).unwrap_or(0.0),
        flight.frames.len(),
        sc.stats.updates,
        sc.stats.rejected_outliers,
        sc.stats.skipped,
        filter_name(ekf),
        flight.info.scenario,
        planner::scenario::sha256_prefix(&flight.info.scenario_sha256),
    )
}

/// Runs the localizability experiment and writes `out_dir`.
pub fn localizability(cfg: &LocalizabilityConfig) -> Result<LocalizabilityOutcome> {
    let s = &cfg.scenario;
    let phase = s
        .phase_index(&cfg.phase)
        .with_context(|| format!("phase {} is not in the scenario", cfg.phase))?;
    check_counts(&cfg.counts)?;
    if s.cost.enabled {
        bail!("the localizability experiment plans without the installation cost (its plans are scored by utility alone, as the paper's): set cost.enabled = false in its scenario, or run `eval cost` for the cost function");
    }
    // (A tag id names one location's tag, which some plans have and others do not: the
    // experiment would stop at the first plan without it, after the planning.)
    if !s.flight.missing_tags.is_empty() {
        bail!(
            "[flight] missing_tags = {:?} takes tags out of one plan, and the experiment flies many plans with different tags: fly that plan alone (`sim fly --plan PLAN --set flight.missing_tags=[…]`, then `eval estimate`)",
            s.flight.missing_tags
        );
    }
    // The flight settings before the minutes of planning: each trajectory's simulation is set
    // up once (path, world, sensors) on a plan with every location, and nothing is flown.
    let scene = Scene::build(s);
    let options = scene.locations_in(phase).count();
    if let Some(&c) = cfg.counts.iter().find(|&&c| c > options) {
        bail!(
            "the tag count {c} is more than the {options} placement options of {}: give counts of at most {options} (--counts; the all-options bound is the table's last column)",
            cfg.phase
        );
    }
    let every = Plan::every_location(s, &scene);
    for &traj in &cfg.trajectories {
        sim::fly::Simulation::new(s, &every, &cfg.phase, traj, 0)
            .with_context(|| format!("checking the {} flight before planning", traj.label()))?;
    }
    let mut time = TimeReport::default();
    let out = &cfg.out_dir;
    for sub in ["plans", "flights", "figures"] {
        std::fs::create_dir_all(out.join(sub))
            .with_context(|| format!("creating {}", out.join(sub).display()))?;
    }

    let t = Instant::now();
    let pb = bar(1, "planning (GA per metric and tag count)", cfg.quiet);
    let plans = localizability_plans(cfg, &scene, phase);
    pb.finish_and_clear();
    for p in &plans {
        write_atomically(
            &out.join("plans").join(format!("{}.json", p.name)),
            p.plan.to_json().as_bytes(),
        )?;
    }
    time.add("planning", t.elapsed());

    // Flights: every plan × trajectory × seed, in parallel, in a fixed order.
    let t = Instant::now();
    let mut jobs = Vec::new();
    for (pi, _) in plans.iter().enumerate() {
        for &traj in &cfg.trajectories {
            for &seed in &cfg.seeds {
                jobs.push((pi, traj, seed));
            }
        }
    }
    let pb = bar(jobs.len(), "flying, estimating, scoring", cfg.quiet);
    let first_seed = cfg.seeds.first().copied();
    let runs: Vec<RunRecord> = jobs
        .par_iter()
        .map(|&(pi, traj, seed)| -> Result<RunRecord> {
            let np = &plans[pi];
            let (flight, estimate, sc) =
                fly_and_score(s, &np.plan, &cfg.phase, traj, seed, &cfg.ekf)?;
            if cfg.all_flights || Some(seed) == first_seed {
                write_run_files(
                    &out.join("flights"),
                    &format!("{}-{}-seed{}", traj.id(), np.name, seed),
                    &flight,
                    &estimate,
                )?;
            }
            pb.inc(1);
            Ok(RunRecord {
                plan: np.name.clone(),
                row: np.row.clone(),
                max_tags: np.max_tags,
                tags: flight.tag_map.len(),
                trajectory: traj,
                seed,
                score: sc,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    pb.finish_and_clear();
    time.add("flights + EKF + scoring", t.elapsed());

    let t = Instant::now();
    let table = localizability_table(cfg, options, &runs);
    write_atomically(&out.join("table.md"), table.to_markdown().as_bytes())?;
    write_atomically(&out.join("table.csv"), table.to_csv().as_bytes())?;
    write_atomically(&out.join("table.json"), table.to_json().as_bytes())?;
    write_atomically(
        &out.join("runs.json"),
        (serde_json::to_string_pretty(&runs)? + "\n").as_bytes(),
    )?;
    figures::rmse_vs_tags_svg(
        &out.join("figures").join("figure11-rmse-vs-tags.svg"),
        &table,
    )?;
    for p in &plans {
        if let Some(pp) = p.plan.phase(&cfg.phase) {
            let title = format!("Figure 12: {}, {} tags", plan_label(&p.plan), pp.tags.len());
            figures::plan_heatmap_svg(
                &out.join("figures").join(format!("figure12-{}.svg", p.name)),
                s,
                &scene,
                phase,
                pp,
                &title,
            )?;
        }
    }
    time.add("tables + figures", t.elapsed());

    // Rerun: per trajectory, the first seed's runs at the 40 % count (each metric and random)
    // and the bound, side by side in one recording.
    let t = Instant::now();
    if let Some(seed) = first_seed {
        let target = cfg
            .counts
            .iter()
            .copied()
            .min_by_key(|c| (*c as i64 - (0.4 * options as f64).round() as i64).abs())
            .unwrap_or(0);
        let chosen: Vec<&NamedPlan> = plans
            .iter()
            .filter(|p| p.max_tags == target || p.row == "all")
            .collect();
        for &traj in &cfg.trajectories {
            let flown: Vec<(String, &NamedPlan, Flight, Estimate, String)> = chosen
                .par_iter()
                .map(|np| -> Result<_> {
                    let (flight, estimate, sc) =
                        fly_and_score(s, &np.plan, &cfg.phase, traj, seed, &cfg.ekf)?;
                    let name = format!("{}-{}", traj.id(), np.name);
                    let summary = run_summary(&name, &plan_label(&np.plan), &flight, &sc, &cfg.ekf);
                    Ok((name, *np, flight, estimate, summary))
                })
                .collect::<Result<Vec<_>>>()?;
            let logs: Vec<RunLog> = flown
                .iter()
                .map(|(name, np, flight, estimate, summary)| RunLog {
                    run_name: name,
                    scenario: s,
                    phase,
                    plan_phase: np.plan.phase(&cfg.phase).expect("planned phase"),
                    flight,
                    estimate,
                    summary_markdown: summary,
                })
                .collect();
            let path = out.join(format!("{}.rrd", traj.id()));
            write_rrd(&path, "pga-tapp-localizability", &logs)
                .with_context(|| format!("writing {}", path.display()))?;
        }
    }
    time.add("rerun logs", t.elapsed());
    Ok(LocalizabilityOutcome {
        table,
        runs,
        plans,
        time,
    })
}

/// Aggregates runs into the table.
pub fn localizability_table(
    cfg: &LocalizabilityConfig,
    options: usize,
    runs: &[RunRecord],
) -> LocalizabilityTable {
    let mut row_labels: Vec<String> = cfg.metrics.iter().map(|m| m.name().to_string()).collect();
    row_labels.push("random".into());
    let rmse = |traj: Trajectory, row: &str, count: Option<usize>| -> RmseCell {
        let v: Vec<f64> = runs
            .iter()
            .filter(|r| {
                r.trajectory == traj && r.row == row && count.is_none_or(|c| r.max_tags == c)
            })
            .map(|r| r.score.position_rmse_m)
            .collect();
        RmseCell::from_rmse_m(&v)
    };
    let blocks = cfg
        .trajectories
        .iter()
        .map(|&traj| TrajectoryBlock {
            trajectory: traj,
            rows: row_labels
                .iter()
                .map(|label| RmseRow {
                    label: label.clone(),
                    cells: cfg
                        .counts
                        .iter()
                        .map(|&c| rmse(traj, label, Some(c)))
                        .collect(),
                    tags: cfg
                        .counts
                        .iter()
                        .map(|&c| {
                            runs.iter()
                                .find(|r| r.row == *label && r.max_tags == c)
                                .map_or(0, |r| r.tags)
                        })
                        .collect(),
                })
                .collect(),
            bound: rmse(traj, "all", None),
        })
        .collect();
    let s = &cfg.scenario;
    LocalizabilityTable {
        phase: cfg.phase.clone(),
        setting: format!(
            "tags of {} at {}; planned at {}, flown at {} m; estimated by the {}",
            list_cm(&s.tags.sizes_m),
            list_m(&s.tags.heights_m),
            list_m(&s.planning.altitudes_m),
            sim::trajectory::flight_altitude_m(s),
            filter_name(&cfg.ekf)
        ),
        options,
        counts: cfg.counts.clone(),
        seeds: cfg.seeds.clone(),
        blocks,
    }
}

/// The filter, as tables and run summaries name it: "iterated EKF (at most 10 linearizations
/// a tag)" or "plain EKF update".
pub fn filter_name(ekf: &EkfConfig) -> String {
    if ekf.update_iterations <= 1 {
        "plain EKF update".into()
    } else {
        format!(
            "iterated EKF (at most {} linearizations a tag)",
            ekf.update_iterations
        )
    }
}

/// `[0.12, 0.165]` as "12 cm, 16.5 cm".
fn list_cm(sizes_m: &[f64]) -> String {
    let cm: Vec<String> = sizes_m
        .iter()
        .map(|m| format!("{} cm", short(100.0 * m)))
        .collect();
    cm.join(", ")
}

/// `[1.0, 1.5]` as "1 m, 1.5 m".
fn list_m(v: &[f64]) -> String {
    let m: Vec<String> = v.iter().map(|&x| format!("{} m", short(x))).collect();
    m.join(", ")
}

/// What a report's plans were made with, read off the scenario they were planned on (so
/// that `--set` shows in the header): phases, tags, altitudes, budget, metric and GA.
fn planning_setting(s: &Scenario, metric: Metric) -> String {
    let phases: Vec<&str> = s.phases.iter().map(|p| p.name.as_str()).collect();
    let alpha: Vec<String> = s.tags.accessibility.iter().map(|a| a.to_string()).collect();
    format!(
        "{}, {} phases ({}), tags of {} (α = {}) at heights {}, planned at altitudes {}, at most {} tags a phase, metric {}, GA of {} members × {} iterations (stall rule {}), seed {}",
        s.name,
        phases.len(),
        phases.join(", "),
        list_cm(&s.tags.sizes_m),
        alpha.join(", "),
        list_m(&s.tags.heights_m),
        list_m(&s.planning.altitudes_m),
        s.tags.max_per_phase,
        metric.name(),
        s.ga.population,
        s.ga.iterations,
        s.ga.stall_iterations,
        s.ga.seed
    )
}

/// How a GA run ended, from its fitness trace: at the iteration limit (and whether it was still
/// improving) or by the stall rule.
fn ga_stop(plan: &Plan, s: &Scenario) -> String {
    let trace = &plan.fitness_trace;
    // The trace holds the initial population's best, then one entry an iteration.
    let n = trace.len().saturating_sub(1);
    let last_gain = trace
        .windows(2)
        .rposition(|w| w[1] > w[0])
        .map_or(0, |k| k + 1);
    if n >= s.ga.iterations {
        format!(
            "The GA ran to its limit of {} iterations; its last gain came at iteration {}{}.",
            s.ga.iterations,
            last_gain,
            if n - last_gain < s.ga.stall_iterations.max(1) {
                " (still improving: more iterations may find a fitter plan)"
            } else {
                ""
            }
        )
    } else {
        format!(
            "The GA stopped after {n} iterations, {} without a gain (the stall rule).",
            n - last_gain
        )
    }
}

/// Per-phase counts of a plan: tags kept from the previous phase (left standing or renewed in
/// the same size) and newly placed, from its installation schedule.
pub fn kept_and_new(plan: &Plan) -> (Vec<usize>, Vec<usize>) {
    Schedule::with(plan, |_, _| true)
        .work()
        .iter()
        .map(|w| (w.kept + w.replacements, w.placements))
        .unzip()
}

/// Table 3 style rows of one plan.
fn plan_rows(label: &str, plan: &Plan, sizes_m: &[f64]) -> String {
    let c = &plan.cost;
    let mut s = format!("### {label}\n\n| phase | tags | by size [{}] | placements | removals | utility | share of options |\n|---|---:|---:|---:|---:|---:|---:|\n", sizes_m.iter().map(|x| format!("{:.1} cm", 100.0 * x)).collect::<Vec<_>>().join(", "));
    for p in &plan.phases {
        s += &format!(
            "| {} | {} | {:?} | {} | {} | {:.3} | {:.1} % |\n",
            p.name,
            p.tags.len(),
            p.tags_by_size,
            p.placements,
            p.removals,
            p.utility,
            100.0 * p.share_of_options
        );
    }
    s += &format!(
        "\nProject: placements by size {:?} (total **{}**), removals **{}**, replacements {}, U = {:.3}, J = {:.3} (w_plc = {:.4}), fitness {:.3}, {} GA iterations.\n\n",
        c.placements_by_size,
        c.placements_by_size.iter().sum::<usize>(),
        c.removals,
        c.replacements,
        plan.utility,
        c.cost,
        c.w_plc,
        plan.fitness,
        plan.fitness_trace.len().saturating_sub(1)
    );
    s
}

/// Writes the heatmap of every phase of a plan.
fn phase_heatmaps(
    out: &Path,
    stem: &str,
    label: &str,
    scenario: &Scenario,
    scene: &Scene,
    plan: &Plan,
) -> Result<()> {
    for pp in &plan.phases {
        let p = scenario.phase_index(&pp.name).context("a planned phase")?;
        let title = format!(
            "{label}, phase {}: {} tags, {}",
            pp.name,
            pp.tags.len(),
            plan_label(plan)
        );
        figures::plan_heatmap_svg(
            &out.join(format!("{stem}-{}.svg", pp.name)),
            scenario,
            scene,
            p,
            pp,
            &title,
        )?;
    }
    Ok(())
}

fn plan_with(
    scenario: &Scenario,
    metric: Metric,
    quiet: bool,
    what: &str,
) -> Result<(Plan, Duration)> {
    let t = Instant::now();
    let pb = bar(scenario.ga.iterations, what, quiet);
    let request = planner::planning::PlanRequest {
        metric,
        ..Default::default()
    };
    let outcome = planner::planning::make_plan(scenario, &request, |i, _| {
        if i % 50 == 0 {
            pb.set_position(i as u64);
        }
    })?;
    pb.finish_and_clear();
    Ok((outcome.plan, t.elapsed()))
}

/// The cost-function experiment (Figure 13, Table 3); returns the Markdown report.
pub fn cost(overrides: &[String], out: &Path, quiet: bool) -> Result<(String, TimeReport)> {
    let mut base: Vec<String> = COST_OVERRIDES.iter().map(|s| s.to_string()).collect();
    base.extend_from_slice(overrides);
    let with = Scenario::sample_unit(&base)?;
    let mut without_o = base.clone();
    without_o.push("cost.enabled=false".into());
    let without = Scenario::sample_unit(&without_o)?;
    std::fs::create_dir_all(out.join("figures"))
        .with_context(|| format!("creating {}", out.join("figures").display()))?;
    let mut time = TimeReport::default();
    let (plan_with_cost, d) = plan_with(&with, Metric::Trace, quiet, "GA with cost")?;
    time.add("GA with cost", d);
    let (plan_without, d) = plan_with(&without, Metric::Trace, quiet, "GA without cost")?;
    time.add("GA without cost", d);
    let t = Instant::now();
    write_atomically(
        &out.join("plan-with-cost.json"),
        plan_with_cost.to_json().as_bytes(),
    )?;
    write_atomically(
        &out.join("plan-without-cost.json"),
        plan_without.to_json().as_bytes(),
    )?;
    let scene = Scene::build(&with);
    Schedule::of(&plan_with_cost, &with, &scene).write_csv(&out.join("schedule-with-cost.csv"))?;
    Schedule::of(&plan_without, &without, &scene)
        .write_csv(&out.join("schedule-without-cost.csv"))?;
    figures::fitness_trace_svg(
        &out.join("figures").join("figure13-fitness.svg"),
        &[
            ("with cost", &plan_with_cost.fitness_trace),
            ("without cost", &plan_without.fitness_trace),
        ],
        "Best fitness per GA iteration (sample unit, trace)",
    )?;
    phase_heatmaps(
        &out.join("figures"),
        "with-cost",
        "Sample unit with the installation cost (Figure 13)",
        &with,
        &scene,
        &plan_with_cost,
    )?;
    phase_heatmaps(
        &out.join("figures"),
        "without-cost",
        "Sample unit without the installation cost (Figure 13)",
        &without,
        &scene,
        &plan_without,
    )?;
    let mut report = format!(
        "# Cost function experiment (Table 3, Figure 13)\n\n{}.\n\n",
        planning_setting(&with, Metric::Trace)
    );
    report += &format!("| | with cost | without cost |\n|---|---|---|\n| w_plc | S_min = {} %, P_c = {} % → {:.4} | 0 |\n| λ_rmv, λ_rpl | {}, {} | N/A |\n| n_plc by size (total) | {:?} ({}) | {:?} ({}) |\n| n_rmv | {} | {} |\n| U | {:.3} | {:.3} |\n\n",
        short(100.0 * with.cost.s_min), short(100.0 * with.cost.p_c), plan_with_cost.cost.w_plc, with.cost.lambda_rmv, with.cost.lambda_rpl,
        plan_with_cost.cost.placements_by_size, plan_with_cost.cost.placements_by_size.iter().sum::<usize>(),
        plan_without.cost.placements_by_size, plan_without.cost.placements_by_size.iter().sum::<usize>(),
        plan_with_cost.cost.removals, plan_without.cost.removals, plan_with_cost.utility, plan_without.utility);
    report += &plan_rows("With cost", &plan_with_cost, &with.tags.sizes_m);
    report += &plan_rows("Without cost", &plan_without, &with.tags.sizes_m);
    write_atomically(&out.join("table3.md"), report.as_bytes())?;
    time.add("tables + figures", t.elapsed());
    Ok((report, time))
}

/// The large-project experiment (Figures 14, 15); returns the Markdown report.
pub fn large(overrides: &[String], out: &Path, quiet: bool) -> Result<(String, TimeReport)> {
    let s = Scenario::large_project(overrides)?;
    std::fs::create_dir_all(out.join("figures"))
        .with_context(|| format!("creating {}", out.join("figures").display()))?;
    let mut time = TimeReport::default();
    let (plan, d) = plan_with(&s, Metric::Trace, quiet, "GA, large project")?;
    time.add("GA", d);
    let t = Instant::now();
    write_atomically(&out.join("plan.json"), plan.to_json().as_bytes())?;
    let scene = Scene::build(&s);
    Schedule::of(&plan, &s, &scene).write_csv(&out.join("schedule.csv"))?;
    let (kept, new) = kept_and_new(&plan);
    let names: Vec<String> = plan.phases.iter().map(|p| p.name.clone()).collect();
    figures::deployment_svg(
        &out.join("figures").join("figure15-deployment.svg"),
        &names,
        &kept,
        &new,
        "Tags kept and newly added per phase (large project)",
    )?;
    figures::fitness_trace_svg(
        &out.join("figures").join("figure14-fitness.svg"),
        &[("large project", &plan.fitness_trace)],
        "Best fitness per GA iteration (large project, trace)",
    )?;
    phase_heatmaps(
        &out.join("figures"),
        "figure14",
        "Large project (Figure 14)",
        &s,
        &scene,
        &plan,
    )?;
    let total_options: usize = plan.phases.iter().map(|p| p.options).sum();
    let placements: usize = plan.cost.placements_by_size.iter().sum();
    let mut report = format!(
        "# Large project experiment (Figures 14, 15)\n\n{}; {:.0} m² of ROI cells in {}; S_min {} %, P_c {} %, λ_rmv {}.\n\n| phase | tags | kept | new | placements | removals | options | share of options | utility |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n",
        planning_setting(&s, Metric::Trace),
        plan.phases.last().map(|p| p.cells as f64 * s.planning.cell_m * s.planning.cell_m).unwrap_or(0.0),
        plan.phases.last().map_or("the last phase", |p| p.name.as_str()),
        short(100.0 * s.cost.s_min),
        short(100.0 * s.cost.p_c),
        s.cost.lambda_rmv
    );
    for (k, p) in plan.phases.iter().enumerate() {
        report += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {:.1} % | {:.2} |\n",
            p.name,
            p.tags.len(),
            kept[k],
            new[k],
            p.placements,
            p.removals,
            p.options,
            100.0 * p.share_of_options,
            p.utility
        );
    }
    report += &format!(
        "\nProject: **{placements} placements** over {total_options} options ({:.1} % of the options), {} removals; the paper's large project: 142 placements, 14.8 %.\n",
        100.0 * placements as f64 / total_options.max(1) as f64,
        plan.cost.removals
    );
    report += &format!(
        "\nU = {:.2}, J = {:.2} (w_plc = {:.4}), fitness U − J = {:.2}. {}\n",
        plan.utility,
        plan.cost.cost,
        plan.cost.w_plc,
        plan.fitness,
        ga_stop(&plan, &s)
    );
    write_atomically(&out.join("report.md"), report.as_bytes())?;
    time.add("tables + figures", t.elapsed());
    Ok((report, time))
}

/// A plan phase made from a flight's own tag map, for logging a flight without its plan.
pub fn phase_plan_from_flight(flight: &Flight) -> PhasePlan {
    let tags: Vec<planner::plan::PlannedTag> = flight
        .tag_map
        .iter()
        .map(|t| planner::plan::PlannedTag {
            location: t.location.clone(),
            tag_id: t.tag_id,
            center: t.center,
            normal: t.normal,
            height_m: t.center[2],
            size_m: t.size_m,
        })
        .collect();
    PhasePlan::unscored(&flight.info.phase, tags)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeated_zero_too_many_or_no_counts_are_refused_before_any_output() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("localizability");
        let mut cfg = LocalizabilityConfig::paper(&[], out.clone()).unwrap();
        for (counts, says) in [
            (vec![17, 9, 17], "the tag count 17 is given twice"),
            (vec![0, 9], "a tag count of 0"),
            (vec![], "no tag counts"),
            (
                vec![9, 100],
                "the tag count 100 is more than the 81 placement options of T3",
            ),
        ] {
            cfg.counts = counts;
            let err = localizability(&cfg).unwrap_err().to_string();
            assert!(err.contains(says), "{err}");
            assert!(!out.exists(), "nothing may be written");
        }
    }

    #[test]
    fn overrides_the_experiment_sets_itself_are_refused() {
        // They would be written into the plan files and change nothing.
        for (o, says) in [
            ("tags.max_per_phase=10", "--counts"),
            ("cost.enabled=true", "eval cost"),
            (" cost.s_min = 0.1", "eval cost"),
        ] {
            let err = LocalizabilityConfig::paper(&[o.into()], "unused".into())
                .unwrap_err()
                .to_string();
            assert!(err.contains(says), "{o}: {err}");
        }
        for ok in ["ga.iterations=20", "cost.enabled=false"] {
            assert!(
                LocalizabilityConfig::paper(&[ok.into()], "unused".into()).is_ok(),
                "{ok}"
            );
        }
        assert_eq!(list_cm(&[0.14, 0.165]), "14 cm, 16.5 cm");
        assert_eq!(short(100.0 * 0.07), "7");
        // A configuration built in code with the cost on is refused before any output.
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("localizability");
        let mut cfg = LocalizabilityConfig::paper(&[], out.clone()).unwrap();
        cfg.scenario.cost.enabled = true;
        let err = localizability(&cfg).unwrap_err().to_string();
        assert!(err.contains("without the installation cost"), "{err}");
        assert!(!out.exists(), "nothing may be written");
    }

    #[test]
    fn a_stall_stop_and_the_limit_are_told_apart() {
        // The trace holds the initial best and one entry an iteration.
        let mut s = Scenario::sample_unit(&[]).unwrap();
        s.ga.iterations = 10;
        s.ga.stall_iterations = 3;
        let mut plan = Plan::unscored(&s, vec![], "hand");
        plan.fitness_trace = vec![1.0, 2.0, 3.0, 3.0, 3.0, 3.0]; // 5 iterations, gain at 2
        let said = ga_stop(&plan, &s);
        assert!(
            said.contains("stopped after 5 iterations, 3 without a gain"),
            "{said}"
        );
        plan.fitness_trace = (0..=10).map(|i| i as f64).collect(); // gains to the limit
        let said = ga_stop(&plan, &s);
        assert!(
            said.contains("ran to its limit of 10 iterations; its last gain came at iteration 10"),
            "{said}"
        );
        assert!(said.contains("still improving"), "{said}");
        plan.fitness_trace = vec![0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0];
        let said = ga_stop(&plan, &s); // 9 iterations: stopped by the rule, one short of 10
        assert!(
            said.contains("stopped after 9 iterations, 8 without a gain"),
            "{said}"
        );
    }

    #[test]
    fn few_options_give_each_count_once() {
        // Tags 4 m apart leave a handful of options in T3, so 10 … 50 % round to equal counts.
        let cfg =
            LocalizabilityConfig::paper(&["tags.spacing_m=4.0".into()], "unused".into()).unwrap();
        let s = &cfg.scenario;
        let options = Scene::build(s)
            .locations_in(s.phase_index("T3").unwrap())
            .count();
        let rounded: Vec<usize> = [0.1, 0.2, 0.3, 0.4, 0.5]
            .iter()
            .map(|f| ((f * options as f64).round() as usize).max(1))
            .collect();
        assert!(
            rounded.windows(2).any(|w| w[0] == w[1]),
            "{options} options: {rounded:?} must repeat a count for this test"
        );
        assert!(
            cfg.counts.windows(2).all(|w| w[0] < w[1]),
            "{:?}",
            cfg.counts
        );
        assert!(check_counts(&cfg.counts).is_ok());
    }
}

//! The `eval` command line. `main` only calls [`run`].
//!
//! ```text
//! eval                      the localizability experiment (Figure 11) into results/localizability
//! eval localizability …     the same, with options
//! eval cost                 the cost-function experiment (Table 3, Figure 13) into results/cost
//! eval large                the large-project experiment (Figures 14, 15) into results/large
//! eval estimate FLIGHT.mcap one flight, estimated and scored
//! ```

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use planner::scenario::Scenario;
use sim::Trajectory;

use crate::ekf::{run_ekf, EkfConfig, Initialization};
use crate::experiments::{self, LocalizabilityConfig};
use crate::rrd::{encode_rrd, RunLog};
use crate::score::score;

/// Plan, fly, estimate, score: the paper's experiments.
#[derive(Parser, Debug)]
#[command(
    name = "eval",
    version,
    about,
    args_conflicts_with_subcommands = true,
    after_help = "Without a command, eval runs the localizability experiment (Figure 11) with the options above, into results/localizability. It plans without the cost and sets the tag budgets itself: it refuses `--set tags.max_per_phase` (use `--counts`) and `--set cost.*` (`eval cost` is the cost function's experiment)."
)]
pub struct Cli {
    /// Experiment (default: localizability, with the options below).
    #[command(subcommand)]
    pub command: Option<Command>,
    /// The localizability experiment's options, when no experiment is named.
    #[command(flatten)]
    pub localizability: LocalizabilityArgs,
}

/// Subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Figure 11: RMSE of each metric function's plans against the tag count (refuses `--set
    /// tags.max_per_phase`, use `--counts`, and `--set cost.*`).
    Localizability(LocalizabilityArgs),
    /// Table 3, Figure 13: plans with and without the installation cost.
    Cost(CommonArgs),
    /// Figures 14, 15: the large project.
    Large(CommonArgs),
    /// One flight (an MCAP with the sim's topics), estimated and scored.
    Estimate(EstimateArgs),
}

/// Options every experiment has.
#[derive(clap::Args, Debug, Default)]
pub struct CommonArgs {
    /// Output folder (default: results/EXPERIMENT, e.g. results/cost).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override a scenario parameter, `section.key=value` (repeatable), e.g. `--set
    /// ga.iterations=500`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

/// `eval localizability`.
#[derive(clap::Args, Debug, Default)]
pub struct LocalizabilityArgs {
    /// Shared options.
    #[command(flatten)]
    pub common: CommonArgs,
    /// Number of noise seeds per cell (0 … N−1).
    #[arg(long, default_value_t = 5)]
    pub seeds: u64,
    /// Maximum tag counts (default: 10 … 50 % of the options).
    #[arg(long, value_delimiter = ',')]
    pub counts: Vec<usize>,
    /// Trajectories (default: cwk,lsa,spn).
    #[arg(long, value_delimiter = ',')]
    pub trajectories: Vec<Trajectory>,
    /// Keep the flights of every seed, not only the first.
    #[arg(long)]
    pub all_flights: bool,
    /// The filter's options.
    #[command(flatten)]
    pub filter: FilterArgs,
}

/// The filter's options (`eval localizability`, `eval estimate`).
#[derive(clap::Args, Debug)]
pub struct FilterArgs {
    /// Linearizations of a tag's correction at most: 10 is the iterated EKF (the default), 1
    /// the paper's plain EKF update.
    #[arg(long, value_name = "N", default_value_t = EkfConfig::default().update_iterations)]
    pub update_iterations: usize,
}

impl Default for FilterArgs {
    fn default() -> Self {
        FilterArgs {
            update_iterations: EkfConfig::default().update_iterations,
        }
    }
}

impl FilterArgs {
    /// The filter's configuration, or an error that says what to give.
    pub fn config(&self) -> Result<EkfConfig> {
        if !(1..=MAX_UPDATE_ITERATIONS).contains(&self.update_iterations) {
            bail!(
                "--update-iterations {}: give 1 (the plain EKF update) to {MAX_UPDATE_ITERATIONS} linearizations of a tag's correction",
                self.update_iterations
            );
        }
        Ok(EkfConfig {
            update_iterations: self.update_iterations,
            ..EkfConfig::default()
        })
    }
}

/// The most linearizations `--update-iterations` takes: Gauss-Newton converges in a few, so
/// more only says that something else is wrong.
pub const MAX_UPDATE_ITERATIONS: usize = 100;

/// `eval estimate`.
#[derive(clap::Args, Debug)]
pub struct EstimateArgs {
    /// The flight (MCAP with /ground_truth, /odometry, /camera/camera_info, /tag_detections).
    pub flight: PathBuf,
    /// The scenario the flight was made in, for the Rerun world (default: the embedded one
    /// whose hash the flight names).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Output folder (default: next to the flight).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The filter's options.
    #[command(flatten)]
    pub filter: FilterArgs,
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    let start = Instant::now();
    match cli
        .command
        .unwrap_or(Command::Localizability(cli.localizability))
    {
        Command::Localizability(a) => {
            let out = a
                .common
                .out
                .clone()
                .unwrap_or_else(|| PathBuf::from("results/localizability"));
            let mut cfg = LocalizabilityConfig::paper(&a.common.overrides, out.clone())?;
            if a.seeds == 0 || a.seeds > 1000 {
                bail!("--seeds {}: give 1 to 1000 noise seeds a cell", a.seeds);
            }
            cfg.seeds = (0..a.seeds).collect();
            if !a.counts.is_empty() {
                cfg.counts = a.counts.clone();
            }
            if !a.trajectories.is_empty() {
                cfg.trajectories = a.trajectories.clone();
            }
            if let Some(t) = cfg
                .trajectories
                .iter()
                .enumerate()
                .find_map(|(k, t)| cfg.trajectories[..k].contains(t).then_some(t))
            {
                bail!(
                    "--trajectories names {} twice: give each trajectory once",
                    t.id()
                );
            }
            cfg.all_flights = a.all_flights;
            cfg.ekf = a.filter.config()?;
            cfg.quiet = a.common.quiet;
            let o = experiments::localizability(&cfg)?;
            planner::out!("{}", o.table.to_markdown())?;
            let rrds: Vec<String> = cfg
                .trajectories
                .iter()
                .map(|t| format!("{}.rrd", t.id()))
                .collect();
            planner::outln!(
                "results in {}: table.md/.csv/.json, runs.json, plans/, flights/ (MCAP with /ekf/pose, TUM), figures/, {}",
                out.display(),
                rrds.join(" ")
            )?;
            planner::out!("{}", o.time.render())?;
        }
        Command::Cost(a) => {
            let out = a
                .out
                .clone()
                .unwrap_or_else(|| PathBuf::from("results/cost"));
            let (report, time) = experiments::cost(&a.overrides, &out, a.quiet)?;
            planner::out!("{report}")?;
            planner::outln!("results in {}", out.display())?;
            planner::out!("{}", time.render())?;
        }
        Command::Large(a) => {
            let out = a
                .out
                .clone()
                .unwrap_or_else(|| PathBuf::from("results/large"));
            let (report, time) = experiments::large(&a.overrides, &out, a.quiet)?;
            planner::out!("{report}")?;
            planner::outln!("results in {}", out.display())?;
            planner::out!("{}", time.render())?;
        }
        Command::Estimate(a) => estimate(a)?,
    }
    eprintln!("done in {:.1} s", start.elapsed().as_secs_f64());
    Ok(())
}

fn estimate(a: EstimateArgs) -> Result<()> {
    let config = a.filter.config()?;
    let stem = a
        .flight
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "flight".into());
    let out = a.out.clone().unwrap_or_else(|| {
        a.flight
            .parent()
            .map(|p| p.to_path_buf())
            .unwrap_or_default()
    });
    if out.exists() && !out.is_dir() {
        bail!(
            "--out {} is a file: give the folder the estimate's files go into",
            out.display()
        );
    }
    // The outputs, checked against the inputs before any work (a flight named `x.rrd` would
    // be replaced by its own Rerun log).
    let estimated = format!("{stem}.estimated");
    let rrd = out.join(format!("{stem}.rrd"));
    let [mcap, tum_estimate, tum_ground_truth] = experiments::run_file_paths(&out, &estimated);
    let outputs = [
        ("the estimated flight", mcap.as_path()),
        ("the TUM estimate", tum_estimate.as_path()),
        ("the TUM ground truth", tum_ground_truth.as_path()),
        ("the Rerun log", rrd.as_path()),
    ];
    let mut inputs = vec![("flight", a.flight.as_path())];
    inputs.extend(a.scenario.as_deref().map(|s| ("scenario", s)));
    planner::plan::check_output_paths(&inputs, &outputs).map_err(anyhow::Error::msg)?;

    let flight = sim::record::read_flight(&a.flight).context("reading the flight")?;
    // Every input before any output: the scenario for the Rerun world must be the flight's.
    let scenario = match &a.scenario {
        Some(p) => {
            let s = Scenario::load(p, &[])?;
            if s.content_sha256 != flight.info.scenario_sha256 {
                bail!(
                    "{} is not the scenario this flight was made in (`{}`, SHA-256 {}…): pass that scenario file to --scenario, or leave it out for an embedded one",
                    p.display(),
                    flight.info.scenario,
                    planner::scenario::sha256_prefix(&flight.info.scenario_sha256)
                );
            }
            Some(s)
        }
        None => [Scenario::sample_unit(&[])?, Scenario::large_project(&[])?]
            .into_iter()
            .find(|s| s.content_sha256 == flight.info.scenario_sha256),
    };
    let estimate = run_ekf(&flight, &config);
    if estimate.samples.is_empty() {
        match config.initialization {
            Initialization::StartPose if flight.ground_truth.is_empty() => bail!(
                "{}: the filter never started, since it starts at the first sample of /ground_truth (the known start pose) and the flight has {} ground-truth samples: record /ground_truth (world → base_link) from the start of the flight",
                a.flight.display(),
                flight.ground_truth.len()
            ),
            Initialization::StartPose => bail!(
                "{}: the filter started at the first /ground_truth pose ({:.3} s) but produced no estimate: none of the {} frames of /tag_detections (the first at {}) could be processed after it; check the frames' stamps against /ground_truth's",
                a.flight.display(),
                flight.ground_truth[0].t_s,
                flight.frames.len(),
                flight.frames.first().map_or("none".to_string(), |f| format!("{:.3} s", f.t_s))
            ),
            Initialization::FirstDetectionPnp => {
                let seen = flight
                    .frames
                    .iter()
                    .filter(|f| !f.detections.is_empty())
                    .count();
                bail!(
                    "{}: the filter never started, since it starts at the first frame whose detections of mapped tags give a pose (PnP), and none of the {} frames of /tag_detections did ({seen} had a detection, of {} mapped tags): check /tag_detections and the tag map",
                    a.flight.display(),
                    flight.frames.len(),
                    flight.tag_map.len()
                )
            }
        }
    }
    let sc = score(&estimate, &flight.ground_truth).context("scoring")?;
    if sc.stats.updates == 0 || sc.stats.predictions == 0 {
        eprintln!(
            "warning: the filter used {} tag detections and {} odometry samples of this flight ({} frames, {} skipped, {} odometry samples skipped): its score is dead reckoning or the prior alone; check /tag_detections, /odometry and the camera metadata",
            sc.stats.updates,
            sc.stats.predictions,
            sc.stats.frames,
            sc.stats.skipped,
            sc.stats.skipped_odometry
        );
    }
    if sc.pairs * 10 < estimate.samples.len() * 9 {
        eprintln!(
            "warning: only {} of the {} estimate samples have a ground-truth sample within {} s ({} ground-truth samples over {:.2}-{:.2} s): the RMSE covers that part of the flight alone",
            sc.pairs,
            estimate.samples.len(),
            crate::score::EVO_MAX_DIFF_S,
            flight.ground_truth.len(),
            flight.ground_truth.first().map_or(0.0, |g| g.t_s),
            flight.ground_truth.last().map_or(0.0, |g| g.t_s),
        );
    }
    let mut files = experiments::run_files(&out, &estimated, &flight, &estimate)?;
    let plan_phase = experiments::phase_plan_from_flight(&flight);
    let summary = experiments::run_summary(&stem, &flight.info.plan, &flight, &sc, &config);
    if let Some(s) = &scenario {
        if let Some(p) = s.phase_index(&flight.info.phase) {
            let bytes = encode_rrd(
                "pga-tapp-estimate",
                &[RunLog {
                    run_name: &stem,
                    scenario: s,
                    phase: p,
                    plan_phase: &plan_phase,
                    flight: &flight,
                    estimate: &estimate,
                    summary_markdown: &summary,
                }],
            )?;
            files.push((rrd.clone(), bytes));
        } else {
            eprintln!(
                "note: the flight's phase `{}` is not a phase of {}: no Rerun log",
                flight.info.phase, s.name
            );
        }
    } else {
        eprintln!(
            "note: the flight's scenario (`{}`, SHA-256 {}…) is not one of the embedded ones (their texts differ): pass its file with --scenario FILE for a Rerun log",
            flight.info.scenario,
            planner::scenario::sha256_prefix(&flight.info.scenario_sha256)
        );
    }
    experiments::write_files(&files)?;
    planner::out!("{summary}")?;
    planner::outln!("{}", serde_json::to_string_pretty(&sc)?)?;
    for (path, _) in &files {
        planner::outln!("wrote {}", path.display())?;
    }
    Ok(())
}

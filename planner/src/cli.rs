//! The planner's command line: argument parsing and the summary it prints. `main` only calls
//! [`run`].

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use crate::metric::Metric;
use crate::optimize::Optimizer;
use crate::plan::{write_all_atomically, Plan};
use crate::planning::{make_plan, PlanOutcome, PlanRequest};
use crate::scenario::Scenario;
use crate::schedule::Schedule;

/// PGA-TaPP tag placement planner.
#[derive(Parser, Debug)]
#[command(name = "planner", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Plan tag placements for every phase of a scenario.
    Plan(PlanArgs),
}

/// `planner plan`.
#[derive(clap::Args, Debug)]
pub struct PlanArgs {
    /// Scenario file (TOML); the embedded sample unit when omitted.
    pub scenario: Option<PathBuf>,
    /// Metric function: logdet, trace, mineig or area.
    #[arg(long, default_value = "trace")]
    pub metric: Metric,
    /// Optimizer: ga (the GA engine), greedy, random (best of 100 random configurations) or all
    /// (every option occupied, the largest size: the lower bound of the RMSE).
    #[arg(long, default_value = "ga")]
    pub optimizer: Optimizer,
    /// Maximum tags per phase (overrides `[tags] max_per_phase`).
    #[arg(long)]
    pub max_tags: Option<usize>,
    /// Plan only these phases (repeatable); all when omitted.
    #[arg(long = "phase")]
    pub phases: Vec<String>,
    /// Seed of the GA (and of `random`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Plan without the installation cost (J = 0).
    #[arg(long)]
    pub no_cost: bool,
    /// Override a scenario parameter, `section.key=value` in TOML syntax (repeatable), e.g.
    /// `--set ga.iterations=500 --set tags.sizes_m=[0.23]`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Where to write the plan (JSON).
    #[arg(long, default_value = "plan.json")]
    pub out: PathBuf,
    /// Also write the installation schedule (CSV): per phase, the tags to remove, place,
    /// replace and keep.
    #[arg(long, value_name = "FILE")]
    pub schedule: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Plan(args) => plan(args),
    }
}

fn plan(args: PlanArgs) -> anyhow::Result<()> {
    let start = Instant::now();
    let mut outputs = vec![("--out", args.out.as_path())];
    outputs.extend(args.schedule.as_deref().map(|s| ("--schedule", s)));
    let inputs: Vec<(&str, &std::path::Path)> = args
        .scenario
        .as_deref()
        .map(|s| ("scenario", s))
        .into_iter()
        .collect();
    crate::plan::check_output_paths(&inputs, &outputs).map_err(anyhow::Error::msg)?;
    let mut overrides = args.overrides.clone();
    if args.no_cost {
        overrides.push("cost.enabled=false".into());
    }
    let scenario = Scenario::load_or_default(args.scenario.as_deref(), &overrides)
        .context("loading the scenario")?;
    let request = PlanRequest {
        metric: args.metric,
        optimizer: args.optimizer,
        max_tags: args.max_tags,
        phases: args.phases.clone(),
        seed: args.seed,
    };
    let bar = if args.quiet || args.optimizer != Optimizer::Ga {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(scenario.ga.iterations as u64);
        b.set_style(
            ProgressStyle::with_template(
                "{spinner} GA {bar:40} {pos}/{len} generations, best fitness {msg} ({elapsed})",
            )
            .expect("valid template"),
        );
        b
    };
    let outcome = make_plan(&scenario, &request, |i, best| {
        if i % 25 == 0 {
            bar.set_position(i as u64);
            bar.set_message(format!("{best:.3}"));
        }
    })
    .with_context(|| format!("planning {}", scenario.origin))?;
    bar.finish_and_clear();
    let schedule = args
        .schedule
        .as_ref()
        .map(|path| (path, Schedule::of(&outcome.plan, &scenario, &outcome.scene)));
    // Both files or neither: each is written beside its target before either replaces it.
    let plan_json = outcome.plan.to_json();
    let schedule_csv = schedule.as_ref().map(|(path, s)| (path, s.to_csv()));
    let mut files: Vec<(&Path, &[u8])> = vec![(args.out.as_path(), plan_json.as_bytes())];
    files.extend(
        schedule_csv
            .iter()
            .map(|(path, csv)| (path.as_path(), csv.as_bytes())),
    );
    write_all_atomically(&files).with_context(|| match &schedule_csv {
        Some((path, _)) => format!(
            "writing the plan to {} and the schedule to {} (neither was written)",
            args.out.display(),
            path.display()
        ),
        None => format!("writing the plan to {}", args.out.display()),
    })?;
    crate::out!(
        "{}",
        summary(&scenario, &outcome, start.elapsed().as_secs_f64())
    )?;
    crate::outln!("plan written to {}", args.out.display())?;
    if let Some((path, _)) = &schedule {
        crate::outln!("installation schedule written to {}", path.display())?;
    }
    Ok(())
}

/// The end-of-run summary: per phase the tags by size, placements, removals, utility, share of
/// options used, then the cost terms and where the time went.
pub fn summary(scenario: &Scenario, outcome: &PlanOutcome, total_s: f64) -> String {
    let plan: &Plan = &outcome.plan;
    let sizes: Vec<String> = scenario
        .tags
        .sizes_m
        .iter()
        .map(|s| format!("{:.1} cm", s * 100.0))
        .collect();
    let budget = if plan.parameters.optimizer == Optimizer::All.name() {
        "every option occupied".to_string()
    } else {
        format!(
            "at most {} tags a phase",
            plan.parameters.tags.max_per_phase
        )
    };
    let mut s = format!(
        "{} ({}): metric {}, optimizer {}, {budget}\n",
        plan.scenario.name, plan.scenario.origin, plan.parameters.metric, plan.parameters.optimizer,
    );
    let by_size_header = format!("by size [{}]", sizes.join(", "));
    let by_size: Vec<String> = plan
        .phases
        .iter()
        .map(|p| format!("{:?}", p.tags_by_size))
        .collect();
    let w = by_size
        .iter()
        .map(String::len)
        .chain([by_size_header.len()])
        .max()
        .unwrap_or(0);
    s += &format!(
        "{:<8} {:>6} {:>w$} {:>10} {:>8} {:>9} {:>8}\n",
        "phase", "tags", by_size_header, "placements", "removals", "utility", "options"
    );
    for (p, by_size) in plan.phases.iter().zip(&by_size) {
        s += &format!(
            "{:<8} {:>6} {:>w$} {:>10} {:>8} {:>9.3} {:>4} ({:>4.1}%)\n",
            p.name,
            p.tags.len(),
            by_size,
            p.placements,
            p.removals,
            p.utility,
            p.options,
            100.0 * p.share_of_options
        );
    }
    let c = &plan.cost;
    s += &format!(
        "project: placements by size {:?} (total {}), removals {}, replacements {}, U = {:.4}, J = {:.4} (w_plc {:.4}), fitness {:.4}\n",
        c.placements_by_size,
        c.placements_by_size.iter().sum::<usize>(),
        c.removals,
        c.replacements,
        plan.utility,
        c.cost,
        c.w_plc,
        plan.fitness
    );
    let t = &outcome.timings;
    s += &format!(
        "time: {:.2} s total: scene {:.3} s, lookup table {:.3} s ({} poses, {} detections, {:.1} MB), fitness set-up {:.3} s, {} {:.3} s{}\n",
        total_s,
        t.scene.as_secs_f64(),
        t.table.as_secs_f64(),
        outcome.poses,
        outcome.entries,
        outcome.table_bytes as f64 / 1e6,
        t.fitness.as_secs_f64(),
        plan.parameters.optimizer,
        t.optimize.as_secs_f64(),
        if outcome.iterations > 0 { format!(" ({} generations)", outcome.iterations) } else { String::new() }
    );
    s
}

/// Writes `text` to standard output, for the command lines of every crate: a closed pipe
/// (`planner plan | head -3`) ends the output quietly, and any other failure (`> /dev/full`)
/// is an error that names stdout, where `print!` would panic.
pub fn stdout(text: &str) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.map_err(|e| anyhow::anyhow!("writing to standard output: {e}")),
    }
}

/// `print!` through [`stdout`]: `planner::out!("{x}")?`.
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => { $crate::cli::stdout(&format!($($arg)*)) };
}

/// `println!` through [`stdout`]: `planner::outln!("{x}")?`.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => { $crate::cli::stdout(&format!("{}\n", format_args!($($arg)*))) };
}

//! `sim`: fly a kinematic Parrot Bebop 2 past a plan's tags and record the flight to MCAP.
//!
//! ```text
//! sim fly [SCENARIO] --plan plan.json --trajectory cwk|lsa|spn [--phase NAME] [--seed S]
//!         [--out flight.mcap] [--set section.key=value]...
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};
use planner::plan::Plan;
use planner::scenario::Scenario;
use sim::fly::{default_phase, fly, FlightSummary};
use sim::Trajectory;

/// Kinematic Bebop 2 flights past a tag plan: noisy corner detections and odometry with
/// ground truth, recorded to MCAP (ROS 2).
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Simulate one flight and write it to MCAP.
    Fly {
        /// Scenario file (TOML); the embedded sample unit when omitted.
        scenario: Option<PathBuf>,
        /// Plan file (JSON) written by `planner`.
        #[arg(long)]
        plan: PathBuf,
        /// Trajectory: cwk (crab walk), lsa (look straight ahead) or spn (spinning).
        #[arg(long)]
        trajectory: Trajectory,
        /// Phase to fly; the plan's last phase when omitted.
        #[arg(long)]
        phase: Option<String>,
        /// Seed of the sensor noise.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output MCAP file.
        #[arg(long, default_value = "flight.mcap")]
        out: PathBuf,
        /// Override a scenario parameter, in TOML syntax (e.g. `flight.dropout_prob=0.1`).
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
        overrides: Vec<String>,
    },
}

fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Command::Fly {
            scenario,
            plan,
            trajectory,
            phase,
            seed,
            out,
            overrides,
        } => {
            let mut inputs = vec![("plan", plan.as_path())];
            inputs.extend(scenario.as_deref().map(|s| ("scenario", s)));
            planner::plan::check_output_paths(&inputs, &[("--out", out.as_path())])
                .map_err(anyhow::Error::msg)?;
            let scenario = Scenario::load_or_default(scenario.as_deref(), &overrides)?;
            let plan = Plan::load(&plan)?;
            let phase = match phase {
                Some(p) => p,
                None => default_phase(&plan)
                    .context("the plan has no phases")?
                    .to_string(),
            };
            if plan.scenario.overrides != scenario.overrides {
                // (A plan made for one camera or depth of view may be flown with another, as an
                // experiment would; a forgotten --set is said here.)
                let list = |o: &[String]| {
                    if o.is_empty() {
                        "without overrides".to_string()
                    } else {
                        let sets: Vec<String> = o.iter().map(|x| format!("--set {x}")).collect();
                        format!("with {}", sets.join(" "))
                    }
                };
                eprintln!(
                    "note: the plan was made {}, this flight is flown {}: the camera, noise and path follow the flight's parameters; the tags are the plan's (its `tags.*` and `planning.*` have no effect here)",
                    list(&plan.scenario.overrides),
                    list(&scenario.overrides)
                );
            }
            let flight = fly(&scenario, &plan, &phase, trajectory, seed)?;
            sim::record::write_flight(&flight, &out)
                .with_context(|| format!("cannot write {}", out.display()))?;
            let s = FlightSummary::of(&flight);
            planner::outln!(
                "{} in phase {} of {} (seed {seed}): {:.1} s, {} tags on site, {} frames, {:.2} detections per frame, {:.1}% of frames with a detection, {} odometry samples -> {}",
                trajectory.label(),
                phase,
                scenario.name,
                s.duration_s,
                s.tags,
                s.frames,
                s.detections_per_frame,
                100.0 * s.share_with_detection,
                s.odometry,
                out.display()
            )?;
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

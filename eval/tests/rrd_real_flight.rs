//! The Rerun run log of real pipeline output: the sample unit's T3 planned greedily (trace),
//! flown by the sim on CWK and SPN, estimated by the EKF, scored, and written to one `.rrd`.
//! Checks what a user opening it relies on: it verifies with the CLI, every documented entity
//! path is there, and a real flight stays at a few MB.
//!
//! Set `RRD_TEST_OUT=/some/dir` to keep the file (for the screenshot tool).

use std::path::Path;
use std::process::Command;

use eval::ekf::{run_ekf, EkfConfig};
use eval::experiments::{plan_label, run_summary};
use eval::rrd::{self, RunLog};
use eval::score::score;
use planner::metric::Metric;
use planner::optimize::Optimizer;
use planner::planning::{make_plan, PlanRequest};
use planner::scenario::Scenario;
use sim::flight::Trajectory;

#[test]
fn a_planned_flown_and_estimated_flight_logs_to_a_small_verified_rrd() {
    let scenario = Scenario::sample_unit(&[]).unwrap();
    let request = PlanRequest {
        metric: Metric::Trace,
        optimizer: Optimizer::Greedy,
        max_tags: Some(20),
        phases: vec!["T3".into()],
        seed: Some(1),
    };
    let plan = make_plan(&scenario, &request, |_, _| {}).unwrap().plan;
    let phase = scenario.phase_index("T3").unwrap();
    let plan_phase = plan.phase("T3").unwrap();
    let flown: Vec<_> = [Trajectory::Cwk, Trajectory::Spn]
        .into_iter()
        .map(|traj| {
            let flight = sim::fly::fly(&scenario, &plan, "T3", traj, 3).unwrap();
            let estimate = run_ekf(&flight, &EkfConfig::default());
            let sc = score(&estimate, &flight.ground_truth).unwrap();
            let name = format!("{}-trace-greedy", traj.id());
            let summary = run_summary(
                &name,
                &plan_label(&plan),
                &flight,
                &sc,
                &EkfConfig::default(),
            );
            // The summary names the filter that made the estimate.
            assert!(
                summary.contains("| filter | iterated EKF (at most 10 linearizations a tag) |"),
                "{summary}"
            );
            let plain = EkfConfig {
                update_iterations: 1,
                ..EkfConfig::default()
            };
            assert!(run_summary(&name, &plan_label(&plan), &flight, &sc, &plain)
                .contains("| filter | plain EKF update |"));
            eprintln!(
                "{name}: {:.1} s, {} frames, RMSE {:.2} cm",
                flight.ground_truth.last().unwrap().t_s,
                flight.frames.len(),
                100.0 * sc.position_rmse_m
            );
            (name, flight, estimate, summary)
        })
        .collect();
    let runs: Vec<RunLog> = flown
        .iter()
        .map(|(name, flight, estimate, summary)| RunLog {
            run_name: name,
            scenario: &scenario,
            phase,
            plan_phase,
            flight,
            estimate,
            summary_markdown: summary,
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rrd-real-flight.rrd");
    rrd::write_rrd(&path, "pga_tapp_test", &runs).unwrap();
    let size = std::fs::metadata(&path).unwrap().len();
    let seconds: f64 = flown
        .iter()
        .map(|(_, f, _, _)| f.ground_truth.last().unwrap().t_s)
        .sum();
    eprintln!(
        "{}: {size} bytes for {seconds:.0} s of flight",
        path.display()
    );
    // A few MB at most for a 60–120 s flight: at most 40 kB a flight second.
    assert!(
        (size as f64) < 40_000.0 * seconds,
        "{size} bytes for {seconds:.0} s"
    );

    if let Some(dir) = std::env::var_os("RRD_TEST_OUT") {
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::copy(&path, Path::new(&dir).join("rrd-real-flight.rrd")).unwrap();
    }
    let cli = Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/rerun");
    if !cli.exists() {
        assert!(
            std::env::var_os("PGA_TAPP_SKIP_TOOLS").is_some(),
            "{} is missing: run `bash .ci/python-tools.sh` first (the README's test command does), or set PGA_TAPP_SKIP_TOOLS=1 to skip the checks by external tools",
            cli.display()
        );
        eprintln!("SKIP `rerun rrd verify`: {} is missing", cli.display());
        return;
    }
    let out = Command::new(&cli)
        .args(["rrd", "verify"])
        .arg(&path)
        .env("RERUN_ANALYTICS", "off")
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("rerun rrd verify:\n{text}");
    assert!(out.status.success(), "{text}");
    let out = Command::new(&cli)
        .args(["rrd", "print"])
        .arg(&path)
        .env("RERUN_ANALYTICS", "off")
        .output()
        .unwrap();
    let printed = String::from_utf8_lossy(&out.stdout);
    let mut expected = rrd::world_entity_paths(&scenario, phase);
    for (name, ..) in &flown {
        expected.extend(rrd::run_entity_paths(name));
    }
    let missing: Vec<&String> = expected
        .iter()
        .filter(|p| !printed.contains(&format!(" - /{p} - ")))
        .collect();
    assert!(missing.is_empty(), "not in `rerun rrd print`: {missing:?}");
}

//! The RMSE `eval` reports equals what evo (an external tool, PyPI) computes from the MCAP that
//! `eval` writes: `evo_ape mcap OUT.mcap /ground_truth /ekf/pose`.

use std::process::Command;

use eval::ekf::EkfConfig;
use eval::experiments::{fly_and_score, write_run_files, LOCALIZABILITY_OVERRIDES};
use planner::planning::{make_plan, PlanRequest};
use planner::scenario::Scenario;
use sim::Trajectory;

use crate::tools::venv_tool;

fn evo_rmse(stdout: &str) -> Option<f64> {
    stdout.lines().find_map(|l| {
        let mut it = l.split_whitespace();
        (it.next()? == "rmse")
            .then(|| it.next()?.parse().ok())
            .flatten()
    })
}

#[test]
fn reported_rmse_equals_evo_ape_on_the_written_mcap() {
    let Some(evo_ape) = venv_tool("evo_ape") else {
        return;
    };
    let o: Vec<String> = LOCALIZABILITY_OVERRIDES
        .iter()
        .map(|s| s.to_string())
        .collect();
    let mut s = Scenario::sample_unit(&o).unwrap();
    s.ga.iterations = 200;
    let request = PlanRequest {
        max_tags: Some(30),
        phases: vec!["T3".into()],
        ..Default::default()
    };
    let plan = make_plan(&s, &request, |_, _| {}).unwrap().plan;
    let dir = tempfile::tempdir().unwrap();
    for traj in [Trajectory::Cwk, Trajectory::Spn] {
        let (flight, estimate, sc) =
            fly_and_score(&s, &plan, "T3", traj, 1, &EkfConfig::default()).unwrap();
        let stem = format!("run-{}", traj.label());
        write_run_files(dir.path(), &stem, &flight, &estimate).unwrap();
        let mcap = dir.path().join(format!("{stem}.mcap"));
        let out = Command::new(&evo_ape)
            .args(["mcap", mcap.to_str().unwrap(), "/ground_truth", "/ekf/pose"])
            .env("MPLBACKEND", "Agg")
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "evo_ape failed:\n{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let evo = evo_rmse(&stdout).unwrap_or_else(|| panic!("no rmse in evo's output:\n{stdout}"));
        eprintln!(
            "{}: eval {:.9} m, evo_ape {:.9} m",
            traj.label(),
            sc.position_rmse_m,
            evo
        );
        assert!(
            (evo - sc.position_rmse_m).abs() < 1e-6,
            "{}: evo {evo} vs eval {}",
            traj.label(),
            sc.position_rmse_m
        );
        // And the TUM files carry the same trajectory: evo_ape tum as a second route.
        let tum = Command::new(&evo_ape)
            .args([
                "tum",
                dir.path()
                    .join(format!("{stem}.ground_truth.tum"))
                    .to_str()
                    .unwrap(),
                dir.path()
                    .join(format!("{stem}.estimate.tum"))
                    .to_str()
                    .unwrap(),
            ])
            .env("MPLBACKEND", "Agg")
            .output()
            .unwrap();
        let tum_rmse =
            evo_rmse(&String::from_utf8_lossy(&tum.stdout)).expect("evo_ape tum prints an rmse");
        assert!(
            (tum_rmse - sc.position_rmse_m).abs() < 1e-6,
            "TUM route: {tum_rmse}"
        );
    }
}

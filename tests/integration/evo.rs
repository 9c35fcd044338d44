//! The RMSE `eval` reports equals what evo (an external tool, PyPI) computes from the MCAP that
//! `eval` writes: `evo_ape mcap OUT.mcap /ground_truth /ekf/pose`, for the position RMSE
//! (evo's default `trans_part`) and the rotation RMSE (`--pose_relation angle_deg`).

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

use eval::ekf::EkfConfig;
use eval::experiments::{fly_and_score, write_run_files, LOCALIZABILITY_OVERRIDES};
use eval::score::{associate, EVO_MAX_DIFF_S};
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

/// The RMSE `evo_ape mcap MCAP /ground_truth /ekf/pose EXTRA…` prints.
fn evo_ape_mcap_rmse(evo_ape: &Path, mcap: &Path, extra: &[&str]) -> f64 {
    let out = Command::new(evo_ape)
        .arg("mcap")
        .arg(mcap)
        .args(["/ground_truth", "/ekf/pose"])
        .args(extra)
        .env("MPLBACKEND", "Agg")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "evo_ape {extra:?} failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    evo_rmse(&stdout).unwrap_or_else(|| panic!("no rmse in evo's output:\n{stdout}"))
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
        let evo = evo_ape_mcap_rmse(&evo_ape, &mcap, &[]);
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
        // The rotation RMSE against evo's `angle_deg` relation: the angle of C_true⁻¹ C_est
        // (evo: the rotation vector's norm of that matrix; eval: from the quaternion). evo
        // prints 6 decimals, so 1e-6 deg is its rounding (≤ 5e-7) plus a little.
        let evo_deg = evo_ape_mcap_rmse(&evo_ape, &mcap, &["--pose_relation", "angle_deg"]);
        eprintln!(
            "{}: eval {:.9} deg, evo_ape angle_deg {:.9} deg",
            traj.label(),
            sc.rotation_rmse_deg,
            evo_deg
        );
        assert!(
            sc.rotation_rmse_deg > 0.01,
            "the rotation errors must not vanish"
        );
        assert!(
            (evo_deg - sc.rotation_rmse_deg).abs() < 1e-6,
            "{}: evo {evo_deg} deg vs eval {} deg",
            traj.label(),
            sc.rotation_rmse_deg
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

/// Runs evo's own `associate_trajectories` on each (reference, estimate) pair of stamp lists
/// and returns the pairs of indices it keeps. Each pose's x coordinate carries its index, so
/// the association is read back from the synchronized trajectories evo returns.
const EVO_ASSOCIATE_SCRIPT: &str = r#"
import json, sys
import numpy as np
from evo.core.sync import associate_trajectories
from evo.core.trajectory import PoseTrajectory3D

def trajectory(stamps):
    n = len(stamps)
    xyz = np.zeros((n, 3))
    xyz[:, 0] = np.arange(n)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return PoseTrajectory3D(positions_xyz=xyz, orientations_quat_wxyz=quat,
                            timestamps=np.array(stamps, dtype=float))

out = []
for reference, estimate in json.load(sys.stdin)["cases"]:
    try:
        ref, est = associate_trajectories(trajectory(reference), trajectory(estimate),
                                          max_diff=float(sys.argv[1]))
        out.append([[int(a), int(b)] for a, b in zip(ref.positions_xyz[:, 0],
                                                    est.positions_xyz[:, 0])])
    except Exception:  # evo raises when nothing is associated
        out.append([])
print(json.dumps(out))
"#;

/// Stamp lists on a grid of 1/256 s, so that midpoints are exact ties in floating point, with
/// duplicated stamps, gaps, ends beyond the other list, and one unsorted list.
fn association_cases() -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut state: u64 = 0x2545_f491_4f6c_dd1d;
    let mut next = move |n: u64| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state % n
    };
    let mut cases = Vec::new();
    for trial in 0..40 {
        let mut reference = Vec::new();
        let mut k: u64 = next(4);
        while k < 1024 {
            let t = k as f64 / 256.0;
            reference.push(t);
            if next(8) == 0 {
                reference.push(t); // a duplicated stamp
            }
            k += 1 + next(3) + if next(20) == 0 { 6 } else { 0 }; // gaps wider than max_diff
        }
        let mut estimate = Vec::new();
        let mut j: u64 = next(6);
        while j < 1100 {
            // Halves of the grid: exact ties between two reference neighbours two apart.
            estimate.push(j as f64 / 512.0);
            j += 5 + next(12);
        }
        if trial % 4 == 1 {
            std::mem::swap(&mut reference, &mut estimate);
        }
        if trial % 10 == 7 {
            let n = reference.len();
            reference.swap(n / 3, 2 * n / 3); // evo's linear fallback
        }
        cases.push((reference, estimate));
    }
    cases
}

#[test]
fn association_is_evos_on_ties_duplicates_gaps_and_unsorted_stamps() {
    let Some(python) = venv_tool("python") else {
        return;
    };
    let cases = association_cases();
    let input = serde_json::json!({ "cases": cases }).to_string();
    let mut child = Command::new(&python)
        .args(["-c", EVO_ASSOCIATE_SCRIPT, &EVO_MAX_DIFF_S.to_string()])
        .env("MPLBACKEND", "Agg")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "evo's association failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let evo: Vec<Vec<(usize, usize)>> = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(evo.len(), cases.len());
    let (mut pairs, mut on_duplicates) = (0, 0);
    for (i, ((reference, estimate), evo_pairs)) in cases.iter().zip(&evo).enumerate() {
        let ours = associate(reference, estimate, EVO_MAX_DIFF_S);
        assert_eq!(&ours, evo_pairs, "case {i}");
        pairs += ours.len();
        let long = if estimate.len() > reference.len() {
            estimate
        } else {
            reference
        };
        on_duplicates += ours
            .iter()
            .map(|&(r, e)| if long == reference { r } else { e })
            .filter(|&j| (j > 0 && long[j - 1] == long[j]) || long.get(j + 1) == Some(&long[j]))
            .count();
    }
    eprintln!("{pairs} pairs, {on_duplicates} on duplicated stamps, all as evo's");
    assert!(
        pairs > 3000 && on_duplicates > 100,
        "the cases must exercise the ties"
    );
}

//! The `eval` command line refuses careless input before it writes anything, and its results
//! do not depend on the thread count.

use std::path::Path;
use std::process::Command;

use planner::plan::Plan;
use planner::scenario::Scenario;
use planner::scene::Scene;
use sim::Trajectory;

fn eval(args: &[&str]) -> (bool, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_eval"))
        .args(args)
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn is_empty_or_missing(dir: &Path) -> bool {
    std::fs::read_dir(dir).map_or(true, |mut d| d.next().is_none())
}

#[test]
fn repeated_trajectories_and_absurd_seed_counts_are_refused_before_any_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("loc");
    let o = out.to_str().unwrap();
    for (args, says) in [
        (
            vec!["--trajectories", "cwk,lsa,cwk", "--out", o],
            "names cwk twice",
        ),
        (
            vec!["--seeds", "18446744073709551615", "--out", o],
            "1 to 1000",
        ),
        (vec!["--seeds", "0", "--out", o], "1 to 1000"),
        (vec!["--counts", "9,9", "--out", o], "given twice"),
        (
            vec!["--set", "flight.margin_m=4.0", "--out", o],
            "checking the CWK flight before planning",
        ),
        (
            vec!["--set", "flight.missing_tags=[1]", "--out", o],
            "fly that plan alone",
        ),
    ] {
        let (ok, stderr) = eval(&args);
        assert!(!ok, "{args:?} was accepted");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(is_empty_or_missing(&out), "{args:?} wrote into {o}");
    }
}

#[test]
fn a_bad_override_of_the_cost_or_large_experiment_leaves_no_folder() {
    let dir = tempfile::tempdir().unwrap();
    for experiment in ["cost", "large"] {
        let out = dir.path().join(experiment);
        let (ok, stderr) = eval(&[
            experiment,
            "--set",
            "ga.popsize=3",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(
            !ok && stderr.contains("override `ga.popsize=3`"),
            "{stderr}"
        );
        assert!(!out.exists(), "{experiment}: {} was created", out.display());
    }
}

#[test]
fn a_flight_is_estimated_only_against_its_own_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let s = Scenario::sample_unit(&[]).unwrap();
    let plan = Plan::every_location(&s, &Scene::build(&s));
    let flight = sim::fly::fly(&s, &plan, "T3", Trajectory::Spn, 0).unwrap();
    let mcap = dir.path().join("f.mcap");
    sim::record::write_flight(&flight, &mcap).unwrap();
    let out = dir.path().join("est");
    let large = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/large-project.toml");
    let (ok, stderr) = eval(&[
        "estimate",
        mcap.to_str().unwrap(),
        "--scenario",
        large.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(
        stderr.contains("is not the scenario this flight was made in")
            && stderr.contains("sample-unit"),
        "{stderr}"
    );
    assert!(is_empty_or_missing(&out), "outputs were written");
    // Its own scenario (the embedded one) gives the estimate, its files and a Rerun log.
    let (ok, stderr) = eval(&[
        "estimate",
        mcap.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    for f in [
        "f.estimated.mcap",
        "f.estimated.estimate.tum",
        "f.estimated.ground_truth.tum",
        "f.rrd",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
}

/// `estimate` refuses, before it reads anything, outputs that would replace its inputs, and
/// writes its files all or none.
#[test]
fn estimate_neither_overwrites_its_inputs_nor_leaves_some_of_its_files() {
    let dir = tempfile::tempdir().unwrap();
    let s = Scenario::sample_unit(&[]).unwrap();
    let plan = Plan::every_location(&s, &Scene::build(&s));
    let flight = sim::fly::fly(&s, &plan, "T3", Trajectory::Cwk, 0).unwrap();
    // A flight whose name is that of its own Rerun log.
    let named_rrd = dir.path().join("f.rrd");
    sim::record::write_flight(&flight, &named_rrd).unwrap();
    let before = std::fs::read(&named_rrd).unwrap();
    let (ok, stderr) = eval(&["estimate", named_rrd.to_str().unwrap()]);
    assert!(!ok, "accepted");
    assert!(
        stderr.contains("is the flight") && stderr.contains("overwrite"),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read(&named_rrd).unwrap(),
        before,
        "the flight changed"
    );

    // An output that cannot be written (a folder in the Rerun log's place): none is written.
    let mcap = dir.path().join("g.mcap");
    sim::record::write_flight(&flight, &mcap).unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir_all(out.join("g.rrd")).unwrap();
    let (ok, stderr) = eval(&[
        "estimate",
        mcap.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok && stderr.contains("g.rrd"), "{stderr}");
    let names: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["g.rrd"], "files were left");

    // `--out` naming a file, not a folder.
    let (ok, stderr) = eval(&[
        "estimate",
        mcap.to_str().unwrap(),
        "--out",
        named_rrd.to_str().unwrap(),
    ]);
    assert!(!ok && stderr.contains("is a file"), "{stderr}");
}

#[test]
fn the_localizability_experiment_gives_the_same_bytes_on_one_thread_and_on_two() {
    let dir = tempfile::tempdir().unwrap();
    let run = |threads: &str| {
        let out = dir.path().join(format!("threads-{threads}"));
        let o = Command::new(env!("CARGO_BIN_EXE_eval"))
            .args(["--quiet", "--seeds", "2", "--counts", "6,12"])
            .args(["--trajectories", "spn,cwk", "--set", "ga.iterations=150"])
            .arg("--out")
            .arg(&out)
            .env("RAYON_NUM_THREADS", threads)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out
    };
    let (one, two) = (run("1"), run("2"));
    let mut files = vec![
        "table.json".to_string(),
        "table.csv".into(),
        "table.md".into(),
        "runs.json".into(),
    ];
    for sub in ["plans", "flights"] {
        let mut names: Vec<String> = std::fs::read_dir(one.join(sub))
            .unwrap()
            .map(|e| format!("{sub}/{}", e.unwrap().file_name().to_string_lossy()))
            .filter(|n| n.ends_with(".json") || n.ends_with(".tum"))
            .collect();
        names.sort();
        files.extend(names);
    }
    // 11 plans (the four metrics and random at two counts, the bound), and the first seed's
    // two TUM files for each plan and trajectory.
    assert_eq!(files.len(), 4 + 11 + 11 * 2 * 2, "{files:?}");
    for f in &files {
        let (a, b) = (
            std::fs::read(one.join(f)).unwrap(),
            std::fs::read(two.join(f)).unwrap(),
        );
        assert!(!a.is_empty(), "{f} is empty");
        assert!(a == b, "{f} differs between 1 and 2 threads");
    }
}

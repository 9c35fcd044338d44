//! The `planner` binary: bad scenarios are refused with a clear message, a non-zero exit and
//! no plan or schedule file; a good one writes both, and they agree; the same seed writes the
//! same bytes whatever the thread count.

use std::path::Path;
use std::process::Command;

const GOOD: &str = planner::scenario::SAMPLE_UNIT_TOML;

/// Runs `planner plan` on `scenario_text` with `--out DIR/plan.json --schedule
/// DIR/schedule.csv`: whether it succeeded, its stderr, and whether it wrote any file.
fn plan(dir: &Path, scenario_text: &str, extra: &[&str]) -> (bool, String, bool) {
    let scenario = dir.join("scenario.toml");
    std::fs::write(&scenario, scenario_text).unwrap();
    let out = dir.join("plan.json");
    let schedule = dir.join("schedule.csv");
    let _ = std::fs::remove_file(&out);
    let _ = std::fs::remove_file(&schedule);
    let o = Command::new(env!("CARGO_BIN_EXE_planner"))
        .args([
            "plan",
            scenario.to_str().unwrap(),
            "--quiet",
            "--out",
            out.to_str().unwrap(),
            "--schedule",
            schedule.to_str().unwrap(),
            "--set",
            "ga.iterations=20",
        ])
        .args(extra)
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).to_string(),
        out.exists() || schedule.exists(),
    )
}

/// Each bad scenario with the words its message must contain.
fn bad_scenarios() -> Vec<(&'static str, String, Vec<&'static str>)> {
    let roi_block =
        "[[roi]]\nid = \"LIVING\"\npolygon = [[0.5, 0.5], [5.0, 0.5], [5.0, 7.5], [0.5, 7.5]]";
    vec![
        (
            "syntax error",
            GOOD.replacen("[project]", "[project", 1),
            vec!["line", "column"],
        ),
        (
            "unknown key",
            GOOD.replacen("cell_m = 0.5", "cell_size = 0.5", 1),
            vec!["unknown field", "cell_size", "line"],
        ),
        (
            "self-crossing polygon",
            GOOD.replacen(
                "footprint = [[2.6, 4.0], [3.0, 4.0], [3.0, 4.4], [2.6, 4.4]]",
                "footprint = [[2.6, 4.0], [3.0, 4.4], [3.0, 4.0], [2.6, 4.4]]",
                1,
            ),
            vec!["C1", "crosses itself"],
        ),
        (
            "ROI outside the building",
            GOOD.replacen(
                roi_block,
                &roi_block.replace("[0.5, 7.5]]", "[0.5, 17.5]]"),
                1,
            ),
            vec!["LIVING", "outside the building"],
        ),
        (
            "unknown phase name",
            GOOD.replacen("built = \"T3\"", "built = \"T9\"", 1),
            vec!["P-R1", "T9", "T1, T2, T3"],
        ),
        (
            "negative size",
            GOOD.replacen("sizes_m = [0.165]", "sizes_m = [-0.165]", 1),
            vec!["sizes_m", "positive"],
        ),
        (
            "empty tag sizes",
            GOOD.replacen("sizes_m = [0.165]", "sizes_m = []", 1),
            vec!["sizes_m is empty"],
        ),
        (
            "more tag sizes than supported",
            GOOD.replacen(
                "sizes_m = [0.165]",
                &format!("sizes_m = [{}]", vec!["0.165"; 16].join(", ")),
                1,
            ),
            vec!["sizes_m has 16 entries", "at most 15"],
        ),
        (
            "no option visible from any cell",
            GOOD.replacen("sizes_m = [0.165]", "sizes_m = [0.004]", 1),
            vec!["no tag placement option is detectable"],
        ),
        (
            "wrong type",
            GOOD.replacen("max_per_phase = 32", "max_per_phase = \"many\"", 1),
            vec!["max_per_phase", "line"],
        ),
        (
            "accessibility count",
            GOOD.replacen("accessibility = [1.0]", "accessibility = [1.0, 0.5]", 1),
            vec!["accessibility", "one α per size"],
        ),
        (
            "removed before built",
            GOOD.replacen("built = \"T3\"", "built = \"T3\"\nremoved = \"T2\"", 1),
            vec!["P-R1", "removed"],
        ),
        (
            "no phase",
            GOOD.replace("[[phase]]", "[[unused]]"),
            vec!["unknown field"],
        ),
        (
            "an element id with a slash",
            GOOD.replacen("id = \"C1\"", "id = \"C/1\"", 1),
            vec!["element id `C/1`", "without `/`"],
        ),
        (
            "a phase without any ROI",
            GOOD.replace(
                "importance = 1.0\n",
                "importance = 1.0\nphases = [\"T1\"]\n",
            ),
            vec![
                "phase T2 has no region of interest",
                "add T2 to an ROI's phases",
            ],
        ),
        (
            "a z-range of three numbers",
            GOOD.replacen("z = [0.0, 3.0]", "z = [0.0, 3.0, 7.0]", 1),
            vec!["line", "invalid length 3, expected exactly 2 numbers"],
        ),
        (
            "a height given twice",
            GOOD.replacen("heights_m = [1.5]", "heights_m = [1.5, 1.5]", 1),
            vec!["heights_m gives 1.5 twice", "give each once"],
        ),
        (
            "cells too small to plan",
            GOOD.replacen("cell_m = 0.5", "cell_m = 0.00001", 1),
            vec!["cell_m", "grid cells", "use larger cells"],
        ),
        (
            "a camera pitch that is not a number",
            format!("{GOOD}\n[uav]\ncamera_tilt_deg = nan\n"),
            vec!["camera_tilt_deg", "between -90 and 90"],
        ),
        (
            "endless mutation",
            format!("{GOOD}\n[ga]\nmutation_genes = inf\n"),
            vec!["mutation_genes", "[0, 10000]"],
        ),
        (
            "tag ids beyond tag36h11",
            GOOD.replacen(
                "heights_m = [1.5]",
                "heights_m = [1.5]\nfirst_tag_id = 580",
                1,
            ),
            vec!["first_tag_id", "tag36h11 has ids 0-586", "at most"],
        ),
        (
            "a no-fly zone off the site",
            format!(
                "{GOOD}\n[[no_fly]]\nid = \"FAR\"\npolygon = [[50.0, 50.0], [51.0, 50.0], [51.0, 51.0]]\n"
            ),
            vec!["no-fly zone `FAR` lies wholly outside the building", "move it over"],
        ),
        // `[flight]` is checked with the rest, so that no plan is made for a flight its
        // numbers already rule out.
        (
            "a negative hover",
            format!("{GOOD}\n[flight]\nhover_s = -1.0\n"),
            vec!["[flight] hover_s = -1", "≥ 0 seconds"],
        ),
        (
            "a waypoint that is not a number",
            format!("{GOOD}\n[flight]\nwaypoints = [[1.0, 1.0], [nan, 2.0]]\n"),
            vec!["[flight] waypoints entry 2", "finite coordinates"],
        ),
        (
            "odometry that shrinks every speed to nothing",
            format!("{GOOD}\n[uav]\nodometry_scale_error = -1.0\n"),
            vec!["odometry_scale_error = -1", "> -1"],
        ),
        (
            "a population of the fittest pair alone, with no children",
            format!("{GOOD}\n[ga]\npopulation = 2\n"),
            vec!["population = 2", "at least 3"],
        ),
        (
            "a principal point outside the image",
            format!("{GOOD}\n[uav]\ncu_px = -5000.0\n"),
            vec!["cu_px = -5000", "must lie in the image"],
        ),
        (
            "a corner noise whose information overflows",
            format!("{GOOD}\n[uav]\nsigma_px = 1e-200\n"),
            vec!["sigma_px", "0.001 to 1000"],
        ),
        (
            "a body of no size",
            format!("{GOOD}\n[uav]\nbody_size_m = [nan, 0.38, 0.09]\n"),
            vec!["body_size_m", "each positive"],
        ),
        (
            "an altitude given twice",
            GOOD.replacen("altitudes_m = [1.5]", "altitudes_m = [1.5, 1.5]", 1),
            vec!["altitudes_m gives 1.5 twice"],
        ),
        (
            "yaw steps that leave a gap",
            GOOD.replacen("yaw_step_deg = 20", "yaw_step_deg = 7", 1),
            vec!["yaw_step_deg = 7", "divide 360"],
        ),
        (
            "an ROI in no phase",
            GOOD.replacen("importance = 1.0\n", "importance = 1.0\nphases = []\n", 1),
            vec!["phases = []", "leave `phases` out"],
        ),
        (
            "an ROI that outweighs everything by 300 orders of magnitude",
            GOOD.replacen("importance = 1.0", "importance = 1e308", 1),
            vec!["importance", "at most 1e6"],
        ),
        (
            "a partition drawn as a line, its corners given twice",
            GOOD.replacen(
                "[[5.0, 6.1], [5.1, 6.1], [5.1, 8.0], [5.0, 8.0]]",
                "[[5.0, 6.1], [5.0, 6.1], [5.0, 8.0], [5.0, 8.0]]",
                1,
            ),
            vec!["P-R1", "repeats vertex 1 (5, 6.1) as vertex 2", "give each corner once"],
        ),
        (
            "an installation height above every element",
            GOOD.replacen("heights_m = [1.5]", "heights_m = [10.0]", 1),
            vec!["no tag placement spot", "heights inside the elements' z-ranges"],
        ),
        (
            "an ROI between the grid's cell centres",
            GOOD.replacen(
                roi_block,
                &format!("[[roi]]\nid = \"NOOK\"\npolygon = [[1.05, 1.05], [1.2, 1.05], [1.2, 1.2], [1.05, 1.2]]\nimportance = 1.0\n\n{roi_block}"),
                1,
            ),
            vec!["ROI `NOOK` holds no navigable cell in phase T1", "enlarge it"],
        ),
        (
            "a flight over the roof",
            format!("{GOOD}\n[flight]\naltitude_m = 50.0\n"),
            vec!["[flight] altitude_m = 50 m", "fly over the building"],
        ),
        (
            "a lookup table too large to hold",
            GOOD.replacen("cell_m = 0.5", "cell_m = 0.02", 1),
            vec!["query poses", "larger cells"],
        ),
    ]
}

#[test]
fn bad_scenarios_are_refused_with_a_clear_message_and_no_output_file() {
    let dir = tempfile::tempdir().unwrap();
    let cases = bad_scenarios();
    assert!(cases.len() >= 8);
    for (what, text, words) in cases {
        assert_ne!(text, GOOD, "{what}: the test did not change the scenario");
        let (ok, stderr, wrote) = plan(dir.path(), &text, &[]);
        assert!(!ok, "{what}: accepted");
        assert!(!wrote, "{what}: a plan or schedule file was written");
        for w in words {
            assert!(stderr.contains(w), "{what}: message lacks `{w}`:\n{stderr}");
        }
        assert!(
            stderr.contains("scenario.toml"),
            "{what}: message does not name the file:\n{stderr}"
        );
    }
}

/// A population whose members could not be held is refused before the GA starts (it ran for
/// minutes and then failed to allocate), where the linear metrics, which keep no per-pose
/// values, take it.
#[test]
fn a_population_too_large_for_memory_is_refused_before_the_ga() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!("{GOOD}\n[ga]\npopulation = 100000\niterations = 1\n");
    let (ok, stderr, wrote) = plan(dir.path(), &text, &["--metric", "logdet"]);
    assert!(!ok && !wrote);
    assert!(
        stderr.contains("[ga] population = 100000 with logdet")
            && stderr.contains("lower [ga] population"),
        "{stderr}"
    );
    let text = format!("{GOOD}\n[ga]\npopulation = 200\niterations = 1\n");
    let (ok, stderr, wrote) = plan(dir.path(), &text, &["--metric", "logdet"]);
    assert!(ok && wrote, "{stderr}");
}

#[test]
fn unknown_phase_on_the_command_line_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (ok, stderr, wrote) = plan(dir.path(), GOOD, &["--phase", "T7"]);
    assert!(!ok && !wrote);
    assert!(
        stderr.contains("T7") && stderr.contains("T1, T2, T3"),
        "{stderr}"
    );
    // Phases with a gap, under the installation cost: T2's tags would be counted as if T1's
    // stood straight into T3. Without the cost each phase is planned on its own and it plans.
    let (ok, stderr, wrote) = plan(dir.path(), GOOD, &["--phase", "T3", "--phase", "T1"]);
    assert!(!ok && !wrote);
    assert!(
        stderr.contains("--phase T1, T3")
            && stderr.contains("plan T2 too")
            && stderr.contains("--no-cost"),
        "{stderr}"
    );
    let (ok, stderr, wrote) = plan(
        dir.path(),
        GOOD,
        &[
            "--phase",
            "T1",
            "--phase",
            "T3",
            "--no-cost",
            "--optimizer",
            "greedy",
        ],
    );
    assert!(ok && wrote, "{stderr}");
}

/// The good scenario writes a plan and a schedule whose rows are, per phase, the plan's tags
/// (placed, replaced or kept) and its removals.
#[test]
fn the_good_scenario_plans_and_schedules() {
    let dir = tempfile::tempdir().unwrap();
    let (ok, stderr, _) = plan(dir.path(), GOOD, &["--optimizer", "random"]);
    assert!(ok, "{stderr}");
    let plan = planner::plan::Plan::load(&dir.path().join("plan.json")).unwrap();
    let mut rows = csv::Reader::from_path(dir.path().join("schedule.csv")).unwrap();
    assert_eq!(
        rows.headers().unwrap(),
        vec![
            "phase", "action", "reason", "tag_id", "size_m", "location", "x_m", "y_m", "z_m",
            "normal_x", "normal_y"
        ]
    );
    let rows: Vec<csv::StringRecord> = rows.records().map(|r| r.unwrap()).collect();
    let mut removals = 0;
    for p in &plan.phases {
        let mut standing: Vec<(u32, String)> = rows
            .iter()
            .filter(|r| &r[0] == p.name.as_str() && &r[1] != "remove")
            .map(|r| (r[3].parse().unwrap(), r[5].to_string()))
            .collect();
        let mut tags: Vec<(u32, String)> = p
            .tags
            .iter()
            .map(|t| (t.tag_id, t.location.clone()))
            .collect();
        standing.sort();
        tags.sort();
        assert_eq!(standing, tags, "phase {}", p.name);
        let removed = rows
            .iter()
            .filter(|r| &r[0] == p.name.as_str() && &r[1] == "remove")
            .count();
        assert_eq!(removed, p.removals, "phase {}", p.name);
        removals += removed;
    }
    assert_eq!(removals, plan.cost.removals);
    assert!(
        removals > 0,
        "a random plan should change some tags between phases"
    );
}

#[test]
fn same_seed_same_bytes_with_one_or_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("s.toml");
    std::fs::write(&scenario, GOOD).unwrap();
    let mut files = Vec::new();
    // (greedy evaluates its gains in parallel; with mineig it refreshes many a step)
    for (threads, metric, optimizer) in [
        ("1", "logdet", "ga"),
        ("2", "logdet", "ga"),
        ("1", "trace", "ga"),
        ("2", "trace", "ga"),
        ("1", "mineig", "greedy"),
        ("2", "mineig", "greedy"),
    ] {
        let out = dir
            .path()
            .join(format!("plan-{metric}-{optimizer}-{threads}.json"));
        let o = Command::new(env!("CARGO_BIN_EXE_planner"))
            .env("RAYON_NUM_THREADS", threads)
            .args([
                "plan",
                scenario.to_str().unwrap(),
                "--quiet",
                "--metric",
                metric,
                "--optimizer",
                optimizer,
                "--seed",
                "42",
                "--set",
                "ga.iterations=150",
            ])
            .args(["--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        files.push(std::fs::read(&out).unwrap());
    }
    assert_eq!(
        files[0], files[1],
        "logdet plan differs between 1 and 2 threads"
    );
    assert_eq!(
        files[2], files[3],
        "trace plan differs between 1 and 2 threads"
    );
    assert_eq!(
        files[4], files[5],
        "mineig greedy plan differs between 1 and 2 threads"
    );
    assert_ne!(files[0], files[2]);
    let plan: planner::plan::Plan = serde_json::from_slice(&files[0]).unwrap();
    assert_eq!(plan.parameters.seed, 42);
    assert_eq!(plan.fitness_trace.len(), 151);
    assert!(
        plan.fitness_trace.windows(2).all(|w| w[1] >= w[0]),
        "the best fitness never decreases"
    );
}

/// An output that names the scenario, or two outputs that name one file, are refused before
/// any work, and the scenario is left as it was.
#[test]
fn outputs_that_would_overwrite_an_input_or_each_other_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("scenario.toml");
    std::fs::write(&scenario, GOOD).unwrap();
    let same = dir.path().join("same.csv");
    let through_dots = dir.path().join(".").join("same.csv");
    // Through a folder that does not exist yet (the writer would create it, then `..` leads
    // back), for the scenario and for the other output.
    let through_new = dir.path().join("new").join("..").join("scenario.toml");
    let same_through_new = dir.path().join("new").join("..").join("same.csv");
    let folder = dir.path().to_str().unwrap();
    for (args, says) in [
        (vec!["--out", scenario.to_str().unwrap()], "--out"),
        (vec!["--out", folder], "is a folder"),
        (vec!["--out", through_new.to_str().unwrap()], "--out"),
        (
            vec![
                "--out",
                same.to_str().unwrap(),
                "--schedule",
                same_through_new.to_str().unwrap(),
            ],
            "--schedule and --out both name",
        ),
        (
            vec![
                "--out",
                same.to_str().unwrap(),
                "--schedule",
                through_dots.to_str().unwrap(),
            ],
            "--schedule and --out both name",
        ),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_planner"))
            .args(["plan", scenario.to_str().unwrap(), "--quiet"])
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?}");
        assert!(stderr.contains(says) && stderr.contains("give"), "{stderr}");
        assert_eq!(std::fs::read_to_string(&scenario).unwrap(), GOOD);
        assert!(!same.exists());
        assert!(!dir.path().join("new").exists(), "{args:?} made a folder");
    }
}

/// A schedule that cannot be written leaves the plan file as it was (absent, or the old one):
/// both files or neither.
#[test]
fn a_schedule_that_cannot_be_written_leaves_no_plan() {
    let dir = tempfile::tempdir().unwrap();
    // A schedule path under a regular file cannot be created, whoever runs the test.
    let blocker = dir.path().join("not-a-folder");
    std::fs::write(&blocker, "x").unwrap();
    let schedule = blocker.join("schedule.csv");
    for old in [None, Some("an older plan")] {
        let out = dir.path().join("plan.json");
        if let Some(text) = old {
            std::fs::write(&out, text).unwrap();
        }
        let o = Command::new(env!("CARGO_BIN_EXE_planner"))
            .args(["plan", "--quiet", "--optimizer", "random", "--out"])
            .arg(&out)
            .arg("--schedule")
            .arg(&schedule)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success());
        assert!(
            stderr.contains("the schedule") && stderr.contains("neither was written"),
            "{stderr}"
        );
        match old {
            None => assert!(!out.exists(), "the plan was left behind"),
            Some(text) => assert_eq!(std::fs::read_to_string(&out).unwrap(), text),
        }
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(
            left.len(),
            1 + old.is_some() as usize,
            "temporary files left"
        );
    }
}

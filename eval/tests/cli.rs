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
        (
            vec!["--update-iterations", "0", "--out", o],
            "give 1 (the plain EKF update) to 100",
        ),
        (
            vec!["--update-iterations", "101", "--out", o],
            "give 1 (the plain EKF update) to 100",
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

/// Every file under `dir`, relative to it, sorted.
fn files_under(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let path = e.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let rel = path.strip_prefix(dir).unwrap();
                out.push(rel.to_string_lossy().into_owned());
            }
        }
    }
    out.sort();
    out
}

/// Runs `eval ARGS --out DIR` with `RAYON_NUM_THREADS=threads`.
fn run_on_threads(args: &[&str], out: &Path, threads: &str) {
    let o = Command::new(env!("CARGO_BIN_EXE_eval"))
        .args(args)
        .arg("--out")
        .arg(out)
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The same files in both folders, byte for byte, but the Rerun logs (whose row and chunk
/// ids come from the clock: `tests/integration/tools.rs` compares their data with `rerun rrd
/// compare`); returns their names.
fn assert_same_files(one: &Path, two: &Path) -> Vec<String> {
    let files = files_under(one);
    assert_eq!(files, files_under(two), "different files were written");
    let compared: Vec<String> = files.into_iter().filter(|f| !f.ends_with(".rrd")).collect();
    for f in &compared {
        let (a, b) = (
            std::fs::read(one.join(f)).unwrap(),
            std::fs::read(two.join(f)).unwrap(),
        );
        assert!(!a.is_empty(), "{f} is empty");
        assert!(a == b, "{f} differs between 1 and 2 threads");
    }
    compared
}

#[test]
fn the_localizability_experiment_gives_the_same_bytes_on_one_thread_and_on_two() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "--quiet",
        "--seeds",
        "2",
        "--counts",
        "6,12",
        "--trajectories",
        "spn,cwk",
        "--set",
        "ga.iterations=150",
    ];
    let (one, two) = (dir.path().join("one"), dir.path().join("two"));
    run_on_threads(&args, &one, "1");
    run_on_threads(&args, &two, "2");
    let files = assert_same_files(&one, &two);
    let count = |pred: &dyn Fn(&str) -> bool| files.iter().filter(|f| pred(f)).count();
    // 11 plans (the four metrics and random at two counts, the bound); the first seed's flight
    // (MCAP) and its two TUM files for each plan and trajectory; the figures.
    assert_eq!(
        count(&|f| f.starts_with("plans/") && f.ends_with(".json")),
        11,
        "{files:?}"
    );
    assert_eq!(count(&|f| f.ends_with(".mcap")), 11 * 2, "{files:?}");
    assert_eq!(count(&|f| f.ends_with(".tum")), 11 * 2 * 2, "{files:?}");
    assert!(
        count(&|f| f.starts_with("figures/") && f.ends_with(".svg")) >= 2,
        "{files:?}"
    );
    for f in ["table.json", "table.csv", "table.md", "runs.json"] {
        assert!(files.iter().any(|g| g == f), "{f} missing: {files:?}");
    }
    table_summarizes_its_runs(&one);
}

/// `--update-iterations 1` runs the paper's plain EKF update instead of the iterated one: the
/// same plans, other estimates, and the table says which filter ran.
#[test]
fn the_filter_option_picks_the_update_and_the_outputs_name_it() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "--quiet",
        "--seeds",
        "1",
        "--counts",
        "6",
        "--trajectories",
        "cwk",
        "--set",
        "ga.iterations=150",
    ];
    let (iterated, plain) = (dir.path().join("iterated"), dir.path().join("plain"));
    run_on_threads(&args, &iterated, "2");
    let mut plain_args = args.to_vec();
    plain_args.extend(["--update-iterations", "1"]);
    run_on_threads(&plain_args, &plain, "2");
    let read = |d: &Path, f: &str| std::fs::read_to_string(d.join(f)).unwrap();
    assert!(
        read(&iterated, "table.md")
            .contains("estimated by the iterated EKF (at most 10 linearizations a tag)"),
        "{}",
        read(&iterated, "table.md")
    );
    assert!(
        read(&plain, "table.md").contains("estimated by the plain EKF update"),
        "{}",
        read(&plain, "table.md")
    );
    for f in files_under(&iterated)
        .iter()
        .filter(|f| f.starts_with("plans/"))
    {
        assert_eq!(
            read(&iterated, f),
            read(&plain, f),
            "{f}: the filter changed a plan"
        );
    }
    let runs = |d: &Path| -> Vec<eval::experiments::RunRecord> {
        serde_json::from_str(&read(d, "runs.json")).unwrap()
    };
    let (a, b) = (runs(&iterated), runs(&plain));
    assert_eq!(a.len(), b.len());
    assert!(
        a.iter()
            .zip(&b)
            .any(|(x, y)| x.score.position_rmse_m != y.score.position_rmse_m),
        "the two filters gave the same estimates"
    );
}

/// Every cell of `table.json` recomputed here from `runs.json`: the mean and sample standard
/// deviation over the seeds of the runs of its trajectory, row and budget (the bound: the
/// runs of `all`), in cm; and the tags each row's plan placed.
fn table_summarizes_its_runs(out: &Path) {
    let read = |f: &str| std::fs::read_to_string(out.join(f)).unwrap();
    let table: eval::tables::LocalizabilityTable =
        serde_json::from_str(&read("table.json")).unwrap();
    let runs: Vec<eval::experiments::RunRecord> = serde_json::from_str(&read("runs.json")).unwrap();
    let stats = |rmse_m: &[f64]| -> (f64, f64, usize) {
        let n = rmse_m.len() as f64;
        let mean = rmse_m.iter().sum::<f64>() / n;
        let ss: f64 = rmse_m.iter().map(|v| (v - mean) * (v - mean)).sum();
        (100.0 * mean, 100.0 * (ss / (n - 1.0)).sqrt(), rmse_m.len())
    };
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(1.0);
    assert_eq!(table.blocks.len(), 2);
    let mut checked = 0;
    for block in &table.blocks {
        let of = |row: &str, budget: Option<usize>| -> Vec<f64> {
            runs.iter()
                .filter(|r| r.trajectory == block.trajectory && r.row == row)
                .filter(|r| budget.is_none_or(|b| r.max_tags == b))
                .map(|r| r.score.position_rmse_m)
                .collect()
        };
        let bound = stats(&of("all", None));
        assert!(
            close(block.bound.mean_cm, bound.0)
                && close(block.bound.std_cm, bound.1)
                && block.bound.n == 2,
            "{:?} bound {:?} against {bound:?}",
            block.trajectory,
            block.bound
        );
        assert_eq!(block.rows.len(), 5, "four metrics and random");
        for row in &block.rows {
            for (k, &budget) in table.counts.iter().enumerate() {
                let rmse = of(&row.label, Some(budget));
                let want = stats(&rmse);
                let cell = row.cells[k];
                assert_eq!(want.2, 2, "{} at {budget}: one run a seed", row.label);
                assert!(
                    close(cell.mean_cm, want.0) && close(cell.std_cm, want.1),
                    "{:?} {} at {budget}: {cell:?} against {want:?}",
                    block.trajectory,
                    row.label
                );
                let placed = runs
                    .iter()
                    .find(|r| r.row == row.label && r.max_tags == budget)
                    .unwrap()
                    .tags;
                assert_eq!(row.tags[k], placed, "{} at {budget}", row.label);
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 2 * 5 * 2);
    // The trajectories differ, so a table that mixed them up would not pass the above.
    let cell = |b: usize| table.blocks[b].rows[0].cells[0].mean_cm;
    assert!(cell(0) != cell(1), "two trajectories with equal cells");
}

/// The number after `label` in `text` (e.g. "total **" → 32).
fn number_after(text: &str, label: &str) -> usize {
    let at = text
        .find(label)
        .unwrap_or_else(|| panic!("no {label:?} in:\n{text}"))
        + label.len();
    let digits: String = text[at..]
        .chars()
        .take_while(|c| c.is_ascii_digit())
        .collect();
    digits
        .parse()
        .unwrap_or_else(|_| panic!("no number after {label:?} in:\n{text}"))
}

#[test]
fn the_cost_and_large_reports_tell_their_own_setting_and_plans_on_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    // Overrides the reports must show: a budget and GA other than the experiments' own.
    let sets = [
        "--set",
        "tags.max_per_phase=10",
        "--set",
        "ga.iterations=120",
    ];
    for (experiment, report) in [("cost", "table3.md"), ("large", "report.md")] {
        let args: Vec<&str> = [experiment, "--quiet"]
            .iter()
            .chain(&sets)
            .copied()
            .collect();
        let (one, two) = (
            dir.path().join(format!("{experiment}-1")),
            dir.path().join(format!("{experiment}-2")),
        );
        run_on_threads(&args, &one, "1");
        run_on_threads(&args, &two, "2");
        let files = assert_same_files(&one, &two);
        assert!(files.iter().any(|f| f.starts_with("figures/")), "{files:?}");
        let text = std::fs::read_to_string(one.join(report)).unwrap();
        assert!(text.contains("at most 10 tags a phase"), "{text}");
        assert!(text.contains("× 120 iterations"), "{text}");
        let plans: Vec<String> = files
            .iter()
            .filter(|f| f.ends_with(".json"))
            .cloned()
            .collect();
        assert_eq!(
            plans.len(),
            if experiment == "cost" { 2 } else { 1 },
            "{plans:?}"
        );
        for f in &plans {
            let plan = Plan::load(&one.join(f)).unwrap();
            for p in &plan.phases {
                assert!(p.tags.len() <= 10, "{f} {}: {} tags", p.name, p.tags.len());
            }
            let placed: usize = plan.cost.placements_by_size.iter().sum();
            let removed = plan.cost.removals;
            // Placements and removals counted again from the tags, phase to phase.
            let mut before = std::collections::BTreeMap::new();
            let (mut placements, mut removals) = (0, 0);
            for p in &plan.phases {
                let now: std::collections::BTreeMap<_, _> = p
                    .tags
                    .iter()
                    .map(|t| (t.location.clone(), t.size_m.to_bits()))
                    .collect();
                placements += now
                    .iter()
                    .filter(|(l, s)| before.get(*l) != Some(*s))
                    .count();
                // A size change is a removal and a placement (Eq. 18, `planner::cost`).
                removals += before
                    .iter()
                    .filter(|(l, s)| now.get(*l) != Some(*s))
                    .count();
                before = now;
            }
            assert_eq!((placed, removed), (placements, removals), "{f}");
            if experiment == "large" {
                assert_eq!(number_after(&text, "Project: **"), placed, "{text}");
                let options: usize = plan.phases.iter().map(|p| p.options).sum();
                assert_eq!(
                    number_after(&text, " placements** over "),
                    options,
                    "{text}"
                );
                assert_eq!(number_after(&text, "options), "), removed, "{text}");
            }
        }
        if experiment == "cost" {
            let with = Plan::load(&one.join("plan-with-cost.json")).unwrap();
            let without = Plan::load(&one.join("plan-without-cost.json")).unwrap();
            let total = |p: &Plan| p.cost.placements_by_size.iter().sum::<usize>();
            let row = format!(
                "| n_plc by size (total) | {:?} ({}) | {:?} ({}) |",
                with.cost.placements_by_size,
                total(&with),
                without.cost.placements_by_size,
                total(&without)
            );
            assert!(text.contains(&row), "{row} not in:\n{text}");
            assert!(
                text.contains(&format!(
                    "| n_rmv | {} | {} |",
                    with.cost.removals, without.cost.removals
                )),
                "{text}"
            );
        }
    }
}

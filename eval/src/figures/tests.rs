//! Tests of the figures: well-formed SVG, items counted by colour, refused inputs.

use super::floor::*;
use super::*;
use crate::tables::{RmseCell, RmseRow, TrajectoryBlock};
use planner::plan::{CellUtility, PlannedTag};

/// A small XML well-formedness check: balanced tags, quoted attributes, escaped text.
fn assert_well_formed(svg: &str) {
    assert!(svg.starts_with("<svg"), "does not start with <svg");
    assert!(
        svg.trim_end().ends_with("</svg>"),
        "does not end with </svg>"
    );
    let mut stack: Vec<String> = Vec::new();
    let mut rest = svg;
    while let Some(lt) = rest.find('<') {
        let text = &rest[..lt];
        assert!(!text.contains('>'), "stray > in text {text:?}");
        check_entities(text);
        let gt = rest[lt..].find('>').map(|g| lt + g).expect("unclosed tag");
        let tag = &rest[lt + 1..gt];
        assert_eq!(
            tag.matches('"').count() % 2,
            0,
            "unbalanced quotes in <{tag}>"
        );
        if let Some(name) = tag.strip_prefix('/') {
            let open = stack
                .pop()
                .unwrap_or_else(|| panic!("</{name}> closes nothing"));
            assert_eq!(open, name.trim(), "</{name}> closes <{open}>");
        } else if !tag.starts_with('?') && !tag.starts_with('!') {
            let name: String = tag
                .chars()
                .take_while(|c| !c.is_whitespace() && *c != '/')
                .collect();
            assert!(
                !name.is_empty()
                    && name
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == ':'),
                "bad tag name in <{tag}>"
            );
            // attribute values: name="value" pairs
            let attrs = &tag[name.len()..].trim_end_matches('/');
            let mut parts = attrs.split('"');
            while let Some(key) = parts.next() {
                let key = key.trim();
                if key.is_empty() {
                    break;
                }
                assert!(
                    key.ends_with('='),
                    "attribute without value in <{tag}>: {key:?}"
                );
                let value = parts.next().expect("attribute value");
                assert!(!value.contains('<'), "< in attribute");
                check_entities(value);
            }
            if !tag.ends_with('/') {
                stack.push(name);
            }
        }
        rest = &rest[gt + 1..];
        if stack.is_empty() {
            assert!(rest.trim().is_empty(), "content after the root element");
        }
    }
    assert!(stack.is_empty(), "unclosed elements {stack:?}");
}

fn check_entities(s: &str) {
    for (i, _) in s.match_indices('&') {
        let tail = &s[i..];
        assert!(
            ["&lt;", "&gt;", "&amp;", "&quot;", "&apos;"]
                .iter()
                .any(|e| tail.starts_with(e)),
            "unescaped & in {s:?}"
        );
    }
}

fn hex(c: RGBColor) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

/// Elements `<name … attr="value" …/>` whose attribute has that value.
fn count_elements(svg: &str, name: &str, attr: &str, value: &str) -> usize {
    svg.split('<')
        .filter(|t| {
            t.starts_with(&format!("{name} ")) && t.contains(&format!("{attr}=\"{value}\""))
        })
        .count()
}

/// The scene of `s` and its plan view, written to a temporary file and read back.
fn written_plan_view(s: &Scenario) -> (Scene, String) {
    let dir = tempfile::tempdir().unwrap();
    let scene = Scene::build(s);
    let path = dir.path().join("plan.svg");
    plan_view_svg(&path, s, &scene).unwrap();
    (scene, read(&path))
}

fn read(path: &Path) -> String {
    let s = std::fs::read_to_string(path).unwrap();
    assert_well_formed(&s);
    s
}

/// A path whose parent is a regular file: no directory can be made there.
fn bad_path(dir: &Path) -> PathBuf {
    let file = dir.join("not-a-dir");
    std::fs::write(&file, b"x").unwrap();
    file.join("figure.svg")
}

fn assert_refused(r: Result<()>, dir: &Path) {
    let e = r.expect_err("a path under a regular file must be refused");
    assert!(matches!(e, FigureError::Io { .. }), "{e}");
    assert!(e.to_string().contains("figure.svg"), "{e}");
    let left: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        left,
        vec![std::ffi::OsString::from("not-a-dir")],
        "something was left behind"
    );
}

fn table() -> LocalizabilityTable {
    let c = |m: f64| RmseCell {
        mean_cm: m,
        std_cm: 0.4,
        n: 3,
    };
    let rows = |f: f64| {
        ["logdet", "trace", "mineig", "area", "random"]
            .iter()
            .enumerate()
            .map(|(k, l)| RmseRow {
                label: l.to_string(),
                cells: vec![
                    c(f * (9.0 + k as f64)),
                    c(f * (6.0 + k as f64)),
                    c(f * (4.0 + k as f64 * 0.5)),
                ],
                tags: vec![9, 17, 34],
            })
            .collect::<Vec<_>>()
    };
    LocalizabilityTable {
        phase: "T3".into(),
        setting: "tags of 23 cm at 1.5 m; flown at 1.5 m".into(),
        options: 85,
        counts: vec![9, 17, 34],
        seeds: vec![1, 2, 3],
        blocks: [
            sim::Trajectory::Cwk,
            sim::Trajectory::Lsa,
            sim::Trajectory::Spn,
        ]
        .into_iter()
        .enumerate()
        .map(|(k, t)| TrajectoryBlock {
            trajectory: t,
            rows: rows(1.0 + 0.3 * k as f64),
            bound: RmseCell {
                mean_cm: 3.0,
                std_cm: 0.3,
                n: 3,
            },
        })
        .collect(),
    }
}

#[test]
fn utility_colours_run_red_yellow_green_and_clamp() {
    assert_eq!(utility_colour(0.0), RGBColor(215, 48, 39));
    assert_eq!(utility_colour(0.5), RGBColor(254, 224, 79));
    assert_eq!(utility_colour(1.0), RGBColor(26, 152, 80));
    assert_eq!(utility_colour(2.0), utility_colour(1.0));
    assert_eq!(utility_colour(f64::NAN), utility_colour(0.0));
    // No utility colour can be mistaken for a tag's.
    for k in 0..=1000 {
        assert_ne!(utility_colour(k as f64 / 1000.0), TAG_FILL);
    }
}

#[test]
fn hatching_stays_inside_the_polygon() {
    let sq = vec![(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (0.0, 1.0)];
    let segs = hatch_segments(&sq, 0.25);
    assert!(segs.len() > 8);
    for s in &segs {
        for p in s {
            assert!(
                p.0 >= -1e-9 && p.0 <= 2.0 + 1e-9 && p.1 >= -1e-9 && p.1 <= 1.0 + 1e-9,
                "{p:?}"
            );
        }
    }
}

#[test]
fn clipping_keeps_the_part_inside_the_box() {
    let sq = vec![(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
    let c = clip_to_box(&sq, (0.0, 0.0), (2.0, 2.0));
    let area = 0.5
        * (0..c.len())
            .map(|i| c[i].0 * c[(i + 1) % c.len()].1 - c[(i + 1) % c.len()].0 * c[i].1)
            .sum::<f64>();
    assert!((area - 1.0).abs() < 1e-12, "{c:?}");
    assert!(clip_to_box(&sq, (5.0, 5.0), (6.0, 6.0)).is_empty());
    // The two edges on the box's sides are not outlined.
    assert_eq!(outline_inside(&c, Some(((0.0, 0.0), (2.0, 2.0)))).len(), 2);
}

#[test]
fn floor_areas_of_the_embedded_projects_are_64_and_470_m2() {
    let s = Scenario::sample_unit(&[]).unwrap();
    assert!((enclosed_floor_area_m2(&s).unwrap() - 64.0).abs() < 1e-6);
    let l = Scenario::large_project(&[]).unwrap();
    assert!((enclosed_floor_area_m2(&l).unwrap() - 470.0).abs() < 1e-6);
}

#[test]
fn figures_plan_view_draws_one_tick_per_option_spot_and_refuses_a_bad_path() {
    let s = Scenario::sample_unit(&[]).unwrap();
    let (scene, svg) = written_plan_view(&s);
    let spots: usize = (0..s.phases.len())
        .map(|p| option_spots(&scene, p).len())
        .sum();
    // One option at one height per spot in the sample unit.
    assert_eq!(
        spots,
        (0..s.phases.len())
            .map(|p| scene.locations_in(p).count())
            .sum::<usize>()
    );
    // … plus the four ticks of the legend swatch.
    assert_eq!(
        count_elements(&svg, "polyline", "stroke", &hex(OPTION_TICK)),
        spots + 4
    );
    for p in &s.phases {
        assert!(
            svg.contains(&format!(">\n{}", p.name)) || svg.contains(&format!("{} (", p.name)),
            "panel {} missing",
            p.name
        );
    }
    assert!(svg.contains("sample-unit") && svg.contains("64 m²"));
    for r in &s.rois {
        assert!(svg.contains(&r.id), "ROI {} is not labelled", r.id);
    }
    let bad = tempfile::tempdir().unwrap();
    assert_refused(plan_view_svg(&bad_path(bad.path()), &s, &scene), bad.path());
}

#[test]
fn dashes_cover_their_share_of_the_loop_and_lie_on_it() {
    // A 3 m × 2 m rectangle, closed: 10 m, dashes of 0.4 m every 0.65 m.
    let pts = [(0.0, 0.0), (3.0, 0.0), (3.0, 2.0), (0.0, 2.0), (0.0, 0.0)];
    let dashes = dashed(&pts, 0.4, 0.25);
    let length = |d: &Vec<P2>| {
        d.windows(2)
            .map(|w| ((w[1].0 - w[0].0).powi(2) + (w[1].1 - w[0].1).powi(2)).sqrt())
            .sum::<f64>()
    };
    // 15 whole periods of 0.65 m and 0.25 m of a 16th dash.
    assert_eq!(dashes.len(), 16);
    let drawn: f64 = dashes.iter().map(length).sum();
    assert!((drawn - (15.0 * 0.4 + 0.25)).abs() < 1e-9, "{drawn}");
    for d in &dashes[..15] {
        assert!((length(d) - 0.4).abs() < 1e-9, "{d:?}");
    }
    let on_rectangle = |&(x, y): &P2| {
        let edge = |v: f64, a: f64| (v - a).abs() < 1e-9;
        (edge(y, 0.0) || edge(y, 2.0)) && (-1e-9..=3.0 + 1e-9).contains(&x)
            || (edge(x, 0.0) || edge(x, 3.0)) && (-1e-9..=2.0 + 1e-9).contains(&y)
    };
    assert!(dashes.iter().flatten().all(on_rectangle));
    // The dash across the first corner turns with it.
    let corner = dashes.iter().find(|d| d.contains(&(3.0, 0.0))).unwrap();
    assert_eq!(corner.len(), 3, "{corner:?}");
}

#[test]
fn figures_plan_view_draws_each_phases_flight_loop() {
    let s = Scenario::large_project(&[]).unwrap();
    let (_, svg) = written_plan_view(&s);
    let dashes = count_elements(&svg, "polyline", "stroke", &hex(FLIGHT_LOOP));
    // Every phase's loop (40-72 m of dashes 8 px long every 13 px, at about 18 px a
    // metre), and the legend's three.
    let perimeter: f64 = (0..s.phases.len())
        .map(|p| {
            let c = sim::trajectory::loop_corners(&s, p).unwrap();
            (0..c.len())
                .map(|i| (c[(i + 1) % c.len()] - c[i]).norm())
                .sum::<f64>()
        })
        .sum();
    assert!(perimeter > 200.0, "{perimeter}");
    assert!(dashes > 3 + s.phases.len() * 40, "{dashes} dashes");
    assert!(svg.contains("sim flight loop"));
}

#[test]
fn figures_plan_view_of_a_two_height_project_draws_one_tick_per_spot() {
    let s = Scenario::sample_unit(&["tags.heights_m=[1.0, 1.5]".into()]).unwrap();
    let (scene, svg) = written_plan_view(&s);
    let locations: usize = (0..s.phases.len())
        .map(|p| scene.locations_in(p).count())
        .sum();
    let spots: usize = (0..s.phases.len())
        .map(|p| option_spots(&scene, p).len())
        .sum();
    assert_eq!(locations, 2 * spots);
    assert_eq!(
        count_elements(&svg, "polyline", "stroke", &hex(OPTION_TICK)),
        spots + 4
    );
}

fn fake_plan_phase(s: &Scenario, scene: &Scene, p: usize, every: usize) -> PhasePlan {
    let tags: Vec<PlannedTag> = scene
        .locations_in(p)
        .step_by(every)
        .map(|(l, loc)| PlannedTag {
            location: loc.key.clone(),
            tag_id: l as u32,
            center: loc.center,
            normal: loc.normal,
            height_m: loc.center[2],
            size_m: s.tags.sizes_m[0],
        })
        .collect();
    let cells: Vec<CellUtility> = scene.cells[p][0]
        .iter()
        .enumerate()
        .map(|(k, c)| CellUtility {
            i: c.i,
            j: c.j,
            center: c.center,
            utility: (k % 11) as f64 / 10.0,
        })
        .collect();
    PhasePlan {
        name: s.phases[p].name.clone(),
        tags_by_size: vec![tags.len()],
        placements: tags.len(),
        removals: 0,
        options: scene.locations_in(p).count(),
        share_of_options: 0.1,
        utility: 1.0,
        cells: cells.len(),
        tags,
        cell_utility: cells,
    }
}

#[test]
fn figures_heatmap_draws_one_orange_segment_per_tag_and_a_cell_per_cell() {
    let dir = tempfile::tempdir().unwrap();
    let s = Scenario::sample_unit(&[]).unwrap();
    let scene = Scene::build(&s);
    let t3 = s.phase_index("T3").unwrap();
    let pp = fake_plan_phase(&s, &scene, t3, 5);
    assert!(pp.tags.len() > 10);
    let path = dir.path().join("heat.svg");
    plan_heatmap_svg(&path, &s, &scene, t3, &pp, "test heatmap").unwrap();
    let svg = read(&path);
    assert_eq!(
        count_elements(&svg, "polygon", "fill", &hex(TAG_FILL)),
        pp.tags.len()
    );
    // Cells are rectangles in a utility colour; the colour bar adds 60 more.
    let util_rects: usize = (0..=10)
        .map(|k| hex(utility_colour(k as f64 / 10.0)))
        .collect::<std::collections::BTreeSet<_>>()
        .iter()
        .map(|h| count_elements(&svg, "rect", "fill", h))
        .sum();
    assert!(
        util_rects >= pp.cell_utility.len(),
        "{util_rects} < {}",
        pp.cell_utility.len()
    );
    // Some ids are written.
    assert!(pp
        .tags
        .iter()
        .any(|t| svg.contains(&format!(">\n{}\n</text>", t.tag_id))));
    // The wrong phase index is refused before anything is written.
    let wrong = dir.path().join("wrong.svg");
    let e = plan_heatmap_svg(&wrong, &s, &scene, 0, &pp, "x").unwrap_err();
    assert!(
        matches!(e, FigureError::Input { .. }) && e.to_string().contains("T3"),
        "{e}"
    );
    assert!(!wrong.exists());
    let bad = tempfile::tempdir().unwrap();
    assert_refused(
        plan_heatmap_svg(&bad_path(bad.path()), &s, &scene, t3, &pp, "x"),
        bad.path(),
    );
}

#[test]
fn figures_rmse_vs_tags_draws_a_marker_per_cell_and_the_bound() {
    let dir = tempfile::tempdir().unwrap();
    let t = table();
    let path = dir.path().join("rmse.svg");
    rmse_vs_tags_svg(&path, &t).unwrap();
    let svg = read(&path);
    for (k, l) in ["logdet", "trace", "mineig", "area", "random"]
        .iter()
        .enumerate()
    {
        let c = hex(row_colour(l, k));
        // one marker per (trajectory, count), plus one in the legend
        let markers = svg
            .split('<')
            .filter(|e| e.starts_with("circle ") && e.contains(&format!("fill=\"{c}\"")))
            .count();
        assert_eq!(markers, t.blocks.len() * t.counts.len() + 1, "{l}");
    }
    for b in &t.blocks {
        assert!(svg.contains(b.trajectory.label()));
    }
    // The bound's line in every panel plus the legend's.
    assert_eq!(
        count_elements(&svg, "polyline", "stroke", &hex(BOUND_GREEN)),
        t.blocks.len() + 1
    );
    let bad = tempfile::tempdir().unwrap();
    assert_refused(rmse_vs_tags_svg(&bad_path(bad.path()), &t), bad.path());
    let mut broken = t.clone();
    broken.blocks[0].rows[0].cells.pop();
    assert!(matches!(
        rmse_vs_tags_svg(&dir.path().join("b.svg"), &broken),
        Err(FigureError::Input { .. })
    ));
}

#[test]
fn figures_fitness_trace_draws_a_line_per_series() {
    let dir = tempfile::tempdir().unwrap();
    let a: Vec<f64> = (0..200).map(|i| 1.0 - (-(i as f64) / 30.0).exp()).collect();
    let b: Vec<f64> = (0..150)
        .map(|i| 0.8 - 0.8 * (-(i as f64) / 50.0).exp())
        .collect();
    let path = dir.path().join("fit.svg");
    fitness_trace_svg(
        &path,
        &[("with cost", &a), ("without cost", &b)],
        "GA convergence",
    )
    .unwrap();
    let svg = read(&path);
    for k in 0..2 {
        // the line and its legend sample
        assert_eq!(
            count_elements(&svg, "polyline", "stroke", &hex(SERIES[k])),
            2
        );
    }
    assert!(
        svg.contains("with cost") && svg.contains("without cost") && svg.contains("GA convergence")
    );
    assert!(matches!(
        fitness_trace_svg(&dir.path().join("e.svg"), &[("x", &[])], "t"),
        Err(FigureError::Input { .. })
    ));
    let bad = tempfile::tempdir().unwrap();
    assert_refused(
        fitness_trace_svg(&bad_path(bad.path()), &[("a", &a)], "t"),
        bad.path(),
    );
}

#[test]
fn figures_deployment_draws_a_stacked_bar_per_phase() {
    let dir = tempfile::tempdir().unwrap();
    let phases: Vec<String> = (1..=5).map(|i| format!("T{i}")).collect();
    let kept = [0, 10, 12, 60, 75];
    let new = [14, 2, 67, 20, 5];
    let path = dir.path().join("dep.svg");
    deployment_svg(&path, &phases, &kept, &new, "Tag deployment").unwrap();
    let svg = read(&path);
    // bars with a count (T1 keeps none), plus one legend swatch each
    assert_eq!(count_elements(&svg, "rect", "fill", &hex(KEPT_BAR)), 4 + 1);
    assert_eq!(count_elements(&svg, "rect", "fill", &hex(NEW_BAR)), 5 + 1);
    for p in &phases {
        assert!(svg.contains(&format!(">\n{p}\n</text>")), "{p}");
    }
    assert!(svg.contains(">\n79\n</text>"), "the T3 total");
    assert!(matches!(
        deployment_svg(&dir.path().join("x.svg"), &phases, &kept[..4], &new, "t"),
        Err(FigureError::Input { .. })
    ));
    let bad = tempfile::tempdir().unwrap();
    assert_refused(
        deployment_svg(&bad_path(bad.path()), &phases, &kept, &new, "t"),
        bad.path(),
    );
}

//! Figure 12 / 14: one phase's plan over its normalized cell utilities.

use super::floor::*;
use super::*;

/// The paper's Figure 12: phase `phase` of a plan over its navigable cells coloured by
/// normalized utility (0 red → yellow → 1 green, with a colour bar), the standing elements, the
/// ROIs (green outlines) and no-fly zones (red), and the plan's tags as orange segments on their
/// faces, as long as the tag's side, with an arrow along the outward normal, labelled with the
/// AprilTag id where the label fits. `phase` indexes `scenario.phases`; `plan_phase` must be
/// that phase's plan.
pub fn plan_heatmap_svg(
    path: &Path,
    scenario: &Scenario,
    scene: &Scene,
    phase: usize,
    plan_phase: &PhasePlan,
    title: &str,
) -> Result<()> {
    let Some(ph) = scenario.phases.get(phase) else {
        return Err(input_err(
            path,
            format!(
                "phase index {phase} is out of range: the scenario has {} phases",
                scenario.phases.len()
            ),
        ));
    };
    if ph.name != plan_phase.name {
        return Err(input_err(
            path,
            format!(
                "phase index {phase} is `{}` but the plan's phase is `{}`: pass the matching index",
                ph.name, plan_phase.name
            ),
        ));
    }
    if scene.slices.len() != scenario.phases.len() {
        return Err(input_err(
            path,
            "the scene was not built from this scenario",
        ));
    }
    let c = scenario.planning.cell_m;
    // View: the standing elements and the cells.
    // View: the building (standing elements but neighbours and ceilings) and the cells; the
    // neighbours are cut at the view's edge.
    let standing: Vec<&Element> = scenario
        .standing(phase)
        .filter(|e| !matches!(e.kind, ElementKind::Ceiling | ElementKind::Other))
        .collect();
    let cell_pts = plan_phase.cell_utility.iter().flat_map(|u| {
        [
            (u.i as f64 * c, u.j as f64 * c),
            ((u.i + 1) as f64 * c, (u.j + 1) as f64 * c),
        ]
    });
    let ((x0, y0), (x1, y1)) = bbox(
        standing
            .iter()
            .flat_map(|e| pts(&e.footprint))
            .chain(cell_pts),
    );
    if !(x0.is_finite() && y0.is_finite()) {
        return Err(input_err(
            path,
            format!(
                "phase {} has neither standing elements nor cells to draw",
                ph.name
            ),
        ));
    }
    let pad = (0.04 * (x1 - x0).max(y1 - y0)).max(0.4);
    let (lo, hi) = ((x0 - pad, y0 - pad), (x1 + pad, y1 + pad));
    let (dx, dy) = (hi.0 - lo.0, hi.1 - lo.1);
    let s = 760.0 / dx.max(dy);
    let plot = ((dx * s).round() as u32, (dy * s).round() as u32);
    let layout = PanelLayout {
        margin: 10,
        x_label: 48,
        y_label: 56,
        title: 34,
    };
    let panel = layout.size_for(plot);
    let bar_w = 120u32;
    let header = 40u32;
    let legend = plan_legend(scenario, Some(phase));
    let legend_font = 15.0;
    let legend_h = legend_rows_estimate(&legend, legend_font, panel.0 + bar_w)
        * (legend_font * 1.7) as u32
        + 16;
    let size = (panel.0 + bar_w, header + panel.1 + legend_h);

    let mean_u = if plan_phase.cell_utility.is_empty() {
        0.0
    } else {
        plan_phase
            .cell_utility
            .iter()
            .map(|u| u.utility)
            .sum::<f64>()
            / plan_phase.cell_utility.len() as f64
    };
    let sub = format!(
        "{}: {} tags on {} options ({:.0}%), {} cells, mean normalized utility {:.2}",
        ph.name,
        plan_phase.tags.len(),
        plan_phase.options,
        100.0 * plan_phase.share_of_options,
        plan_phase.cell_utility.len(),
        mean_u
    );
    render(path, size, |root| {
        root.draw(&Text::new(
            title.to_string(),
            ((size.0 / 2) as i32, 22),
            font_at(21.0, HPos::Center, VPos::Center),
        ))
        .map_err(de)?;
        let (_, body) = root.split_vertically(header);
        let (main, legend_area) = body.split_vertically(panel.1);
        let (plot_area, bar_area) = main.split_horizontally(panel.0);
        let (mut chart, s) = plan_chart(&plot_area, layout, lo, hi, &sub, 15.0)?;
        // Cells.
        chart
            .draw_series(plan_phase.cell_utility.iter().map(|u| {
                let (a, b) = (
                    (u.i as f64 * c, u.j as f64 * c),
                    ((u.i + 1) as f64 * c, (u.j + 1) as f64 * c),
                );
                Rectangle::new([a, b], utility_colour(u.utility).filled())
            }))
            .map_err(de)?;
        draw_elements(&mut chart, scenario, phase, s, false, Some((lo, hi)))?;
        let (rois, nf) = active_zones(scenario, phase);
        let mut taken = Vec::new();
        draw_zones(
            &mut chart,
            &nf,
            NO_FLY_RED,
            0.0,
            Some(6.0 / s),
            13.0,
            &mut taken,
        )?;
        draw_zones(&mut chart, &rois, ROI_GREEN, 0.0, None, 13.0, &mut taken)?;
        draw_tags(&mut chart, plan_phase, s, &mut taken)?;
        draw_colour_bar(&bar_area, layout)?;
        draw_legend(&legend_area, &legend, legend_font, None)?;
        Ok(())
    })
}

/// The tags as orange segments (to scale) with an arrow along the normal and id labels where
/// they fit. Tags at one spot (several heights) share one label.
pub(super) fn draw_tags(
    chart: &mut PlanChart,
    plan_phase: &PhasePlan,
    px_per_m: f64,
    taken: &mut Vec<PxBox>,
) -> std::result::Result<(), String> {
    let depth_m = (4.0 / px_per_m).max(0.03);
    let arrow_m = (22.0 / px_per_m).max(0.2);
    let head_m = 6.0 / px_per_m;
    for t in &plan_phase.tags {
        let (cx, cy) = (t.center[0], t.center[1]);
        let (nx, ny) = (t.normal[0], t.normal[1]);
        let (ux, uy) = (-ny, nx); // along the face
        let h = t.size_m / 2.0;
        let quad = vec![
            (cx - ux * h, cy - uy * h),
            (cx + ux * h, cy + uy * h),
            (cx + ux * h + nx * depth_m, cy + uy * h + ny * depth_m),
            (cx - ux * h + nx * depth_m, cy - uy * h + ny * depth_m),
        ];
        chart
            .draw_series(std::iter::once(Polygon::new(quad, TAG_FILL.filled())))
            .map_err(de)?;
        let (bx, by) = (cx + nx * depth_m, cy + ny * depth_m);
        let (tx, ty) = (bx + nx * arrow_m, by + ny * arrow_m);
        let head = vec![
            (
                tx - nx * head_m + ux * head_m * 0.6,
                ty - ny * head_m + uy * head_m * 0.6,
            ),
            (tx, ty),
            (
                tx - nx * head_m - ux * head_m * 0.6,
                ty - ny * head_m - uy * head_m * 0.6,
            ),
        ];
        chart
            .draw_series([
                PathElement::new(vec![(bx, by), (tx, ty)], TAG_ARROW.stroke_width(2)),
                PathElement::new(head, TAG_ARROW.stroke_width(2)),
            ])
            .map_err(de)?;
    }
    // Labels: one per plan-view spot, beyond the arrow tip, where they overlap nothing.
    let mut spots: BTreeMap<(i64, i64), (P2, P2, Vec<u32>)> = BTreeMap::new();
    for t in &plan_phase.tags {
        let k = (
            (t.center[0] * 1e4).round() as i64,
            (t.center[1] * 1e4).round() as i64,
        );
        spots
            .entry(k)
            .or_insert((
                (t.center[0], t.center[1]),
                (t.normal[0], t.normal[1]),
                Vec::new(),
            ))
            .2
            .push(t.tag_id);
    }
    let font_px = 11.0;
    let root = chart.plotting_area().strip_coord_spec();
    let base = root.get_base_pixel();
    // Reserve the arrows first, so no label covers another tag's arrow.
    let mut arrows = Vec::new();
    for ((cx, cy), (nx, ny), _) in spots.values() {
        let a = chart.backend_coord(&(*cx, *cy));
        let b =
            chart.backend_coord(&(cx + nx * (depth_m + arrow_m), cy + ny * (depth_m + arrow_m)));
        arrows.push(PxBox {
            x0: a.0.min(b.0) as f64 - 2.0,
            y0: a.1.min(b.1) as f64 - 2.0,
            x1: a.0.max(b.0) as f64 + 2.0,
            y1: a.1.max(b.1) as f64 + 2.0,
        });
    }
    for ((cx, cy), (nx, ny), ids) in spots.values() {
        let mut ids = ids.clone();
        ids.sort_unstable();
        ids.dedup();
        let label = ids
            .iter()
            .map(|i| i.to_string())
            .collect::<Vec<_>>()
            .join(",");
        let w = text_width_px(&label, font_px) + 2.0;
        let hgt = font_px * 1.2;
        let reach = depth_m + arrow_m + (0.5 * w.max(hgt) + 3.0) / px_per_m;
        let p = chart.backend_coord(&(cx + nx * reach, cy + ny * reach));
        let b = PxBox::around((p.0 as f64, p.1 as f64), w, hgt);
        if taken.iter().chain(&arrows).any(|t| t.overlaps(&b)) {
            continue;
        }
        taken.push(b);
        root.draw(&Text::new(
            label,
            (p.0 - base.0, p.1 - base.1),
            font_at(font_px, HPos::Center, VPos::Center).color(&TAG_ARROW),
        ))
        .map_err(de)?;
    }
    Ok(())
}

pub(super) fn draw_colour_bar(area: &Area, layout: PanelLayout) -> std::result::Result<(), String> {
    let (_, h) = area.dim_in_pixel();
    let top = (layout.title + layout.margin) as i32 + 20;
    let bottom = h as i32 - (layout.margin + layout.x_label) as i32;
    let (x0, x1) = (16, 40);
    let steps = 60;
    for k in 0..steps {
        let u = (k as f64 + 0.5) / steps as f64;
        let ya = bottom - ((bottom - top) as f64 * k as f64 / steps as f64).round() as i32;
        let yb = bottom - ((bottom - top) as f64 * (k + 1) as f64 / steps as f64).round() as i32;
        area.draw(&Rectangle::new(
            [(x0, yb), (x1, ya)],
            utility_colour(u).filled(),
        ))
        .map_err(de)?;
    }
    area.draw(&Rectangle::new(
        [(x0, top), (x1, bottom)],
        TEXT.stroke_width(1),
    ))
    .map_err(de)?;
    for v in [0.0, 0.25, 0.5, 0.75, 1.0] {
        let y = bottom - ((bottom - top) as f64 * v).round() as i32;
        area.draw(&PathElement::new(
            vec![(x1, y), (x1 + 5, y)],
            TEXT.stroke_width(1),
        ))
        .map_err(de)?;
        area.draw(&Text::new(
            format!("{v:.2}"),
            (x1 + 8, y),
            font_at(13.0, HPos::Left, VPos::Center),
        ))
        .map_err(de)?;
    }
    area.draw(&Text::new(
        "normalized".to_string(),
        (x0 - 6, top - 30),
        font_at(13.0, HPos::Left, VPos::Center),
    ))
    .map_err(de)?;
    area.draw(&Text::new(
        "cell utility".to_string(),
        (x0 - 6, top - 14),
        font_at(13.0, HPos::Left, VPos::Center),
    ))
    .map_err(de)?;
    Ok(())
}

//! Figure 8 / 10: the project's plan view, one panel per phase.

use super::floor::*;
use super::*;

/// The project's plan view (the paper's Figure 8 / 10), one panel per phase: the standing
/// elements coloured by kind, elements built in that phase with a purple halo, ROIs (translucent
/// green, with ids), no-fly zones (red, hatched), the loop the sim flies in that phase (blue,
/// dashed) and the phase's tag placement options as ticks along their outward normals (one per
/// plan-view spot: options at several heights share it).
/// Axes in metres, equal aspect ratio; the title names the project and its floor area.
pub fn plan_view_svg(path: &Path, scenario: &Scenario, scene: &Scene) -> Result<()> {
    let n = scenario.phases.len();
    if n == 0 || scene.slices.len() != n {
        return Err(input_err(
            path,
            format!(
                "the scene has {} phases but the scenario {}: build the scene from this scenario",
                scene.slices.len(),
                n
            ),
        ));
    }
    let (lo, hi) = plan_extent(scenario);
    let (dx, dy) = (hi.0 - lo.0, hi.1 - lo.1);
    let cols = n.min(3);
    let rows = n.div_ceil(cols);
    let free_slot = rows * cols > n;
    // About 440 px of plot for the longer side of a panel.
    let s = 440.0 / dx.max(dy);
    let plot = ((dx * s).round() as u32, (dy * s).round() as u32);
    let layout = PanelLayout {
        margin: 8,
        x_label: 44,
        y_label: 52,
        title: 30,
    };
    let panel = layout.size_for(plot);
    let header = 70u32;

    let legend = plan_legend(scenario, None);
    let legend_font = 16.0;
    let legend_h = if free_slot {
        0
    } else {
        legend_rows_estimate(&legend, legend_font, panel.0 * cols as u32)
            * (legend_font * 1.7) as u32
            + 20
    };
    let size = (
        panel.0 * cols as u32,
        header + panel.1 * rows as u32 + legend_h,
    );

    let title = format!(
        "{}: plan view, {}, {} phases",
        scenario.name,
        area_text(scenario),
        n
    );
    let subtitle = "ticks: tag placement options along their outward normals · purple halo: built in this phase";
    render(path, size, |root| {
        draw_heading(root, size.0, (&title, 22.0, 24), (subtitle, 52))?;
        let (_, body) = root.split_vertically(header);
        let (grid, legend_area) = body.split_vertically(panel.1 * rows as u32);
        let slots = grid.split_evenly((rows, cols));
        for p in 0..n {
            let ph = &scenario.phases[p];
            let options = scene.locations_in(p).count();
            let cells = distinct_cells(scene, p);
            let date = ph
                .date
                .as_deref()
                .map(|d| format!(" ({d})"))
                .unwrap_or_default();
            let t = format!("{}{date}: {options} options, {cells} cells", ph.name);
            let (mut chart, s) = plan_chart(&slots[p], layout, lo, hi, &t, 17.5)?;
            let (rois, nf) = active_zones(scenario, p);
            // ROIs under the elements, no-fly zones above.
            for (poly, _) in &rois {
                chart
                    .draw_series(std::iter::once(Polygon::new(
                        poly.clone(),
                        ROI_GREEN.mix(0.12).filled(),
                    )))
                    .map_err(de)?;
            }
            draw_elements(&mut chart, scenario, p, s, true, None)?;
            let tick_m = (10.0 / s).max(0.12);
            let ticks: Vec<PathElement<P2>> = option_spots(scene, p)
                .into_iter()
                .map(|((x, y), (nx, ny))| {
                    PathElement::new(
                        vec![(x, y), (x + nx * tick_m, y + ny * tick_m)],
                        OPTION_TICK.stroke_width(2),
                    )
                })
                .collect();
            chart.draw_series(ticks).map_err(de)?;
            // The loop CWK, LSA and SPN fly in this phase, where the sim can derive one.
            if let Ok(corners) = sim::trajectory::loop_corners(scenario, p) {
                let mut closed: Vec<P2> = corners.iter().map(|c| (c.x, c.y)).collect();
                closed.push(closed[0]);
                let dashes = dashed(&closed, 8.0 / s, 5.0 / s)
                    .into_iter()
                    .map(|d| PathElement::new(d, FLIGHT_LOOP.stroke_width(2)));
                chart.draw_series(dashes).map_err(de)?;
            }
            let mut taken = Vec::new();
            draw_zones(&mut chart, &rois, ROI_GREEN, 0.0, None, 14.0, &mut taken)?;
            draw_zones(
                &mut chart,
                &nf,
                NO_FLY_RED,
                0.15,
                Some(6.0 / s),
                14.0,
                &mut taken,
            )?;
        }
        if free_slot {
            let slot = &slots[n];
            let (_, inner) = slot.split_vertically(layout.title + layout.margin + 10);
            let (_, inner) = inner.split_horizontally(layout.y_label);
            inner
                .draw(&Text::new(
                    "Legend".to_string(),
                    (8, 0),
                    font_at(17.0, HPos::Left, VPos::Top),
                ))
                .map_err(de)?;
            let (_, list) = inner.split_vertically(30);
            draw_legend(&list, &legend, legend_font, Some(1))?;
        } else {
            draw_legend(&legend_area, &legend, legend_font, None)?;
        }
        Ok(())
    })
}

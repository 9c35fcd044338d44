//! The line and bar charts: RMSE against the tag count (Figure 11), the GA's best fitness
//! per iteration (Figure 13, left) and the tags kept and added per phase (Figure 15).

use super::*;

// ---------------------------------------------------------------------------------------------
// RMSE against the tag count (Figure 11).

/// Figure 11: one panel per trajectory, position RMSE (cm) against the maximum tag count, a
/// line with markers and ±std error bars per row (logdet, trace, mineig, area, random; slightly
/// offset sideways so their bars stay apart), and the all-options bound as a green line with a
/// ±std band. The panels share the y axis.
pub fn rmse_vs_tags_svg(path: &Path, table: &LocalizabilityTable) -> Result<()> {
    if table.blocks.is_empty() || table.counts.is_empty() {
        return Err(input_err(
            path,
            "the table has no trajectory block or no tag count: nothing to plot",
        ));
    }
    for b in &table.blocks {
        for r in &b.rows {
            if r.cells.len() != table.counts.len() {
                return Err(input_err(
                    path,
                    format!(
                        "{} row `{}` has {} cells for {} tag counts",
                        b.trajectory.label(),
                        r.label,
                        r.cells.len(),
                        table.counts.len()
                    ),
                ));
            }
        }
    }
    let finite = |v: f64| v.is_finite();
    let mut y_max: f64 = 0.0;
    for b in &table.blocks {
        for cell in b
            .rows
            .iter()
            .flat_map(|r| &r.cells)
            .chain(std::iter::once(&b.bound))
        {
            if finite(cell.mean_cm) {
                y_max = y_max.max(
                    cell.mean_cm
                        + if finite(cell.std_cm) {
                            cell.std_cm
                        } else {
                            0.0
                        },
                );
            }
        }
    }
    if y_max.is_nan() || y_max <= 0.0 {
        y_max = 1.0;
    }
    let y_top = y_max * 1.12;
    // The budgets and the tags the plans placed (points sit at the latter).
    let placed = table
        .blocks
        .iter()
        .flat_map(|b| b.rows.iter().flat_map(|r| r.tags.iter().copied()))
        .filter(|&t| t > 0);
    let xs: Vec<usize> = table.counts.iter().copied().chain(placed).collect();
    let (cmin, cmax) = (
        *xs.iter().min().unwrap() as f64,
        *xs.iter().max().unwrap() as f64,
    );
    let xpad = ((cmax - cmin) * 0.08).max(1.0);
    let (xa, xb) = (cmin - xpad, cmax + xpad);
    let dodge = (xb - xa) * 0.012;

    let nb = table.blocks.len();
    let (pw, ph) = (470u32, 420u32);
    let header = 64u32;
    let labels: Vec<String> = {
        let mut v: Vec<String> = Vec::new();
        for r in table.blocks.iter().flat_map(|b| &b.rows) {
            if !v.contains(&r.label) {
                v.push(r.label.clone());
            }
        }
        v
    };
    let mut legend: Vec<(Swatch, String)> = labels
        .iter()
        .enumerate()
        .map(|(k, l)| (Swatch::LineMarker(row_colour(l, k)), l.clone()))
        .collect();
    legend.push((
        Swatch::Band(BOUND_GREEN),
        format!("all {} options (bound) ± std", table.options),
    ));
    let legend_font = 15.0;
    let legend_h = legend_rows_estimate(&legend, legend_font, pw * nb as u32)
        * (legend_font * 1.7) as u32
        + 14;
    let size = (pw * nb as u32, header + ph + legend_h);
    let title = format!(
        "Position RMSE against the number of tags, phase {} ({} options)",
        table.phase, table.options
    );
    let sub = crate::tables::over_seeds(table.seeds.len());
    let counts = table.counts.clone();
    render(path, size, |root| {
        draw_heading(root, size.0, (&title, 19.0, 20), (&sub, 44))?;
        let (_, body) = root.split_vertically(header);
        let (panels, legend_area) = body.split_vertically(ph);
        let slots = panels.split_evenly((1, nb));
        for (b, slot) in table.blocks.iter().zip(&slots) {
            let mut chart = ChartBuilder::on(slot)
                .caption(b.trajectory.label(), font(17.0))
                .margin(10)
                .x_label_area_size(62)
                .y_label_area_size(56)
                .build_cartesian_2d(xa..xb, 0.0..y_top)
                .map_err(de)?;
            chart
                .configure_mesh()
                .x_labels(0)
                .light_line_style(WHITE.mix(0.0))
                .bold_line_style(GRID.stroke_width(1))
                .label_style(font(13.0))
                .axis_desc_style(font(14.0))
                .x_desc("tags placed (ticks: the budgets, share of the options)")
                .y_desc("position RMSE [cm]")
                .y_label_formatter(&|v| format_tick(*v, y_top / 8.0))
                .draw()
                .map_err(de)?;
            let ticks: Vec<(f64, String)> =
                counts.iter().map(|&c| (c as f64, c.to_string())).collect();
            draw_x_ticks(root, &mut chart, &ticks, 0.0, y_top)?;
            for &c in &counts {
                let p = chart.backend_coord(&(c as f64, 0.0));
                let share = format!("{:.0}%", 100.0 * c as f64 / table.options.max(1) as f64);
                root.draw(&Text::new(
                    share,
                    (p.0, p.1 + 25),
                    font_at(12.0, HPos::Center, VPos::Top).color(&RGBColor(110, 110, 110)),
                ))
                .map_err(de)?;
            }
            // The bound: a band of ±std and the mean.
            let bd = b.bound;
            if finite(bd.mean_cm) {
                let sd = if finite(bd.std_cm) { bd.std_cm } else { 0.0 };
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(xa, (bd.mean_cm - sd).max(0.0)), (xb, bd.mean_cm + sd)],
                        BOUND_GREEN.mix(0.18).filled(),
                    )))
                    .map_err(de)?;
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(xa, bd.mean_cm), (xb, bd.mean_cm)],
                        BOUND_GREEN.stroke_width(2),
                    )))
                    .map_err(de)?;
            }
            let nrows = b.rows.len();
            for (k, r) in b.rows.iter().enumerate() {
                let colour = row_colour(
                    &r.label,
                    labels.iter().position(|l| *l == r.label).unwrap_or(k),
                );
                let off = (k as f64 - (nrows as f64 - 1.0) / 2.0) * dodge;
                // At the tags the plan placed: the GA's plans fill their budget, the best of
                // `random`'s draws often does not.
                let pts_: Vec<(f64, f64, f64)> = counts
                    .iter()
                    .zip(&r.cells)
                    .zip(&r.tags)
                    .filter(|((_, c), _)| finite(c.mean_cm))
                    .map(|((&n, c), &placed)| {
                        (
                            if placed > 0 { placed } else { n } as f64 + off,
                            c.mean_cm,
                            if finite(c.std_cm) { c.std_cm } else { 0.0 },
                        )
                    })
                    .collect();
                chart
                    .draw_series(LineSeries::new(
                        pts_.iter().map(|p| (p.0, p.1)),
                        colour.stroke_width(2),
                    ))
                    .map_err(de)?;
                let cap = dodge * 0.6;
                for &(x, m, sd) in &pts_ {
                    if sd > 0.0 {
                        let (lo, hi) = ((m - sd).max(0.0), m + sd);
                        chart
                            .draw_series([
                                PathElement::new(vec![(x, lo), (x, hi)], colour.stroke_width(1)),
                                PathElement::new(
                                    vec![(x - cap, lo), (x + cap, lo)],
                                    colour.stroke_width(1),
                                ),
                                PathElement::new(
                                    vec![(x - cap, hi), (x + cap, hi)],
                                    colour.stroke_width(1),
                                ),
                            ])
                            .map_err(de)?;
                    }
                }
                chart
                    .draw_series(
                        pts_.iter()
                            .map(|p| Circle::new((p.0, p.1), 4, colour.filled())),
                    )
                    .map_err(de)?;
            }
        }
        draw_legend(&legend_area, &legend, legend_font, None)?;
        Ok(())
    })
}

/// Tick marks and labels under the x axis at `ticks` (absolute pixel positions drawn on `root`),
/// and vertical grid lines up to `y_top` unless it is NaN.
pub(super) fn draw_x_ticks<CT>(
    root: &Area,
    chart: &mut ChartContext<SVGBackend, Cartesian2d<RangedCoordf64, CT>>,
    ticks: &[(f64, String)],
    y0: f64,
    y_top: f64,
) -> std::result::Result<(), String>
where
    CT: Ranged<ValueType = f64>,
{
    for (x, label) in ticks {
        if y_top.is_finite() {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(*x, y0), (*x, y_top)],
                    GRID.stroke_width(1),
                )))
                .map_err(de)?;
        }
        let p = chart.backend_coord(&(*x, y0));
        root.draw(&PathElement::new(
            vec![(p.0, p.1), (p.0, p.1 + 5)],
            TEXT.stroke_width(1),
        ))
        .map_err(de)?;
        root.draw(&Text::new(
            label.clone(),
            (p.0, p.1 + 8),
            font_at(13.5, HPos::Center, VPos::Top),
        ))
        .map_err(de)?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Fitness trace (Figure 13, left).

/// Figure 13 (left): the best fitness after each GA iteration, one line per `(label, trace)`
/// series (e.g. "with cost", "without cost"); non-finite values are skipped.
pub fn fitness_trace_svg(path: &Path, series: &[(&str, &[f64])], title: &str) -> Result<()> {
    let values = || {
        series
            .iter()
            .flat_map(|(_, v)| v.iter().copied())
            .filter(|v| v.is_finite())
    };
    if values().next().is_none() {
        return Err(input_err(
            path,
            "no finite fitness value in any series: nothing to plot",
        ));
    }
    let (lo, hi) = values().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let span = (hi - lo).max(hi.abs() * 1e-3).max(1e-9);
    let (ya, yb) = (lo - 0.05 * span, hi + 0.08 * span);
    let n_max = series
        .iter()
        .map(|(_, v)| v.len())
        .max()
        .unwrap_or(1)
        .max(2);
    let size = (900u32, 560u32);
    render(path, size, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, font(19.0))
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(76)
            .build_cartesian_2d(0.0..(n_max - 1) as f64, ya..yb)
            .map_err(de)?;
        chart
            .configure_mesh()
            .light_line_style(WHITE.mix(0.0))
            .bold_line_style(GRID.stroke_width(1))
            .label_style(font(13.0))
            .axis_desc_style(font(14.0))
            .x_desc("iteration")
            .y_desc("best fitness U − J")
            .x_label_formatter(&|v| format!("{}", v.round() as i64))
            .y_label_formatter(&|v| format_tick(*v, (yb - ya) / 8.0))
            .draw()
            .map_err(de)?;
        for (k, (label, v)) in series.iter().enumerate() {
            let colour = SERIES[k % SERIES.len()];
            chart
                .draw_series(LineSeries::new(
                    v.iter()
                        .enumerate()
                        .filter(|(_, y)| y.is_finite())
                        .map(|(i, y)| (i as f64, *y)),
                    colour.stroke_width(2),
                ))
                .map_err(de)?
                .label(format!(
                    "{label} (final {:.3})",
                    v.iter()
                        .rev()
                        .find(|y| y.is_finite())
                        .copied()
                        .unwrap_or(f64::NAN)
                ))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .margin(12)
            .legend_area_size(34)
            .label_font(font(14.0))
            .background_style(WHITE.mix(0.9))
            .border_style(GRID.stroke_width(1))
            .draw()
            .map_err(de)?;
        Ok(())
    })
}

// ---------------------------------------------------------------------------------------------
// Deployment over time (Figure 15).

/// Figure 15: per phase a stacked bar of the tags kept from the previous phase (bottom) and the
/// tags newly added (top), with the counts written on the bars and the total above.
pub fn deployment_svg(
    path: &Path,
    phases: &[String],
    kept: &[usize],
    new: &[usize],
    title: &str,
) -> Result<()> {
    if phases.is_empty() {
        return Err(input_err(path, "no phase: nothing to plot"));
    }
    if kept.len() != phases.len() || new.len() != phases.len() {
        return Err(input_err(
            path,
            format!(
                "{} phases but {} kept and {} new counts: give one of each per phase",
                phases.len(),
                kept.len(),
                new.len()
            ),
        ));
    }
    let top = kept
        .iter()
        .zip(new)
        .map(|(a, b)| a + b)
        .max()
        .unwrap_or(0)
        .max(1) as f64;
    let n = phases.len();
    let size = ((160 + 110 * n as u32).max(520), 500u32);
    let names = phases.to_vec();
    render(path, size, |root| {
        let (main, legend_area) = root.split_vertically(size.1 - 44);
        let mut chart = ChartBuilder::on(&main)
            .caption(title, font(19.0))
            .margin(16)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.6..(n as f64 - 0.4), 0.0..top * 1.15)
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_labels(0)
            .light_line_style(WHITE.mix(0.0))
            .bold_line_style(GRID.stroke_width(1))
            .disable_x_mesh()
            .label_style(font(14.0))
            .axis_desc_style(font(14.0))
            .x_desc("phase")
            .y_desc("tags installed")
            .y_label_formatter(&|v| format!("{}", v.round() as i64))
            .draw()
            .map_err(de)?;
        let ticks: Vec<(f64, String)> = names
            .iter()
            .enumerate()
            .map(|(i, n)| (i as f64, n.clone()))
            .collect();
        draw_x_ticks(root, &mut chart, &ticks, 0.0, f64::NAN)?;
        let hw = 0.32;
        for i in 0..n {
            let (k, a) = (kept[i] as f64, new[i] as f64);
            let x = i as f64;
            if kept[i] > 0 {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x - hw, 0.0), (x + hw, k)],
                        KEPT_BAR.filled(),
                    )))
                    .map_err(de)?;
            }
            if new[i] > 0 {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x - hw, k), (x + hw, k + a)],
                        NEW_BAR.filled(),
                    )))
                    .map_err(de)?;
            }
            let px_per = chart.plotting_area().dim_in_pixel().1 as f64 / (top * 1.15);
            if kept[i] as f64 * px_per > 18.0 {
                chart
                    .draw_series(std::iter::once(Text::new(
                        kept[i].to_string(),
                        (x, k / 2.0),
                        font_at(14.0, HPos::Center, VPos::Center).color(&WHITE),
                    )))
                    .map_err(de)?;
            }
            if new[i] as f64 * px_per > 18.0 {
                chart
                    .draw_series(std::iter::once(Text::new(
                        new[i].to_string(),
                        (x, k + a / 2.0),
                        font_at(14.0, HPos::Center, VPos::Center),
                    )))
                    .map_err(de)?;
            }
            chart
                .draw_series(std::iter::once(Text::new(
                    format!("{}", kept[i] + new[i]),
                    (x, k + a + top * 0.02),
                    font_at(14.0, HPos::Center, VPos::Bottom),
                )))
                .map_err(de)?;
        }
        let legend = vec![
            (
                Swatch::Fill(KEPT_BAR),
                "kept from the previous phase".to_string(),
            ),
            (Swatch::Fill(NEW_BAR), "newly added".to_string()),
        ];
        let (_, la) = legend_area.split_horizontally(60);
        draw_legend(&la, &legend, 15.0, None)?;
        Ok(())
    })
}

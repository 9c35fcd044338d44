//! The building in plan, shared by the plan view and the heatmap: element outlines and
//! fills, hatching, ROIs and no-fly zones, equal-aspect panels, dashed flight loops, the legend
//! of what a phase shows, and the enclosed floor area.

use super::*;

// ---------------------------------------------------------------------------------------------
// Plan-view geometry helpers.

pub(super) type P2 = (f64, f64);

pub(super) fn pts(poly: &[planner::math::Pt2]) -> Vec<P2> {
    poly.iter().map(|p| (p.x, p.y)).collect()
}

pub(super) fn closed(mut v: Vec<P2>) -> Vec<P2> {
    if let Some(&first) = v.first() {
        v.push(first);
    }
    v
}

/// Segments of the hatch lines `x − y = c` (45°, spaced `spacing` apart along x) inside `poly`
/// (even-odd rule).
pub(super) fn hatch_segments(poly: &[P2], spacing: f64) -> Vec<[P2; 2]> {
    let n = poly.len();
    if n < 3 || spacing.is_nan() || spacing <= 0.0 {
        return Vec::new();
    }
    let f = |p: &P2| p.0 - p.1;
    let (lo, hi) = poly
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(f(p)), b.max(f(p)))
        });
    let mut out = Vec::new();
    let mut c = (lo / spacing).floor() * spacing + spacing * 0.5;
    while c < hi {
        // Points where the line x − y = c crosses an edge, as x (then y = x − c).
        let mut xs: Vec<f64> = Vec::new();
        for i in 0..n {
            let (a, b) = (poly[i], poly[(i + 1) % n]);
            let (fa, fb) = (f(&a) - c, f(&b) - c);
            if (fa < 0.0) != (fb < 0.0) {
                let t = fa / (fa - fb);
                xs.push(a.0 + t * (b.0 - a.0));
            }
        }
        xs.sort_by(f64::total_cmp);
        for pair in xs.chunks_exact(2) {
            out.push([(pair[0], pair[0] - c), (pair[1], pair[1] - c)]);
        }
        c += spacing;
    }
    out
}

pub(super) fn bbox(points: impl IntoIterator<Item = P2>) -> (P2, P2) {
    points.into_iter().fold(
        (
            (f64::INFINITY, f64::INFINITY),
            (f64::NEG_INFINITY, f64::NEG_INFINITY),
        ),
        |(lo, hi), p| {
            (
                (lo.0.min(p.0), lo.1.min(p.1)),
                (hi.0.max(p.0), hi.1.max(p.1)),
            )
        },
    )
}

/// The net floor area enclosed by the elements of the first phase, square metres: the free
/// floor not reachable from outside the building without crossing an element, plus the
/// footprints of free-standing elements inside it (columns, cores). Rasterized at 5 cm, so exact
/// for plans on a 5 cm grid. `None` when the first phase's elements enclose nothing.
pub fn enclosed_floor_area_m2(scenario: &Scenario) -> Option<f64> {
    const RES: f64 = 0.05;
    let standing: Vec<&Element> = scenario.standing(0).collect();
    let ((x0, y0), (x1, y1)) = bbox(standing.iter().flat_map(|e| pts(&e.footprint)));
    if !(x0.is_finite() && y0.is_finite()) {
        return None;
    }
    let (ox, oy) = (x0 - 2.0 * RES, y0 - 2.0 * RES);
    let nx = ((x1 - x0) / RES).ceil() as usize + 4;
    let ny = ((y1 - y0) / RES).ceil() as usize + 4;
    if nx * ny > 20_000_000 {
        return None;
    }
    const FREE: u32 = u32::MAX;
    let mut owner = vec![FREE; nx * ny];
    for (k, e) in standing.iter().enumerate() {
        let ((ex0, ey0), (ex1, ey1)) = bbox(pts(&e.footprint));
        let i0 = (((ex0 - ox) / RES).floor().max(0.0)) as usize;
        let i1 = (((ex1 - ox) / RES).ceil() as usize).min(nx);
        let j0 = (((ey0 - oy) / RES).floor().max(0.0)) as usize;
        let j1 = (((ey1 - oy) / RES).ceil() as usize).min(ny);
        for j in j0..j1 {
            for i in i0..i1 {
                let p = planner::math::Pt2::new(
                    ox + (i as f64 + 0.5) * RES,
                    oy + (j as f64 + 0.5) * RES,
                );
                if planner::geometry::contains_closed(&e.footprint, &p) {
                    owner[j * nx + i] = k as u32;
                }
            }
        }
    }
    // Flood the free cells from the border.
    let mut outside = vec![false; nx * ny];
    let mut stack: Vec<usize> = Vec::new();
    for i in 0..nx {
        stack.push(i);
        stack.push((ny - 1) * nx + i);
    }
    for j in 0..ny {
        stack.push(j * nx);
        stack.push(j * nx + nx - 1);
    }
    while let Some(c) = stack.pop() {
        if outside[c] || owner[c] != FREE {
            continue;
        }
        outside[c] = true;
        let (i, j) = (c % nx, c / nx);
        if i > 0 {
            stack.push(c - 1);
        }
        if i + 1 < nx {
            stack.push(c + 1);
        }
        if j > 0 {
            stack.push(c - nx);
        }
        if j + 1 < ny {
            stack.push(c + nx);
        }
    }
    let enclosed_free = |c: usize| owner[c] == FREE && !outside[c];
    let free_cells = (0..nx * ny).filter(|&c| enclosed_free(c)).count();
    if free_cells == 0 {
        return None;
    }
    // A free-standing element: every neighbour of its cells is its own or enclosed free floor.
    let mut interior = vec![true; standing.len()];
    let mut cells_of = vec![0usize; standing.len()];
    for c in 0..nx * ny {
        let k = owner[c];
        if k == FREE {
            continue;
        }
        cells_of[k as usize] += 1;
        let (i, j) = (c % nx, c / nx);
        let neighbours = [
            (i > 0).then(|| c - 1),
            (i + 1 < nx).then(|| c + 1),
            (j > 0).then(|| c - nx),
            (j + 1 < ny).then(|| c + nx),
        ];
        for n in neighbours {
            match n {
                Some(n) if owner[n] == k || enclosed_free(n) => {}
                _ => interior[k as usize] = false,
            }
        }
    }
    let element_cells: usize = (0..standing.len())
        .filter(|&k| interior[k])
        .map(|k| cells_of[k])
        .sum();
    Some((free_cells + element_cells) as f64 * RES * RES)
}

/// The navigable cells of phase `p`: distinct (i, j) over the planning altitudes.
pub(super) fn distinct_cells(scene: &Scene, p: usize) -> usize {
    let mut set = std::collections::BTreeSet::new();
    for alt in &scene.cells[p] {
        for c in alt {
            set.insert((c.i, c.j));
        }
    }
    set.len()
}

/// The distinct plan-view tag spots of phase `p` (options at several heights share one), with
/// their outward normals.
pub(super) fn option_spots(scene: &Scene, p: usize) -> Vec<(P2, P2)> {
    let mut seen: BTreeMap<(i64, i64, i64, i64), (P2, P2)> = BTreeMap::new();
    for (_, l) in scene.locations_in(p) {
        let key = |v: f64| (v * 1e5).round() as i64;
        seen.entry((
            key(l.center[0]),
            key(l.center[1]),
            key(l.normal[0]),
            key(l.normal[1]),
        ))
        .or_insert(((l.center[0], l.center[1]), (l.normal[0], l.normal[1])));
    }
    seen.into_values().collect()
}

/// How an element kind is drawn: fill, edge, hatched.
pub(super) fn kind_style(kind: ElementKind) -> (Option<RGBColor>, RGBColor, bool) {
    match kind {
        ElementKind::Wall => (Some(WALL), WALL, false),
        ElementKind::Partition => (Some(PARTITION), PARTITION, false),
        ElementKind::Column => (Some(COLUMN), COLUMN, false),
        ElementKind::Door | ElementKind::Window => (Some(OPENING), OPENING_EDGE, false),
        ElementKind::Ceiling => (None, CEILING_EDGE, false),
        ElementKind::Other => (Some(OTHER_FILL), OTHER_HATCH, true),
    }
}

pub(super) fn kind_label(kind: ElementKind) -> &'static str {
    match kind {
        ElementKind::Wall => "wall",
        ElementKind::Partition => "partition",
        ElementKind::Column => "column",
        ElementKind::Door => "door",
        ElementKind::Window => "window",
        ElementKind::Ceiling => "ceiling (outline)",
        ElementKind::Other => "other",
    }
}

/// Clips a polygon to the box `lo..hi` (Sutherland–Hodgman; the box is convex).
pub(super) fn clip_to_box(poly: &[P2], lo: P2, hi: P2) -> Vec<P2> {
    let mut out: Vec<P2> = poly.to_vec();
    // (axis, bound, keep when coordinate ≥ bound?)
    for (axis, bound, keep_ge) in [
        (0, lo.0, true),
        (0, hi.0, false),
        (1, lo.1, true),
        (1, hi.1, false),
    ] {
        let input = std::mem::take(&mut out);
        let n = input.len();
        let coord = |p: &P2| if axis == 0 { p.0 } else { p.1 };
        let inside = |p: &P2| {
            if keep_ge {
                coord(p) >= bound
            } else {
                coord(p) <= bound
            }
        };
        for i in 0..n {
            let (a, b) = (input[i], input[(i + 1) % n]);
            let cross = |a: P2, b: P2| {
                let t = (bound - coord(&a)) / (coord(&b) - coord(&a));
                (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1))
            };
            match (inside(&a), inside(&b)) {
                (true, true) => out.push(b),
                (true, false) => out.push(cross(a, b)),
                (false, true) => {
                    out.push(cross(a, b));
                    out.push(b);
                }
                (false, false) => {}
            }
        }
    }
    out
}

/// The edges of a (clipped) polygon that do not lie on the clip box's sides, as polylines.
pub(super) fn outline_inside(poly: &[P2], view: Option<(P2, P2)>) -> Vec<Vec<P2>> {
    let Some((lo, hi)) = view else {
        return vec![closed(poly.to_vec())];
    };
    let on_side = |a: &P2, b: &P2| {
        let eq = |x: f64, y: f64| (x - y).abs() < 1e-9;
        (eq(a.0, lo.0) && eq(b.0, lo.0))
            || (eq(a.0, hi.0) && eq(b.0, hi.0))
            || (eq(a.1, lo.1) && eq(b.1, lo.1))
            || (eq(a.1, hi.1) && eq(b.1, hi.1))
    };
    let n = poly.len();
    (0..n)
        .filter(|&i| !on_side(&poly[i], &poly[(i + 1) % n]))
        .map(|i| vec![poly[i], poly[(i + 1) % n]])
        .collect()
}

/// The order elements are drawn in plan view: ceilings first (outlines), then other and solid
/// elements that start above the floor (a lintel over a door, which would hide it), then
/// openings (also those with a sill), then solid elements on top.
fn draw_rank(e: &Element) -> u8 {
    match e.kind {
        ElementKind::Ceiling => 0,
        ElementKind::Other => 1,
        ElementKind::Door | ElementKind::Window => 2,
        _ if e.z_m[0] > 0.0 => 1,
        _ => 3,
    }
}

/// Draws the standing elements of phase `p` (clipped to `view` when given); elements built in
/// `p` (p > 0) get a purple halo when `mark_new`.
pub(super) fn draw_elements(
    chart: &mut PlanChart,
    scenario: &Scenario,
    p: usize,
    px_per_m: f64,
    mark_new: bool,
    view: Option<(P2, P2)>,
) -> std::result::Result<(), String> {
    let hatch_m = 7.0 / px_per_m;
    let mut standing: Vec<&Element> = scenario.standing(p).collect();
    standing.sort_by_key(|e| draw_rank(e));
    // Halos first, under every element, so they never hide one.
    if mark_new && p > 0 {
        let halos: Vec<PathElement<P2>> = standing
            .iter()
            .filter(|e| e.built == p)
            .map(|e| {
                PathElement::new(
                    closed(pts(&e.footprint)),
                    NEW_EDGE.mix(0.75).stroke_width(7),
                )
            })
            .collect();
        chart.draw_series(halos).map_err(de)?;
    }
    for e in standing {
        let poly = match view {
            Some((lo, hi)) => clip_to_box(&pts(&e.footprint), lo, hi),
            None => pts(&e.footprint),
        };
        if poly.len() < 3 {
            continue;
        }
        let (fill, edge, hatched) = kind_style(e.kind);
        if let Some(f) = fill {
            chart
                .draw_series(std::iter::once(Polygon::new(poly.clone(), f.filled())))
                .map_err(de)?;
        }
        if hatched {
            let segs = hatch_segments(&poly, hatch_m);
            chart
                .draw_series(
                    segs.into_iter()
                        .map(|s| PathElement::new(s.to_vec(), OTHER_HATCH.stroke_width(1))),
                )
                .map_err(de)?;
        }
        chart
            .draw_series(
                outline_inside(&poly, view)
                    .into_iter()
                    .map(|l| PathElement::new(l, edge.stroke_width(1))),
            )
            .map_err(de)?;
    }
    Ok(())
}

/// Sizes of a plan panel: margins, label areas and title strip, pixels.
#[derive(Clone, Copy)]
pub(super) struct PanelLayout {
    pub(super) margin: u32,
    pub(super) x_label: u32,
    pub(super) y_label: u32,
    pub(super) title: u32,
}

impl PanelLayout {
    pub(super) fn size_for(&self, plot: (u32, u32)) -> (u32, u32) {
        (
            plot.0 + 2 * self.margin + self.y_label,
            plot.1 + 2 * self.margin + self.x_label + self.title,
        )
    }
}

/// Builds an equal-aspect chart over the data box `lo..hi` in `area` (below a title strip of
/// `layout.title` pixels, where `title` is written), returning it and its scale (px per metre).
pub(super) fn plan_chart<'a, 'b>(
    area: &'a Area<'b>,
    layout: PanelLayout,
    lo: P2,
    hi: P2,
    title: &str,
    title_px: f64,
) -> std::result::Result<(PlanChart<'a, 'b>, f64), String> {
    let (w, h) = area.dim_in_pixel();
    area.draw(&Text::new(
        title.to_string(),
        ((w / 2) as i32, (layout.title / 2) as i32),
        font_at(title_px, HPos::Center, VPos::Center),
    ))
    .map_err(de)?;
    let plot_w = w.saturating_sub(2 * layout.margin + layout.y_label).max(10) as f64;
    let plot_h = h
        .saturating_sub(2 * layout.margin + layout.x_label + layout.title)
        .max(10) as f64;
    let (dx, dy) = ((hi.0 - lo.0).max(1e-6), (hi.1 - lo.1).max(1e-6));
    let s = (plot_w / dx).min(plot_h / dy);
    let (cx, cy) = ((lo.0 + hi.0) / 2.0, (lo.1 + hi.1) / 2.0);
    let (rx, ry) = (plot_w / s / 2.0, plot_h / s / 2.0);
    let mut chart = ChartBuilder::on(area)
        .margin_top(layout.margin + layout.title)
        .margin_bottom(layout.margin)
        .margin_left(layout.margin)
        .margin_right(layout.margin)
        .x_label_area_size(layout.x_label)
        .y_label_area_size(layout.y_label)
        .build_cartesian_2d((cx - rx)..(cx + rx), (cy - ry)..(cy + ry))
        .map_err(de)?;
    let step = nice_step(dx.max(dy) / 6.0);
    let n_x = ((2.0 * rx) / step).round() as usize + 1;
    let n_y = ((2.0 * ry) / step).round() as usize + 1;
    chart
        .configure_mesh()
        .x_labels(n_x)
        .y_labels(n_y)
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(GRID.stroke_width(1))
        .label_style(font(14.0))
        .axis_desc_style(font(15.0))
        .x_desc("x [m], east")
        .y_desc("y [m], north")
        .x_label_formatter(&|v| format_m(*v))
        .y_label_formatter(&|v| format_m(*v))
        .draw()
        .map_err(de)?;
    Ok((chart, s))
}

/// Draws polygon outlines with translucent fill, optional hatch, and id labels at their top
/// left corner (inside), avoiding `taken` label boxes.
pub(super) fn draw_zones(
    chart: &mut PlanChart,
    zones: &[(Vec<P2>, String)],
    colour: RGBColor,
    fill_alpha: f64,
    hatch_m: Option<f64>,
    font_px: f64,
    taken: &mut Vec<PxBox>,
) -> std::result::Result<(), String> {
    for (poly, _) in zones {
        if fill_alpha > 0.0 {
            chart
                .draw_series(std::iter::once(Polygon::new(
                    poly.clone(),
                    colour.mix(fill_alpha).filled(),
                )))
                .map_err(de)?;
        }
        if let Some(h) = hatch_m {
            let segs = hatch_segments(poly, h);
            chart
                .draw_series(
                    segs.into_iter()
                        .map(|s| PathElement::new(s.to_vec(), colour.mix(0.55).stroke_width(1))),
                )
                .map_err(de)?;
        }
        chart
            .draw_series(std::iter::once(PathElement::new(
                closed(poly.clone()),
                colour.stroke_width(2),
            )))
            .map_err(de)?;
    }
    for (poly, label) in zones {
        // Inside the top-left corner when the label fits in the zone, else just outside it
        // (above, left, below), wherever it overlaps no earlier label.
        let ((x0, y0), (x1, y1)) = bbox(poly.iter().copied());
        let (l, t) = chart.backend_coord(&(x0, y1));
        let (r, b) = chart.backend_coord(&(x1, y0));
        let (l, t, r, b) = (l as f64, t as f64, r as f64, b as f64);
        let w = text_width_px(label, font_px) + 6.0;
        let h = font_px * 1.3;
        let at = |x: f64, y: f64| PxBox {
            x0: x,
            y0: y,
            x1: x + w,
            y1: y + h,
        };
        let mut candidates = Vec::new();
        if w + 8.0 <= r - l && h + 8.0 <= b - t {
            candidates.push(at(l + 4.0, t + 4.0));
        }
        candidates.extend([
            at(l, t - h - 3.0),
            at(l - w - 3.0, t),
            at(l, b + 3.0),
            at(r - w, t - h - 3.0),
        ]);
        let b = candidates
            .iter()
            .copied()
            .find(|c| !taken.iter().any(|t| t.overlaps(c)))
            .unwrap_or(candidates[0]);
        taken.push(b);
        let root = chart.plotting_area().strip_coord_spec();
        let base = root.get_base_pixel();
        let rel = |x: f64, y: f64| ((x as i32) - base.0, (y as i32) - base.1);
        root.draw(&Rectangle::new(
            [rel(b.x0, b.y0), rel(b.x1, b.y1)],
            WHITE.mix(0.8).filled(),
        ))
        .map_err(de)?;
        root.draw(&Text::new(
            label.clone(),
            rel(b.x0 + 3.0, (b.y0 + b.y1) / 2.0),
            font_at(font_px, HPos::Left, VPos::Center).color(&colour),
        ))
        .map_err(de)?;
    }
    Ok(())
}

/// Labelled polygons (ROIs, no-fly zones).
pub(super) type Zones = Vec<(Vec<P2>, String)>;

pub(super) fn active_zones(scenario: &Scenario, p: usize) -> (Zones, Zones) {
    let rois = scenario
        .active_rois(p)
        .map(|r| {
            let label = if (r.importance - 1.0).abs() > 1e-12 {
                format!("{} (I = {})", r.id, r.importance)
            } else {
                r.id.clone()
            };
            (pts(&r.polygon), label)
        })
        .collect();
    let nf = scenario
        .no_fly
        .iter()
        .filter(|n| n.phases.contains(&p))
        .map(|n| {
            let label = match n.z_m {
                Some([a, b]) => format!("{} (z {a}-{b} m)", n.id),
                None => n.id.clone(),
            };
            (pts(&n.polygon), label)
        })
        .collect();
    (rois, nf)
}

/// The view box of a plan: every element, ROI and no-fly zone, padded by 3%.
pub(super) fn plan_extent(scenario: &Scenario) -> (P2, P2) {
    let all = scenario
        .elements
        .iter()
        .flat_map(|e| pts(&e.footprint))
        .chain(scenario.rois.iter().flat_map(|r| pts(&r.polygon)))
        .chain(scenario.no_fly.iter().flat_map(|n| pts(&n.polygon)));
    let ((x0, y0), (x1, y1)) = bbox(all);
    let pad = 0.03 * (x1 - x0).max(y1 - y0);
    ((x0 - pad, y0 - pad), (x1 + pad, y1 + pad))
}

pub(super) fn area_text(scenario: &Scenario) -> String {
    match enclosed_floor_area_m2(scenario) {
        Some(a) => format!("{a:.0} m² floor"),
        None => {
            let e = scenario.extent();
            format!(
                "{:.1} m × {:.1} m extent",
                e.max.x - e.min.x,
                e.max.y - e.min.y
            )
        }
    }
}

/// The dashes of the polyline `pts`: `on` long, `off` apart, in its units, continuing across
/// its corners.
pub(super) fn dashed(pts: &[P2], on: f64, off: f64) -> Vec<Vec<P2>> {
    let mut out: Vec<Vec<P2>> = Vec::new();
    let (mut drawing, mut left) = (true, on);
    let mut current: Vec<P2> = pts.first().map(|&p| vec![p]).unwrap_or_default();
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let mut at = 0.0;
        while len - at > left {
            at += left;
            let p = (a.0 + (b.0 - a.0) * at / len, a.1 + (b.1 - a.1) * at / len);
            if drawing {
                current.push(p);
                out.push(std::mem::take(&mut current));
            } else {
                current = vec![p];
            }
            drawing = !drawing;
            left = if drawing { on } else { off };
        }
        left -= len - at;
        if drawing {
            current.push(b);
        }
    }
    if drawing && current.len() > 1 {
        out.push(current);
    }
    out
}

/// Legend entries for the kinds present, ROIs, no-fly zones, and the flight loop and tag options
/// (the plan view, `heatmap_phase` None) or the tags of a heatmap of that phase (only what
/// stands in it).
pub(super) fn plan_legend(
    scenario: &Scenario,
    heatmap_phase: Option<usize>,
) -> Vec<(Swatch, String)> {
    let options = heatmap_phase.is_none();
    let present = |k: ElementKind| match heatmap_phase {
        None => scenario.elements.iter().any(|e| e.kind == k),
        Some(p) => scenario.standing(p).any(|e| e.kind == k),
    };
    let mut v = Vec::new();
    let kinds = [
        ElementKind::Wall,
        ElementKind::Partition,
        ElementKind::Column,
        ElementKind::Door,
        ElementKind::Window,
        ElementKind::Ceiling,
        ElementKind::Other,
    ];
    for k in kinds {
        if !present(k) || (k == ElementKind::Window && present(ElementKind::Door)) {
            continue;
        }
        let (fill, edge, hatched) = kind_style(k);
        let sw = match (fill, hatched) {
            (Some(f), true) => Swatch::Hatched(f, edge),
            (Some(f), false) => Swatch::Fill(f),
            (None, _) => Swatch::Outline(edge, 1),
        };
        let label = if k == ElementKind::Door && present(ElementKind::Window) {
            "door, window"
        } else {
            kind_label(k)
        };
        v.push((sw, label.to_string()));
    }
    if options && scenario.elements.iter().any(|e| e.built > 0) {
        v.push((Swatch::Outline(NEW_EDGE, 3), "built in this phase".into()));
    }
    v.push((
        if options {
            Swatch::Translucent(ROI_GREEN)
        } else {
            Swatch::Outline(ROI_GREEN, 2)
        },
        "region of interest".into(),
    ));
    let no_fly = match heatmap_phase {
        None => !scenario.no_fly.is_empty(),
        Some(p) => scenario.no_fly.iter().any(|n| n.phases.contains(&p)),
    };
    if no_fly {
        v.push((
            Swatch::Hatched(NO_FLY_LIGHT, NO_FLY_RED),
            "no-fly zone".into(),
        ));
    }
    if options {
        v.push((Swatch::Dashed(FLIGHT_LOOP), "sim flight loop".into()));
        v.push((Swatch::Tick(OPTION_TICK), "tag placement option".into()));
    } else {
        v.push((Swatch::Tag, "planned tag (to scale), normal".into()));
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    fn element(kind: ElementKind, z_m: [f64; 2]) -> Element {
        Element {
            id: "E".into(),
            kind,
            footprint: vec![],
            z_m,
            installable: false,
            built: 0,
            removed: None,
        }
    }

    #[test]
    fn a_lintel_is_drawn_under_its_door_and_a_window_with_a_sill_over_the_neighbours() {
        let rank = |k, z| draw_rank(&element(k, z));
        let door = rank(ElementKind::Door, [0.0, 2.1]);
        assert!(
            rank(ElementKind::Wall, [2.1, 3.0]) < door,
            "the lintel hides the door"
        );
        assert!(
            rank(ElementKind::Wall, [0.0, 3.0]) > door,
            "walls end over window frames"
        );
        assert!(rank(ElementKind::Window, [0.9, 2.1]) > rank(ElementKind::Other, [0.0, 3.0]));
    }
}

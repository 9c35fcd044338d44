//! The paper's figures as SVG (plotters' SVG backend, text as SVG `<text>`, no font files).
//!
//! | function | figure |
//! |---|---|
//! | [`plan_view_svg`] | Figure 8 / 10: the project's plan view, one panel per phase |
//! | [`plan_heatmap_svg`] | Figure 12 / 14: one phase's plan over its normalized cell utilities |
//! | [`rmse_vs_tags_svg`] | Figure 11: RMSE against the maximum tag count, a panel a trajectory |
//! | [`fitness_trace_svg`] | Figure 13 (left): best fitness per GA iteration |
//! | [`deployment_svg`] | Figure 15: tags kept from the previous phase and newly added, per phase |
//!
//! Plan views are in world metres (x east, y north), equal aspect ratio, drawn to scale: a tag
//! segment is as long as the tag's side. Every function renders into a `String` first and then
//! writes the file atomically ([`planner::plan::write_atomically`]): an error leaves no file, and
//! no partial one.
//!
//! Colour conventions, shared by the plan view and the heatmap:
//!
//! ```text
//! wall       dark grey fill          partition   grey fill        column   blue-grey fill
//! door/window light blue fill        ceiling     grey outline     other    light, hatched
//! ROI        green outline (+ translucent fill in the plan view)  no-fly   red, hatched
//! tag option dark-orange tick along the outward normal (plan view)
//! tag        orange segment on its face, arrow along the normal (heatmap)
//! utility    0 red → 0.5 yellow → 1 green
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use planner::plan::{write_atomically, PhasePlan};
use planner::scenario::{Element, ElementKind, Scenario};
use planner::scene::Scene;

use crate::tables::LocalizabilityTable;

/// A figure that could not be made.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// The file could not be written (nothing is left at `path`).
    #[error("cannot write figure {path}")]
    Io {
        /// Where it was to be written.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The plotting library failed while drawing.
    #[error("cannot draw figure {path}: {message}")]
    Draw {
        /// Where it was to be written.
        path: PathBuf,
        /// The library's message.
        message: String,
    },
    /// The data cannot be drawn as given.
    #[error("cannot draw figure {path}: {message}")]
    Input {
        /// Where it was to be written.
        path: PathBuf,
        /// What is wrong with the data and what to change.
        message: String,
    },
}

/// Short result alias of this module.
pub type Result<T> = std::result::Result<T, FigureError>;

// ---------------------------------------------------------------------------------------------
// Colours (distinct RGB values per role, so tests can count drawn items by colour).

const WALL: RGBColor = RGBColor(77, 77, 77);
const PARTITION: RGBColor = RGBColor(163, 163, 163);
const COLUMN: RGBColor = RGBColor(69, 90, 120);
const OPENING: RGBColor = RGBColor(166, 206, 227);
const OPENING_EDGE: RGBColor = RGBColor(49, 130, 189);
const OTHER_FILL: RGBColor = RGBColor(242, 242, 242);
const OTHER_HATCH: RGBColor = RGBColor(178, 178, 178);
const CEILING_EDGE: RGBColor = RGBColor(140, 140, 140);
const ROI_GREEN: RGBColor = RGBColor(35, 139, 69);
const NO_FLY_RED: RGBColor = RGBColor(215, 25, 28);
/// The no-fly zone's translucent fill over white, for the legend.
const NO_FLY_LIGHT: RGBColor = RGBColor(249, 217, 218);
const NEW_EDGE: RGBColor = RGBColor(123, 50, 148);
/// Stroke of a tag placement option tick in the plan view.
const OPTION_TICK: RGBColor = RGBColor(217, 95, 2);
/// The sim's flight loop (dashed).
const FLIGHT_LOOP: RGBColor = RGBColor(33, 102, 172);
/// Fill of a planned tag's segment in the heatmap.
const TAG_FILL: RGBColor = RGBColor(255, 127, 0);
/// The arrow along a planned tag's normal.
const TAG_ARROW: RGBColor = RGBColor(140, 45, 4);
const TEXT: RGBColor = RGBColor(20, 20, 20);
const GRID: RGBColor = RGBColor(225, 225, 225);
const BOUND_GREEN: RGBColor = RGBColor(44, 160, 44);
const KEPT_BAR: RGBColor = RGBColor(84, 112, 160);
const NEW_BAR: RGBColor = TAG_FILL;

/// Line colours of the series (Figure 11 rows by label, Figure 13 series by order); no green,
/// which is the bound's.
const SERIES: [RGBColor; 7] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(127, 127, 127),
    RGBColor(23, 190, 207),
    RGBColor(188, 189, 34),
];

fn row_colour(label: &str, k: usize) -> RGBColor {
    match label {
        "logdet" => SERIES[0],
        "trace" => SERIES[1],
        "mineig" => SERIES[2],
        "area" => SERIES[3],
        "random" => SERIES[4],
        _ => SERIES[(5 + k) % SERIES.len()],
    }
}

/// Normalized utility → colour: 0 red, 0.5 yellow, 1 green (Figure 12); clamped to [0, 1].
pub fn utility_colour(u: f64) -> RGBColor {
    const RED: (f64, f64, f64) = (215.0, 48.0, 39.0);
    const YELLOW: (f64, f64, f64) = (254.0, 224.0, 79.0);
    const GREEN: (f64, f64, f64) = (26.0, 152.0, 80.0);
    let u = if u.is_finite() {
        u.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (a, b, t) = if u < 0.5 {
        (RED, YELLOW, u / 0.5)
    } else {
        (YELLOW, GREEN, (u - 0.5) / 0.5)
    };
    let mix = |x: f64, y: f64| (x + (y - x) * t).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

// ---------------------------------------------------------------------------------------------
// Text helpers: the SVG backend writes `font-size = size / 1.24`; widths are estimated.

const FONT: &str = "sans-serif";

fn font(size_px: f64) -> TextStyle<'static> {
    // plotters divides the size by 1.24 when it writes the SVG: give it the size we want to see.
    (FONT, size_px * 1.24).into_font().color(&TEXT)
}

fn font_at(size_px: f64, h: HPos, v: VPos) -> TextStyle<'static> {
    font(size_px).pos(Pos::new(h, v))
}

/// Estimated width of `text` at `size_px` (average glyph of a sans-serif font).
fn text_width_px(text: &str, size_px: f64) -> f64 {
    // Advance widths of DejaVu Sans / Helvetica-like faces, in em.
    let em: f64 = text
        .chars()
        .map(|c| match c {
            'A'..='Z' | 'm' | 'w' | '²' => 0.75,
            '0'..='9' => 0.66,
            'i' | 'j' | 'l' | '.' | ',' | ':' | ';' | '\'' | '|' | '!' => 0.30,
            ' ' | '(' | ')' | '-' | 'f' | 't' | 'r' => 0.38,
            _ => 0.60,
        })
        .sum();
    em * size_px
}

/// A pixel box, for keeping labels apart.
#[derive(Clone, Copy, Debug)]
struct PxBox {
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
}

impl PxBox {
    fn around(center: (f64, f64), w: f64, h: f64) -> PxBox {
        PxBox {
            x0: center.0 - w / 2.0,
            y0: center.1 - h / 2.0,
            x1: center.0 + w / 2.0,
            y1: center.1 + h / 2.0,
        }
    }
    fn overlaps(&self, o: &PxBox) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }
}

// ---------------------------------------------------------------------------------------------
// Rendering and writing.

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;
type PlanChart<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Renders `size` pixels with `draw` into a string, then writes it atomically to `path`.
fn render(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Area) -> std::result::Result<(), String>,
) -> Result<()> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        let drawn = root
            .fill(&WHITE)
            .map_err(|e| e.to_string())
            .and_then(|_| draw(&root))
            .and_then(|_| root.present().map_err(|e| e.to_string()));
        drawn.map_err(|message| FigureError::Draw {
            path: path.to_path_buf(),
            message,
        })?;
    }
    if !(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>")) {
        return Err(FigureError::Draw {
            path: path.to_path_buf(),
            message: "the SVG backend produced an incomplete document".into(),
        });
    }
    write_atomically(path, svg.as_bytes()).map_err(|source| FigureError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// A centred title (text, size px, baseline centre y) over a grey 14 px subtitle (text, y).
fn draw_heading(
    root: &Area,
    width_px: u32,
    title: (&str, f64, i32),
    subtitle: (&str, i32),
) -> std::result::Result<(), String> {
    let x = (width_px / 2) as i32;
    root.draw(&Text::new(
        title.0.to_string(),
        (x, title.2),
        font_at(title.1, HPos::Center, VPos::Center),
    ))
    .map_err(de)?;
    root.draw(&Text::new(
        subtitle.0.to_string(),
        (x, subtitle.1),
        font_at(14.0, HPos::Center, VPos::Center).color(&RGBColor(90, 90, 90)),
    ))
    .map_err(de)
}

fn de<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

fn input_err(path: &Path, message: impl Into<String>) -> FigureError {
    FigureError::Input {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

// ---------------------------------------------------------------------------------------------
// Plan-view geometry helpers.

type P2 = (f64, f64);

fn pts(poly: &[planner::math::Pt2]) -> Vec<P2> {
    poly.iter().map(|p| (p.x, p.y)).collect()
}

fn closed(mut v: Vec<P2>) -> Vec<P2> {
    if let Some(&first) = v.first() {
        v.push(first);
    }
    v
}

/// Segments of the hatch lines `x − y = c` (45°, spaced `spacing` apart along x) inside `poly`
/// (even-odd rule).
fn hatch_segments(poly: &[P2], spacing: f64) -> Vec<[P2; 2]> {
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

fn bbox(points: impl IntoIterator<Item = P2>) -> (P2, P2) {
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
fn distinct_cells(scene: &Scene, p: usize) -> usize {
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
fn option_spots(scene: &Scene, p: usize) -> Vec<(P2, P2)> {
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
fn kind_style(kind: ElementKind) -> (Option<RGBColor>, RGBColor, bool) {
    match kind {
        ElementKind::Wall => (Some(WALL), WALL, false),
        ElementKind::Partition => (Some(PARTITION), PARTITION, false),
        ElementKind::Column => (Some(COLUMN), COLUMN, false),
        ElementKind::Door | ElementKind::Window => (Some(OPENING), OPENING_EDGE, false),
        ElementKind::Ceiling => (None, CEILING_EDGE, false),
        ElementKind::Other => (Some(OTHER_FILL), OTHER_HATCH, true),
    }
}

fn kind_label(kind: ElementKind) -> &'static str {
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
fn clip_to_box(poly: &[P2], lo: P2, hi: P2) -> Vec<P2> {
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
fn outline_inside(poly: &[P2], view: Option<(P2, P2)>) -> Vec<Vec<P2>> {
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

/// Draws the standing elements of phase `p` (clipped to `view` when given); elements built in
/// `p` (p > 0) get a purple halo when `mark_new`.
fn draw_elements(
    chart: &mut PlanChart,
    scenario: &Scenario,
    p: usize,
    px_per_m: f64,
    mark_new: bool,
    view: Option<(P2, P2)>,
) -> std::result::Result<(), String> {
    let hatch_m = 7.0 / px_per_m;
    // Ceilings first (outlines), then other, then openings, then solid elements on top.
    let rank = |k: ElementKind| match k {
        ElementKind::Ceiling => 0,
        ElementKind::Other => 1,
        ElementKind::Door | ElementKind::Window => 2,
        _ => 3,
    };
    let mut standing: Vec<&Element> = scenario.standing(p).collect();
    standing.sort_by_key(|e| rank(e.kind));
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

/// A legend entry: a swatch and its label.
#[derive(Clone)]
enum Swatch {
    Fill(RGBColor),
    Hatched(RGBColor, RGBColor),
    Outline(RGBColor, u32),
    Translucent(RGBColor),
    Tick(RGBColor),
    Tag,
    LineMarker(RGBColor),
    Band(RGBColor),
    Dashed(RGBColor),
}

/// Draws legend entries in rows across `area` (pixel space), `font_px` text; returns the rows used.
fn draw_legend(
    area: &Area,
    entries: &[(Swatch, String)],
    font_px: f64,
    columns: Option<usize>,
) -> std::result::Result<usize, String> {
    let (w, _) = area.dim_in_pixel();
    let sw = (font_px * 2.0) as i32;
    let sh = (font_px * 0.9) as i32;
    let row_h = (font_px * 1.7) as i32;
    let pad = (font_px * 0.6) as i32;
    let widths: Vec<i32> = entries
        .iter()
        .map(|(_, t)| sw + pad + text_width_px(t, font_px) as i32 + 2 * pad)
        .collect();
    let col_w = widths.iter().copied().max().unwrap_or(0);
    let (mut x, mut y, mut rows) = (pad, pad, 1usize);
    for (k, ((swatch, label), &wk)) in entries.iter().zip(&widths).enumerate() {
        let step = if columns.is_some() { col_w } else { wk };
        let wrap = match columns {
            Some(c) => k > 0 && k % c == 0,
            None => x + step > w as i32 && x > pad,
        };
        if wrap {
            x = pad;
            y += row_h;
            rows += 1;
        }
        let (x0, y0, x1, y1) = (x, y + (row_h - sh) / 2, x + sw, y + (row_h + sh) / 2);
        let ym = (y0 + y1) / 2;
        match swatch {
            Swatch::Fill(c) => area
                .draw(&Rectangle::new([(x0, y0), (x1, y1)], c.filled()))
                .map_err(de)?,
            Swatch::Hatched(f, h) => {
                area.draw(&Rectangle::new([(x0, y0), (x1, y1)], f.filled()))
                    .map_err(de)?;
                for d in (0..(x1 - x0 + y1 - y0)).step_by(6) {
                    // 45° lines clipped to the swatch
                    let (ax, ay) = (x0 + d.min(x1 - x0), y1 - (d - (x1 - x0)).max(0));
                    let (bx, by) = (x0 + (d - (y1 - y0)).max(0), y1 - d.min(y1 - y0));
                    area.draw(&PathElement::new(
                        vec![(ax, ay), (bx, by)],
                        h.stroke_width(1),
                    ))
                    .map_err(de)?;
                }
                area.draw(&Rectangle::new([(x0, y0), (x1, y1)], h.stroke_width(1)))
                    .map_err(de)?;
            }
            Swatch::Outline(c, wpx) => area
                .draw(&Rectangle::new([(x0, y0), (x1, y1)], c.stroke_width(*wpx)))
                .map_err(de)?,
            Swatch::Translucent(c) => {
                area.draw(&Rectangle::new([(x0, y0), (x1, y1)], c.mix(0.15).filled()))
                    .map_err(de)?;
                area.draw(&Rectangle::new([(x0, y0), (x1, y1)], c.stroke_width(2)))
                    .map_err(de)?;
            }
            Swatch::Dashed(c) => {
                for k in 0..3 {
                    let xa = x0 + k * sw / 3;
                    area.draw(&PathElement::new(
                        vec![(xa, ym), (xa + sw / 5, ym)],
                        c.stroke_width(2),
                    ))
                    .map_err(de)?;
                }
            }
            Swatch::Tick(c) => {
                area.draw(&PathElement::new(
                    vec![(x0, y1), (x1, y1)],
                    WALL.stroke_width(3),
                ))
                .map_err(de)?;
                for k in 0..4 {
                    let xt = x0 + 3 + k * (sw - 6) / 3;
                    area.draw(&PathElement::new(
                        vec![(xt, y1), (xt, y0)],
                        c.stroke_width(2),
                    ))
                    .map_err(de)?;
                }
            }
            Swatch::Tag => {
                area.draw(&PathElement::new(
                    vec![(x0, y1), (x1, y1)],
                    WALL.stroke_width(3),
                ))
                .map_err(de)?;
                // a thick line, not a polygon: polygons of TAG_FILL are the plan's tags
                area.draw(&PathElement::new(
                    vec![(x0 + sw / 4, y1 - 2), (x1 - sw / 4, y1 - 2)],
                    TAG_FILL.stroke_width(5),
                ))
                .map_err(de)?;
                let xm = (x0 + x1) / 2;
                area.draw(&PathElement::new(
                    vec![
                        (xm, y1 - 4),
                        (xm, y0),
                        (xm - 3, y0 + 4),
                        (xm, y0),
                        (xm + 3, y0 + 4),
                    ],
                    TAG_ARROW.stroke_width(2),
                ))
                .map_err(de)?;
            }
            Swatch::LineMarker(c) => {
                area.draw(&PathElement::new(
                    vec![(x0, ym), (x1, ym)],
                    c.stroke_width(2),
                ))
                .map_err(de)?;
                area.draw(&Circle::new(((x0 + x1) / 2, ym), 4, c.filled()))
                    .map_err(de)?;
            }
            Swatch::Band(c) => {
                area.draw(&Rectangle::new([(x0, y0), (x1, y1)], c.mix(0.2).filled()))
                    .map_err(de)?;
                area.draw(&PathElement::new(
                    vec![(x0, ym), (x1, ym)],
                    c.stroke_width(3),
                ))
                .map_err(de)?;
            }
        }
        area.draw(&Text::new(
            label.clone(),
            (x1 + pad, y + row_h / 2),
            font_at(font_px, HPos::Left, VPos::Center),
        ))
        .map_err(de)?;
        x += step;
    }
    Ok(rows)
}

/// Sizes of a plan panel: margins, label areas and title strip, pixels.
#[derive(Clone, Copy)]
struct PanelLayout {
    margin: u32,
    x_label: u32,
    y_label: u32,
    title: u32,
}

impl PanelLayout {
    fn size_for(&self, plot: (u32, u32)) -> (u32, u32) {
        (
            plot.0 + 2 * self.margin + self.y_label,
            plot.1 + 2 * self.margin + self.x_label + self.title,
        )
    }
}

/// Builds an equal-aspect chart over the data box `lo..hi` in `area` (below a title strip of
/// `layout.title` pixels, where `title` is written), returning it and its scale (px per metre).
fn plan_chart<'a, 'b>(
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

fn format_m(v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{}", v.round() as i64)
    } else {
        format!("{v:.1}")
    }
}

/// A tick value with as many decimals as a tick `step` needs.
fn format_tick(v: f64, step: f64) -> String {
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10().floor()).max(0.0) as usize
    } else {
        2
    };
    format!("{v:.decimals$}")
}

/// 1, 2 or 5 times a power of ten, at least `raw`.
fn nice_step(raw: f64) -> f64 {
    let p = 10f64.powf(raw.max(1e-9).log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * p)
        .find(|&s| s >= raw)
        .unwrap_or(10.0 * p)
}

/// Draws polygon outlines with translucent fill, optional hatch, and id labels at their top
/// left corner (inside), avoiding `taken` label boxes.
fn draw_zones(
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
type Zones = Vec<(Vec<P2>, String)>;

fn active_zones(scenario: &Scenario, p: usize) -> (Zones, Zones) {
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
fn plan_extent(scenario: &Scenario) -> (P2, P2) {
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

fn area_text(scenario: &Scenario) -> String {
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

// ---------------------------------------------------------------------------------------------
// 1. Plan view.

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

fn legend_rows_estimate(entries: &[(Swatch, String)], font_px: f64, width: u32) -> u32 {
    let pad = font_px * 0.6;
    let mut rows = 1;
    let mut x = pad;
    for (_, t) in entries {
        let w = font_px * 2.0 + pad + text_width_px(t, font_px) + 2.0 * pad;
        if x + w > width as f64 && x > pad {
            rows += 1;
            x = pad;
        }
        x += w;
    }
    rows
}

/// The dashes of the polyline `pts`: `on` long, `off` apart, in its units, continuing across
/// its corners.
fn dashed(pts: &[P2], on: f64, off: f64) -> Vec<Vec<P2>> {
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
fn plan_legend(scenario: &Scenario, heatmap_phase: Option<usize>) -> Vec<(Swatch, String)> {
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

// ---------------------------------------------------------------------------------------------
// 2. Heatmap of a phase's plan.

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
fn draw_tags(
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

fn draw_colour_bar(area: &Area, layout: PanelLayout) -> std::result::Result<(), String> {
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

// ---------------------------------------------------------------------------------------------
// 3. RMSE against the tag count (Figure 11).

/// Figure 11: one panel per trajectory, position RMSE [cm] against the maximum tag count, a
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
    let (cmin, cmax) = (
        *table.counts.iter().min().unwrap() as f64,
        *table.counts.iter().max().unwrap() as f64,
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
        "Position RMSE against the maximum number of tags, phase {} ({} options)",
        table.phase, table.options
    );
    let sub = format!("mean ± std over {} seeds", table.seeds.len());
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
                .x_desc("maximum number of tags (share of the options)")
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
                let pts_: Vec<(f64, f64, f64)> = counts
                    .iter()
                    .zip(&r.cells)
                    .filter(|(_, c)| finite(c.mean_cm))
                    .map(|(&n, c)| {
                        (
                            n as f64 + off,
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
fn draw_x_ticks<CT>(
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
// 4. Fitness trace (Figure 13, left).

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
// 5. Deployment over time (Figure 15).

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

#[cfg(test)]
mod tests {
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
                })
                .collect::<Vec<_>>()
        };
        LocalizabilityTable {
            phase: "T3".into(),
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
            svg.contains("with cost")
                && svg.contains("without cost")
                && svg.contains("GA convergence")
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
}

//! The paper's figures as SVG (plotters' SVG backend, text as SVG `<text>`, no font files).
//!
//! | function | figure | file |
//! |---|---|---|
//! | [`plan_view_svg`] | Figure 8 / 10: the project's plan view, one panel per phase | `plan_view.rs` |
//! | [`plan_heatmap_svg`] | Figure 12 / 14: one phase's plan over its normalized cell utilities | `heatmap.rs` |
//! | [`rmse_vs_tags_svg`] | Figure 11: RMSE against the maximum tag count, a panel a trajectory | `charts.rs` |
//! | [`fitness_trace_svg`] | Figure 13 (left): best fitness per GA iteration | `charts.rs` |
//! | [`deployment_svg`] | Figure 15: tags kept from the previous phase and newly added, per phase | `charts.rs` |
//!
//! `floor.rs` draws the building in plan for the plan view and the heatmap; this file holds the
//! colours, text, rendering, legends and ticks every figure shares.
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

mod charts;
mod floor;
mod heatmap;
mod plan_view;
#[cfg(test)]
mod tests;

pub use charts::{deployment_svg, fitness_trace_svg, rmse_vs_tags_svg};
pub use floor::enclosed_floor_area_m2;
pub use heatmap::plan_heatmap_svg;
pub use plan_view::plan_view_svg;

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
// Legends and axis ticks, shared by every figure.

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

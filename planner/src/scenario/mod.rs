//! Scenario loading: a 4D model in one TOML file (DESIGN.md, "The scenario format"), parsed
//! into raw serde structs, then validated once into a [`Scenario`] the rest of the code trusts.
//!
//! Every mistake in a file is reported with the file and either the line and column (syntax
//! errors, unknown keys, wrong types: TOML's own spans) or the id of the element, ROI or no-fly
//! zone and its line, and says what to change. Overrides from the command line
//! (`--set section.key=value`, values in TOML syntax) are applied before validation.

mod fixed;
mod params;

pub use params::*;

use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::geometry::{self, Aabb2};
use crate::math::{Pt2, Real};

/// The embedded default scenario: the 64 m² sample unit of the paper's validation.
pub const SAMPLE_UNIT_TOML: &str = include_str!("../../../scenarios/sample-unit.toml");
/// The embedded large project (470 m², five phases).
pub const LARGE_PROJECT_TOML: &str = include_str!("../../../scenarios/large-project.toml");
/// Overrides that give the sample unit the full lookup table of the speed targets (the
/// benchmarks and the README's measured figures): sizes 12, 16.5 and 23 cm, heights 1.0 and
/// 1.5 m, altitudes 1.5 and 2.0 m, in all three phases.
pub const FULL_TABLE_OVERRIDES: [&str; 4] = [
    "tags.sizes_m=[0.12, 0.165, 0.23]",
    "tags.accessibility=[0.5, 1.0, 0.5]",
    "tags.heights_m=[1.0, 1.5]",
    "planning.altitudes_m=[1.5, 2.0]",
];

/// A scenario that cannot be used, and where.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario {path}")]
    Io {
        /// The path given.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// TOML syntax, unknown key, or a value of the wrong type; the message has line and column.
    #[error("{origin}: {message}")]
    Toml {
        /// File name.
        origin: String,
        /// TOML's message with its location.
        message: String,
    },
    /// A command-line override that does not apply.
    #[error("override `{assignment}`: {message}")]
    Override {
        /// The `--set` argument.
        assignment: String,
        /// What is wrong.
        message: String,
    },
    /// A value that parses but cannot be planned with.
    #[error("{origin}{at}: {message}")]
    Invalid {
        /// File name.
        origin: String,
        /// `:line` where the offending item is found, or empty.
        at: String,
        /// What is wrong and what to change.
        message: String,
    },
}

/// Kinds of building elements.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ElementKind {
    /// Load-bearing or envelope wall.
    Wall,
    /// Interior partition.
    Partition,
    /// Column.
    Column,
    /// Door (not installable).
    Door,
    /// Window (not installable).
    Window,
    /// Ceiling or slab.
    Ceiling,
    /// Anything else.
    Other,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawProject {
    name: String,
    #[serde(default)]
    description: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPhase {
    name: String,
    #[serde(default)]
    date: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawElement {
    id: String,
    kind: ElementKind,
    #[serde(deserialize_with = "fixed::points")]
    footprint: Vec<[Real; 2]>,
    #[serde(deserialize_with = "fixed::array")]
    z: [Real; 2],
    #[serde(default)]
    installable: Option<bool>,
    #[serde(default)]
    built: Option<String>,
    #[serde(default)]
    removed: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRoi {
    id: String,
    #[serde(deserialize_with = "fixed::points")]
    polygon: Vec<[Real; 2]>,
    #[serde(default = "one")]
    importance: Real,
    #[serde(default)]
    phases: Option<Vec<String>>,
}

fn one() -> Real {
    1.0
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNoFly {
    id: String,
    #[serde(deserialize_with = "fixed::points")]
    polygon: Vec<[Real; 2]>,
    #[serde(default, deserialize_with = "fixed::option_array")]
    z: Option<[Real; 2]>,
    #[serde(default)]
    phases: Option<Vec<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    project: RawProject,
    #[serde(rename = "phase", default)]
    phases: Vec<RawPhase>,
    #[serde(rename = "element", default)]
    elements: Vec<RawElement>,
    #[serde(rename = "roi", default)]
    rois: Vec<RawRoi>,
    #[serde(rename = "no_fly", default)]
    no_fly: Vec<RawNoFly>,
    #[serde(default)]
    tags: TagParams,
    #[serde(default)]
    planning: PlanningParams,
    #[serde(default)]
    uav: UavParams,
    #[serde(default)]
    cost: CostParams,
    #[serde(default)]
    ga: GaParams,
    #[serde(default)]
    flight: FlightParams,
}

/// A construction phase (T1, T2, ...).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Phase {
    /// Name, unique.
    pub name: String,
    /// Date, as written.
    pub date: Option<String>,
}

/// A building element in plan view, alive in phases `built ≤ p < removed`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Element {
    /// Unique id.
    pub id: String,
    /// Kind.
    pub kind: ElementKind,
    /// Footprint, counter-clockwise (reoriented if the file gave it clockwise), metres.
    pub footprint: Vec<Pt2>,
    /// Bottom and top elevation, metres.
    pub z_m: [Real; 2],
    /// Whether tags may be installed on it.
    pub installable: bool,
    /// Index of the first phase it stands in.
    pub built: usize,
    /// Index of the first phase it no longer stands in.
    pub removed: Option<usize>,
}

impl Element {
    /// Whether it stands in phase `p` (`built ≤ p < removed`).
    pub fn stands_in(&self, p: usize) -> bool {
        p >= self.built && self.removed.is_none_or(|r| p < r)
    }

    /// Whether it stands in phase `p` and its z-range contains altitude `z` (a slice obstacle).
    pub fn obstructs(&self, p: usize, z: Real) -> bool {
        self.stands_in(p) && self.z_m[0] <= z && z <= self.z_m[1]
    }
}

/// A region of interest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Roi {
    /// Unique id.
    pub id: String,
    /// Polygon, counter-clockwise, metres.
    pub polygon: Vec<Pt2>,
    /// I_roi of Eq. 17.
    pub importance: Real,
    /// Indices of the phases it is active in.
    pub phases: Vec<usize>,
}

/// A no-fly zone.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NoFly {
    /// Unique id.
    pub id: String,
    /// Polygon, counter-clockwise, metres.
    pub polygon: Vec<Pt2>,
    /// Altitudes it covers, metres (`None`: all).
    pub z_m: Option<[Real; 2]>,
    /// Indices of the phases it is active in.
    pub phases: Vec<usize>,
}

impl NoFly {
    /// Whether it forbids altitude `z` in phase `p`.
    pub fn covers(&self, p: usize, z: Real) -> bool {
        self.phases.contains(&p) && self.z_m.is_none_or(|[a, b]| a <= z && z <= b)
    }
}

/// A validated scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    /// `[project] name`.
    pub name: String,
    /// `[project] description`.
    pub description: Option<String>,
    /// Where it was read from (a path, or `<embedded sample-unit>`).
    pub origin: String,
    /// SHA-256 of the file's bytes, hex.
    pub content_sha256: String,
    /// Overrides applied on top of the file, as given.
    pub overrides: Vec<String>,
    /// Phases, in order.
    pub phases: Vec<Phase>,
    /// Building elements.
    pub elements: Vec<Element>,
    /// Regions of interest.
    pub rois: Vec<Roi>,
    /// No-fly zones.
    pub no_fly: Vec<NoFly>,
    /// `[tags]`.
    pub tags: TagParams,
    /// `[planning]`.
    pub planning: PlanningParams,
    /// `[uav]`.
    pub uav: UavParams,
    /// `[cost]`.
    pub cost: CostParams,
    /// `[ga]`.
    pub ga: GaParams,
    /// `[flight]`.
    pub flight: FlightParams,
}

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Scenario::parse(&text, &path.display().to_string(), overrides)
    }

    /// The embedded sample unit, with overrides.
    pub fn sample_unit(overrides: &[String]) -> Result<Scenario, ScenarioError> {
        Scenario::parse(SAMPLE_UNIT_TOML, "<embedded sample-unit>", overrides)
    }

    /// The embedded sample unit with [`FULL_TABLE_OVERRIDES`].
    pub fn sample_unit_full_table() -> Scenario {
        Scenario::sample_unit(&FULL_TABLE_OVERRIDES.map(String::from))
            .expect("the embedded sample unit takes its own overrides")
    }

    /// The embedded large project, with overrides.
    pub fn large_project(overrides: &[String]) -> Result<Scenario, ScenarioError> {
        Scenario::parse(LARGE_PROJECT_TOML, "<embedded large-project>", overrides)
    }

    /// Reads `path`, or the embedded sample unit when `path` is `None`.
    pub fn load_or_default(
        path: Option<&Path>,
        overrides: &[String],
    ) -> Result<Scenario, ScenarioError> {
        match path {
            Some(p) => Scenario::load(p, overrides),
            None => Scenario::sample_unit(overrides),
        }
    }

    /// Parses and validates scenario text; `origin` names it in messages.
    pub fn parse(
        text: &str,
        origin: &str,
        overrides: &[String],
    ) -> Result<Scenario, ScenarioError> {
        let toml_err = |e: toml::de::Error| ScenarioError::Toml {
            origin: origin.to_string(),
            message: e.to_string().trim_end().to_string(),
        };
        // Parse the file as written first, so its errors carry the file's lines and columns.
        let mut raw: RawScenario = toml::from_str(text).map_err(toml_err)?;
        if !overrides.is_empty() {
            let mut table: toml::Table = text.parse().map_err(toml_err)?;
            for assignment in overrides {
                apply_override(&mut table, assignment)?;
            }
            raw = RawScenario::deserialize(toml::Value::Table(table)).map_err(|e| {
                // toml puts "in `section.key`" on a line of its own: one line, in brackets.
                let message = e.to_string();
                let message = match message.trim_end().split_once("\nin `") {
                    Some((what, place)) => format!("{what} (in `{place})"),
                    None => message.trim_end().to_string(),
                };
                // Name the override the error is about (its section and key appear in the
                // message: "… (in `uav.camera_offset_m`)", "unknown field `popsize` … (in `ga`)"),
                // the last one given if several set the same key; else all of them.
                let about = overrides.iter().rev().find(|o| {
                    let (key, _) = override_parts(o);
                    let (section, field) = key.split_once('.').unwrap_or((key, ""));
                    message.contains(&format!("`{key}`"))
                        || (message.contains(&format!("`{field}`"))
                            && message.contains(&format!("`{section}`")))
                });
                ScenarioError::Override {
                    assignment: about.cloned().unwrap_or_else(|| overrides.join(" ")),
                    message,
                }
            })?;
        }
        let sha = Sha256::digest(text.as_bytes());
        let content_sha256 = sha.iter().map(|b| format!("{b:02x}")).collect();
        // A value the file does not hold is named as the override's.
        validate(raw, text, origin, content_sha256, overrides.to_vec()).map_err(|e| match e {
            ScenarioError::Invalid {
                origin,
                at,
                message,
            } => {
                let about = overrides.iter().rev().find(|o| {
                    let (key, _) = override_parts(o);
                    key.split_once('.').is_some_and(|(section, field)| {
                        message.contains(&format!("[{section}] {field}"))
                    })
                });
                let message = match about {
                    Some(o) => format!("{message} (set by the override `{o}`)"),
                    None => message,
                };
                ScenarioError::Invalid {
                    origin,
                    at,
                    message,
                }
            }
            other => other,
        })
    }

    /// Index of the phase named `name`.
    pub fn phase_index(&self, name: &str) -> Option<usize> {
        self.phases.iter().position(|p| p.name == name)
    }

    /// The phase names, comma-separated, for messages that list the choices.
    pub fn phase_names(&self) -> String {
        self.phases
            .iter()
            .map(|p| p.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The elements standing in phase `p`.
    pub fn standing(&self, p: usize) -> impl Iterator<Item = &Element> {
        self.elements.iter().filter(move |e| e.stands_in(p))
    }

    /// The ROIs active in phase `p`.
    pub fn active_rois(&self, p: usize) -> impl Iterator<Item = &Roi> {
        self.rois.iter().filter(move |r| r.phases.contains(&p))
    }

    /// Bounding box of every element footprint (the building's extent).
    pub fn extent(&self) -> Aabb2 {
        Aabb2::of(
            self.elements
                .iter()
                .flat_map(|e| e.footprint.iter().copied()),
        )
    }
}

/// The key and the value of an override `section.key=value`, trimmed (the value empty when
/// there is no `=`).
pub fn override_parts(assignment: &str) -> (&str, &str) {
    let (key, value) = assignment.split_once('=').unwrap_or((assignment, ""));
    (key.trim(), value.trim())
}

fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), ScenarioError> {
    let err = |message: String| ScenarioError::Override {
        assignment: assignment.to_string(),
        message,
    };
    let (key, value) = assignment
        .split_once('=')
        .ok_or_else(|| err("expected `section.key=value`, e.g. `tags.max_per_phase=30`".into()))?;
    let path: Vec<&str> = key.trim().split('.').collect();
    const SECTIONS: [&str; 6] = ["tags", "planning", "uav", "cost", "ga", "flight"];
    if path.len() != 2 || !SECTIONS.contains(&path[0]) {
        return Err(err(format!(
            "the key must be `section.key` with section one of {}",
            SECTIONS.join(", ")
        )));
    }
    let value_text = value.trim();
    let parsed: toml::Value = match format!("v = {value_text}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").expect("just parsed"),
        // An array, table or quoted string that does not parse is a typo to report.
        Err(e) if value_text.starts_with(['[', '{', '"', '\'']) => {
            return Err(err(format!(
                "`{value_text}` is not a TOML value: {}",
                e.message().trim_end()
            )));
        }
        // A bare word is taken as a string (`flight.detection=logistic`).
        Err(_) => toml::Value::String(value_text.to_string()),
    };
    let section = table
        .entry(path[0].to_string())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()))
        .as_table_mut()
        .ok_or_else(|| err(format!("`{}` in the file is not a table", path[0])))?;
    section.insert(path[1].to_string(), parsed);
    Ok(())
}

/// The `:line` of the first line that gives `id = "<id>"`, for messages.
/// Where each entry of the array of tables `[[header]]` is, as `:line` (of its `id = ...`
/// line, else of its header), in file order; if the file does not write them as `[[header]]`
/// sections (an inline array), each is found by its id instead.
fn entry_lines<'a>(text: &str, header: &str, ids: impl Iterator<Item = &'a str>) -> Vec<String> {
    let ids: Vec<&str> = ids.collect();
    let compact: Vec<String> = text
        .lines()
        .map(|l| {
            let l = l.split('#').next().unwrap_or("");
            l.chars().filter(|c| !c.is_whitespace()).collect()
        })
        .collect();
    let marker = format!("[[{header}]]");
    let mut lines = Vec::new();
    // A table header (`[uav]`, `[[roi]]`), not a line of a multi-line array.
    let is_header = |c: &str| {
        c.starts_with("[[") || (c.starts_with('[') && c[1..].starts_with(char::is_alphabetic))
    };
    for (i, c) in compact.iter().enumerate() {
        if *c == marker {
            let line = match compact[i + 1..]
                .iter()
                .take_while(|c| !is_header(c))
                .position(|c| c.starts_with("id="))
            {
                Some(k) => i + 2 + k,
                None => i + 1,
            };
            lines.push(format!(":{line}"));
        }
    }
    if lines.len() == ids.len() {
        lines
    } else {
        ids.iter().map(|id| locate(text, id)).collect()
    }
}

fn locate(text: &str, id: &str) -> String {
    for (i, line) in text.lines().enumerate() {
        let compact: String = line.chars().filter(|c| !c.is_whitespace()).collect();
        if compact.starts_with(&format!("id=\"{id}\"")) {
            return format!(":{}", i + 1);
        }
    }
    String::new()
}

fn validate(
    raw: RawScenario,
    text: &str,
    origin: &str,
    content_sha256: String,
    overrides: Vec<String>,
) -> Result<Scenario, ScenarioError> {
    let invalid = |at: String, message: String| ScenarioError::Invalid {
        origin: origin.to_string(),
        at,
        message,
    };
    let top = |message: String| invalid(String::new(), message);

    if raw.phases.is_empty() {
        return Err(top(
            "no [[phase]]: add at least one, e.g. `[[phase]] name = \"T1\"`".into(),
        ));
    }
    let mut phases = Vec::new();
    for p in &raw.phases {
        if p.name.trim().is_empty() {
            return Err(top(
                "a [[phase]] has an empty name: give each phase a name, e.g. \"T1\"".into(),
            ));
        }
        if phases.iter().any(|q: &Phase| q.name == p.name) {
            return Err(top(format!(
                "phase `{}` is given twice: phase names must be unique",
                p.name
            )));
        }
        phases.push(Phase {
            name: p.name.clone(),
            date: p.date.clone(),
        });
    }
    let phase_of = |what: &str, id: &str, at: &str, name: &str| -> Result<usize, ScenarioError> {
        phases.iter().position(|p| p.name == name).ok_or_else(|| {
            let known: Vec<&str> = phases.iter().map(|p| p.name.as_str()).collect();
            invalid(
                at.to_string(),
                format!(
                    "{what} `{id}` names phase `{name}`, which is not a [[phase]]; use one of {}",
                    known.join(", ")
                ),
            )
        })
    };
    let phase_list = |what: &str,
                      id: &str,
                      at: &str,
                      names: &Option<Vec<String>>|
     -> Result<Vec<usize>, ScenarioError> {
        match names {
                None => Ok((0..phases.len()).collect()),
                Some(list) if list.is_empty() => Err(invalid(
                    at.to_string(),
                    format!("{what} `{id}` has phases = []: name the phases it is in, or leave `phases` out for every phase"),
                )),
                Some(list) => {
                    let mut v = list
                        .iter()
                        .map(|n| phase_of(what, id, at, n))
                        .collect::<Result<Vec<_>, _>>()?;
                    v.sort_unstable();
                    v.dedup();
                    Ok(v)
                }
            }
    };
    let polygon = |what: &str,
                   id: &str,
                   at: &str,
                   pts: &[[Real; 2]]|
     -> Result<Vec<Pt2>, ScenarioError> {
        let at = at.to_string();
        if pts.len() < 3 {
            return Err(invalid(
                at,
                format!(
                    "{what} `{id}` has {} vertices: a polygon needs at least 3",
                    pts.len()
                ),
            ));
        }
        if pts.iter().flatten().any(|v| !v.is_finite()) {
            return Err(invalid(
                at,
                format!("{what} `{id}` has a coordinate that is not a finite number"),
            ));
        }
        if let Some(v) = pts.iter().flatten().find(|v| v.abs() > MAX_COORDINATE_M) {
            return Err(invalid(
                at,
                format!(
                    "{what} `{id}` has a coordinate of {v} m: coordinates are metres from the project base point, at most {MAX_COORDINATE_M} m away"
                ),
            ));
        }
        let mut poly: Vec<Pt2> = pts.iter().map(|p| Pt2::new(p[0], p[1])).collect();
        if poly.len() > 3 && poly.first() == poly.last() {
            poly.pop(); // a closing vertex repeated
        }
        let n = poly.len();
        if let Some(k) = (0..n).find(|&k| poly[k] == poly[(k + 1) % n]) {
            return Err(invalid(
                at,
                format!(
                    "{what} `{id}` repeats vertex {} ({}, {}) as vertex {}: give each corner once",
                    k + 1,
                    poly[k].x,
                    poly[k].y,
                    (k + 1) % n + 1
                ),
            ));
        }
        if let Some((i, j)) = geometry::self_crossing(&poly) {
            return Err(invalid(
                at.clone(),
                format!("{what} `{id}` crosses itself (edges {i} and {j}); list its vertices in order around its boundary"),
            ));
        }
        if geometry::area(&poly) < 1e-9 {
            return Err(invalid(
                at,
                format!("{what} `{id}` has zero area: its vertices are collinear"),
            ));
        }
        if geometry::signed_area2(&poly) < 0.0 {
            poly.reverse();
        }
        Ok(poly)
    };

    let mut elements: Vec<Element> = Vec::new();
    let element_at = entry_lines(text, "element", raw.elements.iter().map(|e| e.id.as_str()));
    for (e, at) in raw.elements.iter().zip(&element_at) {
        let at = at.clone();
        // An id names the element in location keys (`<element>/e<edge>/p<position>/h<height>`).
        if e.id.trim().is_empty() || e.id.contains('/') {
            return Err(invalid(
                at,
                format!(
                    "element id `{}`: give a non-empty id without `/` (it begins every location key, `id/e0/p0/h0`)",
                    e.id
                ),
            ));
        }
        if elements.iter().any(|q| q.id == e.id) {
            return Err(invalid(
                at,
                format!("element id `{}` is used twice: ids must be unique", e.id),
            ));
        }
        let footprint = polygon("element", &e.id, &at, &e.footprint)?;
        if !(e.z[0].is_finite() && e.z[1].is_finite() && e.z[0] < e.z[1]) {
            return Err(invalid(
                at,
                format!(
                    "element `{}` has z = {:?}: give [bottom, top] with bottom < top",
                    e.id, e.z
                ),
            ));
        }
        let built = match &e.built {
            Some(n) => phase_of("element", &e.id, &at, n)?,
            None => 0,
        };
        let removed = match &e.removed {
            Some(n) => Some(phase_of("element", &e.id, &at, n)?),
            None => None,
        };
        if let Some(r) = removed {
            if r <= built {
                return Err(invalid(at, format!("element `{}` is removed in {} but built in {}: `removed` must come after `built`", e.id, phases[r].name, phases[built].name)));
            }
        }
        let default_installable = !matches!(e.kind, ElementKind::Door | ElementKind::Window);
        elements.push(Element {
            id: e.id.clone(),
            kind: e.kind,
            footprint,
            z_m: e.z,
            installable: e.installable.unwrap_or(default_installable),
            built,
            removed,
        });
    }
    if elements.is_empty() {
        return Err(top(
            "no [[element]]: a scenario needs the walls that tags go on".into(),
        ));
    }
    let extent = Aabb2::of(elements.iter().flat_map(|e| e.footprint.iter().copied()));
    // The UAV flies inside the building: at or above the tallest element it would fly over
    // every wall, see no tag face on, and score dead reckoning alone.
    let top_m = elements.iter().map(|e| e.z_m[1]).fold(Real::MIN, Real::max);
    let over = |what: &str, a: Real| {
        top(format!(
            "{what} {a} m is not below the tallest element's top ({top_m} m): the UAV would fly over the building; give an altitude inside it"
        ))
    };
    if let Some(&a) = raw.planning.altitudes_m.iter().find(|&&a| a >= top_m) {
        return Err(over("[planning] altitudes_m: the altitude", a));
    }
    if let Some(a) = raw.flight.altitude_m.filter(|&a| a >= top_m) {
        return Err(over("[flight] altitude_m =", a));
    }

    let mut rois: Vec<Roi> = Vec::new();
    let roi_at = entry_lines(text, "roi", raw.rois.iter().map(|r| r.id.as_str()));
    for (r, at) in raw.rois.iter().zip(&roi_at) {
        let at = at.clone();
        if rois.iter().any(|q| q.id == r.id) {
            return Err(invalid(at, format!("ROI id `{}` is used twice", r.id)));
        }
        let poly = polygon("ROI", &r.id, &at, &r.polygon)?;
        if let Some(v) = poly.iter().find(|v| !extent.contains(v, 1e-9)) {
            return Err(invalid(
                at,
                format!(
                    "ROI `{}` lies outside the building: its vertex ({}, {}) is outside the extent of the elements [{}, {}] × [{}, {}]; move the ROI inside the walls",
                    r.id, v.x, v.y, extent.min.x, extent.max.x, extent.min.y, extent.max.y
                ),
            ));
        }
        if !(r.importance > 0.0 && r.importance <= MAX_IMPORTANCE) {
            return Err(invalid(
                at,
                format!(
                    "ROI `{}` has importance {}: it must be positive, at most {MAX_IMPORTANCE:.0e} (a weight relative to the other ROIs)",
                    r.id, r.importance
                ),
            ));
        }
        rois.push(Roi {
            id: r.id.clone(),
            polygon: poly,
            importance: r.importance,
            phases: phase_list("ROI", &r.id, &at, &r.phases)?,
        });
    }
    if rois.is_empty() {
        return Err(top(
            "no [[roi]]: give at least one region of interest to plan for".into(),
        ));
    }

    let mut no_fly: Vec<NoFly> = Vec::new();
    let no_fly_at = entry_lines(text, "no_fly", raw.no_fly.iter().map(|n| n.id.as_str()));
    for (n, at) in raw.no_fly.iter().zip(&no_fly_at) {
        let at = at.clone();
        if no_fly.iter().any(|q| q.id == n.id) {
            return Err(invalid(at, format!("no-fly id `{}` is used twice", n.id)));
        }
        let poly = polygon("no-fly zone", &n.id, &at, &n.polygon)?;
        // (A zone may reach past the walls, a hoist's outside the façade, but one wholly
        // outside them keeps the UAV out of nothing: a typo.)
        let b = Aabb2::of(poly.iter().copied());
        if b.max.x < extent.min.x
            || b.min.x > extent.max.x
            || b.max.y < extent.min.y
            || b.min.y > extent.max.y
        {
            return Err(invalid(
                at,
                format!(
                    "no-fly zone `{}` lies wholly outside the building: [{}, {}] × [{}, {}] against the elements' [{}, {}] × [{}, {}]; move it over the part of the floor the UAV must avoid",
                    n.id, b.min.x, b.max.x, b.min.y, b.max.y, extent.min.x, extent.max.x, extent.min.y, extent.max.y
                ),
            ));
        }
        if let Some(z) = n.z {
            if z[0].is_nan() || z[1].is_nan() || z[0] >= z[1] {
                return Err(invalid(
                    at,
                    format!(
                        "no-fly zone `{}` has z = {:?}: give [bottom, top] with bottom < top",
                        n.id, z
                    ),
                ));
            }
        }
        no_fly.push(NoFly {
            id: n.id.clone(),
            polygon: poly,
            z_m: n.z,
            phases: phase_list("no-fly zone", &n.id, &at, &n.phases)?,
        });
    }

    for name in raw.flight.phase_waypoints.keys() {
        if !phases.iter().any(|p| &p.name == name) {
            let known: Vec<&str> = phases.iter().map(|p| p.name.as_str()).collect();
            return Err(top(format!(
                "[flight] phase_waypoints names phase `{name}`, which is not a [[phase]]; use one of {}",
                known.join(", ")
            )));
        }
    }
    validate_params(
        &raw.tags,
        &raw.planning,
        &raw.uav,
        &raw.cost,
        &raw.ga,
        &raw.flight,
    )
    .map_err(top)?;
    // The grid the ROIs span, before anything is built from it: each ROI's cells (of its
    // bounding box) and the phases it is planned in.
    let cells_and_phases: Vec<(Real, Real)> = rois
        .iter()
        .map(|r| {
            let b = geometry::Aabb2::of(r.polygon.iter().copied());
            let cells = ((b.max.x - b.min.x) / raw.planning.cell_m + 1.0)
                * ((b.max.y - b.min.y) / raw.planning.cell_m + 1.0);
            (cells, r.phases.len() as Real)
        })
        .collect();
    let roi_cells: Real = cells_and_phases.iter().map(|(c, _)| c).sum();
    if roi_cells > MAX_GRID_CELLS {
        return Err(top(format!(
            "[planning] cell_m = {} m makes about {roi_cells:.3e} grid cells over the ROIs, more than the {MAX_GRID_CELLS:.0e} the planner takes: use larger cells (0.5 m is the paper's)",
            raw.planning.cell_m
        )));
    }
    // And the lookup table's query poses: cells × the phases they are planned in × altitudes ×
    // yaw steps (an upper bound: cells inside obstacles are not posed).
    let yaw_steps = (360.0 / raw.planning.yaw_step_deg).ceil();
    let poses: Real = cells_and_phases.iter().map(|(c, p)| c * p).sum::<Real>()
        * raw.planning.altitudes_m.len() as Real
        * yaw_steps;
    if poses > MAX_QUERY_POSES {
        return Err(top(format!(
            "[planning] cell_m = {} m, {} altitudes and yaw_step_deg = {} make about {poses:.3e} query poses over the ROIs and their phases, more than the {MAX_QUERY_POSES:.0e} the planner takes (its lookup table needs about 1 GB a million): use larger cells, fewer altitudes or a larger yaw step",
            raw.planning.cell_m,
            raw.planning.altitudes_m.len(),
            raw.planning.yaw_step_deg
        )));
    }

    Ok(Scenario {
        name: raw.project.name,
        description: raw.project.description,
        origin: origin.to_string(),
        content_sha256,
        overrides,
        phases,
        elements,
        rois,
        no_fly,
        tags: raw.tags,
        planning: raw.planning,
        uav: raw.uav,
        cost: raw.cost,
        ga: raw.ga,
        flight: raw.flight,
    })
}

fn positive(name: &str, v: Real) -> Result<(), String> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(format!("{name} = {v}: it must be a positive number"))
    }
}

/// The first 12 hex digits of a SHA-256 (`content_sha256`), as messages and summaries show
/// it: enough to tell scenario files apart at a glance.
pub fn sha256_prefix(sha256_hex: &str) -> &str {
    sha256_hex.get(..12).unwrap_or(sha256_hex)
}

/// Farthest a coordinate may lie from the project base point, metres (100 km).
pub const MAX_COORDINATE_M: Real = 1e5;

/// Most grid cells the ROIs may span (cells × altitudes × yaw steps are the table's poses).
pub const MAX_GRID_CELLS: Real = 2e6;

/// Most query poses of the lookup table (cells × phases × altitudes × yaw steps, estimated
/// from the ROIs' extent): about 1 GB of table a million.
pub const MAX_QUERY_POSES: Real = 3e6;

/// Most yaw steps per cell (0.1° steps).
pub const MAX_YAW_STEPS: Real = 3600.0;

/// The corner-noise standard deviations the planner takes, pixels: beyond them the Fisher
/// information of a tag (∝ 1/σ²) overflows or vanishes against the metrics' `1 +`.
pub const MIN_SIGMA_PX: Real = 1e-3;
/// See [`MIN_SIGMA_PX`].
pub const MAX_SIGMA_PX: Real = 1e3;

/// The largest ROI importance (Eq. 17 weights ROIs against each other).
pub const MAX_IMPORTANCE: Real = 1e6;

/// Most members of a GA population.
pub const MAX_POPULATION: usize = 100_000;

/// The highest id of the tag36h11 family (587 codes).
pub const MAX_TAG36H11_ID: u32 = 586;

/// Most tag sizes a scenario may offer (a gene value is a size index, and the fitness keeps a
/// 4-bit digit per size of each pose's view of a location).
pub const MAX_TAG_SIZES: usize = 15;

fn validate_params(
    t: &TagParams,
    p: &PlanningParams,
    u: &UavParams,
    c: &CostParams,
    g: &GaParams,
    f: &FlightParams,
) -> Result<(), String> {
    if t.sizes_m.is_empty() {
        return Err(
            "[tags] sizes_m is empty: give at least one tag side length, e.g. sizes_m = [0.165]"
                .into(),
        );
    }
    if t.sizes_m.len() > MAX_TAG_SIZES {
        return Err(format!(
            "[tags] sizes_m has {} entries: at most {MAX_TAG_SIZES} tag sizes are supported",
            t.sizes_m.len()
        ));
    }
    for s in &t.sizes_m {
        positive("[tags] sizes_m entry", *s)?;
    }
    for (name, list) in [
        ("[tags] sizes_m", &t.sizes_m),
        ("[tags] heights_m", &t.heights_m),
        ("[planning] altitudes_m", &p.altitudes_m),
    ] {
        if let Some((k, v)) = list
            .iter()
            .enumerate()
            .find(|(k, v)| list[..*k].contains(v))
        {
            return Err(format!(
                "{name} gives {v} twice (entries {} and {}): give each once",
                list.iter().position(|x| x == v).unwrap_or(0) + 1,
                k + 1
            ));
        }
    }
    if t.first_tag_id > MAX_TAG36H11_ID {
        return Err(format!(
            "[tags] first_tag_id = {}: tag36h11 has ids 0-{MAX_TAG36H11_ID}",
            t.first_tag_id
        ));
    }
    if t.accessibility.len() != t.sizes_m.len() {
        return Err(format!(
            "[tags] accessibility has {} entries but sizes_m has {}: give one α per size",
            t.accessibility.len(),
            t.sizes_m.len()
        ));
    }
    for a in &t.accessibility {
        if !(*a > 0.0 && *a <= 1.0) {
            return Err(format!(
                "[tags] accessibility entry {a}: α must lie in (0, 1] (Eq. 18)"
            ));
        }
    }
    if t.heights_m.is_empty() {
        return Err("[tags] heights_m is empty: give at least one installation height".into());
    }
    for h in &t.heights_m {
        positive("[tags] heights_m entry", *h)?;
    }
    if t.max_per_phase == 0 {
        return Err("[tags] max_per_phase = 0: allow at least one tag a phase".into());
    }
    positive("[tags] spacing_m", t.spacing_m)?;
    if p.altitudes_m.is_empty() {
        return Err("[planning] altitudes_m is empty: give at least one flight altitude".into());
    }
    for a in &p.altitudes_m {
        positive("[planning] altitudes_m entry", *a)?;
    }
    positive("[planning] cell_m", p.cell_m)?;
    if !(p.yaw_step_deg > 0.0 && p.yaw_step_deg <= 360.0) {
        return Err(format!(
            "[planning] yaw_step_deg = {}: it must lie in (0, 360]",
            p.yaw_step_deg
        ));
    }
    let steps = (360.0 / p.yaw_step_deg).round();
    if ((steps * p.yaw_step_deg) - 360.0).abs() > 1e-9 {
        return Err(format!(
            "[planning] yaw_step_deg = {}: it must divide 360, so that the yaws cover the circle evenly (e.g. 10, 20, 30, 45)",
            p.yaw_step_deg
        ));
    }
    if 360.0 / p.yaw_step_deg > MAX_YAW_STEPS {
        return Err(format!(
            "[planning] yaw_step_deg = {}: at most {MAX_YAW_STEPS} yaw steps a cell, so at least {} degrees",
            p.yaw_step_deg,
            360.0 / MAX_YAW_STEPS
        ));
    }
    for (n, v) in [
        ("fu_px", u.fu_px),
        ("fv_px", u.fv_px),
        ("camera_rate_hz", u.camera_rate_hz),
        ("dov_m", u.dov_m),
        ("sigma_px", u.sigma_px),
        ("odometry_rate_hz", u.odometry_rate_hz),
    ] {
        positive(&format!("[uav] {n}"), v)?;
    }
    if u.width_px == 0 || u.height_px == 0 {
        return Err("[uav] width_px and height_px must be positive".into());
    }
    if !((0.0..=u.width_px as Real).contains(&u.cu_px)
        && (0.0..=u.height_px as Real).contains(&u.cv_px))
    {
        return Err(format!(
            "[uav] cu_px = {}, cv_px = {}: the principal point must lie in the image, [0, {}] × [0, {}] px",
            u.cu_px, u.cv_px, u.width_px, u.height_px
        ));
    }
    if !(MIN_SIGMA_PX..=MAX_SIGMA_PX).contains(&u.sigma_px) {
        return Err(format!(
            "[uav] sigma_px = {}: give the corner noise in pixels, {MIN_SIGMA_PX} to {MAX_SIGMA_PX} (1 px is the paper's)",
            u.sigma_px
        ));
    }
    if let Some(v) = u.body_size_m.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
        return Err(format!(
            "[uav] body_size_m = {:?}: give the body's length, width and height in metres, each positive (the entry {v} is not)",
            u.body_size_m
        ));
    }
    if u.sl_min_px.is_nan() || u.sl_min_px < 0.0 {
        return Err(format!("[uav] sl_min_px = {}: it must be ≥ 0", u.sl_min_px));
    }
    if !(u.sigma_px_per_m.is_finite() && u.sigma_px_per_m >= 0.0) {
        return Err(format!(
            "[uav] sigma_px_per_m = {}: it must be a number ≥ 0",
            u.sigma_px_per_m
        ));
    }
    if !(u.camera_tilt_deg.is_finite() && u.camera_tilt_deg.abs() < 90.0) {
        return Err(format!(
            "[uav] camera_tilt_deg = {}: give a pitch between -90 and 90 degrees",
            u.camera_tilt_deg
        ));
    }
    if u.camera_offset_m.iter().any(|v| !v.is_finite()) {
        return Err(format!(
            "[uav] camera_offset_m = {:?}: give three finite numbers (metres, vehicle frame)",
            u.camera_offset_m
        ));
    }
    if c.enabled {
        if !(c.lambda_rmv > 0.0 && c.lambda_rmv <= 1.0) {
            return Err(format!(
                "[cost] lambda_rmv = {}: it must lie in (0, 1] (Eq. 18)",
                c.lambda_rmv
            ));
        }
        if !(c.lambda_rpl >= 0.0 && c.lambda_rpl <= 1.0) {
            return Err(format!(
                "[cost] lambda_rpl = {}: it must lie in [0, 1] (Eq. 18)",
                c.lambda_rpl
            ));
        }
        if !(c.s_min >= 0.0 && c.p_c >= 0.0 && c.s_min <= 1.0 && c.p_c <= 1.0) {
            return Err("[cost] s_min and p_c are shares in [0, 1] (Eq. 19): 6% is 0.06".into());
        }
    }
    if g.population < 3 || g.population > MAX_POPULATION {
        return Err(format!(
            "[ga] population = {}: it must be at least 3 (the fittest pair is carried over, the rest are children) and at most {MAX_POPULATION}",
            g.population
        ));
    }
    if !((0.0..=1e4).contains(&g.mutation_genes) && (0.0..=1.0).contains(&g.crossover_prob)) {
        return Err(format!(
            "[ga] mutation_genes = {} and crossover_prob = {}: mutation_genes must lie in [0, 10000] (genes flipped a child) and crossover_prob in [0, 1]",
            g.mutation_genes, g.crossover_prob
        ));
    }
    positive("[flight] speed_mps", f.speed_mps)?;
    positive("[flight] accel_mps2", f.accel_mps2)?;
    positive("[flight] yaw_rate_dps", f.yaw_rate_dps)?;
    if !(100.0..=10_000.0).contains(&f.ground_truth_rate_hz) {
        return Err(format!(
            "[flight] ground_truth_rate_hz = {}: ground truth is sampled at 100 Hz to 10 kHz",
            f.ground_truth_rate_hz
        ));
    }
    for (n, v) in [
        ("camera_rate_hz", u.camera_rate_hz),
        ("odometry_rate_hz", u.odometry_rate_hz),
    ] {
        if v > 1000.0 {
            return Err(format!("[uav] {n} = {v}: at most 1000 Hz"));
        }
    }
    for (n, v) in [
        ("dropout_prob", f.dropout_prob),
        ("outlier_prob", f.outlier_prob),
    ] {
        if !(0.0..=1.0).contains(&v) {
            return Err(format!("[flight] {n} = {v}: a probability lies in [0, 1]"));
        }
    }
    validate_motion_and_sensors(u, f)
}

/// The rest of `[flight]` and the odometry of `[uav]`: checked with the scenario, so that a
/// plan is never made from a scenario that cannot be flown for a reason its numbers show.
/// (What depends on the building or the plan, a margin too wide for an ROI, a path through a
/// wall, a missing tag's id, is checked where the flight is built.)
fn validate_motion_and_sensors(u: &UavParams, f: &FlightParams) -> Result<(), String> {
    let at_least_zero = |name: &str, v: Real, unit: &str| {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(format!("{name} = {v}: it must be a number ≥ 0 {unit}"))
        }
    };
    let finite = |name: &str, v: Real, unit: &str| {
        if v.is_finite() {
            Ok(())
        } else {
            Err(format!("{name} = {v}: give a finite number of {unit}"))
        }
    };
    positive("[flight] spin_rate_dps", f.spin_rate_dps)?;
    if let Some(a) = f.altitude_m {
        positive("[flight] altitude_m", a)?;
    }
    at_least_zero("[flight] hover_s", f.hover_s, "seconds")?;
    at_least_zero("[flight] margin_m", f.margin_m, "metres")?;
    at_least_zero("[flight] outlier_px", f.outlier_px, "pixels")?;
    if f.detection == DetectionModel::Logistic {
        positive("[flight] logistic_width_px", f.logistic_width_px)?;
        finite("[flight] logistic_l50_px", f.logistic_l50_px, "pixels")?;
    }
    let lists = f
        .waypoints
        .iter()
        .map(|w| ("[flight] waypoints".to_string(), w))
        .chain(
            f.phase_waypoints
                .iter()
                .map(|(phase, w)| (format!("[flight] phase_waypoints.{phase}"), w)),
        );
    for (list, points) in lists {
        for (k, p) in points.iter().enumerate() {
            if !p
                .iter()
                .all(|v| v.is_finite() && v.abs() <= MAX_COORDINATE_M)
            {
                return Err(format!(
                    "{list} entry {} is {p:?}: give finite coordinates in metres from the project base point, at most {MAX_COORDINATE_M} m away",
                    k + 1
                ));
            }
        }
    }
    at_least_zero("[uav] odometry_sigma_mps", u.odometry_sigma_mps, "m/s")?;
    at_least_zero(
        "[uav] odometry_sigma_radps",
        u.odometry_sigma_radps,
        "rad/s",
    )?;
    for b in u.odometry_bias_mps {
        finite("[uav] odometry_bias_mps entry", b, "m/s")?;
    }
    finite(
        "[uav] odometry_bias_yaw_radps",
        u.odometry_bias_yaw_radps,
        "rad/s",
    )?;
    if !(u.odometry_scale_error.is_finite() && u.odometry_scale_error > -1.0) {
        return Err(format!(
            "[uav] odometry_scale_error = {}: it must be > -1 (measured = (1 + scale) · true)",
            u.odometry_scale_error
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_scenarios_validate() {
        let s = Scenario::sample_unit(&[]).unwrap();
        assert_eq!(s.phases.len(), 3);
        let l = Scenario::large_project(&[]).unwrap();
        assert_eq!(l.phases.len(), 5);
    }

    /// The line an error names is the offending entry's, also when its id repeats another
    /// entry's or is written with single quotes.
    #[test]
    fn errors_name_the_line_of_the_entry_they_are_about() {
        let line_of = |text: &str, needle: &str, nth: usize| {
            text.lines()
                .enumerate()
                .filter(|(_, l)| l.contains(needle))
                .nth(nth)
                .map(|(i, _)| i + 1)
                .unwrap()
        };
        let error = |text: &str| {
            Scenario::parse(text, "s.toml", &[])
                .unwrap_err()
                .to_string()
        };
        // A second element called W-S1: the message points at the second one.
        let text = SAMPLE_UNIT_TOML.replacen("id = \"C1\"", "id = \"W-S1\"", 1);
        let e = error(&text);
        let at = line_of(&text, "id = \"W-S1\"", 1);
        assert!(
            e.contains(&format!("s.toml:{at}:")) && e.contains("used twice"),
            "{e}"
        );
        // An ROI with an element's id and a bad importance: the ROI's line, not the element's.
        let text = SAMPLE_UNIT_TOML
            .replacen("id = \"LIVING\"", "id = \"C1\"", 1)
            .replacen("importance = 1.0", "importance = -1.0", 1);
        let e = error(&text);
        let at = line_of(&text, "id = \"C1\"", 1);
        assert!(
            e.contains(&format!("s.toml:{at}:")) && e.contains("importance"),
            "{e}"
        );
        // Single quotes.
        let text = SAMPLE_UNIT_TOML
            .replacen("id = \"BEDROOM\"", "id = 'BEDROOM'", 1)
            .replacen(
                "importance = 1.0\n\n[tags]",
                "importance = 0.0\n\n[tags]",
                1,
            );
        let e = error(&text);
        let at = line_of(&text, "id = 'BEDROOM'", 0);
        assert!(
            e.contains(&format!("s.toml:{at}:")) && e.contains("BEDROOM"),
            "{e}"
        );
    }

    #[test]
    fn overrides_apply_and_unknown_keys_in_them_are_refused() {
        let s = Scenario::sample_unit(&[
            "tags.max_per_phase=7".into(),
            "flight.detection=logistic".into(),
        ])
        .unwrap();
        assert_eq!(s.tags.max_per_phase, 7);
        assert_eq!(s.flight.detection, DetectionModel::Logistic);
        let e = Scenario::sample_unit(&["tags.max_tags=7".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("max_tags"), "{e}");
        // An array that does not parse is reported, not taken for a string.
        let e = Scenario::sample_unit(&["tags.sizes_m=[0.23".into()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("not a TOML value") && e.contains("unclosed array"),
            "{e}"
        );
        // A value out of range that an override set is named as the override's.
        let e = Scenario::sample_unit(&["uav.sigma_px=1e-200".into()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("[uav] sigma_px") && e.contains("set by the override `uav.sigma_px=1e-200`"),
            "{e}"
        );
        // Of several overrides, the message quotes the one it is about.
        let e = Scenario::sample_unit(&["tags.max_per_phase=7".into(), "ga.popsize=3".into()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("override `ga.popsize=3`:") && !e.contains("max_per_phase=7"),
            "{e}"
        );
        // On one line, with the section the key was looked for in.
        assert!(
            !e.trim_end().contains('\n') && e.contains("(in `ga`)"),
            "{e}"
        );
    }
}

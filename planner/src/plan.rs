//! The plan file: a 4D tag placement plan as JSON, with everything needed to reproduce it.
//!
//! It names the scenario (name, origin and SHA-256 of its text), every parameter used, and per
//! phase the tags (location key, AprilTag id, centre, normal, height, size), the placement and
//! removal counts, the utility, and the normalized utility of every navigable cell (the
//! heatmap of Figure 12); then the cost terms of Eq. 18 and the GA's best fitness per iteration.
//! Nothing in it depends on the machine or the clock, so the same seed writes the same bytes.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::camera::TagGeometry;
use crate::math::{Pt3, Real, Vec3};
use crate::scenario::{CostParams, GaParams, PlanningParams, Scenario, TagParams, UavParams};
use crate::scene::Location;

/// Which scenario a plan was made from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScenarioIdentity {
    /// `[project] name`.
    pub name: String,
    /// Where it was read from.
    pub origin: String,
    /// SHA-256 of the scenario text.
    pub content_sha256: String,
    /// Command-line overrides applied.
    pub overrides: Vec<String>,
}

impl ScenarioIdentity {
    /// The identity of `scenario`.
    pub fn of(scenario: &Scenario) -> ScenarioIdentity {
        ScenarioIdentity {
            name: scenario.name.clone(),
            origin: scenario.origin.clone(),
            content_sha256: scenario.content_sha256.clone(),
            overrides: scenario.overrides.clone(),
        }
    }
}

/// Every parameter the plan was made with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanParameters {
    /// Metric function: `logdet`, `trace`, `mineig` or `area`.
    pub metric: String,
    /// Optimizer: `ga`, `greedy`, `random` or `all`.
    pub optimizer: String,
    /// Seed of the optimizer.
    pub seed: u64,
    /// Names of the phases planned.
    pub phases: Vec<String>,
    /// `[tags]` (with `max_per_phase` after any `--max-tags`).
    pub tags: TagParams,
    /// `[planning]`.
    pub planning: PlanningParams,
    /// `[uav]`.
    pub uav: UavParams,
    /// `[cost]`.
    pub cost: CostParams,
    /// `[ga]`.
    pub ga: GaParams,
}

/// One installed tag.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlannedTag {
    /// Location key (`element/e<edge>/p<position>/h<height>`), the same spot in every phase.
    pub location: String,
    /// AprilTag id (tag36h11).
    pub tag_id: u32,
    /// Centre, world frame, metres.
    pub center: [Real; 3],
    /// Outward unit normal.
    pub normal: [Real; 3],
    /// Installation height, metres (= `center[2]`).
    pub height_m: Real,
    /// Side length, metres.
    pub size_m: Real,
}

impl PlannedTag {
    /// The tag's geometry for the camera model.
    pub fn geometry(&self) -> TagGeometry {
        TagGeometry {
            center: Pt3::new(self.center[0], self.center[1], self.center[2]),
            normal: Vec3::new(self.normal[0], self.normal[1], self.normal[2]),
            size_m: self.size_m,
        }
    }
}

impl PlannedTag {
    /// The tag of side `size_m` with AprilTag id `tag_id` at a placement location.
    pub fn at(location: &Location, tag_id: u32, size_m: Real) -> PlannedTag {
        PlannedTag {
            location: location.key.clone(),
            tag_id,
            center: location.center,
            normal: location.normal,
            height_m: location.center[2],
            size_m,
        }
    }
}

/// Normalized utility of one navigable cell (Eq. 16 divided by the all-options bound).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellUtility {
    /// Column index.
    pub i: i32,
    /// Row index.
    pub j: i32,
    /// Centre, metres.
    pub center: [Real; 2],
    /// Normalized utility in [0, 1].
    pub utility: Real,
}

/// The plan of one phase.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhasePlan {
    /// Phase name.
    pub name: String,
    /// Tags installed in this phase.
    pub tags: Vec<PlannedTag>,
    /// Tags of each size (in `[tags] sizes_m` order).
    pub tags_by_size: Vec<usize>,
    /// New placements in this phase (a new spot, or a new size on a spot).
    pub placements: usize,
    /// Tags removed when entering this phase.
    pub removals: usize,
    /// Feasible placement locations in this phase.
    pub options: usize,
    /// Share of the locations used, `tags / options`.
    pub share_of_options: Real,
    /// Phase utility U_Ti (Eq. 17).
    pub utility: Real,
    /// Number of navigable cells (distinct (i, j) over altitudes).
    pub cells: usize,
    /// Normalized utility of every navigable cell.
    pub cell_utility: Vec<CellUtility>,
}

impl PhasePlan {
    /// A phase with a given set of tags and no scores (no utility, no cells): a tag set made
    /// by hand, or read back from a flight's tag map, to fly or to log.
    pub fn unscored(name: &str, tags: Vec<PlannedTag>) -> PhasePlan {
        let mut sizes: Vec<Real> = tags.iter().map(|t| t.size_m).collect();
        sizes.sort_by(|a, b| a.total_cmp(b));
        sizes.dedup();
        let tags_by_size = sizes
            .iter()
            .map(|s| tags.iter().filter(|t| t.size_m == *s).count())
            .collect();
        PhasePlan {
            name: name.to_string(),
            tags_by_size,
            placements: tags.len(),
            removals: 0,
            options: tags.len(),
            share_of_options: if tags.is_empty() { 0.0 } else { 1.0 },
            utility: 0.0,
            cells: 0,
            cell_utility: Vec::new(),
            tags,
        }
    }
}

/// The cost terms of Eq. 18-19.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CostTerms {
    /// Placements per size over the project.
    pub placements_by_size: Vec<usize>,
    /// Removals over the project.
    pub removals: usize,
    /// Replacements over the project.
    pub replacements: usize,
    /// w_plc = S_min · P_c · n_cells (0 when the cost is disabled).
    pub w_plc: Real,
    /// J of Eq. 18.
    pub cost: Real,
}

/// A 4D tag placement plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Format version of this file.
    pub format: u32,
    /// The scenario.
    pub scenario: ScenarioIdentity,
    /// The parameters.
    pub parameters: PlanParameters,
    /// Per phase, in order.
    pub phases: Vec<PhasePlan>,
    /// Total utility U (Eq. 17).
    pub utility: Real,
    /// The cost terms.
    pub cost: CostTerms,
    /// Fitness U − J (Eq. 15).
    pub fitness: Real,
    /// Best fitness after each iteration (one entry for non-iterative optimizers).
    pub fitness_trace: Vec<Real>,
}

/// A plan file that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// I/O.
    #[error("cannot read plan {path}")]
    Io {
        /// Path.
        path: String,
        /// OS error.
        source: std::io::Error,
    },
    /// Not a plan.
    #[error("{path} is not a plan file")]
    Json {
        /// Path.
        path: String,
        /// Parser error (line and column).
        source: serde_json::Error,
    },
    /// A plan of another file format.
    #[error("{path} is a plan file of format {found}; this planner reads format {expected}: plan again with this version")]
    Format {
        /// Path.
        path: String,
        /// Its `format`.
        found: u32,
        /// [`Plan::FORMAT`].
        expected: u32,
    },
    /// A plan file whose contents no planner writes (edited by hand, or by a broken tool).
    #[error("{path}: {what}; plan again, or correct the file")]
    Invalid {
        /// Path.
        path: String,
        /// What is wrong.
        what: String,
    },
}

impl Plan {
    /// The plan file format written by this version.
    pub const FORMAT: u32 = 1;

    /// A plan of unscored phases for `scenario` (see [`PhasePlan::unscored`]); `optimizer`
    /// names where the tags came from (e.g. `hand`).
    pub fn unscored(scenario: &Scenario, phases: Vec<PhasePlan>, optimizer: &str) -> Plan {
        Plan {
            format: Plan::FORMAT,
            scenario: ScenarioIdentity::of(scenario),
            parameters: PlanParameters {
                metric: "none".into(),
                optimizer: optimizer.into(),
                seed: 0,
                phases: phases.iter().map(|p| p.name.clone()).collect(),
                tags: scenario.tags.clone(),
                planning: scenario.planning.clone(),
                uav: scenario.uav.clone(),
                cost: scenario.cost.clone(),
                ga: scenario.ga.clone(),
            },
            phases,
            utility: 0.0,
            cost: CostTerms::default(),
            fitness: 0.0,
            fitness_trace: Vec::new(),
        }
    }

    /// Every location of every phase carrying a tag of the first size, ids by location index:
    /// the densest tag set, for tests and benchmarks of flights.
    pub fn every_location(scenario: &Scenario, scene: &crate::scene::Scene) -> Plan {
        let size_m = scenario.tags.sizes_m[0];
        let phases = (0..scenario.phases.len())
            .map(|p| {
                let tags = scene
                    .locations_in(p)
                    .map(|(i, l)| PlannedTag::at(l, scenario.tags.first_tag_id + i as u32, size_m))
                    .collect();
                PhasePlan::unscored(&scenario.phases[p].name, tags)
            })
            .collect();
        Plan::unscored(scenario, phases, "every-location")
    }

    /// Reads a plan file.
    pub fn load(path: &Path) -> Result<Plan, PlanError> {
        let text = std::fs::read_to_string(path).map_err(|source| PlanError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let plan: Plan = serde_json::from_str(&text).map_err(|source| PlanError::Json {
            path: path.display().to_string(),
            source,
        })?;
        if plan.format != Plan::FORMAT {
            return Err(PlanError::Format {
                path: path.display().to_string(),
                found: plan.format,
                expected: Plan::FORMAT,
            });
        }
        plan.check().map_err(|what| PlanError::Invalid {
            path: path.display().to_string(),
            what,
        })?;
        Ok(plan)
    }

    /// What every plan the planner writes satisfies, and every plan flown must: each phase
    /// once, tag ids of tag36h11 and each once a phase (every tag on site needs its own),
    /// finite centres, unit normals and positive sizes. [`Plan::load`] applies it.
    pub fn check(&self) -> Result<(), String> {
        let max_id = crate::scenario::MAX_TAG36H11_ID;
        for (k, phase) in self.phases.iter().enumerate() {
            if self.phases[..k].iter().any(|p| p.name == phase.name) {
                return Err(format!("phase `{}` is planned twice", phase.name));
            }
            for (i, t) in phase.tags.iter().enumerate() {
                let at = format!("phase `{}`, tag {i} (`{}`)", phase.name, t.location);
                if t.tag_id > max_id {
                    return Err(format!(
                        "{at} has id {}, outside tag36h11's 0-{max_id}",
                        t.tag_id
                    ));
                }
                if let Some(u) = phase.tags[..i].iter().find(|u| u.tag_id == t.tag_id) {
                    return Err(format!(
                        "{at} has id {}, which the phase uses twice (also at `{}`): every tag on site needs its own id",
                        t.tag_id, u.location
                    ));
                }
                let n = crate::math::Vec3::from(t.normal);
                if !(t.center.iter().all(|v| v.is_finite())
                    && (n.norm() - 1.0).abs() < 1e-6
                    && t.size_m.is_finite()
                    && t.size_m > 0.0)
                {
                    return Err(format!(
                        "{at} has centre {:?}, normal {:?}, size {} m: a tag needs a finite centre, a unit normal and a positive size",
                        t.center, t.normal, t.size_m
                    ));
                }
            }
        }
        Ok(())
    }

    /// The planned phase names, comma-separated, for messages that list the choices.
    pub fn phase_names(&self) -> String {
        self.phases
            .iter()
            .map(|p| p.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The plan of the phase named `name`.
    pub fn phase(&self, name: &str) -> Option<&PhasePlan> {
        self.phases.iter().find(|p| p.name == name)
    }

    /// Pretty JSON with a trailing newline.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).expect("a plan serializes");
        s.push('\n');
        s
    }
}

/// Refuses output paths that name an input or each other (`--out scenario.toml` would
/// overwrite the scenario; `--schedule X --out X` would leave one of the two), before any work.
/// `outputs` are (option, path) pairs; the message names the options.
pub fn check_output_paths(
    inputs: &[(&str, &Path)],
    outputs: &[(&str, &Path)],
) -> Result<(), String> {
    // The file a path names, whether or not it exists yet: its longest existing ancestor with
    // links and `..` resolved, then the rest as the folders it creates will resolve it
    // (`new/../plan.json` is `plan.json`).
    let identity = |p: &Path| -> PathBuf {
        let absolute = std::env::current_dir()
            .map(|d| d.join(p))
            .unwrap_or_else(|_| p.to_path_buf());
        let mut rest = Vec::new();
        let mut base = absolute.as_path();
        loop {
            if let Ok(mut resolved) = std::fs::canonicalize(base) {
                for part in rest.iter().rev() {
                    match part {
                        std::path::Component::ParentDir => {
                            resolved.pop();
                        }
                        std::path::Component::Normal(name) => resolved.push(name),
                        _ => {}
                    }
                }
                return resolved;
            }
            match (base.parent(), base.components().next_back()) {
                (Some(parent), Some(last)) => {
                    rest.push(last);
                    base = parent;
                }
                _ => return absolute,
            }
        }
    };
    for (k, (option, path)) in outputs.iter().enumerate() {
        if path.is_dir() {
            return Err(format!(
                "{option} {} is a folder: give a file name in it",
                path.display()
            ));
        }
        let id = identity(path);
        for (what, input) in inputs {
            if identity(input) == id {
                return Err(format!(
                    "{option} {} is the {what}: writing there would overwrite it; give another file",
                    path.display()
                ));
            }
        }
        for (other, other_path) in &outputs[..k] {
            if identity(other_path) == id {
                return Err(format!(
                    "{option} and {other} both name {}: give each its own file",
                    path.display()
                ));
            }
        }
    }
    Ok(())
}

/// Writes `bytes` to `path` atomically: a temporary file beside it (unique to the process and
/// the call), written, synced and renamed over `path`, so that a failure never leaves a
/// half-written `path`; on any error the temporary file is removed. A symbolic link is
/// followed (the file it points to is replaced, the link stays); an existing target that is
/// not a regular file (`/dev/null`, a FIFO) is written in place, since renaming over it would
/// replace the device with a file. Errors say what failed and on which path.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_all_atomically(&[(path, bytes)])
}

/// Writes several files as [`write_atomically`] does, all or none: every temporary file is
/// written and synced before the first is renamed over its target, so that an error while
/// writing (a full disk, a folder that cannot be made) replaces none of the targets. Only a
/// rename that fails after an earlier one succeeded (renames within one folder do not fail on
/// a working file system) leaves the earlier files written.
pub fn write_all_atomically(files: &[(&Path, &[u8])]) -> std::io::Result<()> {
    let mut staged: Vec<(tempfile::NamedTempFile, PathBuf)> = Vec::with_capacity(files.len());
    for (path, bytes) in files {
        if let Some(s) = stage(path, bytes)? {
            staged.push(s);
        }
    }
    // (A temporary file not yet renamed is removed when it drops, on every return.)
    for (tmp, target) in staged {
        tmp.persist(&target).map_err(|e| {
            std::io::Error::new(
                e.error.kind(),
                format!(
                    "cannot rename the temporary file to {}: {}",
                    target.display(),
                    e.error
                ),
            )
        })?;
    }
    Ok(())
}

/// The temporary file of [`write_atomically`], written and synced: `(temporary, target)`, or
/// `None` when the target is a device written in place. The temporary file is created beside
/// the target (`.NAME.XXXXXX.tmp`, exclusively, so never over another file) with the
/// permissions a new file gets (0o666 less the umask), not the 0o600 of `tempfile`'s default.
fn stage(path: &Path, bytes: &[u8]) -> std::io::Result<Option<(tempfile::NamedTempFile, PathBuf)>> {
    use std::io::Write as _;
    let fail = |action: &str, p: &Path, e: std::io::Error| {
        std::io::Error::new(e.kind(), format!("cannot {action} {}: {e}", p.display()))
    };
    let target = match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => {
            std::fs::canonicalize(path).map_err(|e| fail("follow the link", path, e))?
        }
        _ => path.to_path_buf(),
    };
    if let Ok(m) = std::fs::metadata(&target) {
        if m.is_dir() {
            return Err(std::io::Error::new(
                std::io::ErrorKind::IsADirectory,
                format!("{} is a directory: give a file name", target.display()),
            ));
        }
        if !m.is_file() {
            let mut f = std::fs::OpenOptions::new()
                .write(true)
                .open(&target)
                .map_err(|e| fail("open", &target, e))?;
            f.write_all(bytes).map_err(|e| fail("write", &target, e))?;
            return Ok(None);
        }
    }
    let dir = target
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| fail("create the folder", dir, e))?;
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let prefix = format!(".{name}.");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut tmp = builder
        .tempfile_in(dir)
        .map_err(|e| fail("create a temporary file in", dir, e))?;
    let tmp_path = tmp.path().to_path_buf();
    tmp.write_all(bytes)
        .map_err(|e| fail("write", &tmp_path, e))?;
    tmp.as_file()
        .sync_all()
        .map_err(|e| fail("sync", &tmp_path, e))?;
    Ok(Some((tmp, target)))
}

#[cfg(test)]
mod tests {
    use super::write_atomically;

    fn names(dir: &std::path::Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_plan_of_another_format_is_refused_by_name() {
        let s = crate::scenario::Scenario::sample_unit(&[]).unwrap();
        let mut plan = super::Plan::every_location(&s, &crate::scene::Scene::build(&s));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("plan.json");
        write_atomically(&path, plan.to_json().as_bytes()).unwrap();
        let back = super::Plan::load(&path).unwrap();
        assert_eq!((back.format, back.phases.len()), (1, plan.phases.len()));
        plan.format = 99;
        write_atomically(&path, plan.to_json().as_bytes()).unwrap();
        let e = super::Plan::load(&path).unwrap_err().to_string();
        assert!(
            e.contains("format 99") && e.contains("reads format 1"),
            "{e}"
        );
    }

    /// A plan file edited into what no planner writes is refused by what is wrong.
    #[test]
    fn an_edited_plan_is_refused_by_what_no_planner_writes() {
        let s = crate::scenario::Scenario::sample_unit(&[]).unwrap();
        let good = super::Plan::every_location(&s, &crate::scene::Scene::build(&s));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("plan.json");
        type Edit = Box<dyn Fn(&mut super::Plan)>;
        let edits: Vec<(&str, Edit)> = vec![
            (
                "outside tag36h11's 0-586",
                Box::new(|p| p.phases[2].tags[0].tag_id = 9999),
            ),
            (
                "which the phase uses twice",
                Box::new(|p| p.phases[2].tags[1].tag_id = p.phases[2].tags[0].tag_id),
            ),
            (
                "phase `T1` is planned twice",
                Box::new(|p| p.phases[1].name = "T1".into()),
            ),
            (
                "a unit normal",
                Box::new(|p| p.phases[0].tags[0].normal = [0.0, 0.0, 2.0]),
            ),
            (
                "a positive size",
                Box::new(|p| p.phases[0].tags[0].size_m = -0.1),
            ),
        ];
        for (says, edit) in edits {
            let mut plan = good.clone();
            edit(&mut plan);
            write_atomically(&path, plan.to_json().as_bytes()).unwrap();
            let e = super::Plan::load(&path).unwrap_err().to_string();
            assert!(e.contains(says) && e.contains("plan.json"), "{says}: {e}");
        }
        write_atomically(&path, good.to_json().as_bytes()).unwrap();
        assert_eq!(super::Plan::load(&path).unwrap(), good);
    }

    /// What the planner writes, the sim and eval read back bit for bit: positions, normals,
    /// every cell's utility, the cost terms and the fitness trace (serde_json's default
    /// parser can miss a float's last bit; the workspace enables `float_roundtrip`).
    #[test]
    fn a_plan_reads_back_exactly_as_it_was_written() {
        use crate::optimize::Optimizer;
        use crate::planning::{make_plan, PlanRequest};
        let s = crate::scenario::Scenario::sample_unit(&[]).unwrap();
        let request = PlanRequest {
            optimizer: Optimizer::Greedy,
            ..PlanRequest::default()
        };
        let plan = make_plan(&s, &request, |_, _| {}).unwrap().plan;
        let floats: usize = plan
            .phases
            .iter()
            .map(|p| 8 * p.tags.len() + 3 * p.cell_utility.len())
            .sum();
        assert!(floats > 1000, "too few numbers to test: {floats}");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("plan.json");
        write_atomically(&path, plan.to_json().as_bytes()).unwrap();
        let back = super::Plan::load(&path).unwrap();
        for (a, b) in plan.phases.iter().zip(&back.phases) {
            for (x, y) in a.tags.iter().zip(&b.tags) {
                let bits = |t: &super::PlannedTag| {
                    [t.center, t.normal]
                        .concat()
                        .into_iter()
                        .map(f64::to_bits)
                        .collect::<Vec<u64>>()
                };
                assert_eq!(bits(x), bits(y), "tag {} of {}", x.tag_id, a.name);
            }
            for (x, y) in a.cell_utility.iter().zip(&b.cell_utility) {
                assert_eq!(x.utility.to_bits(), y.utility.to_bits(), "{}", a.name);
            }
        }
        assert_eq!(back, plan);
        assert_eq!(back.to_json(), plan.to_json());
    }

    #[test]
    fn atomic_writes_replace_files_follow_links_and_refuse_folders() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("plan.json");
        write_atomically(&file, b"one").unwrap();
        write_atomically(&file, b"two").unwrap();
        assert_eq!(std::fs::read(&file).unwrap(), b"two");
        assert_eq!(
            names(dir.path()),
            ["plan.json"],
            "no temporary file is left"
        );

        // A link stays a link; the file it points to gets the bytes.
        let link = dir.path().join("latest.json");
        std::os::unix::fs::symlink(&file, &link).unwrap();
        write_atomically(&link, b"three").unwrap();
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read(&file).unwrap(), b"three");

        // A folder is refused with its name, and nothing is written.
        let sub = dir.path().join("results");
        std::fs::create_dir(&sub).unwrap();
        let err = write_atomically(&sub, b"x").unwrap_err().to_string();
        assert!(err.contains("is a directory"), "{err}");
        assert_eq!(names(dir.path()), ["latest.json", "plan.json", "results"]);
        assert!(names(&sub).is_empty());

        // Missing folders are made.
        write_atomically(&dir.path().join("a/b/c.json"), b"deep").unwrap();
        assert_eq!(
            std::fs::read(dir.path().join("a/b/c.json")).unwrap(),
            b"deep"
        );

        // The file gets the permissions a file created in place gets (0o666 less the umask),
        // not a temporary file's owner-only 0o600: others can read a plan as they could
        // before it was replaced.
        use std::os::unix::fs::PermissionsExt as _;
        let mode = |p: &std::path::Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        let plain = dir.path().join("plain.json");
        std::fs::write(&plain, b"x").unwrap();
        assert_eq!(mode(&file), mode(&plain));
        assert_ne!(mode(&plain), 0o600, "the umask hides the difference");
    }

    /// All or none: a second file that cannot be written leaves the first target as it was
    /// and no temporary file behind.
    #[test]
    fn several_files_are_written_all_or_none() {
        let dir = tempfile::tempdir().unwrap();
        let plan = dir.path().join("plan.json");
        std::fs::write(&plan, b"old").unwrap();
        let blocked = dir.path().join("results");
        std::fs::create_dir(&blocked).unwrap();
        let err = super::write_all_atomically(&[(&plan, b"new"), (&blocked, b"x")]).unwrap_err();
        assert!(err.to_string().contains("is a directory"), "{err}");
        assert_eq!(std::fs::read(&plan).unwrap(), b"old");
        assert_eq!(names(dir.path()), ["plan.json", "results"]);
        super::write_all_atomically(&[(&plan, b"new"), (&dir.path().join("s.csv"), b"s")]).unwrap();
        assert_eq!(std::fs::read(&plan).unwrap(), b"new");
        assert_eq!(names(dir.path()), ["plan.json", "results", "s.csv"]);
    }
}

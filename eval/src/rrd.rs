//! A Rerun log of one or more runs (plan → flight → estimate), written to one `.rrd` file with a
//! blueprint, so the viewer opens on the 3D world, the camera's view, the error plots and a
//! summary of every run.
//!
//! One recording holds the building of one phase (`world/…`, shared by every run) and, per run,
//! its plan, trajectories, vehicle, camera, detections, covariance and errors under
//! `runs/<run>/…`, all on the `flight_time` timeline, so runs of one experiment (several
//! trajectories, several metric functions, several tag budgets) line up in time and in space.
//!
//! Frames and units (DESIGN.md): the Rerun root frame is the world frame (x east, y north, z up,
//! metres; logged as `RIGHT_HAND_Z_UP`). The vehicle frame is x forward, y left, z up; the camera
//! frame is the optical frame (x right, y down, z forward, Rerun's `RDF`); image space is pixels,
//! u right, v down, origin at the top-left corner of the image. Time is `flight_time`, seconds
//! since the start of the flight (a duration timeline). Rerun stores `f32`.
//!
//! Entity paths (`<run>` is the run name with every character outside `[A-Za-z0-9_.-]`
//! replaced by `_`, see [`run_path_name`]; `<element>`, `<roi>`, `<no_fly>` are the scenario's
//! ids, sanitized the same way); "static" means logged once, on every timeline:
//!
//! ```text
//! /                                         ViewCoordinates RIGHT_HAND_Z_UP (static)
//! world/building/<element>                  Mesh3D: footprint extruded over [z0, z1], every
//!                                           element standing in the phase, coloured by kind
//!                                           (static)
//! world/rois/<roi>                          LineStrips3D: active ROI outline at z = 0.01 m (static)
//! world/no_fly/<no_fly>                     LineStrips3D: active no-fly zone, wireframe prism
//!                                           (static)
//! runs/<run>/plan/tags                      Boxes3D: the plan's tags of the phase, squares of
//!                                           side size_m on their faces (5 mm thick), labelled
//!                                           `#<id> <size> cm` (shown always up to 48 tags,
//!                                           else on hover), coloured by size (static)
//! runs/<run>/plan/tag_markers               Points3D: a dot of 3 UI points 3 cm in front of
//!                                           each tag, its colour, so small tags show from afar
//!                                           (static)
//! runs/<run>/plan/cell_utility              Mesh3D: one square a navigable cell at z = 0.005 m,
//!                                           coloured by normalized utility in [0, 1] (red 0 →
//!                                           yellow 0.5 → green 1, as in the SVGs), Figure 12
//!                                           (static; absent when the plan has no cells)
//! runs/<run>/ground_truth/trajectory        LineStrips3D: true vehicle origin, world, one strip
//!                                           decimated to the camera rate, light grey under the
//!                                           estimate's run colour (static)
//! runs/<run>/estimate/trajectory            LineStrips3D: estimated vehicle origin, one strip
//!                                           (static)
//! runs/<run>/vehicle                        Transform3D world_from_vehicle, TRUE pose, at every
//!                                           camera frame; TransformAxes3D (0.3 m)
//! runs/<run>/vehicle/body                   Boxes3D: [uav] body_size_m, vehicle frame (static)
//! runs/<run>/vehicle/camera                 Transform3D vehicle_from_camera (T_cv⁻¹) + Pinhole
//!                                           (intrinsics, RDF, frustum 1 m deep) (static)
//! runs/<run>/vehicle/camera/frame           LineStrips2D: the image border, pixels (static)
//! runs/<run>/vehicle/camera/detections      LineStrips2D: detected corner quads (bl, br, tr, tl,
//!                                           closed), pixels, labelled with the tag id; every
//!                                           camera frame with detections (and an empty one when
//!                                           the detections stop)
//! runs/<run>/vehicle/camera/predicted       LineStrips2D: the same tags' corners projected
//!                                           from the ESTIMATED pose (the filter's view of them)
//! runs/<run>/estimate/vehicle               Transform3D world_from_vehicle, estimated, at every
//!                                           estimate sample; TransformAxes3D (0.2 m)
//! runs/<run>/estimate/vehicle/position_covariance
//!                                           Ellipsoids3D: 3σ ellipsoid of the position, from
//!                                           the ρ block of the 6×6 covariance (vehicle frame),
//!                                           translucent white
//! runs/<run>/tags_detected                  Scalars: tags detected in the camera frame, at every
//!                                           camera frame
//! runs/<run>/error/norm_m                   Scalars: |p̂ − p| (m) at every estimate sample
//! runs/<run>/error/x_m                      Scalars: p̂ − p along world x (m)
//! runs/<run>/error/y_m                      Scalars: p̂ − p along world y (m)
//! runs/<run>/error/z_m                      Scalars: p̂ − p along world z (m)
//! runs/<run>/error/sigma_m                  Scalars: √tr Σ_pp (m), the RMS of norm_m the
//!                                           filter expects (E|e|² = tr Σ_pp)
//! runs/<run>/error/x_bound_m                Scalars, two series: ±3σ of the position along
//!                                           world x (m), from Σ_pp (world) below
//! runs/<run>/error/y_bound_m                the same along world y
//! runs/<run>/error/z_bound_m                the same along world z
//! runs/<run>/error/rotation_deg             Scalars: ‖log(C⁻¹ Ĉ)‖ (deg), the rotation error
//!                                           (evo's angle_deg), at every estimate sample
//! runs/<run>/error/nees                     Scalars: εᵀ P⁻¹ ε (6 dof) against the ground truth
//!                                           interpolated to the sample's time (see
//!                                           `score::nees_series`); E = 6 for a consistent
//!                                           filter, 95 % of samples below χ²₆(0.95) = 12.6
//! runs/<run>/summary                        TextDocument (markdown): the caller's summary (static)
//! ```
//!
//! (Rerun adds `__properties`, the recording's name, the run names joined by `, `.)
//!
//! The position covariance: with `T_vw = exp(ε^) T̄_vw`, `ε = [ρ; φ]`, the vehicle origin in
//! the world is `p = T_vw⁻¹ 0 ≈ p̄ − C_wv ρ`, so to first order
//!
//! ```text
//! Σ_pp (world) = C_wv Σ_ρρ C_wvᵀ,   Σ_pp (vehicle axes) = Σ_ρρ
//! ```
//!
//! and the ellipsoid is drawn in the estimated vehicle frame with half-axes `3 √λ_i(Σ_ρρ)` along
//! its eigenvectors. Each error sample pairs an estimate sample with the ground-truth sample
//! nearest in time.
//!
//! The blueprint (sent first in the file, active and default for `application_id`):
//!
//! ```text
//! ┌──────────────────────────┬────────────────────────────────────┐
//! │ 3D, tabs: "all runs"     │ camera: one 2D tab a run           │
//! │ (trajectories overlaid,  ├─────────────────┬──────────────────┤
//! │ several runs only), then │ every run, tabs:│ p̂ − p per world  │
//! │ one tab a run (world,    │ |p̂ − p| (m),    │ axis and ±3σ,    │
//! │ plan, heatmap, vehicle); │ rotation (deg), │ one tab a run    │
//! │ opens on the first run   │ NEES, tags seen │                  │
//! │                          ├─────────────────┴──────────────────┤
//! │                          │ summary: one tab a run             │
//! └──────────────────────────┴────────────────────────────────────┘
//! ```
//!
//! The 3D views start from an orbital eye above the south edge of the ROIs looking down at
//! their centre; the camera view shows the image space of `runs/<run>/vehicle/camera` (the
//! detections in white and the corners predicted from the estimate in the run's colour); the
//! plots span the whole flight, their legends in the top-right corner. Blueprint, selection and
//! time panels start collapsed.
//!
//! Size: the static part is about 0.2 MB; a run adds about 22–26 kB a flight second (pose,
//! covariance, errors, ±3σ bounds, NEES and detections at 30 Hz; measured on the sample unit's
//! 52 s flights, six runs in 7–8 MB), so about 3 MB for a 120 s flight.

use std::collections::HashSet;
use std::path::Path;

use nalgebra::{Matrix3, Rotation3, UnitQuaternion};
use planner::camera::TagGeometry;
use planner::math::{Iso3, Pt2, Real, Vec3};
use planner::plan::PhasePlan;
use planner::scenario::{ElementKind, Scenario};
use rerun::blueprint::{
    Blueprint, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel, Spatial2DView,
    Spatial3DView, Tabs, TextDocumentView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::{RecordingStream, RecordingStreamBuilder};
use sim::flight::{Flight, GroundTruth};

use crate::estimate::Estimate;

/// The timeline every temporal entity is logged on: seconds since the start of the flight.
pub const TIMELINE: &str = "flight_time";

/// How many standard deviations the covariance ellipsoid spans along each principal axis.
pub const ELLIPSOID_SIGMAS: Real = 3.0;

/// Every entity path a recording holds, as templates, with what is logged there. `<run>`,
/// `<element>`, `<roi>`, `<no_fly>` stand for sanitized names ([`run_path_name`]).
pub const ENTITY_PATHS: &[(&str, &str)] = &[
    ("/", "ViewCoordinates RIGHT_HAND_Z_UP (static)"),
    (
        "world/building/<element>",
        "Mesh3D: element standing in the phase, extruded footprint (static)",
    ),
    (
        "world/rois/<roi>",
        "LineStrips3D: active ROI outline (static)",
    ),
    (
        "world/no_fly/<no_fly>",
        "LineStrips3D: active no-fly zone wireframe (static)",
    ),
    (
        "runs/<run>/plan/tags",
        "Boxes3D: the plan's tags of the phase, labelled id and size (static)",
    ),
    (
        "runs/<run>/plan/tag_markers",
        "Points3D: a fixed-size dot on each tag (static)",
    ),
    (
        "runs/<run>/plan/cell_utility",
        "Mesh3D: navigable cells coloured by normalized utility (static)",
    ),
    (
        "runs/<run>/ground_truth/trajectory",
        "LineStrips3D: true trajectory (static)",
    ),
    (
        "runs/<run>/estimate/trajectory",
        "LineStrips3D: estimated trajectory (static)",
    ),
    (
        "runs/<run>/vehicle",
        "Transform3D world_from_vehicle (true) at camera frames",
    ),
    ("runs/<run>/vehicle/body", "Boxes3D: vehicle body (static)"),
    (
        "runs/<run>/vehicle/camera",
        "Transform3D vehicle_from_camera + Pinhole (static)",
    ),
    (
        "runs/<run>/vehicle/camera/frame",
        "LineStrips2D: the image border, pixels (static)",
    ),
    (
        "runs/<run>/vehicle/camera/detections",
        "LineStrips2D: detected tag corner quads, pixels",
    ),
    (
        "runs/<run>/vehicle/camera/predicted",
        "LineStrips2D: tag corners projected from the estimate",
    ),
    (
        "runs/<run>/estimate/vehicle",
        "Transform3D world_from_vehicle (estimated)",
    ),
    (
        "runs/<run>/estimate/vehicle/position_covariance",
        "Ellipsoids3D: 3σ position ellipsoid",
    ),
    ("runs/<run>/error/norm_m", "Scalars: position error norm, m"),
    (
        "runs/<run>/error/x_m",
        "Scalars: position error along world x, m",
    ),
    (
        "runs/<run>/error/y_m",
        "Scalars: position error along world y, m",
    ),
    (
        "runs/<run>/error/z_m",
        "Scalars: position error along world z, m",
    ),
    (
        "runs/<run>/error/sigma_m",
        "Scalars: sqrt(trace) of the position covariance, m",
    ),
    (
        "runs/<run>/error/x_bound_m",
        "Scalars: ±3σ of the position along world x, m",
    ),
    (
        "runs/<run>/error/y_bound_m",
        "Scalars: ±3σ of the position along world y, m",
    ),
    (
        "runs/<run>/error/z_bound_m",
        "Scalars: ±3σ of the position along world z, m",
    ),
    (
        "runs/<run>/error/rotation_deg",
        "Scalars: rotation error angle, degrees",
    ),
    (
        "runs/<run>/error/nees",
        "Scalars: NEES of the 6-dof pose error",
    ),
    (
        "runs/<run>/tags_detected",
        "Scalars: tags detected in each camera frame",
    ),
    (
        "runs/<run>/summary",
        "TextDocument: the run's summary (markdown, static)",
    ),
];

/// One run to log: its inputs and results, borrowed.
#[derive(Clone, Copy, Debug)]
pub struct RunLog<'a> {
    /// Name of the run, unique in the recording (e.g. `cwk-trace-32`); sanitized into the
    /// entity path by [`run_path_name`].
    pub run_name: &'a str,
    /// The scenario (every run of one recording must share it).
    pub scenario: &'a Scenario,
    /// Index of the phase flown (every run of one recording must share it).
    pub phase: usize,
    /// The plan of that phase (its tags and cell utilities).
    pub plan_phase: &'a PhasePlan,
    /// The flight.
    pub flight: &'a Flight,
    /// The filter's estimate of the flight.
    pub estimate: &'a Estimate,
    /// Markdown summary of the run (parameters, scores), shown as a text document.
    pub summary_markdown: &'a str,
}

/// Why a run log cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum RrdError {
    /// Nothing to log.
    #[error("no runs to log: give at least one run")]
    NoRuns,
    /// Two runs map to the same entity path.
    #[error("runs `{first}` and `{second}` both log under runs/{path}: give runs distinct names")]
    DuplicateRunName {
        /// The first run's name.
        first: String,
        /// The second run's name.
        second: String,
        /// The entity path part they share.
        path: String,
    },
    /// Runs of different scenarios or phases cannot share the `world/` of one recording.
    #[error(
        "run `{run}` flies {world}, but run `{first}` flies {first_world}: write one .rrd per scenario and phase"
    )]
    MixedWorlds {
        /// The offending run.
        run: String,
        /// Its world: scenario name, start of its SHA-256, overrides, phase.
        world: String,
        /// The first run.
        first: String,
        /// The first run's world.
        first_world: String,
    },
    /// An application id Rerun does not accept.
    #[error("`{id}` cannot be a Rerun application id: give a non-empty name, e.g. `pga_tapp`")]
    ApplicationId {
        /// The id given.
        id: String,
    },
    /// A phase index outside the scenario.
    #[error("run `{run}`: phase index {phase} is out of range (the scenario has {phases} phases)")]
    PhaseOutOfRange {
        /// The run.
        run: String,
        /// The index given.
        phase: usize,
        /// Number of phases in the scenario.
        phases: usize,
    },
    /// The Rerun SDK refused the data.
    #[error("rerun: {0}")]
    Rerun(#[from] rerun::RecordingStreamError),
    /// The recording could not be encoded.
    #[error("cannot encode the recording: {0}")]
    Encode(#[from] rerun::external::re_log_encoding::EncodeError),
    /// The file could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
}

/// The entity path part of a name: every character outside `[A-Za-z0-9_.-]` becomes `_`
/// (an empty name becomes `_`).
pub fn run_path_name(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() {
        "_".into()
    } else {
        s
    }
}

/// The entity paths logged for the run named `run_name` (the `runs/<run>/…` rows of
/// [`ENTITY_PATHS`], with `<run>` filled in).
pub fn run_entity_paths(run_name: &str) -> Vec<String> {
    let run = run_path_name(run_name);
    ENTITY_PATHS
        .iter()
        .filter(|(p, _)| p.starts_with("runs/<run>/"))
        .map(|(p, _)| p.replace("<run>", &run))
        .collect()
}

/// The `world/…` entity paths logged for phase `phase` of `scenario` (one per standing
/// element, active ROI and active no-fly zone).
pub fn world_entity_paths(scenario: &Scenario, phase: usize) -> Vec<String> {
    let mut v: Vec<String> = scenario
        .standing(phase)
        .map(|e| format!("world/building/{}", run_path_name(&e.id)))
        .collect();
    v.extend(
        scenario
            .active_rois(phase)
            .map(|r| format!("world/rois/{}", run_path_name(&r.id))),
    );
    v.extend(
        scenario
            .no_fly
            .iter()
            .filter(|n| n.phases.contains(&phase))
            .map(|n| format!("world/no_fly/{}", run_path_name(&n.id))),
    );
    v
}

/// One sample of the position error of an estimate against ground truth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PositionError {
    /// Time of the estimate sample, seconds.
    pub t_s: Real,
    /// `p̂ − p`: estimated minus true vehicle origin, world frame, metres.
    pub error_in_world_m: Vec3,
    /// `√tr Σ_pp`, metres: the RMS of the error norm the filter expects (`E|e|² = tr Σ_pp`).
    pub sigma_m: Real,
    /// `‖log(C⁻¹ Ĉ)‖`, degrees: the angle between the true and the estimated attitude.
    pub rotation_error_deg: Real,
    /// The filter's σ of the position along each world axis, metres: the square roots of the
    /// diagonal of `Σ_pp (world) = C_wv Σ_ρρ C_wvᵀ` (the position block of the ROS covariance,
    /// [`crate::score::ros_pose_covariance`]).
    pub sigma_world_m: Vec3,
}

/// The ground-truth sample nearest in time to `t_s` (`ground_truth` in time order), if any.
pub fn nearest_ground_truth(ground_truth: &[GroundTruth], t_s: Real) -> Option<&GroundTruth> {
    let k = ground_truth.partition_point(|g| g.t_s < t_s);
    let after = ground_truth.get(k);
    let before = k.checked_sub(1).and_then(|j| ground_truth.get(j));
    match (before, after) {
        (Some(b), Some(a)) => Some(if t_s - b.t_s <= a.t_s - t_s { b } else { a }),
        (b, a) => b.or(a),
    }
}

/// The position error at every estimate sample, against the nearest ground-truth sample.
pub fn position_errors(flight: &Flight, estimate: &Estimate) -> Vec<PositionError> {
    estimate
        .samples
        .iter()
        .filter_map(|s| {
            let gt = nearest_ground_truth(&flight.ground_truth, s.t_s)?;
            let error_in_world_m =
                s.world_from_vehicle.translation.vector - gt.world_from_vehicle.translation.vector;
            let trace = s.covariance[(0, 0)] + s.covariance[(1, 1)] + s.covariance[(2, 2)];
            let ros = crate::score::ros_pose_covariance(&s.world_from_vehicle, &s.covariance);
            let sigma_world_m = Vec3::new(ros[0], ros[7], ros[14]).map(|v| v.max(0.0).sqrt());
            Some(PositionError {
                t_s: s.t_s,
                error_in_world_m,
                sigma_m: trace.max(0.0).sqrt(),
                rotation_error_deg: gt
                    .world_from_vehicle
                    .rotation
                    .angle_to(&s.world_from_vehicle.rotation)
                    .to_degrees(),
                sigma_world_m,
            })
        })
        .collect()
}

/// Encodes the runs into an in-memory `.rrd` (recording and blueprint).
pub fn encode_rrd(application_id: &str, runs: &[RunLog]) -> Result<Vec<u8>, RrdError> {
    let names = check_runs(runs)?;
    let app =
        rerun::ApplicationId::try_new(application_id).map_err(|_| RrdError::ApplicationId {
            id: application_id.into(),
        })?;
    let (rec, storage) = RecordingStreamBuilder::new(app.clone())
        .enabled(true) // a file the caller asked for, whatever the RERUN variable says
        .recording_name(
            runs.iter()
                .map(|r| r.run_name)
                .collect::<Vec<_>>()
                .join(", "),
        )
        .memory()?;
    let end_s = runs
        .iter()
        .flat_map(|r| {
            r.estimate
                .samples
                .last()
                .map(|s| s.t_s)
                .into_iter()
                .chain(r.flight.ground_truth.last().map(|g| g.t_s))
        })
        .fold(0.0, Real::max);
    send_blueprint(&rec, &app, &names, runs[0].scenario, runs[0].phase, end_s)?;
    // Only `flight_time`: no wall-clock `log_time` (nor `log_tick`) in the file.
    rec.set_log_time_enabled(false);
    rec.set_log_tick_enabled(false);

    rec.log_static("/", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
    log_world(&rec, runs[0].scenario, runs[0].phase)?;
    for (k, (run, name)) in runs.iter().zip(&names).enumerate() {
        log_run(&rec, run, name, run_color(k))?;
    }
    Ok(storage.drain_as_bytes()?)
}

/// Writes the runs to `path` as one recording with its blueprint, atomically (a temporary file
/// in the same folder, then a rename).
pub fn write_rrd(path: &Path, application_id: &str, runs: &[RunLog]) -> Result<(), RrdError> {
    let bytes = encode_rrd(application_id, runs)?;
    planner::plan::write_atomically(path, &bytes).map_err(|source| RrdError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// What a run flies, as an error names it: the scenario's name, the start of its SHA-256 and
/// its overrides (any of which tells two versions of one project apart), and the phase.
fn world_of(scenario: &Scenario, phase: usize) -> String {
    let sha = &scenario.content_sha256;
    let mut world = format!("{} ({}", scenario.name, &sha[..sha.len().min(12)]);
    if !scenario.overrides.is_empty() {
        world += &format!(", --set {}", scenario.overrides.join(" --set "));
    }
    let phase_name = scenario.phases.get(phase).map_or("?", |p| p.name.as_str());
    world + &format!(") phase {phase_name}")
}

/// Checks the runs can share one recording; returns their entity path names.
fn check_runs(runs: &[RunLog]) -> Result<Vec<String>, RrdError> {
    let first = runs.first().ok_or(RrdError::NoRuns)?;
    let mut names = Vec::with_capacity(runs.len());
    let mut seen: HashSet<String> = HashSet::new();
    for run in runs {
        let phases = run.scenario.phases.len();
        if run.phase >= phases {
            return Err(RrdError::PhaseOutOfRange {
                run: run.run_name.into(),
                phase: run.phase,
                phases,
            });
        }
        let same_world = run.scenario.name == first.scenario.name
            && run.scenario.content_sha256 == first.scenario.content_sha256
            && run.scenario.overrides == first.scenario.overrides
            && run.phase == first.phase;
        if !same_world {
            return Err(RrdError::MixedWorlds {
                run: run.run_name.into(),
                world: world_of(run.scenario, run.phase),
                first: first.run_name.into(),
                first_world: world_of(first.scenario, first.phase),
            });
        }
        let name = run_path_name(run.run_name);
        if !seen.insert(name.clone()) {
            let other = runs
                .iter()
                .find(|r| run_path_name(r.run_name) == name)
                .expect("seen");
            return Err(RrdError::DuplicateRunName {
                first: other.run_name.into(),
                second: run.run_name.into(),
                path: name,
            });
        }
        names.push(name);
    }
    Ok(names)
}

// ---------------------------------------------------------------------------------------------
// Blueprint

/// Blueprint paths of the views that get properties the SDK's view builders cannot set.
struct ViewPaths {
    spatial_3d: Vec<String>,
    time_series: Vec<String>,
}

/// The layout of the module doc, and the blueprint paths of its 3D and time series views.
fn blueprint(names: &[String]) -> (Blueprint, ViewPaths) {
    let mut views_3d: Vec<String> = Vec::new();
    let mut view_3d = |title: String, contents: Vec<String>| -> ContainerLike {
        let view: ContainerLike = Spatial3DView::new(title)
            .with_origin("/")
            .with_contents(contents)
            .into();
        if let ContainerLike::View(v) = &view {
            views_3d.push(v.blueprint_path().to_string());
        }
        view
    };
    let mut tabs_3d: Vec<ContainerLike> = Vec::new();
    if names.len() > 1 {
        let mut contents = vec!["+ /world/**".to_string()];
        for n in names {
            contents.push(format!("+ /runs/{n}/ground_truth/**"));
            contents.push(format!("+ /runs/{n}/estimate/**"));
        }
        tabs_3d.push(view_3d("3D: all runs (trajectories)".into(), contents));
    }
    for n in names {
        tabs_3d.push(view_3d(
            format!("3D: {n}"),
            vec!["+ /world/**".to_string(), format!("+ /runs/{n}/**")],
        ));
    }
    // With several runs, open on the first run's own view (its plan, heatmap and vehicle); the
    // overlay of every run's trajectories is the tab before it.
    let first_run_3d = (names.len() > 1).then(|| views_3d[1].clone());

    let cameras: Vec<ContainerLike> = names
        .iter()
        .map(|n| {
            // (Only what the camera measured and the filter predicted: the plan's tags
            // projected from 3D would also show those behind walls, beyond the depth of view
            // or off the image, and in their size colours could pass for detections.)
            Spatial2DView::new(format!(
                "camera: {n} (white: detected, run colour: predicted)"
            ))
            .with_origin(format!("/runs/{n}/vehicle/camera"))
            .with_contents(["+ $origin/**".to_string()])
            .into()
        })
        .collect();

    // Every run's |e|, rotation error, NEES and tags seen, one plot each (to compare the runs);
    // the per-axis errors and their ±3σ bands of one run a tab (their colours are the axes',
    // so several runs in one plot could not be told apart). `error/sigma_m` is in no view: the
    // bands show the covariance axis by axis, and NEES its consistency.
    let every_run = |title: &str, series: &str| -> ContainerLike {
        TimeSeriesView::new(title)
            .with_origin("/runs")
            .with_contents(names.iter().map(|n| format!("+ /runs/{n}/{series}")))
            .into()
    };
    let run_plots = vec![
        every_run("position error |p̂ − p| (m)", "error/norm_m"),
        every_run("rotation error (deg)", "error/rotation_deg"),
        every_run(
            "NEES (6 dof: mean 6, 95 % below 12.6 if consistent)",
            "error/nees",
        ),
        every_run("tags detected per frame", "tags_detected"),
    ];
    let axis_plots: Vec<ContainerLike> = names
        .iter()
        .map(|n| {
            TimeSeriesView::new(format!("p̂ − p per world axis, ±3σ (m): {n}"))
                .with_origin(format!("/runs/{n}/error"))
                .with_contents(
                    ["x_m", "y_m", "z_m", "x_bound_m", "y_bound_m", "z_bound_m"]
                        .map(|a| format!("+ $origin/{a}")),
                )
                .into()
        })
        .collect();
    let time_series = run_plots
        .iter()
        .chain(&axis_plots)
        .filter_map(|v| match v {
            ContainerLike::View(v) => Some(v.blueprint_path().to_string()),
            _ => None,
        })
        .collect();
    let errors = Horizontal::new([tabs_or_single(run_plots), tabs_or_single(axis_plots)]);

    let summaries: Vec<ContainerLike> = names
        .iter()
        .map(|n| {
            TextDocumentView::new(format!("summary: {n}"))
                .with_origin(format!("/runs/{n}/summary"))
                .with_contents(["+ $origin".to_string()])
                .into()
        })
        .collect();

    let right = Vertical::new([
        tabs_or_single(cameras),
        errors.into(),
        tabs_or_single(summaries),
    ])
    .with_row_shares([0.40, 0.30, 0.30]);
    let left: ContainerLike = match first_run_3d {
        Some(active) => Tabs::new(tabs_3d).with_active_tab(active).into(),
        None => tabs_or_single(tabs_3d),
    };
    let root = Horizontal::new([left, right.into()]).with_column_shares([0.55, 0.45]);

    let collapsed = rerun::blueprint::components::PanelState::Collapsed;
    let blueprint = Blueprint::new(root)
        .with_auto_layout(false)
        .with_auto_views(false)
        .with_blueprint_panel(BlueprintPanel::new().with_state(collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(collapsed))
        .with_time_panel(
            TimePanel::new()
                .with_timeline(TIMELINE)
                .with_state(collapsed),
        );
    (
        blueprint,
        ViewPaths {
            spatial_3d: views_3d,
            time_series,
        },
    )
}

/// Sends the blueprint through `rec`, with a starting eye for every 3D view (above the south
/// edge of the ROIs, looking down at their centre) and the whole flight `[0, end_s]` on the
/// time axis of every plot. The SDK's view builders cannot set these, so they are logged into
/// the same blueprint store as the view properties the viewer reads
/// (`view/<id>/EyeControls3D`, `view/<id>/TimeAxis`, as the Python SDK does).
fn send_blueprint(
    rec: &RecordingStream,
    app: &rerun::ApplicationId,
    names: &[String],
    scenario: &Scenario,
    phase: usize,
    end_s: Real,
) -> Result<(), RrdError> {
    use rerun::external::re_log_types::StoreKind;
    use rerun::log::LogMsg;
    let (blueprint, views) = blueprint(names);
    let (capture, storage) = RecordingStreamBuilder::new(app.clone())
        .enabled(true)
        .send_properties(false)
        .memory()?;
    blueprint.send(
        &capture,
        rerun::blueprint::BlueprintActivation {
            make_active: true,
            make_default: true,
        },
    )?;
    let mut msgs = storage.take();
    let activation = msgs
        .iter()
        .find_map(|m| match m {
            LogMsg::BlueprintActivationCommand(c) => Some(c.clone()),
            _ => None,
        })
        .expect("Blueprint::send ends with its activation");
    msgs.retain(|m| {
        m.store_id().kind() == StoreKind::Blueprint
            && !matches!(m, LogMsg::BlueprintActivationCommand(_))
    });

    let (props, prop_storage) = RecordingStreamBuilder::from_store_id(&activation.blueprint_id)
        .enabled(true)
        .send_properties(false)
        .memory()?;
    props.set_log_time_enabled(false);
    props.set_log_tick_enabled(false);
    props.set_time_sequence("blueprint", 0);
    let eye = eye_controls(scenario, phase);
    for path in &views.spatial_3d {
        props.log(format!("{path}/EyeControls3D"), &eye)?;
    }
    use rerun::external::re_sdk_types::blueprint::{archetypes::TimeAxis, components::TimeRange};
    use rerun::external::re_sdk_types::datatypes::{
        TimeInt, TimeRange as Range, TimeRangeBoundary,
    };
    let end_ns = (end_s.max(0.0) * 1e9).ceil() as i64;
    let whole_flight = TimeRange(Range {
        start: TimeRangeBoundary::Absolute(TimeInt(0)),
        end: TimeRangeBoundary::Absolute(TimeInt(end_ns)),
    });
    use rerun::external::re_sdk_types::blueprint::{archetypes::PlotLegend, components::Corner2D};
    for path in &views.time_series {
        props.log(
            format!("{path}/TimeAxis"),
            &TimeAxis::new().with_view_range(whole_flight),
        )?;
        // (In a bottom corner the legend hides the start or the end of the flight; the top
        // left, the start, where errors are largest.)
        props.log(
            format!("{path}/PlotLegend"),
            &PlotLegend::new().with_corner(Corner2D::RightTop),
        )?;
    }
    msgs.extend(
        prop_storage
            .take()
            .into_iter()
            .filter(|m| matches!(m, LogMsg::ArrowMsg(..))),
    );
    rec.send_blueprint(msgs, activation);
    Ok(())
}

/// An orbital eye south of and above the active ROIs, looking at their centre.
fn eye_controls(
    scenario: &Scenario,
    phase: usize,
) -> rerun::external::re_sdk_types::blueprint::archetypes::EyeControls3D {
    use rerun::external::re_sdk_types::blueprint::{
        archetypes::EyeControls3D, components::Eye3DKind,
    };
    let pts: Vec<Pt2> = scenario
        .active_rois(phase)
        .flat_map(|r| r.polygon.iter().copied())
        .collect();
    let bx = planner::geometry::Aabb2::of(pts.iter().copied());
    let (cx, cy) = (0.5 * (bx.min.x + bx.max.x), 0.5 * (bx.min.y + bx.max.y));
    let d = (bx.max.x - bx.min.x).max(bx.max.y - bx.min.y).max(1.0);
    EyeControls3D::new()
        .with_kind(Eye3DKind::Orbital)
        .with_look_target([cx as f32, cy as f32, 0.0])
        .with_position([
            (cx - 0.15 * d) as f32,
            (cy - 0.95 * d) as f32,
            (1.35 * d) as f32,
        ])
        .with_eye_up([0.0, 0.0, 1.0])
}

fn tabs_or_single(mut items: Vec<ContainerLike>) -> ContainerLike {
    if items.len() == 1 {
        items.pop().expect("one")
    } else {
        Tabs::new(items).into()
    }
}

// ---------------------------------------------------------------------------------------------
// World

type Rgba = [u8; 4];

fn color(c: Rgba) -> rerun::Color {
    rerun::Color::from_unmultiplied_rgba(c[0], c[1], c[2], c[3])
}

fn kind_color(kind: ElementKind) -> Rgba {
    match kind {
        ElementKind::Wall => [205, 205, 200, 255],
        ElementKind::Partition => [215, 195, 155, 255],
        ElementKind::Column => [160, 160, 170, 255],
        ElementKind::Door => [150, 100, 60, 255],
        ElementKind::Window => [130, 185, 235, 110],
        ElementKind::Ceiling => [225, 225, 225, 60],
        ElementKind::Other => [95, 95, 100, 255],
    }
}

/// Tab10-like palette for runs.
fn run_color(k: usize) -> Rgba {
    const P: [Rgba; 8] = [
        [255, 127, 14, 255],
        [31, 160, 255, 255],
        [44, 200, 44, 255],
        [230, 50, 50, 255],
        [170, 110, 230, 255],
        [240, 120, 200, 255],
        [200, 200, 40, 255],
        [30, 210, 220, 255],
    ];
    P[k % P.len()]
}

/// A tag's colour from its side alone, so that a size has one colour in every recording:
/// cyan at 10 cm, green at 16.7, gold at 23.3, magenta at 30 cm and beyond, linear between.
fn tag_color(size_m: Real) -> Rgba {
    const STOPS: [Rgba; 4] = [
        [0, 225, 255, 255],
        [120, 255, 80, 255],
        [255, 215, 0, 255],
        [255, 40, 210, 255],
    ];
    let t = (((size_m * 100.0 - 10.0) / 20.0).clamp(0.0, 1.0) * 3.0) as f32;
    let k = (t.floor() as usize).min(2);
    let f = t - k as f32;
    let (a, b) = (STOPS[k], STOPS[k + 1]);
    std::array::from_fn(|i| (a[i] as f32 + f * (b[i] as f32 - a[i] as f32)).round() as u8)
}

/// The most tags whose labels are always shown (the sample unit's plans at 40 % of the options
/// have 32-34; the large project's phases up to 80, in clusters).
pub const MAX_TAG_LABELS: usize = 48;

/// The colour of every run's true path.
const GROUND_TRUTH_COLOR: Rgba = [215, 215, 215, 255];

fn lighten(c: Rgba, f: f32) -> Rgba {
    let l = |x: u8| (x as f32 + (255.0 - x as f32) * f).round() as u8;
    [l(c[0]), l(c[1]), l(c[2]), c[3]]
}

/// The heatmap colour of a normalized utility: the figures' scale (red 0 → yellow 0.5 →
/// green 1, [`crate::figures::utility_colour`]), so a colour means the same in every output.
fn utility_rgba(u: Real) -> Rgba {
    let c = crate::figures::utility_colour(u);
    [c.0, c.1, c.2, 255]
}

fn log_world(rec: &RecordingStream, scenario: &Scenario, phase: usize) -> Result<(), RrdError> {
    for el in scenario.standing(phase) {
        let mesh = extrude(&el.footprint, el.z_m[0], el.z_m[1]);
        rec.log_static(
            format!("world/building/{}", run_path_name(&el.id)),
            &rerun::Mesh3D::new(mesh.positions)
                .with_vertex_normals(mesh.normals)
                .with_triangle_indices(mesh.triangles)
                .with_albedo_factor(rerun::Rgba32::from(kind_color(el.kind))),
        )?;
    }
    for roi in scenario.active_rois(phase) {
        rec.log_static(
            format!("world/rois/{}", run_path_name(&roi.id)),
            &rerun::LineStrips3D::new([closed_ring(&roi.polygon, 0.01)])
                .with_colors([color([60, 220, 120, 255])])
                .with_radii([rerun::Radius::new_ui_points(1.5)])
                .with_labels([format!("{} (I = {})", roi.id, roi.importance)]),
        )?;
    }
    let top = scenario
        .elements
        .iter()
        .map(|e| e.z_m[1])
        .fold(0.0, Real::max);
    for nf in scenario.no_fly.iter().filter(|n| n.phases.contains(&phase)) {
        let [z0, z1] = nf.z_m.unwrap_or([0.0, top]);
        let mut strips = vec![closed_ring(&nf.polygon, z0), closed_ring(&nf.polygon, z1)];
        strips.extend(nf.polygon.iter().map(|p| {
            vec![
                [p.x as f32, p.y as f32, z0 as f32],
                [p.x as f32, p.y as f32, z1 as f32],
            ]
        }));
        let n = strips.len();
        rec.log_static(
            format!("world/no_fly/{}", run_path_name(&nf.id)),
            &rerun::LineStrips3D::new(strips)
                .with_colors([color([255, 60, 60, 255])])
                .with_radii([rerun::Radius::new_ui_points(1.5)])
                .with_labels((0..n).map(|k| {
                    if k == 0 {
                        format!("no-fly {}", nf.id)
                    } else {
                        String::new()
                    }
                })),
        )?;
    }
    Ok(())
}

fn closed_ring(poly: &[Pt2], z: Real) -> Vec<[f32; 3]> {
    let mut v: Vec<[f32; 3]> = poly
        .iter()
        .map(|p| [p.x as f32, p.y as f32, z as f32])
        .collect();
    if let Some(&first) = v.first() {
        v.push(first);
    }
    v
}

/// A triangle mesh with per-vertex normals.
struct Mesh {
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
}

/// A counter-clockwise footprint extruded over `[z0, z1]`: top, bottom and side faces with flat
/// normals (vertices duplicated per face).
fn extrude(footprint: &[Pt2], z0: Real, z1: Real) -> Mesh {
    let mut m = Mesh {
        positions: Vec::new(),
        normals: Vec::new(),
        triangles: Vec::new(),
    };
    let tris = triangulate(footprint);
    let p3 = |p: &Pt2, z: Real| [p.x as f32, p.y as f32, z as f32];
    for (z, up) in [(z1, true), (z0, false)] {
        let base = m.positions.len() as u32;
        for p in footprint {
            m.positions.push(p3(p, z));
            m.normals.push([0.0, 0.0, if up { 1.0 } else { -1.0 }]);
        }
        for t in &tris {
            let t = if up { *t } else { [t[0], t[2], t[1]] };
            m.triangles.push([base + t[0], base + t[1], base + t[2]]);
        }
    }
    let n = footprint.len();
    for i in 0..n {
        let (a, b) = (footprint[i], footprint[(i + 1) % n]);
        let d = b - a;
        let len = d.norm();
        if len < 1e-12 {
            continue;
        }
        let normal = [(d.y / len) as f32, (-d.x / len) as f32, 0.0];
        let base = m.positions.len() as u32;
        for p in [p3(&a, z0), p3(&b, z0), p3(&b, z1), p3(&a, z1)] {
            m.positions.push(p);
            m.normals.push(normal);
        }
        m.triangles.push([base, base + 1, base + 2]);
        m.triangles.push([base, base + 2, base + 3]);
    }
    m
}

/// Ear clipping of a simple counter-clockwise polygon; indices into `poly`.
fn triangulate(poly: &[Pt2]) -> Vec<[u32; 3]> {
    let cross = |a: &Pt2, b: &Pt2, c: &Pt2| (b - a).perp(&(c - a));
    let inside = |p: &Pt2, a: &Pt2, b: &Pt2, c: &Pt2| {
        cross(a, b, p) >= 0.0 && cross(b, c, p) >= 0.0 && cross(c, a, p) >= 0.0
    };
    let mut idx: Vec<usize> = (0..poly.len()).collect();
    let mut out = Vec::new();
    while idx.len() > 3 {
        let m = idx.len();
        let ear = (0..m).find(|&k| {
            let (a, b, c) = (idx[(k + m - 1) % m], idx[k], idx[(k + 1) % m]);
            cross(&poly[a], &poly[b], &poly[c]) > 1e-12
                && !idx
                    .iter()
                    .filter(|&&j| j != a && j != b && j != c)
                    .any(|&j| inside(&poly[j], &poly[a], &poly[b], &poly[c]))
        });
        match ear {
            Some(k) => {
                out.push([
                    idx[(k + m - 1) % m] as u32,
                    idx[k] as u32,
                    idx[(k + 1) % m] as u32,
                ]);
                idx.remove(k);
            }
            None => {
                // Collinear vertices only: drop one; otherwise (not simple) fall back to a fan.
                if let Some(k) = (0..m).find(|&k| {
                    cross(
                        &poly[idx[(k + m - 1) % m]],
                        &poly[idx[k]],
                        &poly[idx[(k + 1) % m]],
                    )
                    .abs()
                        <= 1e-12
                }) {
                    idx.remove(k);
                } else {
                    for k in 1..m - 1 {
                        out.push([idx[0] as u32, idx[k] as u32, idx[k + 1] as u32]);
                    }
                    return out;
                }
            }
        }
    }
    if idx.len() == 3 {
        out.push([idx[0] as u32, idx[1] as u32, idx[2] as u32]);
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Runs

fn f3(v: &Vec3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

fn quat(q: &UnitQuaternion<Real>) -> rerun::Quaternion {
    let c = q.coords; // [i, j, k, w]
    rerun::Quaternion::from_xyzw([c.x as f32, c.y as f32, c.z as f32, c.w as f32])
}

fn transform(t: &Iso3) -> rerun::Transform3D {
    rerun::Transform3D::from_translation_rotation(f3(&t.translation.vector), quat(&t.rotation))
}

/// Rotation of the frame whose axes are `x`, `y`, `z` (columns), as a quaternion.
fn frame_quat(x: Vec3, y: Vec3, z: Vec3) -> UnitQuaternion<Real> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, y, z],
    )))
}

fn log_run(rec: &RecordingStream, run: &RunLog, name: &str, rgba: Rgba) -> Result<(), RrdError> {
    let root = format!("runs/{name}");
    let flight = run.flight;
    let scenario = run.scenario;

    // Plan: tags and the utility heatmap.
    const TAG_THICKNESS_M: Real = 0.005;
    const TAG_MARKER_OFFSET_M: Real = 0.03;
    let tags = &run.plan_phase.tags;
    let mut centers = Vec::with_capacity(tags.len());
    let mut halves = Vec::with_capacity(tags.len());
    let mut rotations = Vec::with_capacity(tags.len());
    for t in tags {
        let g = t.geometry();
        let right = Vec3::z().cross(&g.normal).normalize();
        centers.push(f3(&(g.center.coords + g.normal * (0.5 * TAG_THICKNESS_M))));
        halves.push([
            (0.5 * g.size_m) as f32,
            (0.5 * g.size_m) as f32,
            (0.5 * TAG_THICKNESS_M) as f32,
        ]);
        rotations.push(quat(&frame_quat(right, Vec3::z(), g.normal)));
    }
    rec.log_static(
        format!("{root}/plan/tags"),
        &rerun::Boxes3D::from_centers_and_half_sizes(centers, halves)
            .with_quaternions(rotations)
            .with_fill_mode(rerun::FillMode::Solid)
            .with_colors(tags.iter().map(|t| color(tag_color(t.size_m))))
            .with_labels(tags.iter().map(|t| {
                format!(
                    "#{} {} cm",
                    t.tag_id,
                    crate::tables::short(100.0 * t.size_m)
                )
            }))
            // The viewer hides the labels of entities with many instances unless told; past
            // `MAX_TAG_LABELS` they pile up over clustered tags and hide the scene, so they are
            // left to the viewer (a tag's label shows when it is hovered or selected).
            .with_show_labels(tags.len() <= MAX_TAG_LABELS),
    )?;
    // A dot of fixed screen size on each tag, so that small tags in a large building can be
    // found from any distance (a 16.5 cm square is a pixel or two in a 470 m² overview).
    rec.log_static(
        format!("{root}/plan/tag_markers"),
        &rerun::Points3D::new(tags.iter().map(|t| {
            let g = t.geometry();
            f3(&(g.center.coords + g.normal * TAG_MARKER_OFFSET_M))
        }))
        .with_colors(tags.iter().map(|t| color(tag_color(t.size_m))))
        .with_radii([rerun::Radius::new_ui_points(3.0)]),
    )?;

    let c = scenario.planning.cell_m;
    let h = (0.5 * c * 0.94) as f32;
    let cells = &run.plan_phase.cell_utility;
    let mut positions = Vec::with_capacity(4 * cells.len());
    let mut colors = Vec::with_capacity(4 * cells.len());
    let mut triangles = Vec::with_capacity(2 * cells.len());
    for cell in cells {
        let (x, y, z) = (cell.center[0] as f32, cell.center[1] as f32, 0.005_f32);
        let base = positions.len() as u32;
        positions.extend([
            [x - h, y - h, z],
            [x + h, y - h, z],
            [x + h, y + h, z],
            [x - h, y + h, z],
        ]);
        colors.extend([color(utility_rgba(cell.utility)); 4]);
        triangles.extend([[base, base + 1, base + 2], [base, base + 2, base + 3]]);
    }
    if !cells.is_empty() {
        rec.log_static(
            format!("{root}/plan/cell_utility"),
            &rerun::Mesh3D::new(positions)
                .with_vertex_colors(colors)
                .with_triangle_indices(triangles),
        )?;
    }

    // Trajectories (static strips). Ground truth decimated to the camera rate.
    let dt_min = 0.999 / flight.camera_rate_hz.max(1e-9);
    let mut gt_strip: Vec<[f32; 3]> = Vec::new();
    let mut last_t = Real::NEG_INFINITY;
    for (k, g) in flight.ground_truth.iter().enumerate() {
        if g.t_s - last_t >= dt_min || k + 1 == flight.ground_truth.len() {
            gt_strip.push(f3(&g.world_from_vehicle.translation.vector));
            last_t = g.t_s;
        }
    }
    rec.log_static(
        format!("{root}/ground_truth/trajectory"),
        // One light grey for every run (their true paths coincide when they fly one
        // trajectory and seed), wider than the estimate drawn over it in the run's colour.
        &rerun::LineStrips3D::new([gt_strip])
            .with_colors([color(GROUND_TRUTH_COLOR)])
            .with_radii([rerun::Radius::new_ui_points(3.0)]),
    )?;
    let est = &run.estimate.samples;
    rec.log_static(
        format!("{root}/estimate/trajectory"),
        &rerun::LineStrips3D::new([est
            .iter()
            .map(|s| f3(&s.world_from_vehicle.translation.vector))
            .collect::<Vec<_>>()])
        .with_colors([color(rgba)])
        .with_radii([rerun::Radius::new_ui_points(2.0)]),
    )?;

    // Vehicle body and camera (static, in the vehicle frame).
    let [bx, by, bz] = scenario.uav.body_size_m;
    rec.log_static(
        format!("{root}/vehicle/body"),
        &rerun::Boxes3D::from_half_sizes([[
            (0.5 * bx) as f32,
            (0.5 * by) as f32,
            (0.5 * bz) as f32,
        ]])
        .with_colors([color([rgba[0], rgba[1], rgba[2], 160])])
        .with_fill_mode(rerun::FillMode::Solid),
    )?;
    let rig = &flight.camera;
    let pin = &rig.pinhole;
    rec.log_static(
        format!("{root}/vehicle/camera"),
        &transform(&rig.camera_from_vehicle.inverse()),
    )?;
    rec.log_static(
        format!("{root}/vehicle/camera"),
        &rerun::Pinhole::new([
            [pin.fu_px as f32, 0.0, 0.0],
            [0.0, pin.fv_px as f32, 0.0],
            [pin.cu_px as f32, pin.cv_px as f32, 1.0],
        ])
        .with_resolution([pin.width_px as f32, pin.height_px as f32])
        .with_camera_xyz(rerun::components::ViewCoordinates::RDF)
        .with_image_plane_distance(1.0)
        .with_color(color(rgba)),
    )?;
    let (w, h) = (pin.width_px as f32, pin.height_px as f32);
    rec.log_static(
        format!("{root}/vehicle/camera/frame"),
        &rerun::LineStrips2D::new([[[0.0, 0.0], [w, 0.0], [w, h], [0.0, h], [0.0, 0.0]]])
            .with_colors([color([150, 150, 150, 255])])
            .with_radii([rerun::Radius::new_ui_points(1.0)])
            .with_draw_order(50.0),
    )?;

    // Series styles (static). The plots of every run name a series after its run; the per-axis
    // plot is one run's (its tab says which), so its six series go by axis alone.
    let series = |path: &str, label: String, c: Rgba, width: f32| -> Result<(), RrdError> {
        rec.log_static(
            format!("{root}/error/{path}"),
            &rerun::SeriesLines::new()
                .with_names([label])
                .with_colors([color(c)])
                .with_widths([width]),
        )?;
        Ok(())
    };
    let of_run = |label: &str| format!("{} {label}", run.run_name);
    series("norm_m", of_run("|e|"), rgba, 2.0)?;
    let axes: [(&str, Rgba); 3] = [
        ("x", [230, 70, 70, 255]),
        ("y", [70, 200, 70, 255]),
        ("z", [70, 130, 255, 255]),
    ];
    for (axis, c) in axes {
        series(&format!("{axis}_m"), format!("e_{axis}"), c, 1.0)?;
        // ±3σ of that axis, in a paler shade of its colour: e_x should stay inside its band.
        let pale = color(lighten(c, 0.55));
        rec.log_static(
            format!("{root}/error/{axis}_bound_m"),
            &rerun::SeriesLines::new()
                .with_names([format!("+3σ_{axis}"), format!("−3σ_{axis}")])
                .with_colors([pale, pale])
                .with_widths([0.75, 0.75]),
        )?;
    }
    series("sigma_m", of_run("√tr Σ"), lighten(rgba, 0.5), 1.0)?;
    series("rotation_deg", of_run("rotation (deg)"), rgba, 1.5)?;
    series("nees", of_run("NEES"), rgba, 1.0)?;
    rec.log_static(
        format!("{root}/tags_detected"),
        &rerun::SeriesLines::new()
            .with_names([format!("{} tags detected", run.run_name)])
            .with_colors([color(rgba)])
            .with_widths([1.5]),
    )?;

    // Summary.
    rec.log_static(
        format!("{root}/summary"),
        &rerun::TextDocument::from_markdown(run.summary_markdown),
    )?;

    // True vehicle pose and detections at every camera frame.
    rec.log_static(format!("{root}/vehicle"), &rerun::TransformAxes3D::new(0.3))?;
    rec.log_static(
        format!("{root}/estimate/vehicle"),
        &rerun::TransformAxes3D::new(0.2),
    )?;
    let tag_map: std::collections::HashMap<u32, TagGeometry> = flight
        .tag_map
        .iter()
        .map(|t| {
            (
                t.tag_id,
                TagGeometry {
                    center: planner::math::Pt3::from(t.center),
                    normal: Vec3::from(t.normal),
                    size_m: t.size_m,
                },
            )
        })
        .collect();
    // Styles once (static), so the per-frame rows carry only the data.
    rec.log_static(
        format!("{root}/vehicle/camera/detections"),
        &rerun::LineStrips2D::update_fields()
            // (White: no tag size and no run has it.)
            .with_colors([color([255, 255, 255, 255])])
            .with_radii([rerun::Radius::new_ui_points(2.0)])
            .with_draw_order(100.0),
    )?;
    rec.log_static(
        format!("{root}/vehicle/camera/predicted"),
        &rerun::LineStrips2D::update_fields()
            .with_colors([color(rgba)])
            .with_radii([rerun::Radius::new_ui_points(1.0)])
            .with_draw_order(101.0),
    )?;
    rec.log_static(
        format!("{root}/estimate/vehicle/position_covariance"),
        // (Translucent white: the body and frustum have the run's colour.)
        &rerun::Ellipsoids3D::update_fields().with_colors([color([255, 255, 255, 110])]),
    )?;
    let half_frame_s = 0.5 / flight.camera_rate_hz.max(1e-9);
    let mut had_detections = false;
    for frame in &flight.frames {
        rec.set_duration_secs(TIMELINE, frame.t_s);
        if let Some(gt) = nearest_ground_truth(&flight.ground_truth, frame.t_s) {
            rec.log(
                format!("{root}/vehicle"),
                &transform(&gt.world_from_vehicle),
            )?;
        }
        rec.log(
            format!("{root}/tags_detected"),
            &rerun::Scalars::single(frame.detections.len() as f64),
        )?;
        if frame.detections.is_empty() && !had_detections {
            continue;
        }
        had_detections = !frame.detections.is_empty();
        let quads: Vec<Vec<[f32; 2]>> = frame
            .detections
            .iter()
            .map(|d| {
                let mut q: Vec<[f32; 2]> = d
                    .corners_px
                    .iter()
                    .map(|c| [c.x as f32, c.y as f32])
                    .collect();
                q.push(q[0]);
                q
            })
            .collect();
        rec.log(
            format!("{root}/vehicle/camera/detections"),
            &rerun::LineStrips2D::new(quads)
                .with_labels(frame.detections.iter().map(|d| format!("#{}", d.tag_id))),
        )?;
        // The same tags seen from the estimate nearest in time (within half a frame).
        let k = est.partition_point(|s| s.t_s < frame.t_s - half_frame_s);
        let predicted: Vec<Vec<[f32; 2]>> = match est
            .get(k)
            .filter(|s| (s.t_s - frame.t_s).abs() <= half_frame_s)
        {
            Some(s) => {
                let vehicle_from_world = s.world_from_vehicle.inverse();
                frame
                    .detections
                    .iter()
                    .filter_map(|d| tag_map.get(&d.tag_id))
                    .filter_map(|g| rig.project_corners(&vehicle_from_world, &g.corners()))
                    .map(|uv| {
                        let mut q: Vec<[f32; 2]> =
                            uv.iter().map(|c| [c.x as f32, c.y as f32]).collect();
                        q.push(q[0]);
                        q
                    })
                    .collect()
            }
            None => Vec::new(),
        };
        rec.log(
            format!("{root}/vehicle/camera/predicted"),
            &rerun::LineStrips2D::new(predicted),
        )?;
    }

    // Estimated pose, covariance ellipsoid and errors at every estimate sample.
    for s in est {
        rec.set_duration_secs(TIMELINE, s.t_s);
        rec.log(
            format!("{root}/estimate/vehicle"),
            &transform(&s.world_from_vehicle),
        )?;
        let sigma_rho: Matrix3<Real> = s.covariance.fixed_view::<3, 3>(0, 0).into_owned();
        let eig = nalgebra::SymmetricEigen::new((sigma_rho + sigma_rho.transpose()) * 0.5);
        let mut axes = eig.eigenvectors;
        if axes.determinant() < 0.0 {
            axes.set_column(2, &(-axes.column(2)));
        }
        let half = eig
            .eigenvalues
            .map(|l| (ELLIPSOID_SIGMAS * l.max(0.0).sqrt()) as f32);
        rec.log(
            format!("{root}/estimate/vehicle/position_covariance"),
            &rerun::Ellipsoids3D::from_half_sizes([[half[0], half[1], half[2]]]).with_quaternions(
                [quat(&frame_quat(
                    axes.column(0).into(),
                    axes.column(1).into(),
                    axes.column(2).into(),
                ))],
            ),
        )?;
    }
    for e in position_errors(flight, run.estimate) {
        rec.set_duration_secs(TIMELINE, e.t_s);
        let v = e.error_in_world_m;
        for (path, value) in [
            ("norm_m", v.norm()),
            ("x_m", v.x),
            ("y_m", v.y),
            ("z_m", v.z),
            ("sigma_m", e.sigma_m),
            ("rotation_deg", e.rotation_error_deg),
        ] {
            rec.log(
                format!("{root}/error/{path}"),
                &rerun::Scalars::single(value),
            )?;
        }
        for (axis, s) in ["x", "y", "z"].iter().zip(e.sigma_world_m.iter()) {
            let bound = ELLIPSOID_SIGMAS * s;
            rec.log(
                format!("{root}/error/{axis}_bound_m"),
                &rerun::Scalars::new([bound, -bound]),
            )?;
        }
    }
    for (t_s, nees) in crate::score::nees_series(run.estimate, &flight.ground_truth) {
        rec.set_duration_secs(TIMELINE, t_s);
        rec.log(format!("{root}/error/nees"), &rerun::Scalars::single(nees))?;
    }
    rec.reset_time();
    Ok(())
}

//! A flight in memory: the library call `eval` and the CLI use.
//!
//! ```text
//! fly(scenario, plan, phase, trajectory, seed)
//!   tags      the plan's tags of `phase`, less [flight] missing_tags
//!   world     the elements standing in `phase`, those tags, the active no-fly zones (World)
//!   path      CWK | LSA | SPN from [flight] (trajectory::Path), refused if the vehicle's body
//!             collides with an element or enters a no-fly zone anywhere along it
//!   sensors   ground truth at [flight] ground_truth_rate_hz, camera frames, odometry (sensors)
//! ```
//!
//! The plan must name the scenario (`plan.scenario.name`), and each of its tags of the phase
//! must stand at its location's spot in this scenario (within 1 mm, facing the same way): in
//! a plan of the planner's optimizers always, in a hand-made one (`Plan::unscored`, which may
//! place tags anywhere) when the scenario's text differs from the plan's. The SHA-256 of the
//! text is not required to match, so a scenario whose `[flight]` or `[uav]` section was edited
//! can still fly the plan; it tells the two errors apart (a scenario whose walls changed, or
//! a plan file edited by hand). The same
//! (scenario, plan, phase, trajectory, seed) gives the same [`Flight`], bit for bit.

use planner::math::Real;
use planner::plan::{Plan, PlannedTag};
use planner::scenario::Scenario;

use crate::flight::{Flight, FlightInfo, MapTag, Trajectory};
use crate::sensors::{sensor_noise, CameraSensor, NoiseStreams, OdometrySensor};
use crate::trajectory::{Path, PathLimits, TrajectoryError};
use crate::world::{PathError, World, WorldError};

/// Why a flight cannot be simulated, and what to change.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The phase is not in the scenario.
    #[error("phase `{phase}` is not in scenario `{scenario}`: use one of {known}")]
    UnknownPhase {
        /// As given.
        phase: String,
        /// Scenario name.
        scenario: String,
        /// The scenario's phases, comma-separated.
        known: String,
    },
    /// The phase is not in the plan.
    #[error("the plan has no phase `{phase}`: use one of {known} (--phase)")]
    PhaseNotPlanned {
        /// As given.
        phase: String,
        /// The plan's phases, comma-separated.
        known: String,
    },
    /// The plan was made for another scenario.
    #[error("the plan was made for scenario `{plan_scenario}` (read from {plan_origin}), not `{scenario}`: fly it with that scenario file, or plan this one")]
    WrongScenario {
        /// `plan.scenario.name`.
        plan_scenario: String,
        /// `plan.scenario.origin`: where the planner read it.
        plan_origin: String,
        /// `scenario.name`.
        scenario: String,
    },
    /// The flight would last longer than the sim records.
    #[error("the {trajectory} flight would last {duration_s:.3e} s, longer than the {max_s} s the sim records: raise `[flight] speed_mps`, `accel_mps2` or `yaw_rate_dps`, or shorten `hover_s`")]
    TooLong {
        /// Trajectory label.
        trajectory: &'static str,
        /// Its duration, seconds.
        duration_s: Real,
        /// The limit, seconds.
        max_s: Real,
    },
    /// The scenario is the plan's own, but a tag of the plan is not where its spot is: the
    /// plan file was edited.
    #[error("tag {tag_id} of the plan stands at `{location}`, which {reason} in phase `{phase}` of the scenario the plan was made from: the plan file was edited; plan again")]
    PlanEdited {
        /// Tag id.
        tag_id: u32,
        /// Its location key.
        location: String,
        /// What is wrong with the spot.
        reason: String,
        /// Phase.
        phase: String,
    },
    /// The scenario's text differs from the plan's and a tag of the plan has no spot in it.
    #[error("tag {tag_id} of the plan stands at `{location}`, which {reason} in phase `{phase}` of this scenario (its text differs from the one the plan was made from, SHA-256 {plan_sha256}…): fly the plan with that scenario file, or plan this one")]
    PlanDoesNotFit {
        /// The tag's AprilTag id.
        tag_id: u32,
        /// Its location key.
        location: String,
        /// What is wrong with the spot here.
        reason: String,
        /// The phase flown.
        phase: String,
        /// The first 12 hex digits of the plan's scenario hash.
        plan_sha256: String,
    },
    /// A plan no planner writes (two tags of a phase sharing an id, a tag without a size, …).
    #[error("the plan cannot be flown: {what}")]
    InvalidPlan {
        /// What is wrong ([`Plan::check`]).
        what: String,
    },
    /// `[flight] missing_tags` names an id that is not in the phase's plan.
    #[error("[flight] missing_tags names tag {tag_id}, which phase `{phase}` of the plan does not have (its ids: {known})")]
    UnknownMissingTag {
        /// The id.
        tag_id: u32,
        /// Phase.
        phase: String,
        /// The phase's ids.
        known: String,
    },
    /// The odometry is too slow for the yaw rate: one interval would turn by π or more, which
    /// its twist cannot represent.
    #[error(
        "[uav] odometry_rate_hz = {rate_hz} with a yaw rate of {yaw_rate_dps}°/s turns {:.0}° between samples, and the odometry's twist needs less than 90°: raise odometry_rate_hz above {:.2} Hz, or lower [flight] yaw_rate_dps (LSA turns) or spin_rate_dps (SPN)",
        yaw_rate_dps / rate_hz, yaw_rate_dps / 90.0
    )]
    OdometryTooSlow {
        /// Odometry rate, Hz.
        rate_hz: Real,
        /// Highest yaw rate of the path, degrees per second.
        yaw_rate_dps: Real,
    },
    /// The trajectory cannot be built.
    #[error("{trajectory} trajectory: {reason}")]
    Trajectory {
        /// Its label.
        trajectory: &'static str,
        /// Why (part of this message, not a separate error source).
        reason: TrajectoryError,
    },
    /// The trajectory is not flyable.
    #[error("{trajectory} trajectory in phase `{phase}` refused: {reason}")]
    Path {
        /// Its label.
        trajectory: &'static str,
        /// Phase.
        phase: String,
        /// Where it fails (part of this message, not a separate error source).
        reason: PathError,
    },
    /// The world cannot be built.
    #[error(transparent)]
    World(#[from] WorldError),
}

/// The phase flown by default: the plan's last.
pub fn default_phase(plan: &Plan) -> Option<&str> {
    plan.phases.last().map(|p| p.name.as_str())
}

/// Everything a flight is made from, ready to run. Its parts are public so that tests and
/// studies can change a sensor (e.g. zero noise) before [`Simulation::run`].
pub struct Simulation {
    /// The site.
    pub world: World,
    /// The path flown.
    pub path: Path,
    /// Ground-truth rate, Hz.
    pub ground_truth_rate_hz: Real,
    /// The camera.
    pub camera: CameraSensor,
    /// The odometry.
    pub odometry: OdometrySensor,
    /// The random streams of the seed.
    pub streams: NoiseStreams,
    /// Identity and parameters.
    pub info: FlightInfo,
    /// The tags on site, as the estimator gets them.
    pub tag_map: Vec<MapTag>,
}

impl Simulation {
    /// Builds the world, the path and the sensors, and tests the path (module doc).
    pub fn new(
        scenario: &Scenario,
        plan: &Plan,
        phase: &str,
        trajectory: Trajectory,
        seed: u64,
    ) -> Result<Simulation, SimError> {
        // The scenario first: a plan of another project names phases this one lacks.
        if plan.scenario.name != scenario.name {
            return Err(SimError::WrongScenario {
                plan_scenario: plan.scenario.name.clone(),
                plan_origin: plan.scenario.origin.clone(),
                scenario: scenario.name.clone(),
            });
        }
        let phase_index = scenario
            .phase_index(phase)
            .ok_or_else(|| SimError::UnknownPhase {
                phase: phase.to_string(),
                scenario: scenario.name.clone(),
                known: scenario.phase_names(),
            })?;
        let phase_plan = plan.phase(phase).ok_or_else(|| SimError::PhaseNotPlanned {
            phase: phase.to_string(),
            known: plan.phase_names(),
        })?;
        // A plan of the planner's optimizers has its tags at Algorithm 1's spots; a hand-made
        // one (`Plan::unscored`) may put them anywhere, and is checked only against a scenario
        // whose text differs.
        let planner_made = plan
            .parameters
            .optimizer
            .parse::<planner::optimize::Optimizer>()
            .is_ok();
        if planner_made || plan.scenario.content_sha256 != scenario.content_sha256 {
            check_tags_fit(scenario, plan, phase_index, phase_plan)?;
        }
        // (A plan read from a file was checked when loaded; one made in memory is here.)
        plan.check()
            .map_err(|what| SimError::InvalidPlan { what })?;
        let missing = &scenario.flight.missing_tags;
        if let Some(&tag_id) = missing
            .iter()
            .find(|id| !phase_plan.tags.iter().any(|t| t.tag_id == **id))
        {
            return Err(SimError::UnknownMissingTag {
                tag_id,
                phase: phase.to_string(),
                known: phase_plan
                    .tags
                    .iter()
                    .map(|t| t.tag_id.to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        let on_site: Vec<PlannedTag> = phase_plan
            .tags
            .iter()
            .filter(|t| !missing.contains(&t.tag_id))
            .cloned()
            .collect();

        let world = World::new(scenario, phase_index, &on_site)?;
        let path = Path::from_scenario(scenario, phase_index, trajectory).map_err(|reason| {
            SimError::Trajectory {
                trajectory: trajectory.label(),
                reason,
            }
        })?;
        // (NaN fails too.)
        if !matches!(
            path.duration_s.partial_cmp(&MAX_FLIGHT_S),
            Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
        ) {
            return Err(SimError::TooLong {
                trajectory: trajectory.label(),
                duration_s: path.duration_s,
                max_s: MAX_FLIGHT_S,
            });
        }
        let camera = CameraSensor::from_scenario(scenario);
        let odometry = OdometrySensor::from_scenario(scenario);
        let limits = PathLimits::from_flight(&scenario.flight);
        let yaw_rate_dps = limits.max_yaw_rate_radps(trajectory).to_degrees();
        // Keep a margin below 180° per interval so the logarithm is well conditioned.
        if yaw_rate_dps / odometry.rate_hz >= 90.0 {
            return Err(SimError::OdometryTooSlow {
                rate_hz: odometry.rate_hz,
                yaw_rate_dps,
            });
        }
        let ground_truth_rate_hz = scenario.flight.ground_truth_rate_hz;
        world
            .check_path(&path.ground_truth(ground_truth_rate_hz))
            .map_err(|reason| SimError::Path {
                trajectory: trajectory.label(),
                phase: phase.to_string(),
                reason,
            })?;

        let parameters = serde_json::json!({ "uav": scenario.uav, "flight": scenario.flight });
        let info = FlightInfo {
            scenario: scenario.name.clone(),
            scenario_sha256: scenario.content_sha256.clone(),
            phase: phase.to_string(),
            trajectory,
            seed,
            altitude_m: path.altitude_m,
            plan: format!("{}/{}", plan.parameters.metric, plan.parameters.optimizer),
            parameters_json: parameters.to_string(),
        };
        let tag_map = on_site
            .iter()
            .map(|t| MapTag {
                tag_id: t.tag_id,
                location: t.location.clone(),
                center: t.center,
                normal: t.normal,
                size_m: t.size_m,
            })
            .collect();
        Ok(Simulation {
            world,
            path,
            ground_truth_rate_hz,
            camera,
            odometry,
            streams: NoiseStreams::new(seed),
            info,
            tag_map,
        })
    }

    /// Flies the path: ground truth, camera frames and odometry.
    pub fn run(&self) -> Flight {
        let frames = self
            .camera
            .frame_times(self.path.duration_s)
            .map(|(i, t_s)| {
                self.camera.frame(
                    &self.world,
                    &self.streams,
                    i,
                    t_s,
                    &self.path.world_from_vehicle_at(t_s),
                )
            })
            .collect();
        Flight {
            info: self.info.clone(),
            camera: self.camera.rig,
            camera_rate_hz: self.camera.rate_hz,
            noise: sensor_noise(&self.camera, &self.odometry),
            tag_map: self.tag_map.clone(),
            ground_truth: self.path.ground_truth(self.ground_truth_rate_hz),
            odometry: self.odometry.measure(&self.path, &self.streams),
            frames,
        }
    }
}

/// Simulates `trajectory` in `phase` past the plan's tags, in memory, deterministic for `seed`.
pub fn fly(
    scenario: &Scenario,
    plan: &Plan,
    phase: &str,
    trajectory: Trajectory,
    seed: u64,
) -> Result<Flight, SimError> {
    Ok(Simulation::new(scenario, plan, phase, trajectory, seed)?.run())
}

/// The longest flight the sim records, seconds (an hour: some 430,000 ground-truth samples at
/// 120 Hz, kept in memory).
pub const MAX_FLIGHT_S: Real = 3600.0;

/// A plan made from another text of the scenario (an edited model) flies only if each of its
/// tags of the phase still has its spot: the location exists in that phase, at the same centre
/// (1 mm) and facing the same way.
fn check_tags_fit(
    scenario: &Scenario,
    plan: &Plan,
    phase_index: usize,
    phase_plan: &planner::plan::PhasePlan,
) -> Result<(), SimError> {
    let scene = planner::scene::Scene::build(scenario);
    for t in &phase_plan.tags {
        let spot = scene.locations.iter().find(|l| l.key == t.location);
        let reason = match spot {
            None => Some("does not exist".to_string()),
            Some(l) if !l.phases.contains(&phase_index) => {
                Some("is gone (its element is not standing or the spot is covered)".into())
            }
            Some(l) => {
                let moved = (l.center_pt().coords - planner::math::Vec3::from(t.center)).norm();
                let turned = l.normal_vec().dot(&planner::math::Vec3::from(t.normal)) < 1.0 - 1e-6;
                (moved > 1e-3 || turned).then(|| {
                    format!(
                        "has moved by {:.3} m{}",
                        moved,
                        if turned { " and turned" } else { "" }
                    )
                })
            }
        };
        if let Some(reason) = reason {
            if plan.scenario.content_sha256 == scenario.content_sha256 {
                return Err(SimError::PlanEdited {
                    tag_id: t.tag_id,
                    location: t.location.clone(),
                    reason,
                    phase: phase_plan.name.clone(),
                });
            }
            return Err(SimError::PlanDoesNotFit {
                tag_id: t.tag_id,
                location: t.location.clone(),
                reason,
                phase: phase_plan.name.clone(),
                plan_sha256: planner::scenario::sha256_prefix(&plan.scenario.content_sha256)
                    .to_string(),
            });
        }
    }
    Ok(())
}

/// What a flight saw, for summaries.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlightSummary {
    /// Duration, seconds.
    pub duration_s: Real,
    /// Camera frames.
    pub frames: usize,
    /// Detections over all frames.
    pub detections: usize,
    /// Mean detections per frame.
    pub detections_per_frame: Real,
    /// Share of the frames with at least one detection.
    pub share_with_detection: Real,
    /// Odometry samples.
    pub odometry: usize,
    /// Tags on site.
    pub tags: usize,
}

impl FlightSummary {
    /// The summary of `flight`.
    pub fn of(flight: &Flight) -> FlightSummary {
        let frames = flight.frames.len();
        let detections = flight.frames.iter().map(|f| f.detections.len()).sum();
        let with = flight
            .frames
            .iter()
            .filter(|f| !f.detections.is_empty())
            .count();
        let per = |n: usize| {
            if frames == 0 {
                0.0
            } else {
                n as Real / frames as Real
            }
        };
        FlightSummary {
            duration_s: flight.ground_truth.last().map_or(0.0, |g| g.t_s),
            frames,
            detections,
            detections_per_frame: per(detections),
            share_with_detection: per(with),
            odometry: flight.odometry.len(),
            tags: flight.tag_map.len(),
        }
    }
}

//! From a validated scenario to a plan: scene, lookup table, fitness, optimizer, plan file.
//! This is what the CLI and `eval` call.

use std::time::{Duration, Instant};

use crate::fitness::Fitness;
use crate::ga::{self, Member};
use crate::metric::Metric;
use crate::optimize::{self, Optimizer};
use crate::plan::{CellUtility, PhasePlan, Plan, PlanParameters, PlannedTag, ScenarioIdentity};
use crate::scenario::Scenario;
use crate::scene::Scene;
use crate::table::Table;

/// What to plan.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanRequest {
    /// Metric function.
    pub metric: Metric,
    /// Optimizer.
    pub optimizer: Optimizer,
    /// Overrides `[tags] max_per_phase`.
    pub max_tags: Option<usize>,
    /// Phase names to plan (empty: all).
    pub phases: Vec<String>,
    /// Overrides `[ga] seed` (also seeds `random`).
    pub seed: Option<u64>,
}

impl Default for PlanRequest {
    fn default() -> Self {
        PlanRequest {
            metric: Metric::Trace,
            optimizer: Optimizer::Ga,
            max_tags: None,
            phases: Vec::new(),
            seed: None,
        }
    }
}

/// A scenario that cannot be planned.
#[derive(Debug, thiserror::Error)]
pub enum PlanningError {
    /// A budget of no tags.
    #[error("--max-tags 0 plans no tag: give at least 1")]
    NoTagBudget,
    /// More locations than tag36h11 ids from `first_tag_id` on.
    #[error("the scenario has {locations} tag locations, numbered from `[tags] first_tag_id` = {first}, but tag36h11 has ids 0-{max} only: lower first_tag_id to at most {fit}, or offer fewer locations (`[tags] spacing_m`, `heights_m`)")]
    TooManyTagIds {
        /// Locations in the scene.
        locations: usize,
        /// `[tags] first_tag_id`.
        first: u32,
        /// The family's highest id.
        max: u32,
        /// The highest first id that fits (0 when none does).
        fit: i64,
    },
    /// `--phase` names no phase.
    #[error("phase `{name}` is not in the scenario; its phases are {known}")]
    UnknownPhase {
        /// The name given.
        name: String,
        /// The scenario's phases.
        known: String,
    },
    /// Phases planned with the installation cost that skip one between them.
    #[error("--phase {given}: the installation cost (Eq. 18) counts what changes from one planned phase to the next, and {missing} lies between them, where the tags would stand unplanned; plan {missing} too, or plan without the cost (--no-cost)")]
    GappedPhases {
        /// The phases given, in order.
        given: String,
        /// The first phase skipped between them.
        missing: String,
    },
    /// A GA population whose members' pose values would not fit in memory.
    #[error("[ga] population = {population} with {metric}: its members would keep up to {gb:.0} GB of pose values, more than the {} GB the planner takes; lower [ga] population (Table 2's is 50)", MAX_GA_MEMBER_BYTES / 1e9)]
    PopulationTooLarge {
        /// `[ga] population`.
        population: usize,
        /// The metric.
        metric: String,
        /// The estimate, GB.
        gb: f64,
    },
    /// A planned phase in which no ROI is active.
    #[error("phase {phase} has no region of interest: every [[roi]] lists other phases in `phases`; add {phase} to an ROI's phases, or plan other phases (--phase)")]
    NoRoi {
        /// Phase name.
        phase: String,
    },
    /// A phase without navigable cells.
    #[error("phase {phase} has no navigable cell at any altitude {altitudes:?}: its ROIs are covered by walls or no-fly zones; enlarge an ROI, lower `[planning] cell_m`, or check the altitudes")]
    NoCells {
        /// Phase name.
        phase: String,
        /// Altitudes.
        altitudes: Vec<f64>,
    },
    /// An ROI planned in a phase in which it holds no navigable cell: it would weigh nothing.
    #[error("ROI `{roi}` holds no navigable cell in phase {phase} at any altitude {altitudes:?}: no centre of the {cell_m} m grid ((i + ½)·cell_m) lies inside it and outside the elements and no-fly zones standing there, so nothing would be planned for it; enlarge it, move it off the elements, or remove {phase} from its `phases`")]
    EmptyRoi {
        /// ROI id.
        roi: String,
        /// Phase name.
        phase: String,
        /// Altitudes.
        altitudes: Vec<f64>,
        /// `[planning] cell_m`.
        cell_m: f64,
    },
    /// A phase without a single placement spot (Algorithm 1 found none).
    #[error("phase {phase} has no tag placement spot: no installable face of its standing elements takes the largest tag ({largest_m} m) at the heights {heights_m:?} m with spots {spacing_m} m apart; give smaller `[tags] sizes_m`, heights inside the elements' z-ranges, a smaller `[tags] spacing_m`, or installable elements")]
    NoSpots {
        /// Phase name.
        phase: String,
        /// The largest tag side, metres.
        largest_m: f64,
        /// `[tags] heights_m`.
        heights_m: Vec<f64>,
        /// `[tags] spacing_m`.
        spacing_m: f64,
    },
    /// No tag option can be seen from any cell of a phase.
    #[error("phase {phase}: no tag placement option is detectable from any navigable cell (depth of view {dov_m} m, SL_min {sl_min_px} px, {locations} placement options); add installable walls near the ROIs, larger `[tags] sizes_m` or heights near `[planning] altitudes_m`, or check `[uav] dov_m` and `sl_min_px`")]
    NothingVisible {
        /// Phase name.
        phase: String,
        /// `[uav] dov_m`.
        dov_m: f64,
        /// `[uav] sl_min_px`.
        sl_min_px: f64,
        /// Placement options (feasible locations) of the phase.
        locations: usize,
    },
}

/// Where the time went.
#[derive(Clone, Copy, Debug, Default)]
pub struct Timings {
    /// Scene modeling (slices, cells, options).
    pub scene: Duration,
    /// Lookup table.
    pub table: Duration,
    /// Fitness set-up (bounds, weights).
    pub fitness: Duration,
    /// The optimizer.
    pub optimize: Duration,
}

/// A plan and what it took.
#[derive(Clone, Debug)]
pub struct PlanOutcome {
    /// The plan.
    pub plan: Plan,
    /// The scene it was planned on (for what is derived from the plan, such as its schedule).
    pub scene: Scene,
    /// Timings.
    pub timings: Timings,
    /// Query poses in the table.
    pub poses: usize,
    /// Table entries (detections).
    pub entries: usize,
    /// Table memory, bytes.
    pub table_bytes: usize,
    /// GA generations run (0 for other optimizers).
    pub iterations: usize,
}

/// The most memory the GA's members may keep for their pose values with logdet or mineig,
/// bytes (estimated from the table's poses, an upper bound of its pose groups).
pub const MAX_GA_MEMBER_BYTES: f64 = 8e9;

/// Resolves phase names to indices (all phases when empty).
pub fn phase_indices(scenario: &Scenario, names: &[String]) -> Result<Vec<usize>, PlanningError> {
    if names.is_empty() {
        return Ok((0..scenario.phases.len()).collect());
    }
    let mut v = Vec::new();
    for n in names {
        let p = scenario
            .phase_index(n)
            .ok_or_else(|| PlanningError::UnknownPhase {
                name: n.clone(),
                known: scenario.phase_names(),
            })?;
        v.push(p);
    }
    v.sort_unstable();
    v.dedup();
    Ok(v)
}

/// Plans `scenario`; `on_generation(i, best_fitness)` follows the GA.
pub fn make_plan(
    scenario: &Scenario,
    request: &PlanRequest,
    on_generation: impl FnMut(usize, f64),
) -> Result<PlanOutcome, PlanningError> {
    let phases = phase_indices(scenario, &request.phases)?;
    if scenario.cost.enabled {
        if let Some(w) = phases.windows(2).find(|w| w[1] != w[0] + 1) {
            return Err(PlanningError::GappedPhases {
                given: phases
                    .iter()
                    .map(|&p| scenario.phases[p].name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
                missing: scenario.phases[w[0] + 1].name.clone(),
            });
        }
    }
    // (`all` occupies every location whatever the budget.)
    if request.max_tags == Some(0) && request.optimizer != Optimizer::All {
        return Err(PlanningError::NoTagBudget);
    }
    let mut timings = Timings::default();
    let t0 = Instant::now();
    let scene = Scene::build(scenario);
    timings.scene = t0.elapsed();
    let max = crate::scenario::MAX_TAG36H11_ID;
    let first = scenario.tags.first_tag_id;
    if first as u64 + scene.locations.len() as u64 > max as u64 + 1 {
        return Err(PlanningError::TooManyTagIds {
            locations: scene.locations.len(),
            first,
            max,
            fit: (max as i64 + 1 - scene.locations.len() as i64).max(0),
        });
    }
    let t1 = Instant::now();
    let table = Table::build(scenario, &scene, &phases, request.metric);
    timings.table = t1.elapsed();
    check_plannable(scenario, &scene, &table)?;
    if request.optimizer == Optimizer::Ga && !request.metric.is_linear() {
        // A member keeps a slot for each group of poses that see the same genes (at most one a
        // pose), and a generation's parents and children are held at once.
        let bytes = 2.0
            * scenario.ga.population as f64
            * table.poses.len() as f64
            * std::mem::size_of::<crate::pose_values::Slot>() as f64;
        if bytes > MAX_GA_MEMBER_BYTES {
            return Err(PlanningError::PopulationTooLarge {
                population: scenario.ga.population,
                metric: request.metric.name().to_string(),
                gb: bytes / 1e9,
            });
        }
    }
    let t2 = Instant::now();
    let fit = Fitness::new(&table, scenario, true);
    timings.fitness = t2.elapsed();

    let max_per_phase = request.max_tags.unwrap_or(scenario.tags.max_per_phase);
    let mut ga_params = scenario.ga.clone();
    if let Some(s) = request.seed {
        ga_params.seed = s;
    }
    let t3 = Instant::now();
    let (best, trace, iterations) = match request.optimizer {
        Optimizer::Ga => {
            let r = ga::run(&fit, &ga_params, max_per_phase, on_generation);
            (r.best, r.trace, r.iterations)
        }
        Optimizer::Random => {
            let m = optimize::random(&fit, max_per_phase, ga_params.seed);
            let f = m.fitness;
            (m, vec![f], 0)
        }
        Optimizer::All => {
            let m = optimize::all(&fit, Fitness::largest_size_value(scenario));
            let f = m.fitness;
            (m, vec![f], 0)
        }
        Optimizer::Greedy => {
            let m = optimize::greedy(&fit, max_per_phase);
            let f = m.fitness;
            (m, vec![f], 0)
        }
    };
    timings.optimize = t3.elapsed();

    let mut tags_params = scenario.tags.clone();
    tags_params.max_per_phase = max_per_phase;
    let parameters = PlanParameters {
        metric: request.metric.name().into(),
        optimizer: request.optimizer.name().into(),
        seed: ga_params.seed,
        phases: phases
            .iter()
            .map(|&p| scenario.phases[p].name.clone())
            .collect(),
        tags: tags_params,
        planning: scenario.planning.clone(),
        uav: scenario.uav.clone(),
        cost: scenario.cost.clone(),
        ga: ga_params,
    };
    let plan = assemble(scenario, &scene, &fit, &best, parameters, trace);
    Ok(PlanOutcome {
        plan,
        scene,
        timings,
        poses: table.poses.len(),
        entries: table.entries.len(),
        table_bytes: table.memory_bytes(),
        iterations,
    })
}

/// Refuses a table in which some planned phase has no cell, an active ROI without cells, no
/// placement spot, or no cell that sees any option.
fn check_plannable(scenario: &Scenario, scene: &Scene, table: &Table) -> Result<(), PlanningError> {
    for (slot, &p) in table.phases.iter().enumerate() {
        let name = scenario.phases[p].name.clone();
        let cells: Vec<_> = table.cells.iter().filter(|c| c.phase == p).collect();
        if cells.is_empty() && scenario.active_rois(p).next().is_none() {
            return Err(PlanningError::NoRoi { phase: name });
        }
        if cells.is_empty() {
            return Err(PlanningError::NoCells {
                phase: name,
                altitudes: scenario.planning.altitudes_m.clone(),
            });
        }
        // (A cell lists every ROI containing its centre, so an ROI inside another has cells.)
        if let Some(r) = (0..scenario.rois.len()).find(|&r| {
            scenario.rois[r].phases.contains(&p)
                && !scene.cells[p].iter().flatten().any(|c| c.rois.contains(&r))
        }) {
            return Err(PlanningError::EmptyRoi {
                roi: scenario.rois[r].id.clone(),
                phase: name,
                altitudes: scenario.planning.altitudes_m.clone(),
                cell_m: scenario.planning.cell_m,
            });
        }
        if table.phase_genes[slot].is_empty() {
            let largest = scenario.tags.sizes_m.iter().copied().fold(0.0, f64::max);
            return Err(PlanningError::NoSpots {
                phase: name,
                largest_m: largest,
                heights_m: scenario.tags.heights_m.clone(),
                spacing_m: scenario.tags.spacing_m,
            });
        }
        let seen = cells.iter().any(|c| {
            c.poses
                .clone()
                .any(|q| !table.pose_entries(q as usize).is_empty())
        });
        if !seen {
            return Err(PlanningError::NothingVisible {
                phase: name,
                dov_m: scenario.uav.dov_m,
                sl_min_px: scenario.uav.sl_min_px,
                locations: table.phase_genes[slot].len(),
            });
        }
    }
    Ok(())
}

/// Builds the plan file of a chromosome.
pub fn assemble(
    scenario: &Scenario,
    scene: &Scene,
    fit: &Fitness,
    best: &Member,
    parameters: PlanParameters,
    fitness_trace: Vec<f64>,
) -> Plan {
    let t = fit.table;
    let sizes = &scenario.tags.sizes_m;
    let utilities = fit.phase_utilities(&best.genes);
    let cell_u = fit.cell_utilities(&best.genes);
    // Value of every location in every planned phase, for placements and removals.
    let value_at = |l: usize, slot: usize| -> u8 {
        t.phase_genes[slot]
            .clone()
            .find(|&g| t.genes[g].location == l)
            .map(|g| best.genes[g])
            .unwrap_or(0)
    };
    let mut phases = Vec::new();
    for (slot, &p) in t.phases.iter().enumerate() {
        let mut tags = Vec::new();
        let mut by_size = vec![0usize; sizes.len()];
        let (mut placements, mut removals) = (0, 0);
        for g in t.phase_genes[slot].clone() {
            let v = best.genes[g];
            if v == 0 {
                continue;
            }
            let l = t.genes[g].location;
            let loc = &scene.locations[l];
            by_size[v as usize - 1] += 1;
            tags.push(PlannedTag {
                location: loc.key.clone(),
                tag_id: scenario.tags.first_tag_id + l as u32,
                center: loc.center,
                normal: loc.normal,
                height_m: loc.center[2],
                size_m: sizes[v as usize - 1],
            });
        }
        for l in 0..scene.locations.len() {
            let now = value_at(l, slot);
            let before = if slot == 0 { 0 } else { value_at(l, slot - 1) };
            if now > 0 && now != before {
                placements += 1;
            }
            if before > 0 && now != before {
                removals += 1;
            }
        }
        let cell_utility: Vec<CellUtility> = t
            .cells
            .iter()
            .enumerate()
            .filter(|(_, c)| c.phase == p)
            .map(|(k, c)| CellUtility {
                i: c.i,
                j: c.j,
                center: c.center,
                utility: cell_u[k] + 0.0, // −0 as 0
            })
            .collect();
        let options = t.phase_genes[slot].len();
        phases.push(PhasePlan {
            name: scenario.phases[p].name.clone(),
            share_of_options: if options > 0 {
                tags.len() as f64 / options as f64
            } else {
                0.0
            },
            tags,
            tags_by_size: by_size,
            placements,
            removals,
            options,
            utility: utilities[slot],
            cells: cell_utility.len(),
            cell_utility,
        });
    }
    let cost = fit.cost.terms(&best.genes);
    Plan {
        format: Plan::FORMAT,
        scenario: ScenarioIdentity::of(scenario),
        parameters,
        phases,
        utility: best.utility,
        fitness: best.utility - cost.cost,
        cost,
        fitness_trace,
    }
}

//! The installation schedule: the work a crew does on entering each phase of a plan.
//!
//! A plan file lists the tags standing in every phase; the crew needs the difference. Walking
//! the planned phases in order and comparing each phase's tags with the previous one's by
//! location key (the same physical spot in every phase), every spot gives one work item:
//!
//! ```text
//! remove    a tag stood here and does not stand now (or stands in another size)
//! place     a tag stands here now and did not before (or stood in another size)
//! replace   the same tag has stood for k = replace_every phases: a fresh print goes up
//! keep      the same tag stays
//! ```
//!
//! These are the events that Eq. 18 prices ([`crate::cost`]): a size change is a removal and a
//! placement, a run of r phases with the same tag needs ⌊(r − 1)/k⌋ replacements, and a tag on
//! a spot that is gone (its element demolished, or the spot covered by a new one) counts as
//! removed, although the crew has nothing to take down. So the schedule's removals, placements
//! and replacements per phase are the plan's own counts, derived here a second way, from the
//! tag lists alone (a test checks they agree). The first planned phase starts from a bare site.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use crate::plan::{write_atomically, Plan, PlannedTag};
use crate::scenario::Scenario;
use crate::scene::Scene;

/// What the crew does at a spot on entering a phase, in the order they do it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Action {
    /// Take the tag down (or nothing to do if its spot is gone).
    Remove,
    /// Put a tag up.
    Place,
    /// Put a fresh print of the same tag up (every `replace_every` phases).
    Replace,
    /// Leave the tag as it is.
    Keep,
}

/// Why a spot gets its action.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Reason {
    /// Removed: the spot still exists but the plan no longer wants a tag there.
    Replanned,
    /// Removed: the spot is gone in this phase (its element demolished or the spot covered),
    /// the tag with it.
    SpotGone,
    /// Removed and placed again: the spot keeps a tag of another size.
    NewSize,
    /// Placed: the spot had no tag in the previous phase.
    NewSpot,
    /// Replaced: the tag has stood for `replace_every` phases since it was put up.
    Due,
    /// Kept.
    Unchanged,
}

/// One spot's work on entering one phase.
#[derive(Clone, Debug, PartialEq)]
pub struct WorkItem {
    /// Index of the phase in the plan.
    pub phase: usize,
    /// What to do.
    pub action: Action,
    /// Why.
    pub reason: Reason,
    /// The tag concerned: for a removal the one that stood, otherwise the one that stands.
    pub tag: PlannedTag,
}

/// How many items of each action a phase has.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PhaseWork {
    /// Tags taken down or lost with their spot.
    pub removals: usize,
    /// Tags put up.
    pub placements: usize,
    /// Tags renewed.
    pub replacements: usize,
    /// Tags left standing.
    pub kept: usize,
}

/// The work of every planned phase, phase by phase, each in [`Action`] order, then by tag id.
#[derive(Clone, Debug, PartialEq)]
pub struct Schedule {
    /// The planned phases' names, in order.
    pub phases: Vec<String>,
    /// The work items.
    pub items: Vec<WorkItem>,
}

/// `x` rounded to 4 decimals (0.1 mm for coordinates in metres, the tags' own offset from
/// their face), without a negative zero: what a crew reads off the sheet.
fn tenth_mm(x: f64) -> f64 {
    (x * 1e4).round() / 1e4 + 0.0
}

/// A CSV row (the columns of [`Schedule::to_csv`]).
#[derive(Serialize)]
struct Row<'a> {
    phase: &'a str,
    action: Action,
    reason: Reason,
    tag_id: u32,
    size_m: f64,
    location: &'a str,
    x_m: f64,
    y_m: f64,
    z_m: f64,
    normal_x: f64,
    normal_y: f64,
}

impl Schedule {
    /// The schedule of `plan`; `spot_stands(location, phase)` says whether a location key
    /// exists in a phase (by name), which tells a removal by replanning from a spot that is
    /// gone.
    pub fn with(plan: &Plan, spot_stands: impl Fn(&str, &str) -> bool) -> Schedule {
        let k = plan.parameters.cost.replace_every;
        // Per location: the tag standing in the previous phase and for how many consecutive
        // phases a tag of its size has stood there (replacements fall at runs k+1, 2k+1, ...).
        let mut standing: BTreeMap<&str, (&PlannedTag, usize)> = BTreeMap::new();
        let mut items = Vec::new();
        for (p, phase) in plan.phases.iter().enumerate() {
            let now: BTreeMap<&str, &PlannedTag> = phase
                .tags
                .iter()
                .map(|t| (t.location.as_str(), t))
                .collect();
            let mut phase_items = Vec::new();
            let mut next = BTreeMap::new();
            for (&loc, &(before, _)) in &standing {
                match now.get(loc) {
                    Some(t) if t.size_m == before.size_m => {}
                    Some(_) => phase_items.push((Action::Remove, Reason::NewSize, before)),
                    None if spot_stands(loc, &phase.name) => {
                        phase_items.push((Action::Remove, Reason::Replanned, before))
                    }
                    None => phase_items.push((Action::Remove, Reason::SpotGone, before)),
                }
            }
            for (&loc, &t) in &now {
                // `run` phases with this tag so far: a replacement is due after each k.
                let (action, reason, run) = match standing.get(loc) {
                    None => (Action::Place, Reason::NewSpot, 1),
                    Some(&(before, _)) if before.size_m != t.size_m => {
                        (Action::Place, Reason::NewSize, 1)
                    }
                    Some(&(_, run)) if k > 0 && run.is_multiple_of(k) => {
                        (Action::Replace, Reason::Due, run + 1)
                    }
                    Some(&(_, run)) => (Action::Keep, Reason::Unchanged, run + 1),
                };
                phase_items.push((action, reason, t));
                next.insert(loc, (t, run));
            }
            phase_items.sort_by(|a, b| {
                (a.0, a.2.tag_id, &a.2.location).cmp(&(b.0, b.2.tag_id, &b.2.location))
            });
            items.extend(
                phase_items
                    .into_iter()
                    .map(|(action, reason, tag)| WorkItem {
                        phase: p,
                        action,
                        reason,
                        tag: tag.clone(),
                    }),
            );
            standing = next;
        }
        Schedule {
            phases: plan.phases.iter().map(|p| p.name.clone()).collect(),
            items,
        }
    }

    /// The schedule of `plan`, made from `scenario`, with the spots of `scene`.
    pub fn of(plan: &Plan, scenario: &Scenario, scene: &Scene) -> Schedule {
        let spots: BTreeMap<&str, &[usize]> = scene
            .locations
            .iter()
            .map(|l| (l.key.as_str(), l.phases.as_slice()))
            .collect();
        Schedule::with(plan, |loc, phase| {
            match (spots.get(loc), scenario.phase_index(phase)) {
                (Some(phases), Some(p)) => phases.contains(&p),
                _ => false,
            }
        })
    }

    /// The counts of each action in every phase.
    pub fn work(&self) -> Vec<PhaseWork> {
        let mut work = vec![PhaseWork::default(); self.phases.len()];
        for item in &self.items {
            let w = &mut work[item.phase];
            match item.action {
                Action::Remove => w.removals += 1,
                Action::Place => w.placements += 1,
                Action::Replace => w.replacements += 1,
                Action::Keep => w.kept += 1,
            }
        }
        work
    }

    /// CSV with a header: `phase, action, reason, tag_id, size_m, location, x_m, y_m, z_m,
    /// normal_x, normal_y` (the tag's centre in the world frame, metres, to 0.1 mm; its
    /// outward normal, horizontal). Tag ids are AprilTag tag36h11 ids, one per spot.
    pub fn to_csv(&self) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        for item in &self.items {
            let t = &item.tag;
            w.serialize(Row {
                phase: &self.phases[item.phase],
                action: item.action,
                reason: item.reason,
                tag_id: t.tag_id,
                size_m: t.size_m,
                location: &t.location,
                x_m: tenth_mm(t.center[0]),
                y_m: tenth_mm(t.center[1]),
                z_m: tenth_mm(t.center[2]),
                normal_x: tenth_mm(t.normal[0]),
                normal_y: tenth_mm(t.normal[1]),
            })
            .expect("a row of strings and numbers serializes");
        }
        let bytes = w.into_inner().expect("writing to memory cannot fail");
        String::from_utf8(bytes).expect("CSV of UTF-8 fields is UTF-8")
    }

    /// Writes [`Schedule::to_csv`] to `path` atomically.
    pub fn write_csv(&self, path: &Path) -> std::io::Result<()> {
        write_atomically(path, self.to_csv().as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metric::Metric;
    use crate::optimize::Optimizer;
    use crate::plan::PhasePlan;
    use crate::planning::{make_plan, PlanRequest};

    fn tag(location: &str, tag_id: u32, size_m: f64) -> PlannedTag {
        PlannedTag {
            location: location.into(),
            tag_id,
            center: [tag_id as f64, 0.0, 1.5],
            normal: [0.0, 1.0, 0.0],
            height_m: 1.5,
            size_m,
        }
    }

    /// A hand-made three-phase plan whose work is known: `a` changes size, `b` is dropped
    /// where its spot still stands, `d` loses its spot, `c` is new; with k = 1 every tag that
    /// stays is renewed.
    #[test]
    fn a_hand_made_plan_gives_the_work_a_crew_expects() {
        let scenario = Scenario::sample_unit(&["cost.replace_every=1".into()]).unwrap();
        let phases = vec![
            PhasePlan::unscored(
                "T1",
                vec![tag("a", 1, 0.12), tag("b", 2, 0.23), tag("d", 4, 0.23)],
            ),
            PhasePlan::unscored("T2", vec![tag("a", 1, 0.23), tag("c", 3, 0.12)]),
            PhasePlan::unscored("T3", vec![tag("a", 1, 0.23), tag("c", 3, 0.12)]),
        ];
        let plan = Plan::unscored(&scenario, phases, "hand");
        let s = Schedule::with(&plan, |loc, _| loc != "d");
        let got: Vec<(usize, Action, Reason, &str)> = s
            .items
            .iter()
            .map(|i| (i.phase, i.action, i.reason, i.tag.location.as_str()))
            .collect();
        use Action::*;
        use Reason::*;
        assert_eq!(
            got,
            vec![
                (0, Place, NewSpot, "a"),
                (0, Place, NewSpot, "b"),
                (0, Place, NewSpot, "d"),
                (1, Remove, NewSize, "a"),
                (1, Remove, Replanned, "b"),
                (1, Remove, SpotGone, "d"),
                (1, Place, NewSize, "a"),
                (1, Place, NewSpot, "c"),
                (2, Replace, Due, "a"),
                (2, Replace, Due, "c"),
            ]
        );
        // The removal names the tag that stood (12 cm), the placement the one that stands.
        assert_eq!(s.items[3].tag.size_m, 0.12);
        assert_eq!(s.items[6].tag.size_m, 0.23);

        let csv = s.to_csv();
        let mut lines = csv.lines();
        assert_eq!(
            lines.next(),
            Some("phase,action,reason,tag_id,size_m,location,x_m,y_m,z_m,normal_x,normal_y")
        );
        assert_eq!(
            lines.nth(4),
            Some("T2,remove,replanned,2,0.23,b,2.0,0.0,1.5,0.0,1.0")
        );
        assert_eq!(csv.lines().count(), 1 + s.items.len());
    }

    /// On real plans of both projects (random configurations, so that the phases differ in
    /// many spots, and every option occupied, so that every spot that disappears held a tag;
    /// replacements every 2 phases), the schedule's counts, made from the tag lists, equal the
    /// counts the plan file holds, made from the chromosome by the planner and the cost model.
    #[test]
    fn the_schedule_counts_what_the_plan_and_the_cost_model_count() {
        let mut spots_gone = 0;
        for scenario in [
            Scenario::sample_unit(&["cost.replace_every=2".into()]).unwrap(),
            Scenario::large_project(&["cost.replace_every=2".into()]).unwrap(),
        ] {
            let scene = Scene::build(&scenario);
            for optimizer in [Optimizer::Random, Optimizer::All] {
                let request = PlanRequest {
                    metric: Metric::Trace,
                    optimizer,
                    ..Default::default()
                };
                let plan = make_plan(&scenario, &request, |_, _| {}).unwrap().plan;
                let what = format!("{} {}", scenario.name, optimizer.name());
                let s = Schedule::of(&plan, &scenario, &scene);
                let work = s.work();
                assert_eq!(work.len(), plan.phases.len());
                for (w, p) in work.iter().zip(&plan.phases) {
                    assert_eq!(w.placements, p.placements, "{what} {}", p.name);
                    assert_eq!(w.removals, p.removals, "{what} {}", p.name);
                    assert_eq!(w.placements + w.replacements + w.kept, p.tags.len());
                }
                let placements: usize = work.iter().map(|w| w.placements).sum();
                assert_eq!(
                    placements,
                    plan.cost.placements_by_size.iter().sum::<usize>()
                );
                let replacements: usize = work.iter().map(|w| w.replacements).sum();
                assert_eq!(replacements, plan.cost.replacements, "{what}");
                assert!(replacements > 0, "{what}: no replacement was exercised");
                // A spot is gone exactly when its location does not exist in that phase.
                for item in s.items.iter().filter(|i| i.action == Action::Remove) {
                    let loc = scene
                        .locations
                        .iter()
                        .find(|l| l.key == item.tag.location)
                        .unwrap();
                    let p = scenario.phase_index(&s.phases[item.phase]).unwrap();
                    let stands = loc.phases.contains(&p);
                    assert_eq!(
                        item.reason == Reason::SpotGone,
                        !stands,
                        "{what} {}",
                        loc.key
                    );
                    spots_gone += usize::from(!stands);
                }
            }
        }
        assert!(
            spots_gone > 0,
            "no removal of a tag whose spot is gone was exercised"
        );
    }
}

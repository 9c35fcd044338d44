//! The paper-style tables of the experiments, as data and as Markdown, CSV and JSON.
//!
//! Localizability (Figure 11): one block a trajectory, a row a metric function (and the
//! `random` baseline), a column a maximum tag count, each cell the position RMSE in cm as
//! mean ± standard deviation over the noise seeds of that cell's one plan (planned once, with
//! the scenario's `ga.seed`, so the spread is the sensors' and not the planner's); the
//! all-options lower bound alongside. The rows fly the same seeds, so two rows compare best
//! seed by seed.

use serde::{Deserialize, Serialize};
use sim::Trajectory;

/// Mean and standard deviation of a set of RMSEs, centimetres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RmseCell {
    /// Mean over seeds, cm.
    pub mean_cm: f64,
    /// Sample standard deviation over seeds, cm (0 for one seed).
    pub std_cm: f64,
    /// Number of seeds.
    pub n: usize,
}

impl RmseCell {
    /// From RMSEs in metres.
    pub fn from_rmse_m(values_m: &[f64]) -> RmseCell {
        let n = values_m.len();
        let mean = values_m.iter().sum::<f64>() / n.max(1) as f64;
        let var = if n > 1 {
            values_m.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64
        } else {
            0.0
        };
        RmseCell {
            mean_cm: 100.0 * mean,
            std_cm: 100.0 * var.sqrt(),
            n,
        }
    }

    /// `mean ± std`, two decimals; the mean alone for one seed (which has no spread); `–` for a
    /// cell without runs.
    pub fn display(&self) -> String {
        match self.n {
            0 => "–".into(),
            1 => format!("{:.2}", self.mean_cm),
            _ => format!("{:.2} ± {:.2}", self.mean_cm, self.std_cm),
        }
    }

    /// The standard deviation for a CSV field: empty for fewer than two seeds.
    fn csv_std(&self) -> String {
        if self.n < 2 {
            String::new()
        } else {
            format!("{:.6}", self.std_cm)
        }
    }
}

/// One row: an optimizer/metric and its RMSE at each tag count.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RmseRow {
    /// Row label: `logdet`, `trace`, `mineig`, `area`, `random`.
    pub label: String,
    /// One cell per tag count.
    pub cells: Vec<RmseCell>,
    /// Tags the row's plan places, one per tag count (at most the count).
    pub tags: Vec<usize>,
}

/// One trajectory's block.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryBlock {
    /// The trajectory.
    pub trajectory: Trajectory,
    /// Rows.
    pub rows: Vec<RmseRow>,
    /// The all-options lower bound.
    pub bound: RmseCell,
}

/// The localizability table (Figure 11).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LocalizabilityTable {
    /// Phase planned and flown.
    pub phase: String,
    /// Tag sizes, installation heights and flight altitudes, in words.
    pub setting: String,
    /// Placement options in that phase.
    pub options: usize,
    /// Maximum tag counts, one column each.
    pub counts: Vec<usize>,
    /// Seeds per cell.
    pub seeds: Vec<u64>,
    /// One block per trajectory.
    pub blocks: Vec<TrajectoryBlock>,
}

/// `x` to six decimals, without trailing zeros: 7.000000000000001 (100 × 0.07) as "7", 16.5
/// as "16.5" (sizes, heights and shares in reports and labels).
pub fn short(x: f64) -> String {
    format!("{}", (x * 1e6).round() / 1e6 + 0.0)
}

/// "mean ± std over N seeds", or "one seed (no std)".
pub fn over_seeds(n: usize) -> String {
    if n == 1 {
        "one seed (no std)".into()
    } else {
        format!("mean ± std over {n} seeds")
    }
}

impl LocalizabilityTable {
    /// Markdown: a block per trajectory.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "# Localizability: position RMSE [cm], {}\n\nPhase {} ({}), {} placement options; columns are the maximum tag count (share of the options); a plan with fewer tags than its column's count shows them in brackets.\n\n",
            over_seeds(self.seeds.len()),
            self.phase,
            self.setting,
            self.options
        );
        for b in &self.blocks {
            s += &format!("## {}\n\n| metric |", b.trajectory.label());
            for c in &self.counts {
                s += &format!(
                    " {} ({:.0}%) |",
                    c,
                    100.0 * *c as f64 / self.options.max(1) as f64
                );
            }
            s += "\n|---|";
            s += &"---:|".repeat(self.counts.len());
            s += "\n";
            for r in &b.rows {
                s += &format!("| {} |", r.label);
                for ((cell, count), tags) in r.cells.iter().zip(&self.counts).zip(&r.tags) {
                    if tags < count {
                        s += &format!(" {} ({tags} tags) |", cell.display());
                    } else {
                        s += &format!(" {} |", cell.display());
                    }
                }
                s += "\n";
            }
            s += &format!("| all options (bound, {} tags) |", self.options);
            s += &format!(" {} |", b.bound.display()).repeat(self.counts.len());
            s += "\n\n";
        }
        s
    }

    /// CSV: one line per (trajectory, row, count), plus the bound with row `all`. Trajectories
    /// by their ids (`cwk`, as in `table.json` and `runs.json`); the std empty for one seed.
    pub fn to_csv(&self) -> String {
        let mut s = String::from("trajectory,row,max_tags,tags,rmse_mean_cm,rmse_std_cm,seeds\n");
        for b in &self.blocks {
            for r in &b.rows {
                for ((c, cell), tags) in self.counts.iter().zip(&r.cells).zip(&r.tags) {
                    s += &format!(
                        "{},{},{},{},{:.6},{},{}\n",
                        b.trajectory.id(),
                        r.label,
                        c,
                        tags,
                        cell.mean_cm,
                        cell.csv_std(),
                        cell.n
                    );
                }
            }
            s += &format!(
                "{},all,{},{},{:.6},{},{}\n",
                b.trajectory.id(),
                self.options,
                self.options,
                b.bound.mean_cm,
                b.bound.csv_std(),
                b.bound.n
            );
        }
        s
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a table serializes") + "\n"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_sample_std_in_cm() {
        let c = RmseCell::from_rmse_m(&[0.01, 0.03]);
        assert!((c.mean_cm - 2.0).abs() < 1e-12);
        assert!((c.std_cm - 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(RmseCell::from_rmse_m(&[0.05]).std_cm, 0.0);
    }

    #[test]
    fn markdown_and_csv_have_a_line_per_cell() {
        let cell = RmseCell {
            mean_cm: 3.0,
            std_cm: 0.5,
            n: 5,
        };
        let t = LocalizabilityTable {
            phase: "T3".into(),
            setting: "tags of 23 cm at 1.5 m; flown at 1.5 m".into(),
            options: 85,
            counts: vec![17, 34],
            seeds: (0..5).collect(),
            blocks: vec![TrajectoryBlock {
                trajectory: Trajectory::Cwk,
                rows: vec![RmseRow {
                    label: "trace".into(),
                    cells: vec![cell, cell],
                    tags: vec![17, 31],
                }],
                bound: cell,
            }],
        };
        let md = t.to_markdown();
        assert!(
            md.contains("## CWK")
                && md.contains("| trace | 3.00 ± 0.50 | 3.00 ± 0.50 (31 tags) |")
                && md.contains("34 (40%)")
                && md.contains("Phase T3 (tags of 23 cm at 1.5 m; flown at 1.5 m)"),
            "{md}"
        );
        assert!(
            t.to_csv().contains("cwk,trace,34,31,3.000000,0.500000,"),
            "{}",
            t.to_csv()
        );
        assert_eq!(t.to_csv().lines().count(), 1 + 2 + 1);
        let back: LocalizabilityTable = serde_json::from_str(&t.to_json()).unwrap();
        assert_eq!(back, t);
    }

    #[test]
    fn one_seed_shows_the_mean_alone_and_an_empty_csv_std() {
        let one = RmseCell::from_rmse_m(&[0.0321]);
        assert_eq!(one.display(), "3.21");
        assert_eq!(RmseCell::from_rmse_m(&[]).display(), "–");
        let t = LocalizabilityTable {
            phase: "T3".into(),
            setting: "s".into(),
            options: 85,
            counts: vec![34],
            seeds: vec![0],
            blocks: vec![TrajectoryBlock {
                trajectory: Trajectory::Spn,
                rows: vec![RmseRow {
                    label: "logdet".into(),
                    cells: vec![one],
                    tags: vec![34],
                }],
                bound: one,
            }],
        };
        let md = t.to_markdown();
        assert!(
            md.contains("one seed (no std)")
                && md.contains("| logdet | 3.21 |")
                && !md.contains('±'),
            "{md}"
        );
        let csv = t.to_csv();
        assert!(csv.contains("spn,logdet,34,34,3.210000,,1\n"), "{csv}");
        assert!(csv.contains("spn,all,85,85,3.210000,,1\n"), "{csv}");
    }
}

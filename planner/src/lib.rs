//! PGA-TaPP: perception-aware genetic-algorithm tag placement planning (the paper's Methods).
//!
//! From a scenario (a 4D model in TOML, [`scenario`]) the planner builds the 2D scenes of every
//! phase and altitude ([`scene`], Algorithm 1), tests which tag placement options every query
//! pose detects ([`detect`], Algorithm 2) and what Fisher information each gives ([`camera`],
//! Eq. 4-14), keeps that in a lookup table ([`table`]), scores tag configurations with a metric
//! function and the installation cost ([`metric`], [`fitness`], [`cost`], Eq. 15-19), and
//! optimizes the 4D plan with the GA engine or a baseline ([`ga`], [`optimize`]) into a plan
//! file ([`plan`]) and the crew's installation schedule ([`schedule`]); [`planning`] runs it
//! all.
//!
//! The camera and measurement model here is the only one in the project: `sim` and `eval` use it.

pub mod camera;
pub mod cli;
pub mod cost;
pub mod detect;
pub mod fitness;
pub mod ga;
pub mod geometry;
pub mod math;
pub mod metric;
pub mod optimize;
pub mod plan;
pub mod planning;
pub mod pose_values;
pub mod scenario;
pub mod scene;
pub mod schedule;
pub mod table;
pub mod team;

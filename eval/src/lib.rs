//! Closes the loop: plan, fly, estimate, score. The on-manifold SE(3) EKF, the paper's
//! experiments as tables and figures, and a Rerun log of every run.

pub mod cli;
pub mod ekf;
pub mod estimate;
pub mod experiments;
pub mod figures;
pub mod pnp;
pub mod rrd;
pub mod score;
pub mod tables;

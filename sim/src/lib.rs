//! The simulator that replaces the paper's Gazebo/Sphinx environment: a kinematic Parrot
//! Bebop 2 flies CWK, LSA and SPN past a plan's tags and produces noisy corner detections and
//! odometry with exact ground truth, recorded to MCAP in ROS 2 encoding.

pub mod flight;
pub mod fly;
pub mod record;
pub mod ros2;
pub mod sensors;
pub mod trajectory;
pub mod world;

pub use flight::*;

//! `sim_node`: the ODE simulation of the paper's experiments as a ROS 2 node.
//!
//! The pure parts, with no ROS types and tested in isolation:
//! [`supervisor`] (which controller's command is applied, the watchdog),
//! [`timing`] (the fixed tick grid), [`stats`] (counters and latency
//! histograms), [`schedule`] (`--impulse-at`) and [`config`] (flags and the
//! params YAML, through the parameter table [`params`]). [`wire`] validates
//! decoded messages; [`node`] is the thin adapter that connects all of it to
//! DDS through `ros2-client`.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod config;
pub mod node;
pub mod params;
// Documented by their own rework (the tick-sequence crate, the receive path).
#[allow(missing_docs)]
pub mod schedule;
pub mod stats;
#[allow(missing_docs)]
pub mod supervisor;
pub mod timing;
#[allow(missing_docs)]
pub mod wire;

//! `sim_node`: the ODE simulation of the paper's experiments as a ROS 2 node.
//!
//! The pure parts, with no ROS types and tested in isolation:
//! [`supervisor`] (which controller's command is applied, the watchdog) and
//! [`schedule`] (`--impulse-at`), both from the `sim_loop` crate,
//! [`timing`] (the fixed tick grid), [`stats`] (counters and latency
//! histograms) and [`config`] (flags and the params YAML, through the
//! parameter table [`params`]). [`wire`] validates decoded messages; [`node`]
//! is the thin adapter that connects all of it to DDS through `ros2-client`.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod config;
pub mod node;
pub mod params;
pub mod stats;
pub mod timing;
pub mod wire;

/// The pure tick sequence, arbitration and impulse schedule live in
/// `sim_loop`; these are their paths inside the node.
pub use sim_loop::{schedule, supervisor};

//! `sim_node`: the ODE simulation of the paper's experiments as a ROS 2 node.
//!
//! The pure parts, with no ROS types and tested in isolation:
//! [`supervisor`] (which controller's command is applied, the watchdog),
//! [`timing`] (the fixed tick grid), [`stats`] (counters and latency
//! histograms), [`schedule`] (`--impulse-at`) and [`config`] (flags and the
//! params YAML). [`wire`] validates decoded messages; [`node`] is the thin
//! adapter that connects all of it to DDS through `ros2-client`.
#![forbid(unsafe_code)]

pub mod config;
pub mod node;
pub mod params;
pub mod schedule;
pub mod stats;
pub mod supervisor;
pub mod timing;
pub mod wire;

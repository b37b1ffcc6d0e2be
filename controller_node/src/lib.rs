//! `controller_node`: one control law of the [`control`] crate as a ROS 2
//! node, for one joint or N. [`params`] is its parameter table; [`config`]
//! turns flags and a params YAML into a [`design::Design`] through it;
//! [`adapter`] converts between `sensor_msgs/JointState` and the law's
//! `JointsState`/`JointsCommand` by joint name and [`state_guard`] picks the
//! one sim instance answered (both pure, tested without DDS); [`step`] is the
//! state → command step built on them (pure as well); [`node`] is the DDS
//! shell, which runs the step on the DDS receive thread.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod adapter;
pub mod config;
pub mod design;
pub mod node;
pub mod params;
pub mod state_guard;
pub mod step;

//! `controller_node`: one control law of the [`control`] crate as a ROS 2
//! node. [`config`] turns flags and a params YAML into a [`control::LawParams`];
//! [`adapter`] converts between `sensor_msgs/JointState` and the law's
//! `State`/`Command` and [`state_guard`] picks the one sim instance answered
//! (both pure, tested without DDS); [`node`] is the DDS shell.
#![forbid(unsafe_code)]

pub mod adapter;
pub mod config;
pub mod node;
pub mod state_guard;

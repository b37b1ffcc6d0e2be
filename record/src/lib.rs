//! `record`: write rosbag2 MCAP bags of the stack's topics without a ROS 2 install.
//!
//! A bag is a folder `DIR/` with `DIR_0.mcap` and `metadata.yaml`, the layout `ros2 bag record
//! -s mcap` produces (rosbag2 metadata version 9):
//!
//! * MCAP profile `ros2`; one schema per type with encoding `ros2msg` (the full Kilted `.msg`
//!   text with dependencies, from [`msgs::definitions::ros2msg_schema`]); one channel per topic,
//!   message encoding `cdr`, channel metadata `offered_qos_profiles` (the YAML rosbag2 writes);
//! * every message is the raw CDR payload received from DDS with its 4-byte encapsulation
//!   header (RustDDS hands over the representation id but not the two option bytes, which are
//!   written as 0 — ROS 2 readers ignore them);
//! * log time = receive time (ns since the Unix epoch), publish time = the writer's DDS source
//!   timestamp when present, else the receive time;
//! * chunked (uncompressed) with a small chunk size, and the open chunk is closed at least every
//!   `flush_interval`, together with a rewrite of `metadata.yaml`, so a recorder killed with
//!   SIGKILL loses at most the last interval. Such a file has no summary/footer; [`recover`]
//!   (`record --recover DIR`) rewrites it as a complete, indexed bag.
//!
//! The binary (`src/main.rs`) adds the DDS side; this library is the bag writer, usable and
//! testable without DDS.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod bag;
pub mod metadata;
pub mod raw;
pub mod recover;

pub use bag::{BagWriter, TopicSpec};

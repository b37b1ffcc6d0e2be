//! `bench`: end-to-end benchmarks of the stack on this host, over real DDS.
//!
//! What it measures (see `bench/README.md` for the table and how to read it):
//!
//! 1. state→command latency (sim publishes state t_k → receives the command stamped t_k), from
//!    `sim_node --latency-log`, at 30 Hz, 1 kHz and the highest rate the Rust loop sustains, for
//!    the Rust `gains` controller (`controller_node`) and the same law as an rclpy node
//!    (`tests/harness/rclpy_controller.py`), **alternating** short segments in one run so machine
//!    noise hits both alike; every segment on a fresh `ROS_DOMAIN_ID`;
//! 2. real-time tick lateness (tick start after its fixed-grid time) and overruns;
//! 3. the maximum sustained real-time rate (0 overruns, 0 stale ticks);
//! 4. lockstep ticks/s across processes and in-process (no DDS, [`inproc`]);
//! 5. ODE cost per control tick at 1/10/33 substeps ([`inproc`]);
//! 6. RSS and CPU% of `sim_node` and the controller (from `/proc`);
//! 7. the live view's delay, a state on DDS → its `viz` WebSocket frame ([`viz`]);
//! 8. the peers of our 1 kHz round trip in the same run: Cyclone DDS `ddsperf` ping/pong and a
//!    raw UDP ping-pong between two processes ([`peers`]);
//! 9. on its own (`bench --robots 1,2,4,…`): how many robots (sim + active controller +
//!    standby, 30 Hz) one domain on this host holds, with CPU, RSS, threads and discovery time
//!    per N ([`robots`]).
//!
//! Module map: [`cli`] (flags, durations), [`procs`] (child processes: own process group, killed
//! on drop / SIGINT / parent death), [`diag`] (a `/diagnostics` listener, for overrun counts
//! after warm-up), [`logs`] (parsing the latency CSV and log lines), [`stats`] (percentiles),
//! [`dds`] (one segment / one lockstep run), [`plan`] (the whole run, alternation, rate search),
//! [`report`] (JSON, table, README section), [`viz`] (the live view's segment), [`peers`]
//! (ddsperf, UDP), [`robots`] (the scale measurement and its own JSON key and README section).
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod cli;
pub mod dds;
pub mod diag;
pub mod inproc;
pub mod logs;
pub mod peers;
pub mod plan;
pub mod procs;
pub mod report;
pub mod robots;
pub mod stats;
pub mod viz;

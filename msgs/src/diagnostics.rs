//! The names in the sim's `/diagnostics`: the status name suffixes and the
//! key of every value, defined once for the sim that writes them and for the
//! tools (bench, tests) that read them back.

/// Status name suffixes: each status is named `<node>: <suffix>`.
pub mod status {
    /// The tick loop: ticks, overruns, jitter, paused.
    pub const LOOP: &str = "loop";
    /// Commands: latency, applied / standby / rejected counts, sources heard.
    pub const COMMANDS: &str = "commands";
    /// The watchdog: active controller, its state, lost events, switches.
    pub const WATCHDOG: &str = "watchdog";
    /// Impulses: applied and rejected counts.
    pub const IMPULSES: &str = "impulses";
}

/// `loop`: ticks done.
pub const TICKS: &str = "ticks";
/// `loop`: sim time of the last tick, s.
pub const SIM_TIME_S: &str = "sim_time_s";
/// `loop`: ticks that ended after the next one was due.
pub const OVERRUNS: &str = "overruns";
/// `loop`: publishes that failed (slow readers).
pub const PUBLISH_FAILURES: &str = "publish_failures";
/// `loop`: tick start lateness, 50th percentile, µs.
pub const TICK_JITTER_P50_US: &str = "tick_jitter_p50_us";
/// `loop`: tick start lateness, 99th percentile, µs.
pub const TICK_JITTER_P99_US: &str = "tick_jitter_p99_us";
/// `loop`: tick start lateness, maximum, µs.
pub const TICK_JITTER_MAX_US: &str = "tick_jitter_max_us";
/// `loop`: whether the sim is paused.
pub const PAUSED: &str = "paused";
/// `commands`: state publish → accepted command, 50th percentile, µs.
pub const COMMAND_LATENCY_P50_US: &str = "command_latency_p50_us";
/// `commands`: state publish → accepted command, 99th percentile, µs.
pub const COMMAND_LATENCY_P99_US: &str = "command_latency_p99_us";
/// `commands`: state publish → accepted command, maximum, µs.
pub const COMMAND_LATENCY_MAX_US: &str = "command_latency_max_us";
/// `commands`: latency samples.
pub const COMMAND_LATENCY_SAMPLES: &str = "command_latency_samples";
/// `commands`: commands of the active controller applied.
pub const APPLIED_COMMANDS: &str = "applied_commands";
/// `commands`: valid commands of standby controllers.
pub const STANDBY_COMMANDS: &str = "standby_commands";
/// `commands`: ticks that held the last command.
pub const STALE_TICKS: &str = "stale_ticks";
/// `commands`: ticks that applied the fallback.
pub const FALLBACK_TICKS: &str = "fallback_ticks";
/// `commands`: rejected messages (commands and impulses).
pub const REJECTED_TOTAL: &str = "rejected_total";
/// `commands`: prefix of the per-reason command rejection counts.
pub const REJECTED_COMMAND_PREFIX: &str = "rejected_command_";
/// `commands`: prefix of the per-controller counts of commands heard.
pub const HEARD_PREFIX: &str = "heard_";
/// `watchdog`: the controller in charge.
pub const ACTIVE_CONTROLLER: &str = "active_controller";
/// `watchdog`: its state (`ok`, `stale`, `lost`, ...).
pub const STATE: &str = "state";
/// `watchdog`: the controller declared lost, empty if none.
pub const LOST_CONTROLLER: &str = "lost_controller";
/// `watchdog`: the fallback applied when the active controller is lost.
pub const FALLBACK: &str = "fallback";
/// `watchdog`: times the active controller was declared lost.
pub const LOST_EVENTS: &str = "lost_events";
/// `watchdog`: switches of the active controller.
pub const SWITCHES: &str = "switches";
/// `watchdog`: the last switch / loss / recovery.
pub const LAST_EVENT: &str = "last_event";
/// `impulses`: impulses applied.
pub const APPLIED: &str = "applied";
/// `impulses`: prefix of the per-reason impulse rejection counts.
pub const REJECTED_IMPULSE_PREFIX: &str = "rejected_impulse_";

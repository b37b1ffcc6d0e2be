//! The sim's loop, without the transport: what happens in one control tick,
//! written once for the DDS node (`sim_node`), the in-process runner (`lab`),
//! the in-process benchmark (`bench`) and the tests.
//!
//! * [`tick`] — the sequence of one tick ([`TickCore::tick`]): flip a pending
//!   switch at the boundary, publish the state, offer commands to the
//!   supervisor until the active one is in or the deadline passes, decide,
//!   step physics with the scheduled and external impulses. What differs
//!   between the callers (the wire, the clock, the controllers) is behind
//!   [`TickIo`]; the stamp of a tick is [`stamp_ns`], the same for all.
//! * [`supervisor`] — command arbitration (exactly one controller in charge
//!   per tick) and the watchdog (stale → hold, lost → fallback, failover).
//! * [`schedule`] — `--impulse-at T:TORQUE` and the tick rule `round(T / h)`.
//!
//! Plain Rust: no ROS types, no DDS, no clock — everything here is
//! deterministic and tested in isolation.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod schedule;
pub mod supervisor;
pub mod tick;

pub use schedule::{parse_impulses, tick_of, ScheduleError, ScheduledImpulse};
pub use supervisor::{
    Decision, Fallback, FallbackError, Offer, Source, Supervisor, SwitchError, SwitchEvent,
    SwitchGate, UnknownSource, WatchdogConfig, WatchdogState,
};
pub use tick::{stamp_ns, Refusal, TickCore, TickIo, TickReport, Waited};

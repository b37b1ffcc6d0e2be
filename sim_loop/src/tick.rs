//! One control tick, in the order every caller runs it:
//!
//! 1. **boundary** — [`Supervisor::begin_tick`] with the stamp of the current
//!    state: a pending switch (or a failover) flips here, so the whole tick
//!    belongs to one controller ([`TickIo::on_switch`] hears of it first);
//! 2. **publish** the state `k` ([`TickIo::publish_state`]);
//! 3. **offer** commands to the supervisor until the active controller's
//!    command for this stamp is in, or the deadline ([`TickIo::offer_commands`];
//!    real-time mode waits until the tick's deadline, lockstep until it comes,
//!    the in-process runner asks its law);
//! 4. **decide** ([`Supervisor::decide`]: the command, the held one or the
//!    fallback);
//! 5. **step** the scenario one control period with that actuation plus the
//!    impulses of this tick: those scheduled for `round(T / h) == k` about the
//!    joint axis, on the default link (the top of the chain), and those
//!    [`TickIo::topic_impulse_nm`] brings from outside, per link;
//!    the result is state `k + 1`. A refused input (which validation upstream
//!    makes unreachable) leaves nothing undone: the tick is stepped with zero
//!    torque and no impulse instead, and reported;
//! 6. **after** the step, [`TickIo::after_step`] (the node drains standby
//!    traffic that arrived meanwhile).
//!
//! [`TickCore::tick`] allocates nothing (a switch event's names aside), so the
//! node runs it at its full rate.

use sim_core::{LinkTorques, Sim, SimError, SimInput, SimState, MAX_LINKS};

use crate::schedule::{self, ScheduledImpulse};
use crate::supervisor::{Decision, Supervisor, SwitchEvent};

/// The stamp of a state at `sim_time_s`, in ns: the seconds rounded to the
/// nearest nanosecond (0 for a time that is not finite or does not fit ROS
/// time's `i32` seconds). The state's header carries it, and a command answers
/// that state when it carries the same stamp.
pub fn stamp_ns(sim_time_s: f64) -> i64 {
    const NS_PER_S: f64 = 1e9;
    if !sim_time_s.is_finite() {
        return 0;
    }
    let mut whole = sim_time_s.floor();
    let mut nanos = ((sim_time_s - whole) * NS_PER_S).round();
    if nanos >= NS_PER_S {
        whole += 1.0;
        nanos -= NS_PER_S;
    }
    if whole < f64::from(i32::MIN) || whole > f64::from(i32::MAX) {
        return 0;
    }
    whole as i64 * 1_000_000_000 + nanos as i64
}

/// How the wait for the active controller's command ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Waited {
    /// The active controller's command for this tick is in.
    Got,
    /// The deadline passed without it (or nobody is active).
    Timeout,
    /// Stop here: the tick is neither decided nor stepped (shutdown, or the
    /// caller's run ends at this state).
    Stopped,
}

/// What the caller of [`TickCore::tick`] provides: everything that differs
/// between the DDS node and an in-process loop.
pub trait TickIo {
    /// A switch made at this tick's boundary, before the state is published
    /// (the node announces `/active_controller` here).
    fn on_switch(&mut self, _event: &SwitchEvent, _state: &SimState) {}

    /// Publish `state` with its stamp `stamp_ns` (the node: `/joint_states`
    /// and `/clock`).
    fn publish_state(&mut self, state: &SimState, stamp_ns: i64);

    /// Offer commands to `supervisor` ([`Supervisor::offer`]) until it has the
    /// active controller's command for `stamp_ns`
    /// ([`Supervisor::has_command`]) or the deadline passes. Commands from
    /// other sources are offered too (they count as standby traffic and keep
    /// the registry of who is alive).
    fn offer_commands(
        &mut self,
        supervisor: &mut Supervisor,
        state: &SimState,
        stamp_ns: i64,
    ) -> Waited;

    /// World-frame torque (N·m) per link ([`Sim::link_names`]) of impulses
    /// from outside the schedule to add during this tick (the node: validated
    /// `/impulse` messages).
    fn topic_impulse_nm(&mut self, _state: &SimState, _stamp_ns: i64) -> LinkTorques {
        [[0.0; 3]; MAX_LINKS]
    }

    /// After the step, with the tick decided: a chance to offer what arrived
    /// meanwhile, so standby traffic never piles up.
    fn after_step(&mut self, _supervisor: &mut Supervisor) {}
}

/// The scenario refused the tick's input; the tick was stepped with zero
/// torque on every joint and no impulse instead.
#[derive(Clone, Debug, PartialEq)]
pub struct Refusal {
    /// Why the input was refused.
    pub error: SimError,
    /// Set when the zero-torque step failed as well (the state did not move).
    pub zero_torque_error: Option<SimError>,
}

/// What one [`TickCore::tick`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct TickReport {
    /// Index `k` of the state this tick answered.
    pub tick: u64,
    /// Its stamp ([`stamp_ns`]).
    pub stamp_ns: i64,
    /// The switch made at the boundary, if any.
    pub switch: Option<SwitchEvent>,
    /// How the wait for the command ended.
    pub waited: Waited,
    /// The decision; `None` when the tick stopped before deciding
    /// ([`Waited::Stopped`]) and nothing was stepped.
    pub decision: Option<Decision>,
    /// Scheduled impulse torque about the joint axis during this tick (N·m).
    pub scheduled_impulse_nm: f64,
    /// Set when the scenario refused the decided input.
    pub refused: Option<Refusal>,
}

/// The sim's tick loop state: the scenario, the supervisor, the impulse
/// schedule and the last state (the one the next tick publishes).
#[derive(Debug)]
pub struct TickCore {
    scenario: Sim,
    supervisor: Supervisor,
    schedule: Vec<ScheduledImpulse>,
    period_s: f64,
    last_state: SimState,
}

impl TickCore {
    /// A loop at the scenario's current state; `schedule` in any order.
    pub fn new(scenario: Sim, supervisor: Supervisor, mut schedule: Vec<ScheduledImpulse>) -> Self {
        schedule::sort(&mut schedule);
        let period_s = scenario.period_s();
        let last_state = scenario.state();
        Self {
            scenario,
            supervisor,
            schedule,
            period_s,
            last_state,
        }
    }

    /// The state the next tick publishes.
    pub fn state(&self) -> &SimState {
        &self.last_state
    }

    /// The scenario (for its joints, links, poses).
    pub fn scenario(&self) -> &Sim {
        &self.scenario
    }

    /// The supervisor.
    pub fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }

    /// The supervisor, to change its configuration or schedule a switch
    /// between ticks.
    pub fn supervisor_mut(&mut self) -> &mut Supervisor {
        &mut self.supervisor
    }

    /// The impulse schedule, sorted by time.
    pub fn schedule(&self) -> &[ScheduledImpulse] {
        &self.schedule
    }

    /// The control period h (s).
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Back to the initial state at t = 0 (`~/reset`): the active controller
    /// stays, the watchdog forgets its history. The schedule applies again.
    pub fn reset(&mut self) {
        self.scenario.reset();
        self.last_state = self.scenario.state();
        self.supervisor.reset();
    }

    /// Run one tick (see the module docs for the sequence).
    pub fn tick(&mut self, io: &mut impl TickIo) -> TickReport {
        let tick = self.last_state.tick;
        let stamp_ns = stamp_ns(self.last_state.sim_time_s);
        let switch = self.supervisor.begin_tick(stamp_ns);
        if let Some(ev) = &switch {
            io.on_switch(ev, &self.last_state);
        }
        io.publish_state(&self.last_state, stamp_ns);
        let waited = io.offer_commands(&mut self.supervisor, &self.last_state, stamp_ns);
        let mut report = TickReport {
            tick,
            stamp_ns,
            switch,
            waited,
            decision: None,
            scheduled_impulse_nm: 0.0,
            refused: None,
        };
        if waited == Waited::Stopped {
            return report;
        }
        let decision = self.supervisor.decide(&self.last_state.velocity_rad_s);
        let mut impulse = io.topic_impulse_nm(&self.last_state, stamp_ns);
        let scheduled = schedule::torque_at_tick(&self.schedule, tick, self.period_s);
        if scheduled != 0.0 {
            let axis = self.scenario.impulse_axis_world();
            let top = &mut impulse[self.scenario.default_link()];
            for (total, a) in top.iter_mut().zip(axis) {
                *total += scheduled * a;
            }
        }
        report.decision = Some(decision);
        report.scheduled_impulse_nm = scheduled;
        report.refused = self.step(&SimInput {
            command: decision.actuation,
            impulse_torque_nm: impulse,
        });
        io.after_step(&mut self.supervisor);
        report
    }

    fn step(&mut self, input: &SimInput) -> Option<Refusal> {
        let error = match self.scenario.tick(input) {
            Ok(out) => {
                self.last_state = out;
                return None;
            }
            Err(e) => e,
        };
        let safe = SimInput::zero_torque(self.scenario.joints());
        let zero_torque_error = match self.scenario.tick(&safe) {
            Ok(out) => {
                self.last_state = out;
                None
            }
            Err(e) => Some(e),
        };
        Some(Refusal {
            error,
            zero_torque_error,
        })
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use sim_core::{AnkleConfig, ScenarioConfig};

    use control::{Joints, JointsCommand};

    use super::*;
    use crate::supervisor::{Source, SwitchGate, WatchdogConfig, WatchdogState};

    fn torque(torque_nm: f64) -> JointsCommand {
        JointsCommand::Torque {
            torque_nm: Joints::one(torque_nm),
        }
    }

    /// Each source answers with its own constant torque, so the applied one
    /// names its commander.
    fn torque_of(source: &str) -> f64 {
        match source {
            "a" => 1.0,
            "b" => -2.0,
            _ => 7.0,
        }
    }

    #[derive(Default)]
    struct Script {
        /// Sources that answer this tick.
        alive: Vec<&'static str>,
        /// Sources that answer the previous tick's stamp instead.
        wrong_stamp: Vec<&'static str>,
        /// What happened, in order.
        trace: Vec<String>,
        stop: bool,
    }

    impl TickIo for Script {
        fn on_switch(&mut self, ev: &SwitchEvent, state: &SimState) {
            self.trace
                .push(format!("switch {}->{} at {}", ev.from, ev.to, state.tick));
        }
        fn publish_state(&mut self, state: &SimState, stamp_ns: i64) {
            self.trace
                .push(format!("publish {} {stamp_ns}", state.tick));
        }
        fn offer_commands(&mut self, sup: &mut Supervisor, _s: &SimState, stamp: i64) -> Waited {
            if self.stop {
                return Waited::Stopped;
            }
            for src in &self.wrong_stamp {
                let a = torque(torque_of(src));
                sup.offer(src, stamp - 1, a);
            }
            for src in &self.alive {
                let a = torque(torque_of(src));
                sup.offer(src, stamp, a);
            }
            if sup.has_command() {
                Waited::Got
            } else {
                Waited::Timeout
            }
        }
    }

    fn core(active: &str, failover: Option<&str>, impulses: &str) -> (TickCore, Arc<SwitchGate>) {
        let mut a = AnkleConfig {
            ground: false,
            ..AnkleConfig::default()
        };
        a.common.initial_angle_rad = 0.01;
        let scenario = Sim::new(&ScenarioConfig::Ankle(a)).unwrap();
        let gate = SwitchGate::new(30);
        let cfg = WatchdogConfig {
            failover: failover.map(str::to_owned),
            ..WatchdogConfig::default()
        };
        let sup = Supervisor::new(cfg, Arc::clone(&gate), active);
        let schedule = crate::schedule::parse_impulses(impulses).unwrap();
        (TickCore::new(scenario, sup, schedule), gate)
    }

    fn applied(r: &TickReport) -> f64 {
        match r.decision.expect("decided").actuation {
            JointsCommand::Torque { torque_nm } => torque_nm[0],
            JointsCommand::Motor { .. } => panic!("torque expected"),
        }
    }

    #[test]
    fn stamps_round_to_the_nanosecond() {
        assert_eq!(stamp_ns(0.0), 0);
        assert_eq!(stamp_ns(1.5), 1_500_000_000);
        assert_eq!(stamp_ns(10.0 / 30.0), 333_333_333);
        assert_eq!(stamp_ns(0.999_999_999_9), 1_000_000_000);
        assert_eq!(stamp_ns(f64::NAN), 0);
        assert_eq!(stamp_ns(1e12), 0);
        // Whole seconds stay exact far out, where `t·1e9` would not.
        assert_eq!(stamp_ns(86_400.25), 86_400_250_000_000);
    }

    #[test]
    fn the_sequence_runs_in_order_and_answers_the_published_stamp() {
        let (mut c, g) = core("a", None, "");
        let mut io = Script {
            alive: vec!["a", "b"],
            ..Script::default()
        };
        c.tick(&mut io);
        g.request("b").unwrap();
        let r = c.tick(&mut io);
        let h = c.period_s();
        assert_eq!(
            io.trace,
            [
                "publish 0 0".to_owned(),
                "switch a->b at 1".to_owned(),
                format!("publish 1 {}", stamp_ns(h)),
            ]
        );
        assert_eq!((r.tick, r.stamp_ns), (1, stamp_ns(h)));
        assert_eq!(c.state().tick, 2);
    }

    #[test]
    fn a_switch_flips_at_the_boundary_and_one_commander_owns_each_tick() {
        let (mut c, g) = core("a", None, "");
        let mut io = Script {
            alive: vec!["a", "b"],
            ..Script::default()
        };
        for k in 0..20u64 {
            if k == 10 {
                g.request("b").unwrap();
                // Requested between ticks: still `a` until the boundary.
                assert_eq!(c.supervisor().active(), "a");
            }
            let r = c.tick(&mut io);
            let owner = if k < 10 { "a" } else { "b" };
            assert_eq!(r.switch.is_some(), k == 10, "tick {k}");
            assert_eq!(applied(&r), torque_of(owner), "tick {k}");
            assert_eq!(r.decision.unwrap().source, Source::Active);
            assert_eq!(r.waited, Waited::Got);
        }
    }

    #[test]
    fn stale_is_held_lost_gets_the_fallback_and_failover_is_at_the_next_tick() {
        let (mut c, _g) = core("a", Some("b"), "");
        let mut io = Script {
            alive: vec!["a", "b"],
            ..Script::default()
        };
        for _ in 0..5 {
            c.tick(&mut io);
        }
        // `a` answers a stale stamp only: its commands must not count.
        io.alive = vec!["b"];
        io.wrong_stamp = vec!["a"];
        let timeout = c.supervisor().config().command_timeout_ticks;
        for n in 1..timeout {
            let r = c.tick(&mut io);
            let d = r.decision.unwrap();
            assert_eq!(r.waited, Waited::Timeout);
            assert_eq!(d.source, Source::Held, "stale tick {n}");
            assert_eq!(d.watchdog, WatchdogState::Stale(n));
            assert_eq!(applied(&r), torque_of("a"), "zero-order hold");
        }
        let r = c.tick(&mut io);
        let d = r.decision.unwrap();
        assert_eq!(
            (d.source, d.watchdog),
            (Source::Fallback, WatchdogState::Lost)
        );
        assert!(d.became_lost);
        assert_eq!(applied(&r), 0.0, "zero fallback");
        assert_eq!(
            c.supervisor().active(),
            "a",
            "failover waits for the boundary"
        );
        let r = c.tick(&mut io);
        let ev = r.switch.clone().expect("failover at the next boundary");
        assert!(ev.failover && ev.to == "b");
        assert_eq!(r.decision.unwrap().source, Source::Active);
        assert_eq!(applied(&r), torque_of("b"));
    }

    #[test]
    fn a_scheduled_impulse_lands_on_tick_round_t_over_h() {
        // 0.1 s at 30 Hz is tick 3; the open-loop pendulum starts at rest,
        // upright, so only the impulse can move it.
        let mut a = AnkleConfig {
            ground: false,
            ..AnkleConfig::default()
        };
        a.common.initial_angle_rad = 0.0;
        let scenario = Sim::new(&ScenarioConfig::Ankle(a)).unwrap();
        let sup = Supervisor::new(WatchdogConfig::default(), SwitchGate::new(30), "");
        let schedule = crate::schedule::parse_impulses("0.1:2").unwrap();
        let mut c = TickCore::new(scenario, sup, schedule);
        let mut io = Script::default();
        for k in 0..6u64 {
            let before = *c.state();
            let r = c.tick(&mut io);
            assert_eq!(r.scheduled_impulse_nm, if k == 3 { 2.0 } else { 0.0 });
            if k <= 3 {
                assert_eq!(before.velocity_rad_s[0], 0.0, "tick {k}");
            }
        }
        assert!(c.state().velocity_rad_s[0] > 0.0);
    }

    #[test]
    fn a_stopped_tick_neither_decides_nor_steps() {
        let (mut c, _g) = core("a", None, "");
        let mut io = Script {
            stop: true,
            ..Script::default()
        };
        let before = *c.state();
        let r = c.tick(&mut io);
        assert_eq!((r.waited, r.decision), (Waited::Stopped, None));
        assert_eq!(*c.state(), before);
    }

    #[test]
    fn a_refused_input_steps_with_zero_torque_instead() {
        struct Huge;
        impl TickIo for Huge {
            fn publish_state(&mut self, _: &SimState, _: i64) {}
            fn offer_commands(&mut self, sup: &mut Supervisor, _: &SimState, s: i64) -> Waited {
                sup.offer("a", s, torque(1e300));
                Waited::Got
            }
        }
        let (mut c, _g) = core("a", None, "");
        let r = c.tick(&mut Huge);
        let refusal = r.refused.expect("refused");
        assert!(refusal.zero_torque_error.is_none());
        assert_eq!(c.state().tick, 1, "stepped anyway");
        assert_eq!(c.state().applied_torque_nm[0], 0.0);
    }

    #[test]
    fn same_inputs_same_bits() {
        let run = || {
            let (mut c, g) = core("a", Some("b"), "0.2:1.5, 0.5:-3");
            let mut io = Script {
                alive: vec!["a", "b"],
                ..Script::default()
            };
            (0..60u64)
                .map(|k| {
                    if k == 20 {
                        g.request("b").unwrap();
                    }
                    if k == 40 {
                        io.alive = vec!["a"];
                    }
                    c.tick(&mut io);
                    let s = c.state();
                    (s.position_rad[0].to_bits(), s.velocity_rad_s[0].to_bits())
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(), run());
    }
}

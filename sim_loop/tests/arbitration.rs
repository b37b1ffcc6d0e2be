//! The tick sequence driven in-process with real physics and real laws: the
//! supervisor arbitrating between two hot-standby controllers on the ODE
//! ankle, through a switch, a controller loss, and a failover. This is what
//! the node runs per tick, with the wire replaced by direct calls.

use std::sync::Arc;

use control::law::{build, Controller, Law, LawParams};
use control::{Joints, JointsCommand};
use sim_core::{AnkleConfig, ScenarioConfig, Sim, SimState};
use sim_loop::{
    ScheduledImpulse, Source, Supervisor, SwitchGate, TickCore, TickIo, Waited, WatchdogConfig,
    WatchdogState,
};

fn torque(c: JointsCommand) -> f64 {
    match c {
        JointsCommand::Torque { torque_nm } => torque_nm[0],
        JointsCommand::Motor { .. } => panic!("torque law expected"),
    }
}

/// Two controllers answering every published state, like two
/// `controller_node`s in hot standby.
struct Controllers {
    lqr: Box<dyn Controller>,
    gains: Box<dyn Controller>,
    lqr_alive: bool,
    gains_alive: bool,
    /// What each answered this tick.
    said: (Option<f64>, Option<f64>),
}

impl TickIo for Controllers {
    fn publish_state(&mut self, _state: &SimState, _stamp_ns: i64) {}

    fn offer_commands(&mut self, sup: &mut Supervisor, o: &SimState, stamp_ns: i64) -> Waited {
        let s = o.joints_state();
        let lqr = self
            .lqr_alive
            .then(|| torque(self.lqr.update_joints(&s).unwrap()));
        let gains = self
            .gains_alive
            .then(|| torque(self.gains.update_joints(&s).unwrap()));
        for (name, t) in [("lqr", lqr), ("gains", gains)] {
            if let Some(torque_nm) = t {
                let torque_nm = Joints::one(torque_nm);
                sup.offer(name, stamp_ns, JointsCommand::Torque { torque_nm });
            }
        }
        self.said = (lqr, gains);
        if sup.has_command() {
            Waited::Got
        } else {
            Waited::Timeout
        }
    }
}

struct Rig {
    core: TickCore,
    gate: Arc<SwitchGate>,
    io: Controllers,
}

/// What happened in one tick.
struct Tick {
    applied: f64,
    source: Source,
    watchdog: WatchdogState,
    lqr: Option<f64>,
    gains: Option<f64>,
}

impl Rig {
    /// The default ankle under `lqr`, with impulses (N·m about +y) at the given ticks.
    fn new(failover: Option<&str>, impulses: &[(u64, f64)]) -> Self {
        let cfg = ScenarioConfig::Ankle(AnkleConfig::default());
        let h = cfg.common().control_period_s;
        let scenario = Sim::new(&cfg).unwrap();
        let gate = SwitchGate::new(60);
        let wd = WatchdogConfig {
            failover: failover.map(str::to_owned),
            ..WatchdogConfig::default()
        };
        let schedule = impulses
            .iter()
            .map(|&(k, torque_nm)| ScheduledImpulse {
                at_s: k as f64 * h,
                torque_nm,
            })
            .collect();
        Self {
            core: TickCore::new(
                scenario,
                Supervisor::new(wd, Arc::clone(&gate), "lqr"),
                schedule,
            ),
            gate,
            io: Controllers {
                lqr: build(Law::Lqr, &LawParams::default()).unwrap(),
                gains: build(Law::Gains, &LawParams::default()).unwrap(),
                lqr_alive: true,
                gains_alive: true,
                said: (None, None),
            },
        }
    }

    fn tick(&mut self, lqr_alive: bool, gains_alive: bool) -> Tick {
        self.io.lqr_alive = lqr_alive;
        self.io.gains_alive = gains_alive;
        let r = self.core.tick(&mut self.io);
        assert!(r.refused.is_none());
        let d = r.decision.expect("decided");
        let applied = torque(d.actuation);
        Tick {
            applied,
            source: d.source,
            watchdog: d.watchdog,
            lqr: self.io.said.0,
            gains: self.io.said.1,
        }
    }

    fn theta_rad(&self) -> f64 {
        self.core.state().position_rad[0]
    }
}

#[test]
fn switch_is_at_a_boundary_single_owner_and_bumpless() {
    let mut rig = Rig::new(None, &[(30, 3.0)]);
    let mut ticks = Vec::new();
    for k in 0..90 {
        if k == 40 {
            rig.gate.request("gains").unwrap();
        }
        ticks.push(rig.tick(true, true));
    }
    for (k, t) in ticks.iter().enumerate() {
        let owner = if k < 40 { t.lqr } else { t.gains };
        assert_eq!(
            Some(t.applied),
            owner,
            "tick {k} applied a command that is not its owner's"
        );
        assert_eq!(t.source, Source::Active);
    }
    // The jump at the switch is bounded by the laws' difference plus lqr's own change.
    let (before, at) = (&ticks[39], &ticks[40]);
    let jump = (at.applied - before.applied).abs();
    let bound =
        (at.gains.unwrap() - at.lqr.unwrap()).abs() + (at.lqr.unwrap() - before.lqr.unwrap()).abs();
    assert!(jump <= bound + 1e-12, "jump {jump} > bound {bound}");
    assert!(
        ticks[35].applied.abs() > 1e-3,
        "the impulse should have made both laws push"
    );
    assert!(
        rig.theta_rad().abs() < 0.01,
        "held up: θ = {}",
        rig.theta_rad()
    );
}

#[test]
fn a_lost_controller_gets_the_fallback_then_the_failover_takes_over() {
    let mut rig = Rig::new(Some("gains"), &[(5, 3.0)]);
    for _ in 0..20 {
        rig.tick(true, true);
    }
    // lqr dies: held for 2 ticks, fallback on the 3rd, gains active on the 4th.
    let t1 = rig.tick(false, true);
    let t2 = rig.tick(false, true);
    let t3 = rig.tick(false, true);
    assert_eq!(rig.core.supervisor().active(), "lqr", "until the boundary");
    let t4 = rig.tick(false, true);
    assert_eq!((t1.source, t2.source), (Source::Held, Source::Held));
    assert_eq!(t1.applied, t2.applied, "zero-order hold");
    assert_eq!(
        (t3.source, t3.watchdog),
        (Source::Fallback, WatchdogState::Lost)
    );
    assert_eq!(t3.applied, 0.0);
    assert_eq!(rig.core.supervisor().active(), "gains");
    assert_eq!((t4.source, Some(t4.applied)), (Source::Active, t4.gains));
    for _ in 0..60 {
        rig.tick(false, true);
    }
    assert!(
        rig.theta_rad().abs() < 0.01,
        "failover held it: θ = {}",
        rig.theta_rad()
    );
}

#[test]
fn same_inputs_same_bits() {
    let run = || {
        let mut rig = Rig::new(None, &[(10, 2.0)]);
        (0..120)
            .map(|k| {
                if k == 50 {
                    rig.gate.request("gains").unwrap();
                }
                let t = rig.tick(true, true);
                let s = rig.core.state();
                (
                    t.applied.to_bits(),
                    s.position_rad[0].to_bits(),
                    s.velocity_rad_s[0].to_bits(),
                )
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(run(), run());
}

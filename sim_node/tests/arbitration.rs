//! The sim's pure core driven in-process with real physics and real laws:
//! the supervisor arbitrating between two hot-standby controllers on the ODE
//! ankle, through a switch, a controller loss, and a failover. No DDS: this is
//! what the node does per tick, minus the wire.

use std::sync::Arc;

use control::law::{build, Command, Controller, Law, LawParams, State};
use sim_core::{Actuation, AnkleConfig, Scenario, ScenarioConfig, TickInput, TickOutput};
use sim_node::supervisor::{Source, Supervisor, SwitchGate, WatchdogConfig, WatchdogState};

fn torque(c: Command) -> f64 {
    match c {
        Command::Torque { torque_nm } => torque_nm,
        Command::Motor { .. } => panic!("torque law expected"),
    }
}

fn state(o: &TickOutput) -> State {
    State {
        stamp_s: o.sim_time_s,
        position_rad: o.theta_rad,
        velocity_rad_s: o.omega_rad_s,
    }
}

struct Rig {
    scenario: Scenario,
    sup: Supervisor,
    gate: Arc<SwitchGate>,
    lqr: Box<dyn Controller>,
    gains: Box<dyn Controller>,
    last: TickOutput,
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
    fn new(failover: Option<&str>) -> Self {
        let scenario = Scenario::new(&ScenarioConfig::Ankle(AnkleConfig::default())).unwrap();
        let gate = SwitchGate::new(60);
        let cfg = WatchdogConfig {
            failover: failover.map(str::to_owned),
            ..WatchdogConfig::default()
        };
        let last = scenario.state();
        Self {
            scenario,
            sup: Supervisor::new(cfg, Arc::clone(&gate), "lqr"),
            gate,
            lqr: build(Law::Lqr, &LawParams::default()).unwrap(),
            gains: build(Law::Gains, &LawParams::default()).unwrap(),
            last,
        }
    }

    /// One tick; `alive` says which controllers answer; `impulse_nm` about +y.
    fn tick(&mut self, lqr_alive: bool, gains_alive: bool, impulse_nm: f64) -> Tick {
        let stamp_ns = (self.last.sim_time_s * 1e9).round() as i64;
        self.sup.begin_tick(stamp_ns);
        let s = state(&self.last);
        let lqr = lqr_alive.then(|| torque(self.lqr.update(&s).unwrap()));
        let gains = gains_alive.then(|| torque(self.gains.update(&s).unwrap()));
        if let Some(t) = lqr {
            self.sup
                .offer("lqr", stamp_ns, Actuation::Torque { torque_nm: t });
        }
        if let Some(t) = gains {
            self.sup
                .offer("gains", stamp_ns, Actuation::Torque { torque_nm: t });
        }
        let d = self.sup.decide(self.last.omega_rad_s);
        let Actuation::Torque { torque_nm: applied } = d.actuation else {
            panic!("torque expected")
        };
        self.last = self
            .scenario
            .tick(&TickInput {
                actuation: d.actuation,
                impulse_torque_nm: [0.0, impulse_nm, 0.0],
            })
            .unwrap();
        Tick {
            applied,
            source: d.source,
            watchdog: d.watchdog,
            lqr,
            gains,
        }
    }
}

#[test]
fn switch_is_at_a_boundary_single_owner_and_bumpless() {
    let mut rig = Rig::new(None);
    let mut ticks = Vec::new();
    for k in 0..90 {
        if k == 40 {
            rig.gate.request("gains").unwrap();
        }
        ticks.push(rig.tick(true, true, if k == 30 { 3.0 } else { 0.0 }));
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
        rig.last.theta_rad.abs() < 0.01,
        "held up: θ = {}",
        rig.last.theta_rad
    );
}

#[test]
fn a_lost_controller_gets_the_fallback_then_the_failover_takes_over() {
    let mut rig = Rig::new(Some("gains"));
    for k in 0..20 {
        rig.tick(true, true, if k == 5 { 3.0 } else { 0.0 });
    }
    // lqr dies: held for 2 ticks, fallback on the 3rd, gains active on the 4th.
    let t1 = rig.tick(false, true, 0.0);
    let t2 = rig.tick(false, true, 0.0);
    let t3 = rig.tick(false, true, 0.0);
    let t4 = rig.tick(false, true, 0.0);
    assert_eq!((t1.source, t2.source), (Source::Held, Source::Held));
    assert_eq!(t1.applied, t2.applied, "zero-order hold");
    assert_eq!(
        (t3.source, t3.watchdog),
        (Source::Fallback, WatchdogState::Lost)
    );
    assert_eq!(t3.applied, 0.0);
    assert_eq!(rig.sup.active(), "gains");
    assert_eq!((t4.source, Some(t4.applied)), (Source::Active, t4.gains));
    for _ in 0..60 {
        rig.tick(false, true, 0.0);
    }
    assert!(
        rig.last.theta_rad.abs() < 0.01,
        "failover held it: θ = {}",
        rig.last.theta_rad
    );
}

#[test]
fn same_inputs_same_bits() {
    let run = || {
        let mut rig = Rig::new(None);
        (0..120)
            .map(|k| {
                if k == 50 {
                    rig.gate.request("gains").unwrap();
                }
                let t = rig.tick(true, true, if k == 10 { 2.0 } else { 0.0 });
                (
                    t.applied.to_bits(),
                    rig.last.theta_rad.to_bits(),
                    rig.last.omega_rad_s.to_bits(),
                )
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(run(), run());
}

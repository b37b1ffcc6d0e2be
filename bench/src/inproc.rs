//! What runs without DDS: ODE cost per control tick and the in-process lockstep loop.
//!
//! * [`ode_cost`] times [`Scenario::tick`] of the ankle (default config: hinge, ground on) at
//!   1/10/33 substeps, under the same stabilising feedback as `sim_core/benches/tick.rs`
//!   (tracking a slow sine so the state never decays into subnormal floats). The criterion
//!   version of the same measurement: `cargo bench -p sim_core --bench tick`.
//! * [`lockstep_in_process`] is the lockstep loop of `sim_node` + `controller_node --law gains`
//!   with the transport taken out: the sim's own tick sequence ([`sim_loop::TickCore::tick`]:
//!   boundary, supervisor, decision, step) with the law answering each state directly
//!   ([`control::Controller::update`]), on one thread, with the same scenario configuration the
//!   DDS lockstep run uses (`sim_node` defaults at `--rate-hz 1000`).

use std::time::{Duration, Instant};

use anyhow::Context as _;
use control::{build, Controller, Law, LawParams};
use serde::Serialize;
use sim_core::{Actuation, AnkleConfig, Scenario, ScenarioConfig, Sim, SimState, TickInput};
use sim_loop::{Supervisor, SwitchGate, TickCore, TickIo, Waited, WatchdogConfig};

use crate::procs::check_interrupted;

/// µs per control tick at one substep count.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct OdeCost {
    /// ODE steps per tick.
    pub substeps: u32,
    /// Mean, µs.
    pub mean_us: f64,
    /// Median, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// Ticks timed.
    pub ticks: u64,
}

fn round2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

/// Time `Scenario::tick` for about `seconds` at `substeps` ODE steps per tick.
pub fn ode_cost(substeps: u32, seconds: f64) -> anyhow::Result<OdeCost> {
    let mut cfg = AnkleConfig::default();
    cfg.common.substeps = substeps;
    cfg.common.initial_angle_rad = 0.05;
    let mut sim = Scenario::new(&ScenarioConfig::Ankle(cfg)).context("scenario")?;
    let step = |sim: &mut Scenario| -> anyhow::Result<()> {
        let s = sim.state();
        let reference = 0.1 * (s.sim_time_s * 2.0).sin();
        let torque_nm = -(30.0 * (s.theta_rad - reference) + 10.0 * s.omega_rad_s);
        let out = sim.tick(&TickInput {
            actuation: Actuation::Torque { torque_nm },
            impulse_torque_nm: [0.0; 3],
        })?;
        if out.theta_rad.abs() > 1.0 {
            sim.reset();
        }
        Ok(())
    };
    for _ in 0..200 {
        step(&mut sim)?;
    }
    let mut ns: Vec<u32> = Vec::new();
    let start = Instant::now();
    let budget = Duration::from_secs_f64(seconds);
    while start.elapsed() < budget && ns.len() < 5_000_000 {
        for _ in 0..100 {
            let t = Instant::now();
            step(&mut sim)?;
            ns.push(t.elapsed().as_nanos().min(u128::from(u32::MAX)) as u32);
        }
        check_interrupted()?;
    }
    let total: f64 = ns.iter().map(|&x| f64::from(x)).sum();
    let l = crate::stats::latency(&mut ns);
    Ok(OdeCost {
        substeps,
        mean_us: round2(total / ns.len() as f64 / 1000.0),
        p50_us: round2(l.p50 / 1000.0),
        p99_us: round2(l.p99 / 1000.0),
        ticks: ns.len() as u64,
    })
}

/// The scenario of the DDS lockstep run: `sim_node` defaults at `rate_hz`.
pub fn lockstep_scenario(rate_hz: f64) -> ScenarioConfig {
    let mut a = AnkleConfig::default();
    a.common.control_period_s = 1.0 / rate_hz;
    a.common.substeps = 1;
    ScenarioConfig::Ankle(a)
}

/// The controller's name, as `controller_node --law gains` names itself.
const CONTROLLER: &str = "gains";

/// One law answering every state at once: lockstep with a zero-latency transport.
struct Direct {
    law: Box<dyn Controller>,
    failed: Option<control::ControlError>,
}

impl TickIo for Direct {
    fn publish_state(&mut self, _state: &SimState, _stamp_ns: i64) {}

    fn offer_commands(&mut self, sup: &mut Supervisor, state: &SimState, stamp_ns: i64) -> Waited {
        match self.law.update_joints(&state.joints_state()) {
            Ok(cmd) => {
                sup.offer(CONTROLLER, stamp_ns, cmd);
                Waited::Got
            }
            Err(e) => {
                self.failed = Some(e);
                Waited::Stopped
            }
        }
    }
}

/// In-process lockstep ticks/s over about `seconds` (gains law, default K).
pub fn lockstep_in_process(rate_hz: f64, seconds: f64) -> anyhow::Result<f64> {
    let sim = Sim::new(&lockstep_scenario(rate_hz)).context("scenario")?;
    let params = LawParams {
        period_s: 1.0 / rate_hz,
        ..LawParams::default()
    };
    let mut io = Direct {
        law: build(Law::Gains, &params).context("gains law")?,
        failed: None,
    };
    let sup = Supervisor::new(WatchdogConfig::default(), SwitchGate::new(0), CONTROLLER);
    let mut core = TickCore::new(sim, sup, Vec::new());
    io.law.activate_joints(&core.state().joints_state());
    let budget = Duration::from_secs_f64(seconds);
    let start = Instant::now();
    let mut ticks = 0u64;
    while start.elapsed() < budget {
        for _ in 0..1000 {
            let r = core.tick(&mut io);
            if let Some(e) = io.failed.take() {
                return Err(e).context("gains law");
            }
            if let Some(r) = r.refused {
                return Err(r.error).context("tick refused");
            }
            ticks += 1;
        }
        check_interrupted()?;
    }
    Ok(ticks as f64 / start.elapsed().as_secs_f64())
}

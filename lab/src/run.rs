//! The in-process lockstep runner.
//!
//! # Semantics (identical to `sim_node --mode lockstep` with `controller_node`, no delay)
//! Each tick is [`sim_loop::TickCore::tick`], the sim's own tick sequence, with the law in
//! charge as the only controller. For each tick `k = 0, 1, …, N−1` (`N = round(duration / h)`):
//! 1. the law in charge answers state `k` (every joint's `q[k]`, `q̇[k]`, stamp `k·h`) with a
//!    command (its N-joint [`Controller::update_joints`]);
//! 2. the scenario advances one control period with that command held for the whole tick and
//!    the impulses scheduled for tick `k` (`round(T / h) == k`, the sim's `--impulse-at T:TORQUE`
//!    rule) added as a torque about the joint axis on the default link (the top of the chain:
//!    the leg's upper link) during that tick only;
//! 3. the resulting state is state `k + 1`.
//!
//! Controller switches (`Switch`) take effect at the boundary of tick `round(T / h)`: the old
//! law is deactivated, the new one activated with the current state (bumpless) and answers that
//! tick. The laws not in charge are in cold standby (not asked), so a switch is scheduled with
//! [`sim_loop::Supervisor::switch_next_tick`] rather than requested through the gate.
//!
//! A run stops early, flagged [`RunResult::diverged`], when a law fails (non-finite command),
//! a torque exceeds [`sim_core::MAX_ABS_TORQUE_NM`], the scenario refuses a tick, or a joint's
//! `|θ|` exceeds [`RunSpec::divergence_rad`].
//!
//! # Law parameters
//! A run is given the one-joint knobs ([`LawParams`]); [`joints_params`] turns them into the
//! N-joint parameters of the scenario's plant, with the rule of `controller_node`: one joint is
//! [`LawParams::to_joints`] of the matched parameters; the leg is the scenario's geometry
//! ([`control::leg::LegGeometry::law_params`]: its default `Q` and `K`) with the period, design
//! model, `R = r·I` and the per-joint knobs (servo gain, target, limit) the same on every joint.
//!
//! [`run_many`] runs specs in parallel: `threads` scoped worker threads pull indices from a
//! shared counter and each builds its own [`Sim`] (ODE worlds are per thread; `Sim` is
//! `Send`). Results come back in spec order.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use control::law::{build_joints, Controller, JointsParams, Law, LawParams};
use control::model::Plant;
use control::{Joints, JointsCommand};
use sim_core::{Scenario, ScenarioConfig, Sim, SimState, MAX_ABS_TORQUE_NM};
use sim_loop::{
    tick_of, Supervisor, SwitchEvent, SwitchGate, TickCore, TickIo, Waited, WatchdogConfig,
};

use crate::{LabError, Result};

mod scenario;

pub use scenario::{
    ankle, falling_body, impulse_forces, impulse_gain, joints_params, matched, plant_of,
};

/// An impulse: a torque about the joint axis (N·m) held for the one tick `round(at_s / h)`,
/// exactly what `sim_node --impulse-at T:TORQUE` schedules.
pub use sim_loop::ScheduledImpulse as Impulse;

/// A controller switch at sim time `at_s` (rounded to the nearest tick).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Switch {
    /// Sim time (s).
    pub at_s: f64,
    /// The name shown as "in charge" (e.g. the law name, as `controller_node` names itself).
    pub name: String,
    /// The law.
    pub law: Law,
    /// Its parameters (`period_s` and `plant` are matched to the scenario, see [`matched`]).
    pub params: LawParams,
}

/// One in-process run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunSpec {
    /// The scenario (its `common.control_period_s` is the control period).
    pub scenario: ScenarioConfig,
    /// Name of the first controller in charge.
    pub name: String,
    /// The first law in charge.
    pub law: Law,
    /// Its parameters (`period_s` and `plant` are matched to the scenario, see [`matched`]).
    pub params: LawParams,
    /// Later controller switches (any order).
    pub switches: Vec<Switch>,
    /// K of `gains` for every law of the run, row-major `N × 2N` (any joint count), replacing
    /// `params.k` and the leg's default ([`joints_params`]); `None`: those.
    pub gain_k: Option<Vec<f64>>,
    /// Impulses (any order).
    pub impulses: Vec<Impulse>,
    /// Sim duration (s); `round(duration / h)` ticks are run.
    pub duration_s: f64,
    /// Stop (diverged) when a joint's `|θ|` exceeds this (rad). Default 100.
    pub divergence_rad: f64,
}

impl RunSpec {
    /// A run of `scenario` under `law` (default parameters, matched to the scenario) with one
    /// impulse of `impulse_nm` at t = 0, for `duration_s`.
    pub fn new(scenario: ScenarioConfig, law: Law, impulse_nm: f64, duration_s: f64) -> Self {
        RunSpec {
            scenario,
            name: law.to_string(),
            law,
            params: LawParams::default(),
            switches: Vec::new(),
            gain_k: None,
            impulses: vec![Impulse {
                at_s: 0.0,
                torque_nm: impulse_nm,
            }],
            duration_s,
            divergence_rad: 100.0,
        }
    }

    /// The same run with fixed gains `K` (law `gains`).
    pub fn with_gains(mut self, k: [f64; 2]) -> Self {
        self.law = Law::Gains;
        self.name = Law::Gains.to_string();
        self.params.k = k;
        self
    }

    /// The control period h (s) of the scenario.
    pub fn period_s(&self) -> f64 {
        self.scenario.common().control_period_s
    }

    /// Number of ticks the run will take.
    pub fn ticks(&self) -> u64 {
        tick_of(self.duration_s, self.period_s())
    }
}

/// Why a run stopped early.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Divergence {
    /// The tick at which it stopped (the last sample is state `tick`).
    pub tick: u64,
    /// Human-readable reason.
    pub reason: String,
}

/// One sample: state `k` and what was applied during tick `k` (same layout as
/// [`control::theory::JointsSample`]), every joint in [`RunResult::joint_names`] order.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RunSample {
    /// Tick index k.
    pub tick: u64,
    /// `k·h` (s).
    pub t_s: f64,
    /// `q[k]` per joint (rad).
    pub position_rad: Joints,
    /// `q̇[k]` per joint (rad/s).
    pub velocity_rad_s: Joints,
    /// Actuator torque per joint during tick k (N·m, the sim's `applied_torque_nm`; for the
    /// last sample, the command the law gives for it, not applied).
    pub applied_torque_nm: Joints,
    /// Impulse torque during tick k (N·m).
    pub impulse_nm: f64,
    /// Ground contact during tick k.
    pub contact: bool,
    /// Largest penetration during tick k (m).
    pub penetration_m: f64,
    /// Index into [`RunResult::controllers`] of the controller in charge at tick k.
    pub controller: usize,
}

impl Default for RunSample {
    /// Tick 0 of a one-joint run at rest.
    fn default() -> Self {
        RunSample::at_rest(0, 0.0, 1)
    }
}

impl RunSample {
    /// Tick `tick` at `t_s` with `joints` joints at rest, nothing applied.
    fn at_rest(tick: u64, t_s: f64, joints: usize) -> Self {
        let zero = Joints::filled(joints, 0.0).unwrap_or(Joints::one(0.0));
        RunSample {
            tick,
            t_s,
            position_rad: zero,
            velocity_rad_s: zero,
            applied_torque_nm: zero,
            impulse_nm: 0.0,
            contact: false,
            penetration_m: 0.0,
            controller: 0,
        }
    }

    /// `θ[k]` of the first joint (rad): the one-joint scenarios' angle.
    pub fn theta_rad(&self) -> f64 {
        self.position_rad[0]
    }

    /// `θ̇[k]` of the first joint (rad/s).
    pub fn omega_rad_s(&self) -> f64 {
        self.velocity_rad_s[0]
    }

    /// The first joint's actuator torque during tick k (N·m).
    pub fn torque_nm(&self) -> f64 {
        self.applied_torque_nm[0]
    }
}

/// A controller that was in charge during a run.
#[derive(Debug, Clone, PartialEq)]
pub struct InCharge {
    /// First tick in charge.
    pub from_tick: u64,
    /// Name.
    pub name: String,
    /// Law.
    pub law: Law,
    /// Parameters as used (the scenario's plant and period, [`joints_params`]).
    pub params: JointsParams,
}

/// The outcome of [`run_in_process`].
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// Samples for ticks `0..=N` (fewer if diverged).
    pub samples: Vec<RunSample>,
    /// Control period h (s).
    pub period_s: f64,
    /// ODE substeps per tick.
    pub substeps: u32,
    /// The joints, in state order (`[ankle]`, `[hip]` or `[ankle, hip]`).
    pub joint_names: Vec<String>,
    /// The one-joint plant the scenario stands for; `None` for the leg, whose plant is in each
    /// controller's [`InCharge::params`].
    pub plant: Option<Plant>,
    /// Who was in charge from which tick, in time order.
    pub controllers: Vec<InCharge>,
    /// Impulses as applied: (tick, torque N·m), in time order.
    pub impulses: Vec<(u64, f64)>,
    /// Set when the run stopped early.
    pub diverged: Option<Divergence>,
    /// [`impulse_gain`] of the scenario (for the theory).
    pub impulse_gain: Joints,
    /// Wall time of the run (s).
    pub wall_s: f64,
}

impl RunResult {
    /// Ticks actually simulated.
    pub fn ticks_run(&self) -> u64 {
        self.samples.len().saturating_sub(1) as u64
    }
}

fn check_spec(spec: &RunSpec) -> Result<()> {
    if !(spec.duration_s.is_finite() && spec.duration_s >= 0.0 && spec.duration_s <= 1e6) {
        return Err(LabError::input(format!(
            "duration must be in [0, 1e6] s, got {}",
            spec.duration_s
        )));
    }
    if !(spec.divergence_rad.is_finite() && spec.divergence_rad > 0.0) {
        return Err(LabError::input(format!(
            "divergence limit must be finite and > 0, got {}",
            spec.divergence_rad
        )));
    }
    for i in &spec.impulses {
        if !(i.at_s.is_finite() && i.at_s >= 0.0 && i.torque_nm.is_finite()) {
            return Err(LabError::input(format!(
                "impulse {}:{} must have a finite time >= 0 and a finite torque",
                i.at_s, i.torque_nm
            )));
        }
        if i.torque_nm.abs() > MAX_ABS_TORQUE_NM {
            return Err(LabError::input(format!(
                "impulse torque {} exceeds {MAX_ABS_TORQUE_NM} N·m",
                i.torque_nm
            )));
        }
    }
    for s in &spec.switches {
        if !(s.at_s.is_finite() && s.at_s >= 0.0) {
            return Err(LabError::input(format!(
                "switch to {} must have a finite time >= 0, got {}",
                s.name, s.at_s
            )));
        }
    }
    Ok(())
}

/// Why the law in charge did not give a command to apply.
enum Stop {
    /// The law failed (non-finite state or command).
    Law(String),
    /// Its torques (N·m), one of which exceeds what the sim accepts.
    Torque(Joints),
    /// The run's last state: the torques the law answers it with (N·m), not applied.
    Last(Joints),
}

/// The controllers of an in-process run: the law in charge answers each state; the others wait
/// in cold standby.
struct Laws<'a> {
    plan: &'a [InCharge],
    laws: Vec<Box<dyn Controller>>,
    /// The supervisor's name for each plan entry (unique, so that a switch between two entries
    /// of the same law is a switch too).
    keys: Vec<String>,
    current: usize,
    /// Set for the last state: answer it, then stop before stepping.
    last: bool,
    stop: Option<Stop>,
}

impl TickIo for Laws<'_> {
    fn on_switch(&mut self, event: &SwitchEvent, state: &SimState) {
        if let Some(next) = self.keys.iter().position(|k| *k == event.to) {
            self.laws[self.current].deactivate();
            self.current = next;
            self.laws[next].activate_joints(&state.joints_state());
        }
    }

    fn publish_state(&mut self, _state: &SimState, _stamp_ns: i64) {}

    fn offer_commands(
        &mut self,
        supervisor: &mut Supervisor,
        state: &SimState,
        stamp_ns: i64,
    ) -> Waited {
        let cmd = match self.laws[self.current].update_joints(&state.joints_state()) {
            Ok(c) => c,
            Err(e) => {
                let name = &self.plan[self.current].name;
                self.stop = Some(Stop::Law(format!("law {name}: {e}")));
                return Waited::Stopped;
            }
        };
        let torque_nm = match cmd {
            JointsCommand::Torque { torque_nm } => torque_nm,
            JointsCommand::Motor { velocity_rad_s, .. } => {
                Joints::filled(velocity_rad_s.len(), 0.0).unwrap_or(Joints::one(0.0))
            }
        };
        if torque_nm
            .as_slice()
            .iter()
            .any(|t| t.abs() > MAX_ABS_TORQUE_NM)
        {
            self.stop = Some(Stop::Torque(torque_nm));
            return Waited::Stopped;
        }
        if self.last {
            self.stop = Some(Stop::Last(torque_nm));
            return Waited::Stopped;
        }
        supervisor.offer(&self.keys[self.current], stamp_ns, cmd);
        Waited::Got
    }
}

/// Who is in charge from which tick: the first law, then the switches in time order (a switch at
/// the tick of the previous entry replaces it).
fn plan_of(spec: &RunSpec, h: f64) -> Result<Vec<InCharge>> {
    let mut plan: Vec<InCharge> = vec![InCharge {
        from_tick: 0,
        name: spec.name.clone(),
        law: spec.law,
        params: joints_params(&spec.params, &spec.scenario, h, spec.gain_k.as_deref())?,
    }];
    let mut sw: Vec<&Switch> = spec.switches.iter().collect();
    sw.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
    for s in sw {
        let t = tick_of(s.at_s, h);
        let entry = InCharge {
            from_tick: t,
            name: s.name.clone(),
            law: s.law,
            params: joints_params(&s.params, &spec.scenario, h, spec.gain_k.as_deref())?,
        };
        if plan.last().is_some_and(|p| p.from_tick == t) {
            *plan.last_mut().expect("non-empty") = entry;
        } else {
            plan.push(entry);
        }
    }
    Ok(plan)
}

/// Run one spec in this thread (see the module docs for the exact semantics).
pub fn run_in_process(spec: &RunSpec) -> Result<RunResult> {
    check_spec(spec)?;
    let started = Instant::now();
    let scenario = Sim::new(&spec.scenario)?;
    let h = spec.period_s();
    let substeps = spec.scenario.common().substeps;
    let plant = scenario.as_single().map(Scenario::plant);
    let joint_names: Vec<String> = scenario
        .joint_names()
        .iter()
        .map(|n| n.to_string())
        .collect();
    let joints = joint_names.len();
    let n = spec.ticks();
    let plan = plan_of(spec, h)?;
    let mut laws = Vec::with_capacity(plan.len());
    for p in &plan {
        laws.push(build_joints(p.law, &p.params)?);
    }
    let keys: Vec<String> = (0..plan.len())
        .map(|i| format!("{i}:{}", plan[i].name))
        .collect();
    let supervisor = Supervisor::new(WatchdogConfig::default(), SwitchGate::new(0), &keys[0]);
    let mut core = TickCore::new(scenario, supervisor, spec.impulses.clone());
    let mut io = Laws {
        plan: &plan,
        laws,
        keys,
        current: 0,
        last: false,
        stop: None,
    };
    io.laws[0].activate_joints(&core.state().joints_state());

    let mut samples = Vec::with_capacity(n as usize + 1);
    let mut diverged = None;
    // Plan entries whose tick has come (the last of them is in charge).
    let mut due = 1;
    for k in 0..=n {
        while due < plan.len() && plan[due].from_tick <= k {
            core.supervisor_mut().switch_next_tick(&io.keys[due]);
            due += 1;
        }
        let st = *core.state();
        let mut sample = RunSample {
            position_rad: st.position_rad,
            velocity_rad_s: st.velocity_rad_s,
            controller: due - 1,
            ..RunSample::at_rest(k, k as f64 * h, joints)
        };
        // The joint furthest from upright (NaN first: it fails the check).
        let worst = sample
            .position_rad
            .as_slice()
            .iter()
            .map(|q| q.abs())
            .fold(0.0, |w: f64, q| if q > w || q.is_nan() { q } else { w });
        if !(worst.is_finite() && worst <= spec.divergence_rad) {
            samples.push(sample);
            diverged = Some(Divergence {
                tick: k,
                reason: format!("|θ| = {:.3} rad exceeds {} rad", worst, spec.divergence_rad),
            });
            break;
        }
        io.last = k == n;
        let report = core.tick(&mut io);
        match io.stop.take() {
            Some(Stop::Law(reason)) => {
                samples.push(sample);
                diverged = Some(Divergence { tick: k, reason });
                break;
            }
            Some(Stop::Torque(torque_nm)) => {
                sample.applied_torque_nm = torque_nm;
                samples.push(sample);
                let t = torque_nm
                    .as_slice()
                    .iter()
                    .copied()
                    .find(|t| t.abs() > MAX_ABS_TORQUE_NM)
                    .unwrap_or(f64::NAN);
                diverged = Some(Divergence {
                    tick: k,
                    reason: format!("torque {t:.3e} N·m exceeds the sim's limit"),
                });
                break;
            }
            Some(Stop::Last(torque_nm)) => {
                sample.applied_torque_nm = torque_nm;
                samples.push(sample);
                break;
            }
            None => {}
        }
        if let Some(r) = report.refused {
            samples.push(sample);
            diverged = Some(Divergence {
                tick: k,
                reason: format!("sim refused tick {k}: {}", r.error),
            });
            break;
        }
        let out = core.state();
        sample.applied_torque_nm = out.applied_torque_nm;
        sample.impulse_nm = report.scheduled_impulse_nm;
        sample.contact = out.contact;
        sample.penetration_m = out.penetration_m;
        samples.push(sample);
    }
    io.laws[io.current].deactivate();
    let mut impulses: Vec<(u64, f64)> = core
        .schedule()
        .iter()
        .map(|i| (tick_of(i.at_s, h), i.torque_nm))
        .collect();
    impulses.sort_by_key(|a| a.0);
    impulses.retain(|(t, _)| *t < n.max(1));
    Ok(RunResult {
        samples,
        period_s: h,
        substeps,
        joint_names,
        plant,
        controllers: plan,
        impulses,
        diverged,
        impulse_gain: impulse_gain(&spec.scenario)?,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

/// Number of worker threads to use by default: the machine's available parallelism.
pub fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Run all `specs` on `threads` worker threads (0 = [`default_threads`]), each world in its own
/// thread; `on_done(i)` is called (from a worker) after spec `i` finished. Results are in spec
/// order.
pub fn run_many<F>(specs: &[RunSpec], threads: usize, on_done: F) -> Vec<Result<RunResult>>
where
    F: Fn(usize) + Sync,
{
    let threads = if threads == 0 {
        default_threads()
    } else {
        threads
    }
    .clamp(1, specs.len().max(1));
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<Option<Result<RunResult>>>> =
        Mutex::new((0..specs.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= specs.len() {
                    break;
                }
                let r = run_in_process(&specs[i]);
                out.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(r);
                on_done(i);
            });
        }
    });
    out.into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .into_iter()
        .map(|r| r.expect("every index is taken exactly once"))
        .collect()
}

/// Parse `T:LAW[,T:LAW…]` controller switches (law parameters = `base`).
pub fn parse_switches(spec: &str, base: &LawParams) -> Result<Vec<Switch>> {
    let mut out = Vec::new();
    for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (t, l) = item
            .split_once(':')
            .ok_or_else(|| LabError::input(format!("switch '{item}' is not T:LAW")))?;
        let at_s: f64 = t
            .trim()
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite() && *v >= 0.0)
            .ok_or_else(|| {
                LabError::input(format!("switch '{item}': time '{t}' is not a number >= 0"))
            })?;
        let law: Law = l
            .trim()
            .parse()
            .map_err(|e: control::ControlError| LabError::input(format!("switch '{item}': {e}")))?;
        out.push(Switch {
            at_s,
            name: law.to_string(),
            law,
            params: *base,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests;

//! The in-process lockstep runner.
//!
//! # Semantics (identical to `sim_node --mode lockstep` with `controller_node`, no delay)
//! Each tick is [`sim_loop::TickCore::tick`], the sim's own tick sequence, with the law in
//! charge as the only controller. For each tick `k = 0, 1, …, N−1` (`N = round(duration / h)`):
//! 1. the law in charge answers state `k` (`θ[k]`, `θ̇[k]`, stamp `k·h`) with a command;
//! 2. the scenario advances one control period with that command held for the whole tick and
//!    the impulses scheduled for tick `k` (`round(T / h) == k`, the sim's `--impulse-at T:TORQUE`
//!    rule) added as a torque about the joint axis during that tick only;
//! 3. the resulting state is state `k + 1`.
//!
//! Controller switches (`Switch`) take effect at the boundary of tick `round(T / h)`: the old
//! law is deactivated, the new one activated with the current state (bumpless) and answers that
//! tick. The laws not in charge are in cold standby (not asked), so a switch is scheduled with
//! [`sim_loop::Supervisor::switch_next_tick`] rather than requested through the gate.
//!
//! A run stops early, flagged [`RunResult::diverged`], when a law fails (non-finite command),
//! a torque exceeds [`sim_core::MAX_ABS_TORQUE_NM`], the scenario refuses a tick, or `|θ|`
//! exceeds [`RunSpec::divergence_rad`].
//!
//! [`run_many`] runs specs in parallel: `threads` scoped worker threads pull indices from a
//! shared counter and each builds its own [`Scenario`] (ODE worlds are per thread; `Scenario`
//! is `Send`). Results come back in spec order.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use control::law::{build, Controller, Law, LawParams, State};
use control::model::Plant;
use control::JointsCommand;
use sim_core::{
    Actuation, AnkleConfig, FallingBodyConfig, Scenario, ScenarioConfig, Sim, SimState,
    MAX_ABS_TORQUE_NM,
};
use sim_loop::{
    tick_of, Supervisor, SwitchEvent, SwitchGate, TickCore, TickIo, Waited, WatchdogConfig,
};

use crate::{LabError, Result};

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
    /// Impulses (any order).
    pub impulses: Vec<Impulse>,
    /// Sim duration (s); `round(duration / h)` ticks are run.
    pub duration_s: f64,
    /// Stop (diverged) when `|θ|` exceeds this (rad). Default 100.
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
/// [`control::theory::Sample`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct RunSample {
    /// Tick index k.
    pub tick: u64,
    /// `k·h` (s).
    pub t_s: f64,
    /// θ[k] (rad).
    pub theta_rad: f64,
    /// θ̇[k] (rad/s).
    pub omega_rad_s: f64,
    /// Actuator torque about the joint during tick k (N·m, the sim's `applied_torque_nm`; for
    /// the last sample, the command the law gives for it, not applied).
    pub torque_nm: f64,
    /// Impulse torque during tick k (N·m).
    pub impulse_nm: f64,
    /// Ground contact during tick k.
    pub contact: bool,
    /// Largest penetration during tick k (m).
    pub penetration_m: f64,
    /// Index into [`RunResult::controllers`] of the controller in charge at tick k.
    pub controller: usize,
}

/// A controller that was in charge during a run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct InCharge {
    /// First tick in charge.
    pub from_tick: u64,
    /// Name.
    pub name: String,
    /// Law.
    pub law: Law,
    /// Parameters as used (matched to the scenario).
    pub params: LawParams,
}

/// The outcome of [`run_in_process`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunResult {
    /// Samples for ticks `0..=N` (fewer if diverged).
    pub samples: Vec<RunSample>,
    /// Control period h (s).
    pub period_s: f64,
    /// ODE substeps per tick.
    pub substeps: u32,
    /// The linear plant the scenario stands for (for theory).
    pub plant: Plant,
    /// Who was in charge from which tick, in time order.
    pub controllers: Vec<InCharge>,
    /// Impulses as applied: (tick, torque N·m), in time order.
    pub impulses: Vec<(u64, f64)>,
    /// Set when the run stopped early.
    pub diverged: Option<Divergence>,
    /// [`impulse_gain`] of the scenario (for the theory).
    pub impulse_gain: f64,
    /// Wall time of the run (s).
    pub wall_s: f64,
}

impl RunResult {
    /// Ticks actually simulated.
    pub fn ticks_run(&self) -> u64 {
        self.samples.len().saturating_sub(1) as u64
    }
}

/// The default ankle with `substeps` ODE steps per control period, on the ground or not.
pub fn ankle(substeps: u32, ground: bool) -> ScenarioConfig {
    let mut a = AnkleConfig {
        ground,
        ..AnkleConfig::default()
    };
    a.common.substeps = substeps;
    ScenarioConfig::Ankle(a)
}

/// The default falling body with `substeps` ODE steps per control period.
pub fn falling_body(substeps: u32) -> ScenarioConfig {
    let mut f = FallingBodyConfig::default();
    f.common.substeps = substeps;
    ScenarioConfig::FallingBody(f)
}

/// The linear plant a scenario stands for ([`Scenario::plant`], from the actual ODE masses).
pub fn plant_of(scenario: &ScenarioConfig) -> Result<Plant> {
    Ok(Scenario::new(scenario)?.plant())
}

/// How strongly an impulse moves θ compared with the same actuator torque: the factor by which
/// the theory scales the impulse.
///
/// * ankle: 1 — the actuator torque and the impulse are both a torque on the sphere.
/// * falling body: the actuator is the hip's internal torque pair, `q̈ = b·u` with
///   `b = 1/I₁ + 1/J₂` (`J₂ = I₂ + μd²`), but the impulse is an *external* torque on the leg only,
///   which gives `q̈ = τ/J₂` (Lagrange with the system's centre of mass at rest:
///   `I₁φ̈₁ = −u`, `J₂φ̈₂ = u + τ`). The factor is `(1/J₂)/b = (b − 1/I₁)/b` with
///   `I₁ = m₁(s_x² + s_z²)/12` of the main body's box about the hinge axis (its centre of mass).
///   For the default body (5 kg, 0.3 × 0.3 × 0.5 m; 1 kg leg of 1 m) it is 0.3305.
pub fn impulse_gain(scenario: &ScenarioConfig) -> Result<f64> {
    Ok(match scenario {
        ScenarioConfig::Ankle(_) => 1.0,
        ScenarioConfig::Leg(_) => {
            return Err(LabError::input(
                "the leg's impulse is a torque on one link, which enters both joints \
                 (control::leg::Link::torque_to_joint_forces), not one factor"
                    .to_string(),
            ))
        }
        ScenarioConfig::FallingBody(f) => {
            let b = match plant_of(scenario)? {
                Plant::FallingBody { b } => b,
                Plant::Ankle { .. } => 1.0,
            };
            let [sx, _, sz] = f.body_size_m;
            let i1 = f.body_mass_kg * (sx * sx + sz * sz) / 12.0;
            (b - 1.0 / i1) / b
        }
    })
}

/// `params` with `period_s` set to the scenario's control period and `plant` to the
/// scenario's ideal plant — what a correctly configured `controller_node` uses.
pub fn matched(params: &LawParams, period_s: f64, plant: Plant) -> LawParams {
    LawParams {
        period_s,
        plant,
        ..*params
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
    /// Its torque exceeds what the sim accepts (N·m).
    Torque(f64),
    /// The run's last state: the torque the law answers it with (N·m), not applied.
    Last(f64),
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

fn law_state(o: &SimState) -> State {
    State {
        stamp_s: o.sim_time_s,
        position_rad: o.position_rad[0],
        velocity_rad_s: o.velocity_rad_s[0],
    }
}

impl TickIo for Laws<'_> {
    fn on_switch(&mut self, event: &SwitchEvent, state: &SimState) {
        if let Some(next) = self.keys.iter().position(|k| *k == event.to) {
            self.laws[self.current].deactivate();
            self.current = next;
            self.laws[next].activate(&law_state(state));
        }
    }

    fn publish_state(&mut self, _state: &SimState, _stamp_ns: i64) {}

    fn offer_commands(
        &mut self,
        supervisor: &mut Supervisor,
        state: &SimState,
        stamp_ns: i64,
    ) -> Waited {
        let cmd = match self.laws[self.current].update(&law_state(state)) {
            Ok(c) => c,
            Err(e) => {
                let name = &self.plan[self.current].name;
                self.stop = Some(Stop::Law(format!("law {name}: {e}")));
                return Waited::Stopped;
            }
        };
        let actuation = Actuation::from(cmd);
        if let Actuation::Torque { torque_nm } = actuation {
            if torque_nm.abs() > MAX_ABS_TORQUE_NM {
                self.stop = Some(Stop::Torque(torque_nm));
                return Waited::Stopped;
            }
        }
        if self.last {
            self.stop = Some(Stop::Last(cmd.torque_nm().unwrap_or(0.0)));
            return Waited::Stopped;
        }
        supervisor.offer(&self.keys[self.current], stamp_ns, JointsCommand::from(cmd));
        Waited::Got
    }
}

/// Who is in charge from which tick: the first law, then the switches in time order (a switch at
/// the tick of the previous entry replaces it).
fn plan_of(spec: &RunSpec, h: f64, plant: Plant) -> Vec<InCharge> {
    let mut plan: Vec<InCharge> = vec![InCharge {
        from_tick: 0,
        name: spec.name.clone(),
        law: spec.law,
        params: matched(&spec.params, h, plant),
    }];
    let mut sw: Vec<&Switch> = spec.switches.iter().collect();
    sw.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
    for s in sw {
        let t = tick_of(s.at_s, h);
        let entry = InCharge {
            from_tick: t,
            name: s.name.clone(),
            law: s.law,
            params: matched(&s.params, h, plant),
        };
        if plan.last().is_some_and(|p| p.from_tick == t) {
            *plan.last_mut().expect("non-empty") = entry;
        } else {
            plan.push(entry);
        }
    }
    plan
}

/// Run one spec in this thread (see the module docs for the exact semantics).
pub fn run_in_process(spec: &RunSpec) -> Result<RunResult> {
    check_spec(spec)?;
    let started = Instant::now();
    let scenario = Scenario::new(&spec.scenario)?;
    let h = spec.period_s();
    let substeps = spec.scenario.common().substeps;
    let plant = scenario.plant();
    let scenario = Sim::Single(scenario);
    let n = spec.ticks();
    let plan = plan_of(spec, h, plant);
    let mut laws = Vec::with_capacity(plan.len());
    for p in &plan {
        laws.push(build(p.law, &p.params)?);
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
    io.laws[0].activate(&law_state(core.state()));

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
            tick: k,
            t_s: k as f64 * h,
            theta_rad: st.position_rad[0],
            omega_rad_s: st.velocity_rad_s[0],
            controller: due - 1,
            ..RunSample::default()
        };
        if !(sample.theta_rad.is_finite() && sample.theta_rad.abs() <= spec.divergence_rad) {
            samples.push(sample);
            diverged = Some(Divergence {
                tick: k,
                reason: format!(
                    "|θ| = {:.3} rad exceeds {} rad",
                    sample.theta_rad.abs(),
                    spec.divergence_rad
                ),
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
                sample.torque_nm = torque_nm;
                samples.push(sample);
                diverged = Some(Divergence {
                    tick: k,
                    reason: format!("torque {torque_nm:.3e} N·m exceeds the sim's limit"),
                });
                break;
            }
            Some(Stop::Last(torque_nm)) => {
                sample.torque_nm = torque_nm;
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
        sample.torque_nm = out.applied_torque_nm[0];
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

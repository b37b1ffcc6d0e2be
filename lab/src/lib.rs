//! Lab tools for the paper reproduction: everything a user does *after* the stack ran.
//!
//! * [`run`] — the **in-process lockstep runner**: any scenario ([`sim_core::Sim`]: the ankle,
//!   the falling body, the two-link leg) and an N-joint [`control::law`] controller stepped in
//!   one thread through the sim's own tick sequence ([`sim_loop::TickCore`]), with exactly the
//!   semantics of `sim_node --mode lockstep` + `controller_node` (state `k` → `law.update` → command applied
//!   during tick `k`, impulse during its own tick, no delay), and [`run::run_many`] which runs
//!   many such worlds in parallel on threads (each thread owns its worlds).
//! * [`analysis`] — metrics of a θ(t) trace of one or several joints (peak, settle time,
//!   stability, per joint) and the discrete-theory overlay ([`control::theory::predict_joints`],
//!   MIMO for several joints, for the law in charge, starting from the impulse) with the
//!   ODE − theory deviation per joint (RMS, peak).
//! * [`bag`] — read a rosbag2 MCAP bag (folder with `<name>_0.mcap` + `metadata.yaml`, or the
//!   `.mcap` file itself): `joint_states`, `active_controller`, `impulse`, robot by robot when
//!   the robots are in namespaces (`/robot1/joint_states`, …).
//! * [`figure`] — a small declarative figure model rendered with `plotters` to PNG / SVG
//!   (stacked panels, shaded "controller in charge" spans, captions) and a heat map.
//! * [`plot`] — the `plot` command's logic (a bag or a run → figure + text summary).
//! * [`sweep`] — the Fig 11 gain sweep (grid parsing, parallel runs, CSV, heat map).
//! * [`figures`] — `reproduce figN`: the paper's figures 2, 4, 7, 8, 9, 10, 11, and fig12 (the
//!   ZOH vs the ODE design model, ankle and leg).
//!
//! Units everywhere: angles in rad, rates in rad/s, torques in N·m, time in s (sim time).
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod analysis;
pub mod bag;
pub mod figure;
pub mod figures;
pub mod plot;
pub mod run;
pub mod sweep;

/// Errors of the lab tools. [`LabError::Input`] is bad user input (the binaries exit 2 on it);
/// everything else is a failure while doing the work (exit 1).
#[derive(Debug, thiserror::Error)]
pub enum LabError {
    /// Bad user input (flag value, missing file, unreadable bag, …), one line.
    #[error("{0}")]
    Input(String),
    /// The simulator refused a configuration.
    #[error("simulator: {0}")]
    Sim(#[from] sim_core::SimError),
    /// A control law or the theory refused its parameters.
    #[error("control: {0}")]
    Control(#[from] control::ControlError),
    /// A malformed `--impulse-at` schedule.
    #[error(transparent)]
    Schedule(#[from] sim_loop::ScheduleError),
    /// A robot namespace that is not a ROS namespace.
    #[error("namespace: {0}")]
    Namespace(#[from] msgs::ros_args::NameError),
    /// Rendering a figure failed.
    #[error("plot: {0}")]
    Plot(String),
    /// Writing an output file failed.
    #[error("{context}: {source}")]
    Io {
        /// What was being done (includes the path).
        context: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// Writing a CSV failed.
    #[error("csv: {0}")]
    Csv(#[from] csv::Error),
}

impl LabError {
    /// Shorthand for [`LabError::Input`].
    pub fn input(msg: impl Into<String>) -> Self {
        LabError::Input(msg.into())
    }

    /// The process exit code for this error: 2 for bad input, 1 otherwise.
    pub fn exit_code(&self) -> u8 {
        match self {
            LabError::Input(_)
            | LabError::Sim(_)
            | LabError::Control(_)
            | LabError::Schedule(_)
            | LabError::Namespace(_) => 2,
            _ => 1,
        }
    }
}

/// `Result` with [`LabError`].
pub type Result<T, E = LabError> = std::result::Result<T, E>;

/// Wrap an I/O error with what was being done.
pub(crate) fn io_err(context: impl Into<String>) -> impl FnOnce(std::io::Error) -> LabError {
    let context = context.into();
    move |source| LabError::Io { context, source }
}

/// Print `error: …` on one line and return the process exit code (used by the binaries).
pub fn report_error(tool: &str, e: &LabError) -> std::process::ExitCode {
    eprintln!("{tool}: error: {e}");
    std::process::ExitCode::from(e.exit_code())
}

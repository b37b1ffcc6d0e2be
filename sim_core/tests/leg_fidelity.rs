//! Fidelity of the two-link leg in ODE against the discrete theory of the `control` crate: the
//! ODE leg under the `lqr` law after a small impulse on the top link, tick by tick against
//! [`predict_joints`] of the same law and design model (numbers printed with `--nocapture`).
//!
//! The impulse is 1 N·m about +y on the upper link during tick 0 (an angular impulse of
//! 1/30 N·m·s at 30 Hz), the generalised forces `[1, 1]` N·m of the theory. The response peaks
//! near 0.003 rad (ankle) and 0.009 rad (hip): small enough for the linearisation.

use control::joints::{Joints, JointsCommand, JointsState};
use control::law::{build_joints, Law};
use control::leg::Link;
use control::model::DesignModel;
use control::theory::{predict_joints, JointsPredictionSpec};
use sim_core::{Actuation, Leg, LegConfig, LegTickInput};

/// Impulse torque on the top link during tick 0 (N·m).
const IMPULSE_NM: f64 = 1.0;
/// Length of each run (s).
const SECONDS: f64 = 3.0;

/// Per joint: RMS(ODE − theory) over the ticks, and the theory's peak |q|.
struct Fidelity {
    rms_rad: [f64; 2],
    peak_rad: [f64; 2],
}

impl Fidelity {
    fn relative(&self) -> [f64; 2] {
        [0, 1].map(|j| self.rms_rad[j] / self.peak_rad[j])
    }
}

/// The ODE leg at 30 Hz with `substeps` ODE steps per tick (no ground), closed by the `lqr` law
/// designed on `design` (with `design_substeps` for the `ode` map), against that law's theory.
fn lqr_run(substeps: u32, design: DesignModel, design_substeps: u32) -> Fidelity {
    let mut cfg = LegConfig::default();
    cfg.common.substeps = substeps;
    cfg.ground = false;
    let mut sim = Leg::new(&cfg).expect("valid leg");
    let mut params = cfg
        .geometry
        .law_params(cfg.gravity_m_s2)
        .expect("valid leg");
    params.period_s = cfg.common.control_period_s;
    params.design_model = design;
    params.design_substeps = design_substeps;

    let theory = predict_joints(&JointsPredictionSpec {
        law: Law::Lqr,
        params: params.clone(),
        impulse_nm: Joints::new(Link::Upper.torque_to_joint_forces(IMPULSE_NM).as_slice()).unwrap(),
        seconds: SECONDS,
        delay_ticks: 0,
        theta0_rad: Joints::filled(2, 0.0).unwrap(),
    })
    .expect("valid prediction");

    let mut law = build_joints(Law::Lqr, &params).expect("lqr for the leg");
    let state = |out: &sim_core::LegTickOutput| JointsState {
        stamp_s: out.sim_time_s,
        position_rad: Joints::new(&out.angles_rad).unwrap(),
        velocity_rad_s: Joints::new(&out.rates_rad_s).unwrap(),
    };
    let mut out = sim.state();
    law.activate_joints(&state(&out));
    let mut sq = [0.0; 2];
    let mut peak = [0.0f64; 2];
    let ticks = theory.samples.len() - 1;
    for (n, predicted) in theory.samples.iter().enumerate().skip(1) {
        let JointsCommand::Torque { torque_nm } = law.update_joints(&state(&out)).unwrap() else {
            panic!("lqr commands torques");
        };
        let mut input = LegTickInput {
            actuation: [0, 1].map(|j| Actuation::Torque {
                torque_nm: torque_nm[j],
            }),
            ..LegTickInput::default()
        };
        if n == 1 {
            input.impulse_torque_nm = [0.0, IMPULSE_NM, 0.0];
            input.impulse_link = Link::Upper;
        }
        out = sim.tick(&input).unwrap();
        for j in 0..2 {
            let q = predicted.position_rad[j];
            sq[j] += (out.angles_rad[j] - q).powi(2);
            peak[j] = peak[j].max(q.abs());
        }
    }
    Fidelity {
        rms_rad: sq.map(|s| (s / ticks as f64).sqrt()),
        peak_rad: peak,
    }
}

fn report(name: &str, f: &Fidelity) {
    let rel = f.relative();
    eprintln!(
        "{name}: RMS(ODE − theory) [ankle {:.3e}, hip {:.3e}] rad = [{:.3e}, {:.3e}] of the \
         theory's peak [{:.4}, {:.4}] rad",
        f.rms_rad[0], f.rms_rad[1], rel[0], rel[1], f.peak_rad[0], f.peak_rad[1]
    );
}

/// ~1 kHz ODE steps (30 Hz, 33 substeps) against the ZOH theory: under 2 % of the peak per
/// joint; what remains is the first-order integrator's error at 0.5 ms plus the nonlinearity.
#[test]
fn fine_steps_follow_the_zoh_theory() {
    let f = lqr_run(33, DesignModel::Zoh, 1);
    report("30 Hz x 33 substeps vs zoh theory", &f);
    for j in 0..2 {
        assert!(f.peak_rad[j] > 1e-3, "joint {j}: the impulse moved it");
        assert!(
            f.relative()[j] < 0.02,
            "joint {j}: {:.3e} of the peak",
            f.relative()[j]
        );
    }
}

/// One ODE step per 30 Hz tick against the `ode` design model (one step of semi-implicit
/// Euler per period): the theory is then what ODE integrates, and only the nonlinearity and the
/// constraints' softness remain (measured ~1e-5 of the peak; asserted under 1e-4). Designing on the ZOH instead leaves the integrator's error in.
#[test]
fn single_step_follows_the_ode_design_model() {
    let ode = lqr_run(1, DesignModel::Ode, 1);
    let zoh = lqr_run(1, DesignModel::Zoh, 1);
    report("30 Hz x 1 substep vs ode theory", &ode);
    report("30 Hz x 1 substep vs zoh theory", &zoh);
    for j in 0..2 {
        assert!(ode.peak_rad[j] > 1e-3, "joint {j}: the impulse moved it");
        assert!(
            ode.relative()[j] < 1e-4,
            "joint {j}: {:.3e} of the peak",
            ode.relative()[j]
        );
        assert!(
            ode.relative()[j] < zoh.relative()[j] / 10.0,
            "joint {j}: ode design {:.3e} vs zoh {:.3e}",
            ode.relative()[j],
            zoh.relative()[j]
        );
    }
}

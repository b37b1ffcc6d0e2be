//! Unit tests of `run`, beside it (`run.rs` declares `mod tests;`).

use super::*;
use sim_core::FallingBodyConfig;

#[test]
fn sample_layout_and_impulse_tick() {
    let spec = RunSpec {
        impulses: vec![Impulse {
            at_s: 0.1,
            torque_nm: 2.0,
        }],
        ..RunSpec::new(ankle(1, false), Law::OpenLoop, 0.0, 0.5)
    };
    let r = run_in_process(&spec).unwrap();
    assert_eq!(r.samples.len(), 16);
    assert_eq!(r.impulses, vec![(3, 2.0)]);
    assert_eq!(r.samples[3].impulse_nm, 2.0);
    assert_eq!(r.samples[2].theta_rad(), 0.0);
    assert_eq!(r.samples[3].theta_rad(), 0.0);
    assert!(r.samples[4].theta_rad() > 0.0);
    assert!((r.samples[15].t_s - 0.5).abs() < 1e-12);
    assert!(r.diverged.is_none());
}

#[test]
fn gains_law_torque_is_minus_k_x() {
    let spec = RunSpec::new(ankle(10, false), Law::Gains, 1.0, 1.0).with_gains([320.0, 25.0]);
    let r = run_in_process(&spec).unwrap();
    for s in &r.samples[1..] {
        let want = -(320.0 * s.theta_rad() + 25.0 * s.omega_rad_s());
        assert!((s.torque_nm() - want).abs() < 1e-9, "{s:?}");
    }
}

#[test]
fn switches_take_effect_at_their_tick() {
    let base = LawParams::default();
    let spec = RunSpec {
        switches: parse_switches("0.5:gains", &base).unwrap(),
        ..RunSpec::new(ankle(1, true), Law::OpenLoop, 0.5, 1.0)
    };
    let r = run_in_process(&spec).unwrap();
    assert_eq!(r.controllers.len(), 2);
    assert_eq!(r.controllers[1].from_tick, 15);
    assert_eq!(r.samples[14].controller, 0);
    assert_eq!(r.samples[14].torque_nm(), 0.0);
    assert_eq!(r.samples[15].controller, 1);
    assert!(r.samples[15].torque_nm() != 0.0);
}

#[test]
fn unstable_run_is_flagged_not_an_error() {
    let spec = RunSpec {
        divergence_rad: 10.0,
        ..RunSpec::new(ankle(1, false), Law::Gains, 1.0, 5.0).with_gains([-500.0, 0.0])
    };
    let r = run_in_process(&spec).unwrap();
    assert!(r.diverged.is_some(), "{:?}", r.samples.last());
}

#[test]
fn run_many_keeps_order_and_matches_serial() {
    let specs: Vec<RunSpec> = (0..6)
        .map(|i| {
            RunSpec::new(
                ScenarioConfig::FallingBody(FallingBodyConfig::default()),
                Law::Gains,
                1.0,
                1.0,
            )
            .with_gains([10.0 + i as f64, 5.0])
        })
        .collect();
    let par = run_many(&specs, 3, |_| {});
    for (s, p) in specs.iter().zip(par) {
        let serial = run_in_process(s).unwrap();
        assert_eq!(serial.samples, p.unwrap().samples);
    }
}

#[test]
fn many_substeps_reproduce_the_zoh_theory() {
    use crate::analysis::{overlays, total_deviation, Trace};
    let spec = RunSpec::new(ankle(100, false), Law::Gains, 1.0, 2.0).with_gains([320.0, 25.0]);
    let r = run_in_process(&spec).unwrap();
    let tr = Trace::from_run(&r, "t");
    let (ov, notes) = overlays(&tr);
    assert!(notes.is_empty(), "{notes:?}");
    let d = total_deviation(&ov);
    let peak = ov[0].points[0]
        .iter()
        .map(|p| p.1.abs())
        .fold(0.0, f64::max);
    assert_eq!(d.ticks, 61);
    // Within 0.2 % RMS / 0.6 % peak of the theory's peak (30 Hz single step: ~12 % / 50 %).
    assert!(d.rms_rad < 2e-3 * peak, "{d:?} peak {peak}");
    assert!(d.peak_rad < 6e-3 * peak, "{d:?} peak {peak}");
    let one = run_in_process(
        &RunSpec::new(ankle(1, false), Law::Gains, 1.0, 2.0).with_gains([320.0, 25.0]),
    )
    .unwrap();
    let d1 = total_deviation(&overlays(&Trace::from_run(&one, "t")).0);
    assert!(d1.rms_rad > 20.0 * d.rms_rad, "{d1:?} vs {d:?}");
}

#[test]
fn falling_body_impulse_gain_matches_the_ode() {
    let sc = ScenarioConfig::FallingBody(FallingBodyConfig::default());
    let g = impulse_gain(&sc).unwrap()[0];
    assert!((g - 0.3305).abs() < 5e-4, "{g}");
    let mut f = FallingBodyConfig::default();
    f.common.substeps = 50;
    let r = run_in_process(&RunSpec::new(
        ScenarioConfig::FallingBody(f),
        Law::OpenLoop,
        1.0,
        1.0,
    ))
    .unwrap();
    let b = match r.plant.unwrap() {
        Plant::FallingBody { b } => b,
        Plant::Ankle { .. } => unreachable!(),
    };
    // θ̇ after the one-tick impulse = (1/J₂)·τ·h.
    let want = g * b * 1.0 * spec_h();
    let got = r.samples.last().unwrap().omega_rad_s();
    assert!((got - want).abs() < 1e-3 * want, "{got} vs {want}");
}

fn spec_h() -> f64 {
    1.0 / 30.0
}

#[test]
fn switch_parser_names_the_bad_item() {
    let e = parse_switches("1:pid", &LawParams::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("pid"), "{e}");
}

#[test]
fn the_leg_runs_in_process_under_its_n_joint_laws() {
    use control::leg::DEFAULT_GAINS_K;
    let leg = || {
        let mut l = sim_core::LegConfig::default();
        l.common.substeps = 10;
        ScenarioConfig::Leg(l)
    };
    let gains = run_in_process(&RunSpec::new(leg(), Law::Gains, 1.0, 3.0)).unwrap();
    assert!(gains.diverged.is_none());
    assert_eq!(gains.plant, None);
    assert_eq!(gains.impulse_gain.as_slice(), [1.0, 1.0]);
    // u = −K·x per joint with the leg's fixed gain, on every state it answered.
    for s in &gains.samples[..gains.samples.len() - 1] {
        let x = [
            s.position_rad[0],
            s.position_rad[1],
            s.velocity_rad_s[0],
            s.velocity_rad_s[1],
        ];
        for (i, row) in DEFAULT_GAINS_K.iter().enumerate() {
            let want: f64 = -row.iter().zip(x).map(|(k, x)| k * x).sum::<f64>();
            let got = s.applied_torque_nm[i];
            assert!((got - want).abs() < 1e-9 * (1.0 + want.abs()), "{s:?}");
        }
    }
    let peak = |r: &RunResult, j: usize| {
        r.samples
            .iter()
            .map(|s| s.position_rad[j].abs())
            .fold(0.0, f64::max)
    };
    assert!(peak(&gains, 1) > 1e-3, "the impulse moved the hip");
    // lqr, then a switch to gains: both hold the leg, and it is back under 0.01 rad.
    let spec = RunSpec {
        switches: parse_switches("1.5:gains", &LawParams::default()).unwrap(),
        ..RunSpec::new(leg(), Law::Lqr, 1.0, 3.0)
    };
    let r = run_in_process(&spec).unwrap();
    assert!(r.diverged.is_none());
    assert_eq!(r.controllers.len(), 2);
    let last = r.samples.last().unwrap();
    assert!(last.position_rad.as_slice().iter().all(|q| q.abs() < 0.01));
    // Open loop, the leg falls: the run stops, flagged, when a joint passes the limit.
    let fall = run_in_process(&RunSpec {
        divergence_rad: 0.5,
        ..RunSpec::new(leg(), Law::OpenLoop, 1.0, 5.0)
    })
    .unwrap();
    assert!(fall.diverged.is_some(), "{:?}", fall.samples.last());
}

#[test]
fn impulse_forces_follow_the_link() {
    let leg = ScenarioConfig::Leg(sim_core::LegConfig::default());
    let f = |link: &str| impulse_forces(&leg, link, 2.0).unwrap();
    assert_eq!(f("").unwrap().as_slice(), [2.0, 2.0]);
    assert_eq!(f("world").unwrap().as_slice(), [2.0, 2.0]);
    assert_eq!(f("upper").unwrap().as_slice(), [2.0, 2.0]);
    assert_eq!(f("lower").unwrap().as_slice(), [2.0, 0.0]);
    assert_eq!(f("sphere"), None);
    let one = ankle(1, false);
    assert_eq!(
        impulse_forces(&one, "sphere", 2.0)
            .unwrap()
            .unwrap()
            .as_slice(),
        [2.0]
    );
    assert_eq!(impulse_forces(&one, "upper", 2.0).unwrap(), None);
}

#[test]
fn gain_k_sets_the_gain_of_any_joint_count() {
    let leg = ScenarioConfig::Leg(sim_core::LegConfig::default());
    let k: Vec<f64> = (1..=8).map(f64::from).collect();
    let p = joints_params(&LawParams::default(), &leg, 0.02, Some(&k)).unwrap();
    assert_eq!(p.k.shape(), (2, 4));
    assert_eq!((p.k[(0, 3)], p.k[(1, 0)]), (4.0, 5.0));
    assert_eq!(p.period_s, 0.02);
    let e = joints_params(&LawParams::default(), &leg, 0.02, Some(&[320.0, 25.0])).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    assert!(e.to_string().contains("8 finite numbers"), "{e}");
    // One joint: the same K as `params.k`.
    let one = ankle(1, false);
    let via_k = joints_params(&LawParams::default(), &one, 0.02, Some(&[300.0, 20.0])).unwrap();
    let params = LawParams {
        k: [300.0, 20.0],
        ..LawParams::default()
    };
    assert_eq!(via_k, joints_params(&params, &one, 0.02, None).unwrap());
}

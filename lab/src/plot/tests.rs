//! Unit tests of `plot`, beside it (`plot.rs` declares `mod tests;`).

use super::*;
use crate::run::{run_in_process, RunSpec};
use control::law::Law;
use sim_core::{AnkleConfig, ScenarioConfig};

#[test]
fn plot_of_a_run_writes_png_and_svg() {
    let spec = RunSpec::new(
        ScenarioConfig::Ankle(AnkleConfig::default()),
        Law::Gains,
        5.0,
        3.0,
    );
    let r = run_in_process(&spec).unwrap();
    let tr = Trace::from_run(&r, "test run");
    let dir = std::env::temp_dir().join(format!("lab_plot_{}", std::process::id()));
    let png = dir.join("p.png");
    let svg = dir.join("p.svg");
    let s = plot_trace(&tr, &png, Some(&svg), &PlotOptions::default()).unwrap();
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.len() > 10_000, "{}", bytes.len());
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let svg_text = std::fs::read_to_string(&svg).unwrap();
    assert!(svg_text.contains("<svg") && svg_text.contains("θ (rad)"));
    assert!(
        s.contains("peak |θ|") && s.contains("theory:") && s.contains("gains"),
        "{s}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn plot_of_a_bag_with_a_switch() {
    use crate::bag::{read_bag, tests::write_bag, TraceOptions};
    // A real run written as a bag: open loop, impulse at tick 3, gains from tick 15.
    let spec = RunSpec {
        impulses: vec![crate::run::Impulse {
            at_s: 0.1,
            torque_nm: 3.0,
        }],
        switches: crate::run::parse_switches("0.5:gains", &Default::default()).unwrap(),
        ..RunSpec::new(
            ScenarioConfig::Ankle(AnkleConfig::default()),
            Law::OpenLoop,
            0.0,
            2.0,
        )
    };
    let r = run_in_process(&spec).unwrap();
    // effort of message k = torque applied during tick k − 1.
    let states: Vec<(f64, f64, f64, f64)> = r
        .samples
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let eff = if k == 0 {
                0.0
            } else {
                r.samples[k - 1].torque_nm()
            };
            (s.t_s, s.theta_rad(), s.omega_rad_s(), eff)
        })
        .collect();
    let dir = std::env::temp_dir().join(format!("lab_plotbag_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    write_bag(&dir, &states, &[(0, "open_loop"), (15, "gains")], None);
    let tr = read_bag(&dir, None)
        .unwrap()
        .to_trace(&TraceOptions::default())
        .unwrap();
    assert!(tr.impulses_inferred);
    assert!((tr.impulses[0].t_s - 0.1).abs() < 1e-9);
    assert!(
        (tr.impulses[0].torque_nm - 3.0).abs() < 0.1,
        "{:?}",
        tr.impulses
    );
    let png = dir.with_extension("png");
    let s = plot_trace(&tr, &png, None, &PlotOptions::default()).unwrap();
    assert!(s.contains("gains 0.500–2.000 s"), "{s}");
    assert!(s.contains("inferred"), "{s}");
    assert!(std::fs::metadata(&png).unwrap().len() > 10_000);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&png);
}

#[test]
fn plot_of_a_two_joint_bag() {
    use crate::bag::tests::{write_joints_bag, BagState};
    use crate::bag::{read_bag, TraceOptions};
    use sim_core::LegConfig;
    // The leg (33 substeps, no ground) under lqr, 1 N·m on the upper link at tick 3, written
    // as the sim publishes it: effort of message k = torques of tick k − 1.
    let mut leg = LegConfig {
        ground: false,
        ..LegConfig::default()
    };
    leg.common.substeps = 33;
    let spec = RunSpec {
        impulses: vec![crate::run::Impulse {
            at_s: 0.1,
            torque_nm: 1.0,
        }],
        ..RunSpec::new(ScenarioConfig::Leg(leg), Law::Lqr, 0.0, 2.0)
    };
    let r = run_in_process(&spec).unwrap();
    assert_eq!(r.joint_names, ["ankle", "hip"]);
    let mut states: Vec<BagState> = r
        .samples
        .iter()
        .enumerate()
        .map(|(k, s)| BagState {
            t_s: s.t_s,
            names: vec!["ankle", "hip"],
            position: s.position_rad.as_slice().to_vec(),
            velocity: s.velocity_rad_s.as_slice().to_vec(),
            effort: if k == 0 {
                vec![0.0; 2]
            } else {
                r.samples[k - 1].applied_torque_nm.as_slice().to_vec()
            },
        })
        .collect();
    // A state with the right names in another order is read by name.
    let s = &mut states[8];
    s.names.reverse();
    s.position.reverse();
    s.velocity.reverse();
    s.effort.reverse();
    let dir = std::env::temp_dir().join(format!("lab_plotleg_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    write_joints_bag(&dir, &states, &[(0, "lqr")], Some((3, 1.0, "upper")));
    let tr = read_bag(&dir, None)
        .unwrap()
        .to_trace(&TraceOptions::default())
        .unwrap();
    assert_eq!(tr.joints, ["ankle", "hip"]);
    assert_eq!(tr.samples.len(), r.samples.len());
    assert_eq!(tr.samples[8].position_rad, r.samples[8].position_rad);
    assert_eq!(
        tr.samples[8].torque_nm,
        Some(r.samples[8].applied_torque_nm)
    );
    assert!((tr.impulses[0].t_s - 0.1).abs() < 1e-9, "{:?}", tr.impulses);
    assert_eq!(tr.impulses[0].joint_forces_nm.as_slice(), [1.0, 1.0]);

    // The MIMO theory per joint: the bag and the run give the same deviations, small next
    // to each joint's response (the impulse enters both joints).
    let (ov, notes) = overlays(&tr);
    assert!(notes.is_empty(), "{notes:?}");
    assert_eq!(ov.len(), 1);
    let (run_ov, _) = overlays(&Trace::from_run(&r, "run"));
    for j in 0..2 {
        let peak = ov[0].points[j]
            .iter()
            .map(|p| p.1.abs())
            .fold(0.0, f64::max);
        let d = ov[0].deviation[j];
        assert!(peak > 1e-3, "joint {j}: theory peak {peak}");
        assert!(
            d.ticks > 50 && d.rms_rad < 0.02 * peak,
            "joint {j}: {d:?}, peak {peak}"
        );
        let rd = run_ov[0].deviation[j];
        assert_eq!(d.ticks, rd.ticks);
        // The bag's period is the median of its nanosecond stamps: 1/30 s to 1e-9 s.
        assert!(
            (d.rms_rad - rd.rms_rad).abs() <= 1e-5 * rd.rms_rad,
            "{d:?} vs {rd:?}"
        );
    }

    // One θ and one torque panel per joint, a zoom per impulse and joint.
    let m = joint_metrics(&tr, crate::analysis::SETTLE_RAD);
    let fig = trace_figure(&tr, &ov, &m, &PlotOptions::default());
    let labels: Vec<&str> = fig.panels.iter().map(|p| p.y_label.as_str()).collect();
    assert_eq!(
        labels,
        [
            "θ_ankle (rad)",
            "θ_hip (rad)",
            "torque ankle (N·m)",
            "torque hip (N·m)"
        ]
    );
    assert_eq!(fig.panels[1].series[1].points, ov[0].points[1]);
    assert_eq!(fig.zooms.len(), 2);
    let png = dir.with_extension("png");
    let summary = plot_trace(&tr, &png, None, &PlotOptions::default()).unwrap();
    assert!(
        summary.contains("joints 'ankle', 'hip'") && summary.contains("; hip RMS"),
        "{summary}"
    );
    assert!(std::fs::metadata(&png).unwrap().len() > 10_000);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&png);

    // Without /impulse (a scheduled one is not published), the push on the top link is inferred
    // from the jump in both rates.
    write_joints_bag(&dir, &states, &[(0, "lqr")], None);
    let tr = read_bag(&dir, None)
        .unwrap()
        .to_trace(&TraceOptions::default())
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(tr.impulses_inferred);
    let i = tr.impulses[0];
    assert!((i.t_s - 0.1).abs() < 1e-9, "{i:?}");
    assert!((i.torque_nm - 1.0).abs() < 0.02, "{i:?}");
}

#[test]
fn one_zoom_per_impulse_and_one_theory_legend_entry() {
    let spec = RunSpec {
        impulses: vec![
            crate::run::Impulse {
                at_s: 0.5,
                torque_nm: 3.0,
            },
            crate::run::Impulse {
                at_s: 3.0,
                torque_nm: 3.0,
            },
        ],
        ..RunSpec::new(
            ScenarioConfig::Ankle(AnkleConfig::default()),
            Law::Gains,
            0.0,
            6.0,
        )
    };
    let r = run_in_process(&spec).unwrap();
    let tr = Trace::from_run(&r, "/some/where/run_bag");
    let (ov, _) = overlays(&tr);
    let m = joint_metrics(&tr, crate::analysis::SETTLE_RAD);
    let fig = trace_figure(&tr, &ov, &m, &PlotOptions::default());
    assert!(fig.title.starts_with("run_bag — "), "{}", fig.title);
    let theory_labels = fig.panels[0]
        .series
        .iter()
        .filter(|s| s.label.contains("theory"))
        .count();
    assert_eq!(theory_labels, 1, "one legend entry for all overlays");
    assert_eq!(fig.zooms.len(), ov.len());
    assert!(ov.len() >= 2, "{}", ov.len());
    for (z, o) in fig.zooms.iter().zip(&ov) {
        let (lo, hi) = z.x_range.unwrap();
        assert!(
            lo < o.from_s && o.from_s < hi && hi - lo <= 1.8,
            "{lo}..{hi}"
        );
        // Scaled to the response, not to the whole run: the span is a few times the peak.
        let (ylo, yhi) = z.y_range.unwrap();
        let peak = z.series[0]
            .points
            .iter()
            .map(|p| p.1.abs())
            .fold(0.0, f64::max);
        assert!(
            peak > 0.0 && yhi - ylo < 5.0 * peak,
            "{ylo}..{yhi} vs {peak}"
        );
        assert!(z.series[0].points.iter().all(|p| p.0 >= lo && p.0 <= hi));
    }
}

#[test]
fn runaway_theory_is_clipped_to_the_ode_range() {
    let ode = [(0.0, 0.0), (1.0, 1.5)];
    let th = [(0.0, 0.0), (1.0, 1e6)];
    let (lo, hi) = theta_range(&ode, &th);
    assert!(lo < 0.0 && hi < 3.0, "{lo} {hi}");
    let (lo, hi) = theta_range(&ode, &[(0.0, 0.0), (1.0, 1.6)]);
    assert!(lo < 0.0 && hi > 1.6);
}

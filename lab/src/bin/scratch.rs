use lab::analysis::*;
use lab::run::*;
use control::law::Law;
use sim_core::*;
fn main() {
    for (name, sc) in [("ankle ground", ScenarioConfig::Ankle(AnkleConfig::default())),
                       ("ankle noground", ScenarioConfig::Ankle(AnkleConfig{ground:false, ..Default::default()})),
                       ("falling", ScenarioConfig::FallingBody(FallingBodyConfig::default()))] {
        for sub in [1u32, 10, 33] {
            for law in [Law::OpenLoop, Law::Gains] {
                let mut sc = sc; sc.common_mut().substeps = sub;
                let spec = RunSpec::new(sc, law, 1.0, 5.0);
                let r = run_in_process(&spec).unwrap();
                let tr = Trace::from_run(&r, name, "ankle");
                let m = metrics(&tr, 0.01);
                let (ov, notes) = overlays(&tr);
                let d = total_deviation(&ov);
                println!("{name} sub={sub} {law}: peak {:.5} at {:.3} settle {:?} stable {} | rms {:.3e} peak {:.3e} rho {:.4} wall {:.4}ms plant {:?} div {:?} {:?}",
                  m.peak_abs_theta_rad, m.peak_t_s, m.settle_time_s, m.stable, d.rms_rad, d.peak_rad, ov[0].prediction.spectral_radius, r.wall_s*1e3, r.plant, r.diverged, notes);
                let maxpen = r.samples.iter().map(|s| s.penetration_m).fold(0.0, f64::max);
                if maxpen > 0.0 { println!("   max pen {:.4} mm, final theta {:.4}", maxpen*1e3, r.samples.last().unwrap().theta_rad); }
            }
        }
    }
}

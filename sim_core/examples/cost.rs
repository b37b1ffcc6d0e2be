//! Rough cost breakdown: µs per tick for ground on/off and 1/10/33 substeps (no criterion).
#![allow(clippy::field_reassign_with_default)] // nested configs read better edited in place

use std::time::Instant;

use sim_core::{Actuation, AnkleConfig, Scenario, ScenarioConfig, TickInput};

fn main() {
    for ground in [true, false] {
        for substeps in [1u32, 10, 33] {
            let mut a = AnkleConfig::default();
            a.ground = ground;
            a.common.substeps = substeps;
            a.common.initial_angle_rad = 0.05;
            let mut sim = Scenario::new(&ScenarioConfig::Ankle(a)).unwrap();
            let n = 20_000 / substeps as usize;
            let t = Instant::now();
            for _ in 0..n {
                let s = sim.state();
                // Track a slow sine so the state never decays into subnormal floats (which
                // made ODE several times slower in a first version of this bench).
                let reference = 0.1 * (s.sim_time_s * 2.0).sin();
                let torque_nm = -(30.0 * (s.theta_rad - reference) + 10.0 * s.omega_rad_s);
                sim.tick(&TickInput {
                    actuation: Actuation::Torque { torque_nm },
                    impulse_torque_nm: [0.0; 3],
                })
                .unwrap();
            }
            let us = t.elapsed().as_secs_f64() * 1e6 / n as f64;
            println!(
                "ground {ground:5} substeps {substeps:2}: {us:7.2} µs/tick, {:.2} µs/step",
                us / f64::from(substeps)
            );
        }
    }
}

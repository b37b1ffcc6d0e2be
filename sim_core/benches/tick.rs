//! µs per control tick of the ankle scenario (default config, hinge, ground on) with 1, 10 and 33
//! ODE substeps per tick, under a stabilising state feedback so the pendulum stays upright and
//! every tick does the same work (it tracks a slow sine, so the state never decays into
//! subnormal floats, which slow ODE down several times).
#![allow(clippy::field_reassign_with_default)] // nested configs read better edited in place

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use sim_core::{Actuation, AnkleConfig, Scenario, ScenarioConfig, TickInput};

fn bench_tick(c: &mut Criterion) {
    let mut group = c.benchmark_group("ankle_tick");
    for substeps in [1u32, 10, 33] {
        let mut cfg = AnkleConfig::default();
        cfg.common.substeps = substeps;
        cfg.common.initial_angle_rad = 0.05;
        let mut sim = Scenario::new(&ScenarioConfig::Ankle(cfg)).expect("valid config");
        group.bench_with_input(BenchmarkId::from_parameter(substeps), &substeps, |b, _| {
            b.iter(|| {
                let s = sim.state();
                // Track a slow sine so the state never decays into subnormal floats (which
                // made ODE several times slower in a first version of this bench).
                let reference = 0.1 * (s.sim_time_s * 2.0).sin();
                let torque_nm = -(30.0 * (s.theta_rad - reference) + 10.0 * s.omega_rad_s);
                let out = sim
                    .tick(&TickInput {
                        actuation: Actuation::Torque { torque_nm },
                        impulse_torque_nm: [0.0; 3],
                    })
                    .expect("tick");
                if out.theta_rad.abs() > 1.0 {
                    sim.reset();
                }
                out
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_tick);
criterion_main!(benches);

//! The gain sweep of the paper's Fig 11: a grid K₁ × K₂ (× substeps × ERP × CFM) of in-process
//! lockstep runs of the ankle (or falling body) under `gains` with one impulse at t = 0, run in
//! parallel ([`crate::run::run_many`]), each reduced to one CSV row: peak |θ|, settle time,
//! stable, and the deviation from the discrete theory for the same K.
//!
//! `--erp` / `--cfm` set the world ERP / CFM (the joint constraints'); the contact parameters
//! stay at the scenario's.

use std::path::Path;
use std::time::Instant;

use control::law::Law;
use sim_core::ScenarioConfig;

use crate::analysis::{metrics, metrics_rel, overlays, total_deviation, Trace};
use crate::figure::HeatMap;
use crate::run::{run_many, RunSpec};
use crate::{LabError, Result};

/// Parse `a:b:n` into `n` evenly spaced values from `a` to `b` inclusive (`n = 1` → `[a]`), or a
/// single number.
pub fn parse_range(s: &str) -> Result<Vec<f64>> {
    let bad =
        |why: &str| LabError::input(format!("range '{s}': {why} (expected a:b:n or a number)"));
    let parts: Vec<&str> = s.split(':').map(str::trim).collect();
    let num = |p: &str| -> Result<f64> {
        p.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| bad(&format!("'{p}' is not a finite number")))
    };
    match parts.as_slice() {
        [one] => Ok(vec![num(one)?]),
        [a, b, n] => {
            let (a, b) = (num(a)?, num(b)?);
            let n: usize = n
                .parse()
                .ok()
                .filter(|n| (1..=10_000).contains(n))
                .ok_or_else(|| bad(&format!("count '{n}' must be an integer in 1..=10000")))?;
            if n == 1 {
                return Ok(vec![a]);
            }
            Ok((0..n)
                .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
                .collect())
        }
        _ => Err(bad("wrong number of ':'")),
    }
}

/// Parse a comma-separated list (`1,10,33`).
pub fn parse_list<T: std::str::FromStr>(s: &str, what: &str) -> Result<Vec<T>> {
    let v: Vec<T> = s
        .split(',')
        .map(str::trim)
        .filter(|x| !x.is_empty())
        .map(|x| {
            x.parse::<T>()
                .map_err(|_| LabError::input(format!("{what} '{x}' in '{s}' is not valid")))
        })
        .collect::<Result<_>>()?;
    if v.is_empty() {
        return Err(LabError::input(format!("{what} list '{s}' is empty")));
    }
    Ok(v)
}

/// What to sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepSpec {
    /// Base scenario (substeps / ERP / CFM are overridden per grid point).
    pub scenario: ScenarioConfig,
    /// K₁ values (N·m/rad).
    pub k1: Vec<f64>,
    /// K₂ values (N·m·s/rad).
    pub k2: Vec<f64>,
    /// Substep counts.
    pub substeps: Vec<u32>,
    /// World ERP values.
    pub erp: Vec<f64>,
    /// World CFM values.
    pub cfm: Vec<f64>,
    /// Impulse at t = 0 (N·m for one tick).
    pub impulse_nm: f64,
    /// Sim time per run (s).
    pub duration_s: f64,
    /// Settle threshold (rad); not finite (NaN) = 2 % of each run's peak |θ|.
    pub settle_rad: f64,
    /// Worker threads (0 = all cores).
    pub threads: usize,
}

/// One grid point's result (one CSV row).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SweepRow {
    /// K₁ (N·m/rad).
    pub k1: f64,
    /// K₂ (N·m·s/rad).
    pub k2: f64,
    /// ODE substeps per tick.
    pub substeps: u32,
    /// World ERP.
    pub erp: f64,
    /// World CFM.
    pub cfm: f64,
    /// Peak |θ| after the impulse (rad).
    pub peak_theta_rad: f64,
    /// Settle time after the impulse (s); empty if not settled.
    pub settle_time_s: Option<f64>,
    /// ODE run stable (see [`crate::analysis`]).
    pub stable: bool,
    /// RMS of θ_ODE − θ_theory (rad).
    pub rms_vs_theory_rad: f64,
    /// Peak |θ_ODE − θ_theory| (rad).
    pub peak_dev_vs_theory_rad: f64,
    /// Theory spectral radius max|λ| of the closed loop.
    pub theory_spectral_radius: f64,
    /// Theory says stable (max|λ| < 1).
    pub theory_stable: bool,
    /// Run stopped early (|θ| or torque ran away).
    pub diverged: bool,
}

/// The CSV header, in column order.
pub const CSV_COLUMNS: [&str; 13] = [
    "k1",
    "k2",
    "substeps",
    "erp",
    "cfm",
    "peak_theta_rad",
    "settle_time_s",
    "stable",
    "rms_vs_theory_rad",
    "peak_dev_vs_theory_rad",
    "theory_spectral_radius",
    "theory_stable",
    "diverged",
];

/// A finished sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepResult {
    /// Rows in grid order (substeps, erp, cfm, k2, k1 — k1 fastest).
    pub rows: Vec<SweepRow>,
    /// Wall time of the runs (s).
    pub wall_s: f64,
    /// Threads used.
    pub threads: usize,
    /// Sim time per run (s).
    pub duration_s: f64,
}

/// The specs of the grid, in row order.
pub fn grid(spec: &SweepSpec) -> Vec<RunSpec> {
    let mut out = Vec::new();
    for &sub in &spec.substeps {
        for &erp in &spec.erp {
            for &cfm in &spec.cfm {
                for &k2 in &spec.k2 {
                    for &k1 in &spec.k1 {
                        let mut sc = spec.scenario;
                        let c = sc.common_mut();
                        c.substeps = sub;
                        c.erp = erp;
                        c.cfm = cfm;
                        out.push(
                            RunSpec::new(sc, Law::Gains, spec.impulse_nm, spec.duration_s)
                                .with_gains([k1, k2]),
                        );
                    }
                }
            }
        }
    }
    out
}

/// Run the sweep; `progress(i)` is called as each run finishes.
pub fn run_sweep<F: Fn(usize) + Sync>(spec: &SweepSpec, progress: F) -> Result<SweepResult> {
    if spec.k1.is_empty() || spec.k2.is_empty() {
        return Err(LabError::input("the K grid is empty"));
    }
    let specs = grid(spec);
    // Validate once up front so a bad ERP/CFM is one clear line, not N failures.
    for s in &specs {
        s.scenario.validate()?;
    }
    let threads = if spec.threads == 0 {
        crate::run::default_threads()
    } else {
        spec.threads
    };
    let t0 = Instant::now();
    let results = run_many(&specs, threads, progress);
    let wall_s = t0.elapsed().as_secs_f64();
    let mut rows = Vec::with_capacity(specs.len());
    for (s, r) in specs.iter().zip(results) {
        let r = r?;
        let trace = Trace::from_run(&r, "sweep");
        let m = if spec.settle_rad.is_finite() {
            metrics(&trace, spec.settle_rad)
        } else {
            metrics_rel(&trace, 0.02)
        };
        let (ov, _) = overlays(&trace);
        let d = total_deviation(&ov);
        let (rho, th_stable) = ov.first().map_or((f64::NAN, false), |o| {
            (o.prediction.spectral_radius, o.prediction.stable)
        });
        let c = s.scenario.common();
        rows.push(SweepRow {
            k1: s.params.k[0],
            k2: s.params.k[1],
            substeps: c.substeps,
            erp: c.erp,
            cfm: c.cfm,
            peak_theta_rad: m.peak_abs_theta_rad,
            settle_time_s: m.settle_time_s,
            stable: m.stable,
            rms_vs_theory_rad: d.rms_rad,
            peak_dev_vs_theory_rad: d.peak_rad,
            theory_spectral_radius: rho,
            theory_stable: th_stable,
            diverged: r.diverged.is_some(),
        });
    }
    Ok(SweepResult {
        rows,
        wall_s,
        threads,
        duration_s: spec.duration_s,
    })
}

/// Write the rows as CSV with [`CSV_COLUMNS`].
pub fn write_csv(rows: &[SweepRow], path: &Path) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(crate::io_err(format!("create {}", dir.display())))?;
    }
    let mut w = csv::Writer::from_path(path)?;
    w.write_record(CSV_COLUMNS)?;
    for r in rows {
        w.write_record([
            r.k1.to_string(),
            r.k2.to_string(),
            r.substeps.to_string(),
            r.erp.to_string(),
            r.cfm.to_string(),
            format!("{:.6e}", r.peak_theta_rad),
            r.settle_time_s.map_or(String::new(), |t| format!("{t:.4}")),
            r.stable.to_string(),
            format!("{:.6e}", r.rms_vs_theory_rad),
            format!("{:.6e}", r.peak_dev_vs_theory_rad),
            format!("{:.6}", r.theory_spectral_radius),
            r.theory_stable.to_string(),
            r.diverged.to_string(),
        ])?;
    }
    w.flush()
        .map_err(crate::io_err(format!("write {}", path.display())))?;
    Ok(())
}

/// Which value a heat map shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeatValue {
    /// Settle time (s); unstable cells crossed.
    SettleTime,
    /// Peak |θ| (rad, log colour); diverged cells crossed.
    PeakTheta,
    /// RMS ODE − theory (rad, log colour); theory-unstable cells crossed.
    RmsVsTheory,
}

/// Distinct (substeps, erp, cfm) combinations of the rows, in order.
pub fn combos(rows: &[SweepRow]) -> Vec<(u32, f64, f64)> {
    let mut v: Vec<(u32, f64, f64)> = Vec::new();
    for r in rows {
        let c = (r.substeps, r.erp, r.cfm);
        if !v.contains(&c) {
            v.push(c);
        }
    }
    v
}

/// Heat map over K₁ × K₂ of the rows with the given (substeps, erp, cfm).
pub fn heatmap(rows: &[SweepRow], combo: (u32, f64, f64), what: HeatValue) -> HeatMap {
    let sel: Vec<&SweepRow> = rows
        .iter()
        .filter(|r| (r.substeps, r.erp, r.cfm) == combo)
        .collect();
    let mut xs: Vec<f64> = sel.iter().map(|r| r.k1).collect();
    let mut ys: Vec<f64> = sel.iter().map(|r| r.k2).collect();
    for v in [&mut xs, &mut ys] {
        v.sort_by(f64::total_cmp);
        v.dedup();
    }
    let mut values = vec![vec![None; xs.len()]; ys.len()];
    for r in &sel {
        let ix = xs.iter().position(|x| *x == r.k1).unwrap_or(0);
        let iy = ys.iter().position(|y| *y == r.k2).unwrap_or(0);
        values[iy][ix] = match what {
            HeatValue::SettleTime => r.settle_time_s.filter(|_| r.stable),
            HeatValue::PeakTheta => (!r.diverged).then_some(r.peak_theta_rad),
            HeatValue::RmsVsTheory => {
                (r.theory_stable && !r.diverged).then_some(r.rms_vs_theory_rad)
            }
        };
    }
    let (value_label, log, crossed) = match what {
        HeatValue::SettleTime => ("settle time (s)", false, "ODE unstable / not settled"),
        HeatValue::PeakTheta => ("peak |θ| (rad)", true, "diverged"),
        HeatValue::RmsVsTheory => (
            "RMS θ ODE − theory (rad)",
            true,
            "theory unstable or diverged",
        ),
    };
    let n_stable = sel.iter().filter(|r| r.stable).count();
    let n_th = sel.iter().filter(|r| r.theory_stable).count();
    let disagree = sel.iter().filter(|r| r.stable != r.theory_stable).count();
    HeatMap {
        title: format!(
            "Gain sweep: {} over K₁ × K₂ ({} substep{}, ERP {}, CFM {})",
            value_label,
            combo.0,
            if combo.0 == 1 { "" } else { "s" },
            combo.1,
            combo.2
        ),
        x_label: "K₁ (N·m/rad)".into(),
        y_label: "K₂ (N·m·s/rad)".into(),
        value_label: value_label.into(),
        xs,
        ys,
        values,
        log,
        marks: vec![(320.0, 25.0, " paper K".into())],
        caption: vec![format!(
            "{} runs: ODE stable {}, theory stable {}, ODE and theory disagree on {}. Grey × = {}.",
            sel.len(),
            n_stable,
            n_th,
            disagree,
            crossed
        )],
        size: (1100, 820),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim_core::AnkleConfig;

    #[test]
    fn ranges_and_lists() {
        assert_eq!(parse_range("0:10:3").unwrap(), vec![0.0, 5.0, 10.0]);
        assert_eq!(parse_range("7").unwrap(), vec![7.0]);
        assert_eq!(parse_range("1:2:1").unwrap(), vec![1.0]);
        for bad in ["1:2", "a:2:3", "1:2:0", "1:2:x", "1:inf:3"] {
            let e = parse_range(bad).unwrap_err();
            assert!(e.to_string().contains(bad), "{e}");
            assert_eq!(e.exit_code(), 2);
        }
        assert_eq!(
            parse_list::<u32>("1, 10,33", "substeps").unwrap(),
            vec![1, 10, 33]
        );
        assert!(parse_list::<u32>("1,x", "substeps").is_err());
    }

    #[test]
    fn sweep_rows_and_csv_columns() {
        let spec = SweepSpec {
            scenario: ScenarioConfig::Ankle(AnkleConfig::default()),
            k1: vec![0.0, 320.0],
            k2: vec![25.0],
            substeps: vec![1, 10],
            erp: vec![0.2],
            cfm: vec![1e-10],
            impulse_nm: 1.0,
            duration_s: 2.0,
            settle_rad: f64::NAN,
            threads: 2,
        };
        let res = run_sweep(&spec, |_| {}).unwrap();
        assert_eq!(res.rows.len(), 4);
        let paper = &res.rows[1];
        assert_eq!((paper.k1, paper.k2, paper.substeps), (320.0, 25.0, 1));
        assert!(paper.stable && paper.theory_stable);
        let zero = &res.rows[0];
        assert!(!zero.stable && !zero.theory_stable, "{zero:?}");
        let dir = std::env::temp_dir().join(format!("lab_sweep_{}", std::process::id()));
        let csv_path = dir.join("s.csv");
        write_csv(&res.rows, &csv_path).unwrap();
        let text = std::fs::read_to_string(&csv_path).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next().unwrap(), CSV_COLUMNS.join(","));
        assert_eq!(lines.clone().count(), 4);
        for l in lines {
            assert_eq!(l.split(',').count(), CSV_COLUMNS.len(), "{l}");
        }
        let hm = heatmap(&res.rows, (1, 0.2, 1e-10), HeatValue::SettleTime);
        assert_eq!(hm.xs, vec![0.0, 320.0]);
        assert_eq!(hm.values[0][0], None);
        assert!(hm.values[0][1].is_some());
        let png = dir.join("h.png");
        crate::figure::render_heatmap(&hm, &png, None).unwrap();
        assert!(std::fs::metadata(&png).unwrap().len() > 5_000);
        let _ = std::fs::remove_dir_all(&dir);
    }
}

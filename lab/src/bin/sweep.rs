//! `sweep`: the gain sweep of the paper's Fig 11 — a grid K₁ × K₂ (optionally × substeps ×
//! ERP × CFM) of in-process lockstep runs in parallel (threads = cores), with a progress bar,
//! writing a CSV (one row per run) and a heat map PNG per (substeps, ERP, CFM). Prints the wall
//! time. Bad input: one line, exit 2.
#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use lab::sweep::{
    combos, heatmap, parse_list, parse_range, run_sweep, write_csv, HeatValue, SweepSpec,
};
use lab::LabError;
use sim_core::{ScenarioConfig, ScenarioKind};

#[derive(Copy, Clone, Debug, ValueEnum, PartialEq, Eq)]
#[value(rename_all = "snake_case")]
enum Value {
    /// Settle time (s).
    Settle,
    /// Peak |θ| (rad).
    Peak,
    /// RMS ODE − theory (rad).
    Rms,
}

#[derive(Parser, Debug)]
#[command(
    name = "sweep",
    version,
    about = "Gain sweep K1 x K2 (Fig 11) in parallel in-process lockstep runs → CSV + heat map"
)]
struct Cli {
    /// K₁ grid a:b:n (N·m/rad).
    #[arg(long, default_value = "0:640:10")]
    k1: String,
    /// K₂ grid a:b:n (N·m·s/rad).
    #[arg(long, default_value = "0:50:10")]
    k2: String,
    /// Substep counts, comma separated.
    #[arg(long, default_value = "1")]
    substeps: String,
    /// World ERP values, comma separated.
    #[arg(long, default_value = "0.2")]
    erp: String,
    /// World CFM values, comma separated.
    #[arg(long, default_value = "1e-10")]
    cfm: String,
    /// Scenario.
    #[arg(long, value_enum, default_value_t = ScenarioKind::Ankle)]
    scenario: ScenarioKind,
    /// Turn the ankle's ground plane off.
    #[arg(long)]
    no_ground: bool,
    /// Impulse at t = 0 (N·m for one tick).
    #[arg(long, default_value_t = 1.0)]
    impulse: f64,
    /// Sim time per run (s).
    #[arg(long, default_value_t = 5.0)]
    duration: f64,
    /// Absolute settle threshold (rad); default: 2 % of each run's peak |θ|.
    #[arg(long)]
    settle_rad: Option<f64>,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Output CSV.
    #[arg(long, default_value = "out/sweep/sweep.csv")]
    csv: PathBuf,
    /// Output heat map PNG (one per substeps/ERP/CFM combination, suffixed when several).
    #[arg(long, default_value = "out/sweep/sweep.png")]
    png: PathBuf,
    /// Value shown by the heat map.
    #[arg(long, value_enum, default_value_t = Value::Settle)]
    value: Value,
    /// Also write SVGs.
    #[arg(long)]
    svg: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

fn run(cli: &Cli) -> lab::Result<()> {
    let mut scenario = ScenarioConfig::default_for(cli.scenario);
    if let ScenarioConfig::Ankle(a) = &mut scenario {
        a.ground = !cli.no_ground;
    }
    scenario.validate()?;
    if !(cli.impulse.is_finite() && cli.duration.is_finite() && cli.duration > 0.0) {
        return Err(LabError::input(
            "--impulse must be finite and --duration finite and > 0",
        ));
    }
    if let Some(s) = cli.settle_rad {
        if !(s.is_finite() && s > 0.0) {
            return Err(LabError::input(format!(
                "--settle-rad must be > 0, got {s}"
            )));
        }
    }
    let spec = SweepSpec {
        scenario: {
            scenario.common_mut().substeps = 1;
            scenario
        },
        k1: parse_range(&cli.k1)?,
        k2: parse_range(&cli.k2)?,
        substeps: parse_list(&cli.substeps, "substeps")?,
        erp: parse_list(&cli.erp, "erp")?,
        cfm: parse_list(&cli.cfm, "cfm")?,
        impulse_nm: cli.impulse,
        duration_s: cli.duration,
        settle_rad: cli.settle_rad.unwrap_or(f64::NAN),
        threads: cli.threads,
    };
    let n = spec.k1.len() * spec.k2.len() * spec.substeps.len() * spec.erp.len() * spec.cfm.len();
    let bar = if cli.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(n as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} runs ({per_sec}, eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let res = run_sweep(&spec, |_| bar.inc(1))?;
    bar.finish_and_clear();
    write_csv(&res.rows, &cli.csv)?;
    let what = match cli.value {
        Value::Settle => HeatValue::SettleTime,
        Value::Peak => HeatValue::PeakTheta,
        Value::Rms => HeatValue::RmsVsTheory,
    };
    let all = combos(&res.rows);
    let mut pngs = Vec::new();
    for c in &all {
        let png = if all.len() == 1 {
            cli.png.clone()
        } else {
            let stem = cli
                .png
                .file_stem()
                .map_or("sweep".into(), |s| s.to_string_lossy().to_string());
            cli.png
                .with_file_name(format!("{stem}_s{}_erp{}_cfm{}.png", c.0, c.1, c.2))
        };
        let svg = cli.svg.then(|| png.with_extension("svg"));
        let hm = heatmap(&res.rows, *c, what);
        lab::figure::render_heatmap(&hm, &png, svg.as_deref())?;
        pngs.push(png.display().to_string());
    }
    let stable = res.rows.iter().filter(|r| r.stable).count();
    let th = res.rows.iter().filter(|r| r.theory_stable).count();
    println!(
        "{} runs x {} s sim in {:.3} s wall on {} threads ({:.1} runs/s); ODE stable {}/{}, theory stable {}/{}",
        res.rows.len(),
        res.duration_s,
        res.wall_s,
        res.threads,
        res.rows.len() as f64 / res.wall_s.max(1e-9),
        stable,
        res.rows.len(),
        th,
        res.rows.len()
    );
    println!("csv: {}", cli.csv.display());
    println!("heat map: {}", pngs.join(", "));
    Ok(())
}

fn main() -> ExitCode {
    let cli: Cli = msgs::cli::parse_or_exit("sweep");
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => lab::report_error("sweep", &e),
    }
}

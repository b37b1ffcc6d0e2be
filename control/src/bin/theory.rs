//! `theory`: print the discrete model, the gain, the closed-loop poles and the predicted per-tick
//! impulse response of a scenario under a law (table, CSV or JSON), plus two small JSON
//! interfaces (`theory dlqr`, `theory zoh`) used by the python-control reference test.
//!
//! Conventions are those of the `control` crate: `x = [θ, θ̇]` (rad, rad/s) for one joint,
//! `x = [q₁…q_N, q̇₁…q̇_N]` for N, torque `u` in N·m, `u = −K·x`. Numbers are printed with 10
//! significant digits (table, CSV) or as shortest round-trip decimals (JSON). Bad input prints
//! one line on stderr and exits with code 2.
//!
//! Every plant goes through [`run_plant`] with its linear model ([`Mechanical`]): the one-joint
//! scenarios print the one-joint layout (`theta_rad`, `K: [k1, k2]`, JSON of
//! [`control::theory::Prediction`]), an N-joint plant (`--mechanical`) per-joint columns
//! (`theta_rad_1`, …), matrices as lists of rows and JSON of
//! [`control::theory::JointsPrediction`].
//!
//! `--scenario leg` is the two-link leg of [`control::leg`] (default geometry, or
//! `--leg-geometry`), with the leg's default weights and fixed gain
//! ([`control::leg::LegGeometry::law_params`]). Only `theory` offers it: `sim_node` and
//! `controller_node` run one joint, so the leg is not one of the stack's [`ScenarioKind`]s.
#![forbid(unsafe_code)]

#[path = "theory/leg.rs"]
mod leg;
#[path = "theory/print.rs"]
mod print;

use std::io::{Read, Write};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand, ValueEnum};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use control::joints::Joints;
use control::law::{JointsParams, Law};
use control::lqr::dlqr;
use control::mechanical::Mechanical;
use control::model::{
    zoh, DesignModel, Plant, ScenarioKind, DEFAULT_PERIOD_S, STANDARD_GRAVITY_M_S2,
};
use control::theory::{predict_joints, JointsPredictionSpec, Pole, Prediction};
use leg::leg_params;
use print::{csv, g, table};

#[derive(Parser, Debug)]
#[command(
    name = "theory",
    version,
    about = "Discrete theory for the ankle / falling-body scenarios or an N-joint plant: A_d, B_d, K, poles and the predicted impulse response",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Sub>,
    #[command(flatten)]
    predict: PredictArgs,
}

#[derive(Subcommand, Debug)]
enum Sub {
    /// Solve dlqr for JSON {"a": [[..]], "b": [[..]], "q": [[..]], "r": [[..]] | number, "n": [[..]] | null}; print K, S, eigenvalues as JSON.
    Dlqr(JsonArg),
    /// ZOH-discretise JSON {"a": [[..]], "b": [[..]], "h": number}; print {"a_d", "b_d"} as JSON.
    Zoh(JsonArg),
}

#[derive(Args, Debug)]
struct JsonArg {
    /// The JSON document; read from stdin when absent or "-".
    #[arg(long)]
    json: Option<String>,
}

#[derive(Copy, Clone, Debug, ValueEnum, PartialEq, Eq)]
enum Format {
    Table,
    Csv,
    Json,
}

#[derive(Args, Debug)]
struct PredictArgs {
    /// Plant: ankle (inverted pendulum), falling_body (double integrator) or leg (the two-link
    /// leg, theory only: the nodes run one joint). The leg: x = [θ_ankle, θ_hip, θ̇_ankle, θ̇_hip]
    /// (θ_hip relative to the lower link), u = [τ_ankle, τ_hip]; defaults Q = diag(1,1,0,0),
    /// R = I₂, and for --law gains K with rows (130, 37, 35, 11) and (40, 35, 12, 6); --gravity applies; one
    /// --impulse value T is a torque T on the top link (joint forces [T, T]).
    #[arg(long, value_enum, default_value = "ankle")]
    scenario: ScenarioKind,
    /// The leg's geometry for --scenario leg, JSON {"lower": {..}, "upper": {..}}, each
    /// {"length_m", "mass_kg", "width_m", "com_m"?, "inertia_kgm2"?}; default lower 0.5 m 4 kg,
    /// upper 0.5 m 8 kg, 0.05 m wide, uniform.
    #[arg(long)]
    leg_geometry: Option<String>,
    /// An N-joint plant instead of --scenario: JSON {"name": "..", "mass": [[..]],
    /// "gravity_stiffness": [[..]], "damping": [[..]] | null} (M q̈ = G q − D q̇ + τ, N×N each).
    #[arg(long, conflicts_with = "scenario")]
    mechanical: Option<String>,
    /// Control law: lqr | gains | servo | open_loop.
    #[arg(long, default_value = "lqr")]
    law: Law,
    /// The map lqr designs on and the prediction uses: zoh, or ode (--design-substeps steps of
    /// semi-implicit Euler per period, as the simulator integrates).
    #[arg(long, value_enum, default_value = "zoh")]
    design_model: DesignModel,
    /// Semi-implicit Euler steps per period for --design-model ode (the sim's substeps).
    #[arg(long, default_value_t = 1)]
    design_substeps: u32,
    /// LQR Q (2N×2N): 2N numbers (diagonal) or 4N² (row-major). One joint: "q11,q22" or
    /// "q11,q12,q21,q22"; default diag(1, 0) (CᵀC), for N joints diag(1…1, 0…0).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    q: Option<Vec<f64>>,
    /// LQR R (N×N, > 0): N numbers (diagonal) or N² (row-major). Default 1 (identity).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    r: Option<Vec<f64>>,
    /// Fixed gain K for --law gains, N×2N row-major: "k1,k2" for one joint (u = −k1·θ − k2·θ̇).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    k: Option<Vec<f64>>,
    /// Servo gain s (1/s) per joint (one value: every joint): v = s·(target − θ); needs 0 < s·h < 2.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    s: Option<Vec<f64>>,
    /// Servo motor max torque (N·m) per joint (one value: every joint).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    servo_max_torque_nm: Option<Vec<f64>>,
    /// Accept a servo gain outside 0 < s·h < 2.
    #[arg(long)]
    allow_unstable: bool,
    /// Target angle (rad) per joint (one value: every joint).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0",
        allow_hyphen_values = true
    )]
    target_rad: Vec<f64>,
    /// Symmetric torque limit (N·m) per joint (one value: every joint) for the torque laws.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    torque_limit_nm: Option<Vec<f64>>,
    /// Ankle mass (kg).
    #[arg(long, allow_hyphen_values = true)]
    mass_kg: Option<f64>,
    /// Ankle length (m).
    #[arg(long, allow_hyphen_values = true)]
    length_m: Option<f64>,
    /// Gravity (m/s²).
    #[arg(long, allow_hyphen_values = true)]
    gravity: Option<f64>,
    /// Falling-body input gain b (θ̈ = b·u).
    #[arg(long, allow_hyphen_values = true)]
    b: Option<f64>,
    /// The paper's normalised model: m = l = g = 1 (ankle) or b = 1 (falling body).
    #[arg(long)]
    normalised: bool,
    /// Control period h (s).
    #[arg(long, default_value_t = DEFAULT_PERIOD_S, allow_hyphen_values = true)]
    period_s: f64,
    /// Impulse torque (N·m) per joint applied during tick 0 on top of the law (one value: every
    /// joint, which for a chain with relative angles is a torque on the last link).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "1",
        allow_hyphen_values = true
    )]
    impulse: Vec<f64>,
    /// Initial angle (rad) per joint (one value: every joint).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0",
        allow_hyphen_values = true
    )]
    theta0: Vec<f64>,
    /// Duration (s).
    #[arg(long, default_value_t = 3.0, allow_hyphen_values = true)]
    seconds: f64,
    /// Ticks of delay between a state and the command answering it (0 or 1 for the stack).
    #[arg(long, default_value_t = 0)]
    delay_ticks: usize,
    /// Output format.
    #[arg(long, value_enum, default_value = "table")]
    format: Format,
}

fn fail(msg: impl std::fmt::Display) -> ExitCode {
    let line = msg.to_string().replace('\n', " ");
    eprintln!("theory: error: {line}");
    ExitCode::from(2)
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                let _ = e.print();
                return ExitCode::SUCCESS;
            }
            let rendered = e.render().to_string();
            let first = rendered.lines().next().unwrap_or("invalid arguments");
            let first = first.trim_start_matches("error: ");
            return fail(first);
        }
    };
    let result = match cli.command {
        Some(Sub::Dlqr(j)) => read_json(&j).and_then(|s| run_dlqr(&s)),
        Some(Sub::Zoh(j)) => read_json(&j).and_then(|s| run_zoh(&s)),
        None => run_predict(&cli.predict),
    };
    match result {
        Ok(out) => {
            let mut stdout = std::io::stdout().lock();
            if stdout
                .write_all(out.as_bytes())
                .and_then(|_| stdout.flush())
                .is_err()
            {
                return ExitCode::from(1);
            }
            ExitCode::SUCCESS
        }
        Err(e) => fail(e),
    }
}

fn read_json(j: &JsonArg) -> Result<String, String> {
    match j.json.as_deref() {
        Some(s) if s != "-" => Ok(s.to_string()),
        _ => {
            let mut s = String::new();
            std::io::stdin()
                .read_to_string(&mut s)
                .map_err(|e| format!("reading stdin: {e}"))?;
            Ok(s)
        }
    }
}

/// A matrix in JSON: a number (1×1), a flat list (a column) or a list of rows.
#[derive(Deserialize)]
#[serde(untagged)]
enum MatIn {
    Scalar(f64),
    Column(Vec<f64>),
    Rows(Vec<Vec<f64>>),
}

fn to_matrix(m: &MatIn, name: &str) -> Result<DMatrix<f64>, String> {
    match m {
        MatIn::Scalar(x) => Ok(DMatrix::from_element(1, 1, *x)),
        MatIn::Column(v) => Ok(DMatrix::from_column_slice(v.len(), 1, v)),
        MatIn::Rows(rows) => {
            let r = rows.len();
            let c = rows.first().map_or(0, Vec::len);
            if rows.iter().any(|row| row.len() != c) {
                return Err(format!("{name}: rows of different lengths"));
            }
            Ok(DMatrix::from_fn(r, c, |i, j| rows[i][j]))
        }
    }
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DlqrIn {
    a: MatIn,
    b: MatIn,
    q: MatIn,
    r: MatIn,
    #[serde(default)]
    n: Option<MatIn>,
}

#[derive(Serialize)]
struct DlqrOut {
    k: Vec<Vec<f64>>,
    s: Vec<Vec<f64>>,
    eigenvalues: Vec<Pole>,
    method: control::lqr::Method,
    iterations: usize,
    residual: f64,
}

fn run_dlqr(text: &str) -> Result<String, String> {
    let inp: DlqrIn = serde_json::from_str(text).map_err(|e| format!("dlqr JSON: {e}"))?;
    let a = to_matrix(&inp.a, "a")?;
    let b = to_matrix(&inp.b, "b")?;
    let q = to_matrix(&inp.q, "q")?;
    let r = to_matrix(&inp.r, "r")?;
    let n = inp.n.as_ref().map(|n| to_matrix(n, "n")).transpose()?;
    let sol = dlqr(&a, &b, &q, &r, n.as_ref()).map_err(|e| e.to_string())?;
    let out = DlqrOut {
        k: rows(&sol.k),
        s: rows(&sol.s),
        eigenvalues: sol
            .closed_loop_eigenvalues
            .iter()
            .map(|&z| z.into())
            .collect(),
        method: sol.method,
        iterations: sol.iterations,
        residual: sol.residual,
    };
    Ok(serde_json::to_string(&out).map_err(|e| e.to_string())? + "\n")
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ZohIn {
    a: MatIn,
    b: MatIn,
    h: f64,
}

fn run_zoh(text: &str) -> Result<String, String> {
    let inp: ZohIn = serde_json::from_str(text).map_err(|e| format!("zoh JSON: {e}"))?;
    let a = to_matrix(&inp.a, "a")?;
    let b = to_matrix(&inp.b, "b")?;
    let (ad, bd) = zoh(&a, &b, inp.h).map_err(|e| e.to_string())?;
    let out = serde_json::json!({ "a_d": rows(&ad), "b_d": rows(&bd) });
    Ok(out.to_string() + "\n")
}

/// The one-joint plant of the scenario flags.
fn scenario_plant(a: &PredictArgs, kind: ScenarioKind) -> Result<Plant, String> {
    let plant = match kind {
        ScenarioKind::Ankle => {
            if a.b.is_some() {
                return Err("--b applies to --scenario falling_body only".into());
            }
            if a.normalised && (a.mass_kg.is_some() || a.length_m.is_some() || a.gravity.is_some())
            {
                return Err(
                    "--normalised cannot be combined with --mass-kg/--length-m/--gravity".into(),
                );
            }
            let dflt = if a.normalised {
                1.0
            } else {
                STANDARD_GRAVITY_M_S2
            };
            Plant::Ankle {
                mass_kg: a.mass_kg.unwrap_or(1.0),
                length_m: a.length_m.unwrap_or(1.0),
                gravity_m_s2: a.gravity.unwrap_or(dflt),
            }
        }
        ScenarioKind::FallingBody => {
            if a.mass_kg.is_some() || a.length_m.is_some() || a.gravity.is_some() {
                return Err("--mass-kg/--length-m/--gravity apply to --scenario ankle only".into());
            }
            if a.normalised && a.b.is_some() {
                return Err("--normalised cannot be combined with --b".into());
            }
            Plant::FallingBody {
                b: a.b.unwrap_or(1.0),
            }
        }
        ScenarioKind::Leg => return Err("the leg is not a one-joint plant".into()),
    };
    plant.validate().map_err(|e| e.to_string())?;
    Ok(plant)
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MechanicalIn {
    #[serde(default)]
    name: Option<String>,
    mass: MatIn,
    gravity_stiffness: MatIn,
    #[serde(default)]
    damping: Option<MatIn>,
}

/// The N-joint plant of `--mechanical`.
fn mechanical_plant(text: &str) -> Result<Mechanical, String> {
    let inp: MechanicalIn =
        serde_json::from_str(text).map_err(|e| format!("--mechanical JSON: {e}"))?;
    let m = to_matrix(&inp.mass, "mass")?;
    let g = to_matrix(&inp.gravity_stiffness, "gravity_stiffness")?;
    let d = inp
        .damping
        .as_ref()
        .map(|d| to_matrix(d, "damping"))
        .transpose()?;
    let name = inp.name.unwrap_or_else(|| "mechanical".into());
    Mechanical::from_mass(name, &m, &g, d.as_ref()).map_err(|e| e.to_string())
}

/// `v` as one value per joint: one number for every joint, or `n` of them.
fn per_joint(flag: &str, v: &[f64], n: usize) -> Result<Joints, String> {
    match v {
        [x] => Joints::filled(n, *x).map_err(|e| e.to_string()),
        _ if v.len() == n => Joints::new(v).map_err(|e| e.to_string()),
        _ => Err(format!(
            "--{flag} takes 1 or {n} numbers (one per joint), got {}",
            v.len()
        )),
    }
}

/// A square `n×n` matrix from `n` numbers (diagonal) or `n²` (row-major).
fn square(flag: &str, v: &[f64], n: usize) -> Result<DMatrix<f64>, String> {
    if v.len() == n {
        Ok(DMatrix::from_diagonal(
            &nalgebra::DVector::from_column_slice(v),
        ))
    } else if v.len() == n * n {
        Ok(DMatrix::from_row_slice(n, n, v))
    } else {
        Err(format!(
            "--{flag} takes {n} (diagonal) or {} (row-major) numbers, got {}",
            n * n,
            v.len()
        ))
    }
}

/// The law parameters of the flags for a plant whose defaults are `base` (N joints).
fn law_params(a: &PredictArgs, mut p: JointsParams) -> Result<JointsParams, String> {
    let n = p.joints();
    p.period_s = a.period_s;
    p.design_model = a.design_model;
    p.design_substeps = a.design_substeps;
    p.allow_unstable = a.allow_unstable;
    p.target_rad = per_joint("target-rad", &a.target_rad, n)?;
    if let Some(l) = &a.torque_limit_nm {
        p.torque_limit_nm = Some(per_joint("torque-limit-nm", l, n)?);
    }
    if let Some(q) = &a.q {
        p.q = square("q", q, 2 * n)?;
    }
    if let Some(r) = &a.r {
        p.r = square("r", r, n)?;
    }
    if let Some(k) = &a.k {
        if k.len() != 2 * n * n {
            let shape = if n == 1 {
                String::new()
            } else {
                format!(" ({n}x{} row-major)", 2 * n)
            };
            return Err(format!(
                "--k takes {} numbers{shape}, got {}",
                2 * n * n,
                k.len()
            ));
        }
        p.k = DMatrix::from_row_slice(n, 2 * n, k);
    }
    if let Some(s) = &a.s {
        p.s_per_s = per_joint("s", s, n)?;
    }
    if let Some(t) = &a.servo_max_torque_nm {
        p.servo_max_torque_nm = per_joint("servo-max-torque-nm", t, n)?;
    }
    Ok(p)
}

fn run_predict(a: &PredictArgs) -> Result<String, String> {
    match &a.mechanical {
        Some(json) => {
            for (set, flag) in [
                (a.mass_kg.is_some(), "--mass-kg"),
                (a.length_m.is_some(), "--length-m"),
                (a.gravity.is_some(), "--gravity"),
                (a.b.is_some(), "--b"),
                (a.normalised, "--normalised"),
                (a.leg_geometry.is_some(), "--leg-geometry"),
            ] {
                if set {
                    return Err(format!(
                        "{flag} applies to --scenario only, not --mechanical"
                    ));
                }
            }
            let plant = mechanical_plant(json)?;
            let text = format!("{} ({} joints)", plant.name, plant.joints());
            run_plant(a, JointsParams::defaults_for(plant), &text, None)
        }
        None if a.scenario == ScenarioKind::Leg => {
            let (params, text) = leg_params(a)?;
            run_plant(a, params, &text, None)
        }
        None => {
            let kind = a.scenario;
            if a.leg_geometry.is_some() {
                return Err("--leg-geometry applies to --scenario leg only".into());
            }
            let plant = scenario_plant(a, kind)?;
            run_plant(
                a,
                control::law::LawParams {
                    plant,
                    ..Default::default()
                }
                .to_joints(),
                &plant_text(&plant),
                Some(plant),
            )
        }
    }
}

/// Predict and print for any plant: `base` carries the plant's linear model and its default law
/// parameters, `plant_text` names it in the header; `one_joint` selects the one-joint JSON layout.
fn run_plant(
    a: &PredictArgs,
    base: JointsParams,
    plant_text: &str,
    one_joint: Option<Plant>,
) -> Result<String, String> {
    let params = law_params(a, base)?;
    let n = params.joints();
    let spec = JointsPredictionSpec {
        law: a.law,
        impulse_nm: per_joint("impulse", &a.impulse, n)?,
        theta0_rad: per_joint("theta0", &a.theta0, n)?,
        params,
        seconds: a.seconds,
        delay_ticks: a.delay_ticks,
    };
    let pred = predict_joints(&spec).map_err(|e| e.to_string())?;
    Ok(match (a.format, one_joint) {
        (Format::Json, Some(plant)) => {
            serde_json::to_string(&Prediction::from_joints(plant, &pred))
                .map_err(|e| e.to_string())?
                + "\n"
        }
        (Format::Json, None) => serde_json::to_string(&pred).map_err(|e| e.to_string())? + "\n",
        (Format::Csv, _) => csv(&pred, plant_text),
        (Format::Table, _) => table(&pred, plant_text),
    })
}

fn plant_text(p: &Plant) -> String {
    match *p {
        Plant::Ankle {
            mass_kg,
            length_m,
            gravity_m_s2,
        } => format!(
            "ankle mass_kg={} length_m={} gravity_m_s2={}",
            g(mass_kg),
            g(length_m),
            g(gravity_m_s2)
        ),
        Plant::FallingBody { b } => format!("falling_body b={}", g(b)),
    }
}

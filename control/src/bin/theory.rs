//! `theory`: print the discrete model, the gain, the closed-loop poles and the predicted per-tick
//! impulse response of a scenario under a law (table, CSV or JSON), plus two small JSON
//! interfaces (`theory dlqr`, `theory zoh`) used by the python-control reference test.
//!
//! Conventions are those of the `control` crate: `x = [θ, θ̇]` (rad, rad/s), torque `u` in N·m,
//! `u = −K·x`. Numbers are printed with 10 significant digits (table, CSV) or as shortest
//! round-trip decimals (JSON). Bad input prints one line on stderr and exits with code 2.
#![forbid(unsafe_code)]

use std::io::{Read, Write};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand, ValueEnum};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use control::law::{Law, LawParams};
use control::lqr::dlqr;
use control::model::{zoh, Plant, ScenarioKind, DEFAULT_PERIOD_S, STANDARD_GRAVITY_M_S2};
use control::theory::{predict, Pole, Prediction, PredictionSpec};

#[derive(Parser, Debug)]
#[command(
    name = "theory",
    version,
    about = "Discrete theory for the ankle / falling-body scenarios: A_d, B_d, K, poles and the predicted impulse response",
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
    /// Plant: the ankle (inverted pendulum) or the falling body (double integrator).
    #[arg(long, value_enum, default_value = "ankle")]
    scenario: ScenarioKind,
    /// Control law: lqr | gains | servo | open_loop.
    #[arg(long, default_value = "lqr")]
    law: Law,
    /// LQR Q: "q11,q22" (diagonal) or "q11,q12,q21,q22" (row-major). Default 1,0 (CᵀC).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    q: Option<Vec<f64>>,
    /// LQR R (> 0).
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    r: f64,
    /// Fixed gain K for --law gains: "k1,k2" (u = −k1·θ − k2·θ̇).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    k: Option<Vec<f64>>,
    /// Servo gain s (1/s): v = s·(target − θ); needs 0 < s·h < 2.
    #[arg(long, allow_hyphen_values = true)]
    s: Option<f64>,
    /// Servo motor max torque (N·m).
    #[arg(long, allow_hyphen_values = true)]
    servo_max_torque_nm: Option<f64>,
    /// Accept a servo gain outside 0 < s·h < 2.
    #[arg(long)]
    allow_unstable: bool,
    /// Target angle (rad).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    target_rad: f64,
    /// Symmetric torque limit (N·m) for the torque laws.
    #[arg(long, allow_hyphen_values = true)]
    torque_limit_nm: Option<f64>,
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
    /// Impulse torque (N·m) applied during tick 0 on top of the law.
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    impulse: f64,
    /// Initial angle (rad).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    theta0: f64,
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

fn build_spec(a: &PredictArgs) -> Result<PredictionSpec, String> {
    let mut params = LawParams {
        period_s: a.period_s,
        r: a.r,
        target_rad: a.target_rad,
        torque_limit_nm: a.torque_limit_nm,
        allow_unstable: a.allow_unstable,
        ..LawParams::default()
    };
    params.plant = match a.scenario {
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
    };
    if let Some(q) = &a.q {
        params.q = match q.as_slice() {
            [d1, d2] => [[*d1, 0.0], [0.0, *d2]],
            [a11, a12, a21, a22] => [[*a11, *a12], [*a21, *a22]],
            _ => {
                return Err(format!(
                    "--q takes 2 (diagonal) or 4 (row-major) numbers, got {}",
                    q.len()
                ))
            }
        };
    }
    if let Some(k) = &a.k {
        params.k = match k.as_slice() {
            [k1, k2] => [*k1, *k2],
            _ => return Err(format!("--k takes 2 numbers, got {}", k.len())),
        };
    }
    if let Some(s) = a.s {
        params.s_per_s = s;
    }
    if let Some(t) = a.servo_max_torque_nm {
        params.servo_max_torque_nm = t;
    }
    Ok(PredictionSpec {
        law: a.law,
        params,
        impulse_nm: a.impulse,
        seconds: a.seconds,
        delay_ticks: a.delay_ticks,
        theta0_rad: a.theta0,
    })
}

fn run_predict(a: &PredictArgs) -> Result<String, String> {
    let spec = build_spec(a)?;
    let pred = predict(&spec).map_err(|e| e.to_string())?;
    Ok(match a.format {
        Format::Json => serde_json::to_string(&pred).map_err(|e| e.to_string())? + "\n",
        Format::Csv => csv(&pred),
        Format::Table => table(&pred),
    })
}

/// `x` with 10 significant digits (fixed for 1e-4 ≤ |x| < 1e10, else scientific).
fn g(x: f64) -> String {
    if x == 0.0 {
        return "0".into();
    }
    if !x.is_finite() {
        return x.to_string();
    }
    let e = x.abs().log10().floor() as i32;
    if (-4..10).contains(&e) {
        let decimals = (9 - e).max(0) as usize;
        format!("{x:.decimals$}")
    } else {
        format!("{x:.9e}")
    }
}

fn opt(x: Option<f64>) -> String {
    x.map_or_else(String::new, g)
}

fn dash(x: Option<f64>) -> String {
    x.map_or_else(|| "-".to_string(), g)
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

fn header_lines(p: &Prediction) -> Vec<String> {
    let mut v = vec![
        format!("scenario: {}", plant_text(&p.plant)),
        format!("law: {}", p.law),
        format!("period_s: {}", g(p.period_s)),
        format!("delay_ticks: {}", p.delay_ticks),
        format!("impulse_nm: {} (tick 0)", g(p.impulse_nm)),
        format!("theta0_rad: {}", g(p.theta0_rad)),
        format!(
            "A_d: [[{}, {}], [{}, {}]]",
            g(p.a_d[0][0]),
            g(p.a_d[0][1]),
            g(p.a_d[1][0]),
            g(p.a_d[1][1])
        ),
        format!("B_d: [{}, {}]", g(p.b_d[0]), g(p.b_d[1])),
    ];
    match (p.k, p.s_per_s) {
        (Some(k), _) => v.push(format!("K: [{}, {}]  (u = -K x)", g(k[0]), g(k[1]))),
        (None, Some(s)) => v.push(format!(
            "servo s_per_s: {}  (s*h = {}, pole 1 - s*h)",
            g(s),
            g(s * p.period_s)
        )),
        _ => {}
    }
    v.push("closed-loop poles (re, im, |lambda|):".into());
    for z in &p.poles {
        v.push(format!("  {}, {}, {}", g(z.re), g(z.im), g(z.abs)));
    }
    v.push(format!(
        "spectral_radius: {} ({})",
        g(p.spectral_radius),
        if p.stable { "stable" } else { "UNSTABLE" }
    ));
    v
}

const COLUMNS: &str = "tick,t_s,theta_rad,velocity_rad_s,torque_nm,impulse_nm,motor_velocity_rad_s";

fn csv(p: &Prediction) -> String {
    let mut out = String::new();
    for l in header_lines(p) {
        out.push_str("# ");
        out.push_str(&l);
        out.push('\n');
    }
    out.push_str(COLUMNS);
    out.push('\n');
    for s in &p.samples {
        out.push_str(&format!(
            "{},{},{},{},{},{},{}\n",
            s.tick,
            g(s.t_s),
            g(s.theta_rad),
            g(s.velocity_rad_s),
            opt(s.torque_nm),
            g(s.impulse_nm),
            opt(s.motor_velocity_rad_s)
        ));
    }
    out
}

fn table(p: &Prediction) -> String {
    let mut out = String::new();
    for l in header_lines(p) {
        out.push_str(&l);
        out.push('\n');
    }
    out.push('\n');
    out.push_str(&format!(
        "{:>6} {:>17} {:>17} {:>17} {:>17} {:>17} {:>17}\n",
        "tick", "t_s", "theta_rad", "velocity_rad_s", "torque_nm", "impulse_nm", "motor_vel_rad_s"
    ));
    for s in &p.samples {
        out.push_str(&format!(
            "{:>6} {:>17} {:>17} {:>17} {:>17} {:>17} {:>17}\n",
            s.tick,
            g(s.t_s),
            g(s.theta_rad),
            g(s.velocity_rad_s),
            dash(s.torque_nm),
            g(s.impulse_nm),
            dash(s.motor_velocity_rad_s)
        ));
    }
    out
}

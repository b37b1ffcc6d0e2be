//! The table and CSV layouts of a prediction (any number of joints; the one-joint layout for
//! one joint).

use control::joints::Joints;
use control::model::DesignModel;
use control::theory::{JointsPrediction, JointsSample};

/// `x` with 10 significant digits (fixed for 1e-4 ≤ |x| < 1e10, else scientific).
pub fn g(x: f64) -> String {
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

/// `[a, b, …]` with [`g`].
fn list(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|&x| g(x)).collect();
    format!("[{}]", items.join(", "))
}

/// A matrix as a list of rows; a single column (`B_d` of one joint) or a single row (`K` of one
/// joint) flat.
fn matrix(m: &[Vec<f64>], flat: bool) -> String {
    if flat && m.iter().all(|r| r.len() == 1) {
        let col: Vec<f64> = m.iter().map(|r| r[0]).collect();
        return list(&col);
    }
    if flat && m.len() == 1 {
        return list(&m[0]);
    }
    let rows: Vec<String> = m.iter().map(|r| list(r)).collect();
    format!("[{}]", rows.join(", "))
}

/// One value per joint: bare for one joint, a list for several.
fn per(j: &Joints) -> String {
    match j.as_slice() {
        [x] => g(*x),
        xs => list(xs),
    }
}

fn header_lines(p: &JointsPrediction, plant_text: &str) -> Vec<String> {
    let mut v = vec![
        format!("scenario: {plant_text}"),
        format!("law: {}", p.law),
        format!("period_s: {}", g(p.period_s)),
    ];
    if p.design_model == DesignModel::Ode {
        v.push(format!(
            "design_model: ode ({} semi-implicit Euler steps per period)",
            p.design_substeps
        ));
    }
    v.extend([
        format!("delay_ticks: {}", p.delay_ticks),
        format!("impulse_nm: {} (tick 0)", per(&p.impulse_nm)),
        format!("theta0_rad: {}", per(&p.theta0_rad)),
        format!("A_d: {}", matrix(&p.a_d, false)),
        format!("B_d: {}", matrix(&p.b_d, true)),
    ]);
    match (&p.k, &p.s_per_s) {
        (Some(k), _) => v.push(format!("K: {}  (u = -K x)", matrix(k, true))),
        (None, Some(s)) => {
            let mut sh = *s;
            for i in 0..sh.len() {
                sh[i] = s[i] * p.period_s;
            }
            v.push(format!(
                "servo s_per_s: {}  (s*h = {}, pole 1 - s*h)",
                per(s),
                per(&sh)
            ))
        }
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

const QUANTITIES: [&str; 5] = [
    "theta_rad",
    "velocity_rad_s",
    "torque_nm",
    "impulse_nm",
    "motor_velocity_rad_s",
];

/// Column names after `tick, t_s`: the quantity for one joint, `quantity_j` (j = 1…N) for N.
fn columns(joints: usize, table: bool) -> Vec<String> {
    let mut out = Vec::new();
    for q in QUANTITIES {
        // The table's header is narrower: the one-joint table has always said motor_vel_rad_s.
        let q = if table && q == "motor_velocity_rad_s" {
            "motor_vel_rad_s"
        } else {
            q
        };
        if joints == 1 {
            out.push(q.to_string());
        } else {
            out.extend((1..=joints).map(|j| format!("{q}_{j}")));
        }
    }
    out
}

/// The cells after `tick, t_s` of a sample, in [`columns`] order; `none` fills a missing value.
fn cells(s: &JointsSample, joints: usize, none: fn(Option<f64>) -> String) -> Vec<String> {
    let mut out = Vec::new();
    out.extend(s.position_rad.as_slice().iter().map(|&x| g(x)));
    out.extend(s.velocity_rad_s.as_slice().iter().map(|&x| g(x)));
    out.extend((0..joints).map(|j| none(s.torque_nm.map(|t| t[j]))));
    out.extend(s.impulse_nm.as_slice().iter().map(|&x| g(x)));
    out.extend((0..joints).map(|j| none(s.motor_velocity_rad_s.map(|v| v[j]))));
    out
}

pub fn csv(p: &JointsPrediction, plant_text: &str) -> String {
    let mut out = String::new();
    for l in header_lines(p, plant_text) {
        out.push_str("# ");
        out.push_str(&l);
        out.push('\n');
    }
    out.push_str("tick,t_s,");
    out.push_str(&columns(p.joints, false).join(","));
    out.push('\n');
    for s in &p.samples {
        out.push_str(&format!("{},{},", s.tick, g(s.t_s)));
        out.push_str(&cells(s, p.joints, opt).join(","));
        out.push('\n');
    }
    out
}

pub fn table(p: &JointsPrediction, plant_text: &str) -> String {
    let mut out = String::new();
    for l in header_lines(p, plant_text) {
        out.push_str(&l);
        out.push('\n');
    }
    out.push('\n');
    out.push_str(&format!("{:>6} {:>17}", "tick", "t_s"));
    for c in columns(p.joints, true) {
        out.push_str(&format!(" {c:>17}"));
    }
    out.push('\n');
    for s in &p.samples {
        out.push_str(&format!("{:>6} {:>17}", s.tick, g(s.t_s)));
        for c in cells(s, p.joints, dash) {
            out.push_str(&format!(" {c:>17}"));
        }
        out.push('\n');
    }
    out
}

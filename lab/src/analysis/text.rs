//! The words of the analysis: the summary `plot` prints, and the labels and gain text the
//! figures share with it (one joint: `θ`, `[k₁, k₂]`; several: `θ_<joint>`, rows of `K`).

use control::model::DesignModel;

use super::{Metrics, Overlay, Trace, LINEAR_LIMIT_RAD};

/// Who held the joint when: `"open_loop 0.000–1.000 s, lqr 1.000–5.000 s"`.
pub fn in_charge_text(trace: &Trace) -> String {
    trace
        .in_charge
        .iter()
        .map(|s| format!("{} {:.3}–{:.3} s", s.name, s.from_s, s.to_s))
        .collect::<Vec<_>>()
        .join(", ")
}

/// `θ` for one joint, `θ_<name>` for several (labels in summaries and figures).
pub fn theta_label(trace: &Trace, joint: usize) -> String {
    if trace.joints.len() == 1 {
        "θ".to_string()
    } else {
        format!("θ_{}", trace.joints.get(joint).map_or("?", String::as_str))
    }
}

/// A gain `K` for a summary: `[k₁, k₂]` for one joint, `[[…], […]]` for several (3 decimals).
pub fn gain_text(k: &[Vec<f64>]) -> String {
    let row = |r: &Vec<f64>| {
        format!(
            "[{}]",
            r.iter()
                .map(|x| format!("{x:.3}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    match k {
        [one] => row(one),
        rows => format!("[{}]", rows.iter().map(row).collect::<Vec<_>>().join(", ")),
    }
}

/// The readable text summary `plot` prints; `m` holds the metrics of each joint, in order.
pub fn summary(trace: &Trace, m: &[Metrics], ov: &[Overlay], notes: &[String]) -> String {
    let mut s = String::new();
    let t0 = trace.samples.first().map_or(0.0, |x| x.t_s);
    let t1 = trace.samples.last().map_or(0.0, |x| x.t_s);
    let joints = match trace.joints.as_slice() {
        [one] => format!("joint '{one}'"),
        many => format!(
            "joints {}",
            many.iter()
                .map(|j| format!("'{j}'"))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let robot = trace
        .robot
        .as_deref()
        .map_or(String::new(), |ns| format!(", robot {ns}"));
    s.push_str(&format!(
        "{}{robot}: {joints}, {} samples, t = {:.3}–{:.3} s at {:.1} Hz\n",
        trace.source,
        trace.samples.len(),
        t0,
        t1,
        1.0 / trace.period_s
    ));
    if trace.impulses.is_empty() {
        s.push_str("  impulse:      none\n");
    }
    for i in &trace.impulses {
        let who = trace.in_charge_at(i.t_s).map_or("?", |x| x.name.as_str());
        s.push_str(&format!(
            "  impulse:      {:+.3} N·m for one tick at t = {:.3} s ({who} in charge){}\n",
            i.torque_nm,
            i.t_s,
            if trace.impulses_inferred {
                ", inferred from the trace"
            } else {
                ""
            }
        ));
    }
    let several = trace.joints.len() > 1;
    for (j, m) in m.iter().enumerate() {
        // Pad the label so the values line up with the one-joint layout.
        let th = theta_label(trace, j);
        let lead = |what: &str| {
            let label = format!("{what}:");
            if label.chars().count() < 14 {
                format!("  {label:<14}")
            } else {
                format!("  {label} ")
            }
        };
        let who_peak = trace
            .in_charge_at(m.peak_t_s)
            .map_or("?", |x| x.name.as_str());
        s.push_str(&format!(
            "{}{:.4} rad ({:.2}°) at t = {:.3} s, {} in charge\n",
            lead(&format!("peak |{th}|")),
            m.peak_abs_theta_rad,
            m.peak_abs_theta_rad.to_degrees(),
            m.peak_t_s,
            who_peak
        ));
        let settled = if several {
            format!("settled {}", trace.joints[j])
        } else {
            "settled".to_string()
        };
        match m.settle_time_s {
            Some(ts) => {
                let at = trace.start_s() + ts;
                let who = trace.in_charge_at(at).map_or("?", |x| x.name.as_str());
                s.push_str(&format!(
                    "{}|{th}| < {} rad from t = {:.3} s ({:.3} s after the impulse), {} in charge\n",
                    lead(&settled),
                    m.settle_rad,
                    at,
                    ts,
                    who
                ));
            }
            None => s.push_str(&format!(
                "{}no — |{th}| = {:.4} rad at the end (threshold {} rad)\n",
                lead(&settled),
                m.final_abs_theta_rad,
                m.settle_rad
            )),
        }
    }
    let stable = m.iter().all(|m| m.stable);
    s.push_str(&format!(
        "  stable:       {}\n",
        if stable { "yes" } else { "no" }
    ));
    s.push_str(&format!("  in charge:    {}\n", in_charge_text(trace)));
    if let Some(d) = &trace.diverged {
        s.push_str(&format!("  diverged:     {d}\n"));
    }
    for o in ov {
        let k = o
            .prediction
            .k
            .as_ref()
            .map_or(String::new(), |k| format!(", K = {}", gain_text(k)));
        let design = match o.prediction.design_model {
            DesignModel::Zoh => String::new(),
            DesignModel::Ode => format!(
                ", design model ode ({} step{})",
                o.prediction.design_substeps,
                if o.prediction.design_substeps == 1 {
                    ""
                } else {
                    "s"
                }
            ),
        };
        let devs: Vec<String> = o
            .deviation
            .iter()
            .enumerate()
            .map(|(j, d)| {
                let who = if several {
                    format!("{} ", trace.joints[j])
                } else {
                    String::new()
                };
                format!(
                    "{who}RMS {:.3e} rad, peak {:.3e} rad at t = {:.3} s",
                    d.rms_rad, d.peak_rad, d.peak_t_s
                )
            })
            .collect();
        s.push_str(&format!(
            "  theory:       {} ({}{}{}, |λ|max = {:.4}) {:.3}–{:.3} s: ODE − theory {}\n",
            o.name,
            o.law,
            k,
            design,
            o.prediction.spectral_radius,
            o.from_s,
            o.compared_to_s,
            devs.join("; ")
        ));
        if o.compared_to_s < o.to_s - 1e-9 {
            s.push_str(&format!(
                "                (compared until t = {:.3} s, where the theory leaves |θ| <= {LINEAR_LIMIT_RAD} rad)\n",
                o.compared_to_s
            ));
        }
        if !several && (trace.impulse_gain[0] - 1.0).abs() > 1e-12 {
            s.push_str(&format!(
                "                (impulse scaled by {:.4} in the theory: an external torque on the leg, not the hip pair)\n",
                trace.impulse_gain[0]
            ));
        }
        let moving: Vec<String> = o
            .omega0_rad_s
            .as_slice()
            .iter()
            .enumerate()
            .filter(|(_, w)| w.abs() > 1e-6)
            .map(|(j, w)| {
                let rate = if several {
                    format!("θ̇_{}", trace.joints[j])
                } else {
                    "θ̇".to_string()
                };
                format!("{rate} = {w:.4} rad/s")
            })
            .collect();
        if !moving.is_empty() {
            s.push_str(&format!(
                "                ({} at the window start; the prediction assumes 0)\n",
                moving.join(", ")
            ));
        }
    }
    for n in notes {
        s.push_str(&format!("  note:         {n}\n"));
    }
    s
}

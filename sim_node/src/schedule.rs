//! `--impulse-at T:TORQUE[,T:TORQUE...]`: impulses scheduled in sim time,
//! applied as a torque about the joint axis (N·m) for the tick that starts at
//! sim time T (the first tick whose start time is ≥ T − half a period, so
//! T = 1.0 at 30 Hz means tick 30).

/// One scheduled impulse.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScheduledImpulse {
    pub at_s: f64,
    pub torque_nm: f64,
}

/// Parse `T:TORQUE[,T:TORQUE...]`. Errors name the offending item.
pub fn parse_impulses(spec: &str) -> Result<Vec<ScheduledImpulse>, String> {
    let mut out = Vec::new();
    for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (t, tau) = item
            .split_once(':')
            .ok_or_else(|| format!("impulse '{item}' is not T:TORQUE"))?;
        let at_s: f64 = t
            .trim()
            .parse()
            .map_err(|_| format!("impulse '{item}': time '{t}' is not a number"))?;
        let torque_nm: f64 = tau
            .trim()
            .parse()
            .map_err(|_| format!("impulse '{item}': torque '{tau}' is not a number"))?;
        if !at_s.is_finite() || at_s < 0.0 {
            return Err(format!("impulse '{item}': time must be finite and >= 0"));
        }
        if !torque_nm.is_finite() {
            return Err(format!("impulse '{item}': torque must be finite"));
        }
        out.push(ScheduledImpulse { at_s, torque_nm });
    }
    out.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
    Ok(out)
}

/// The tick index at which an impulse scheduled at `at_s` is applied.
pub fn tick_of(at_s: f64, period_s: f64) -> u64 {
    (at_s / period_s).round().max(0.0) as u64
}

/// Sum of the scheduled torques for tick `k` (several may share a tick).
pub fn torque_at_tick(schedule: &[ScheduledImpulse], k: u64, period_s: f64) -> f64 {
    schedule
        .iter()
        .filter(|i| tick_of(i.at_s, period_s) == k)
        .map(|i| i.torque_nm)
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_sorts() {
        let s = parse_impulses("2:-0.5, 0.5:1").unwrap();
        assert_eq!(
            s,
            vec![
                ScheduledImpulse {
                    at_s: 0.5,
                    torque_nm: 1.0
                },
                ScheduledImpulse {
                    at_s: 2.0,
                    torque_nm: -0.5
                }
            ]
        );
        assert!(parse_impulses("").unwrap().is_empty());
    }

    #[test]
    fn rejects_garbage_with_the_item_named() {
        for bad in ["1", "a:1", "1:b", "-1:1", "1:nan", "inf:1"] {
            let e = parse_impulses(bad).unwrap_err();
            assert!(e.contains(bad.split(',').next().unwrap()), "{bad}: {e}");
        }
    }

    #[test]
    fn tick_mapping_at_30_hz() {
        let h = 1.0 / 30.0;
        assert_eq!(tick_of(1.0, h), 30);
        assert_eq!(tick_of(0.0, h), 0);
        let s = parse_impulses("1:0.5,1.0:0.25").unwrap();
        assert_eq!(torque_at_tick(&s, 30, h), 0.75);
        assert_eq!(torque_at_tick(&s, 31, h), 0.0);
    }
}

//! `--impulse-at T:TORQUE[,T:TORQUE...]`: impulses scheduled in sim time,
//! applied as a torque about the joint axis (N·m) for the one tick `round(T / h)`
//! (the tick whose start time is nearest to T, so T = 1.0 at 30 Hz means tick 30).

/// One scheduled impulse.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ScheduledImpulse {
    /// Sim time (s), ≥ 0.
    pub at_s: f64,
    /// Torque about the joint axis (N·m), held for that one tick.
    pub torque_nm: f64,
}

/// An `--impulse-at` item that cannot be scheduled; each names the item.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ScheduleError {
    /// No `:` between time and torque.
    #[error("impulse '{0}' is not T:TORQUE")]
    Syntax(String),
    /// The time is not a number.
    #[error("impulse '{item}': time '{time}' is not a number")]
    Time {
        /// The whole item.
        item: String,
        /// Its time part.
        time: String,
    },
    /// The torque is not a number.
    #[error("impulse '{item}': torque '{torque}' is not a number")]
    Torque {
        /// The whole item.
        item: String,
        /// Its torque part.
        torque: String,
    },
    /// Negative or infinite time.
    #[error("impulse '{0}': time must be finite and >= 0")]
    TimeRange(String),
    /// NaN or infinite torque.
    #[error("impulse '{0}': torque must be finite")]
    TorqueRange(String),
}

/// The sim's configuration errors carry their reason as text.
impl From<ScheduleError> for String {
    fn from(e: ScheduleError) -> Self {
        e.to_string()
    }
}

/// Parse `T:TORQUE[,T:TORQUE...]` (empty items are skipped); sorted by time.
pub fn parse_impulses(spec: &str) -> Result<Vec<ScheduledImpulse>, ScheduleError> {
    let mut out = Vec::new();
    for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (t, tau) = item
            .split_once(':')
            .ok_or_else(|| ScheduleError::Syntax(item.to_owned()))?;
        let at_s: f64 = t.trim().parse().map_err(|_| ScheduleError::Time {
            item: item.to_owned(),
            time: t.to_owned(),
        })?;
        let torque_nm: f64 = tau.trim().parse().map_err(|_| ScheduleError::Torque {
            item: item.to_owned(),
            torque: tau.to_owned(),
        })?;
        if !at_s.is_finite() || at_s < 0.0 {
            return Err(ScheduleError::TimeRange(item.to_owned()));
        }
        if !torque_nm.is_finite() {
            return Err(ScheduleError::TorqueRange(item.to_owned()));
        }
        out.push(ScheduledImpulse { at_s, torque_nm });
    }
    sort(&mut out);
    Ok(out)
}

/// Sort a schedule by time (stable: impulses at the same time keep their order).
pub fn sort(schedule: &mut [ScheduledImpulse]) {
    schedule.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
}

/// The tick index `round(t / h)` (≥ 0) at which something scheduled at sim
/// time `t_s` happens: impulses, and the in-process runner's switches.
pub fn tick_of(t_s: f64, period_s: f64) -> u64 {
    (t_s / period_s).round().max(0.0) as u64
}

/// Sum of the scheduled torques for tick `k` (several may share a tick), N·m.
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
        type Is = fn(&ScheduleError) -> bool;
        let cases: [(&str, Is); 6] = [
            ("1", |e| matches!(e, ScheduleError::Syntax(_))),
            ("a:1", |e| matches!(e, ScheduleError::Time { .. })),
            ("1:b", |e| matches!(e, ScheduleError::Torque { .. })),
            ("-1:1", |e| matches!(e, ScheduleError::TimeRange(_))),
            ("1:nan", |e| matches!(e, ScheduleError::TorqueRange(_))),
            ("inf:1", |e| matches!(e, ScheduleError::TimeRange(_))),
        ];
        for (bad, kind) in cases {
            let e = parse_impulses(&format!("0:1, {bad}")).unwrap_err();
            assert!(kind(&e), "{bad}: {e:?}");
            assert!(e.to_string().contains(&format!("'{bad}'")), "{bad}: {e}");
        }
    }

    #[test]
    fn tick_mapping_at_30_hz() {
        let h = 1.0 / 30.0;
        assert_eq!(tick_of(1.0, h), 30);
        assert_eq!(tick_of(0.0, h), 0);
        assert_eq!(tick_of(0.1, h), 3);
        let s = parse_impulses("1:0.5,1.0:0.25").unwrap();
        assert_eq!(torque_at_tick(&s, 30, h), 0.75);
        assert_eq!(torque_at_tick(&s, 31, h), 0.0);
    }
}

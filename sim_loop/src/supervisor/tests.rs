//! Unit tests of `supervisor`, beside it (`supervisor.rs` declares `mod tests;`).

use super::*;

fn torque(t: f64) -> JointsCommand {
    JointsCommand::Torque {
        torque_nm: Joints::one(t),
    }
}

fn rate(omega_rad_s: f64) -> Joints {
    Joints::one(omega_rad_s)
}

fn sup(active: &str) -> (Supervisor, Arc<SwitchGate>) {
    let gate = SwitchGate::new(30);
    (
        Supervisor::new(WatchdogConfig::default(), Arc::clone(&gate), active),
        gate,
    )
}

/// `lqr` active, `failover` set, both controllers heard in tick 0.
fn both_heard_with_failover(failover: &str) -> (Supervisor, Arc<SwitchGate>) {
    let gate = SwitchGate::new(30);
    let cfg = WatchdogConfig {
        failover: Some(failover.into()),
        ..WatchdogConfig::default()
    };
    let mut s = Supervisor::new(cfg, Arc::clone(&gate), "lqr");
    s.begin_tick(0);
    s.offer("lqr", 0, torque(1.0));
    s.offer("gains", 0, torque(2.0));
    s.decide(&rate(0.0));
    (s, gate)
}

#[test]
fn only_the_active_controllers_stamp_matched_command_is_applied() {
    let (mut s, _g) = sup("lqr");
    s.begin_tick(100);
    assert_eq!(s.offer("gains", 100, torque(5.0)), Offer::Standby);
    assert_eq!(s.offer("lqr", 99, torque(7.0)), Offer::WrongStamp);
    assert!(!s.has_command());
    assert_eq!(s.offer("lqr", 100, torque(1.0)), Offer::Accepted);
    assert_eq!(s.offer("lqr", 100, torque(2.0)), Offer::Duplicate);
    let d = s.decide(&rate(0.0));
    assert_eq!(d.actuation, torque(1.0));
    assert_eq!(d.source, Source::Active);
    assert_eq!(d.watchdog, WatchdogState::Ok);
}

#[test]
fn stale_holds_then_lost_applies_fallback_then_recovers() {
    let (mut s, _g) = sup("lqr");
    s.begin_tick(0);
    s.offer("lqr", 0, torque(3.0));
    assert_eq!(s.decide(&rate(0.0)).source, Source::Active);
    for k in 1..=2 {
        s.begin_tick(k);
        let d = s.decide(&rate(0.0));
        assert_eq!(d.source, Source::Held, "tick {k}");
        assert_eq!(d.actuation, torque(3.0));
        assert_eq!(d.watchdog, WatchdogState::Stale(k as u32));
    }
    s.begin_tick(3);
    let d = s.decide(&rate(2.0));
    assert_eq!(d.source, Source::Fallback);
    assert!(d.became_lost);
    assert_eq!(d.watchdog, WatchdogState::Lost);
    assert_eq!(d.actuation, torque(0.0));
    s.begin_tick(4);
    assert!(!s.decide(&rate(0.0)).became_lost, "lost is reported once");
    s.begin_tick(5);
    s.offer("lqr", 5, torque(-1.0));
    let d = s.decide(&rate(0.0));
    assert!(d.recovered);
    assert_eq!(d.actuation, torque(-1.0));
}

#[test]
fn a_command_after_the_decision_is_late_not_applied() {
    let (mut s, _g) = sup("lqr");
    s.begin_tick(7);
    assert_eq!(s.decide(&rate(0.0)).source, Source::Fallback);
    assert_eq!(s.offer("lqr", 7, torque(1.0)), Offer::Late);
    assert!(!s.has_command());
    s.begin_tick(8);
    assert_eq!(s.offer("lqr", 8, torque(1.0)), Offer::Accepted);
}

#[test]
fn damp_fallback_opposes_velocity() {
    let f = Fallback::parse("damp", 2.0).unwrap();
    assert_eq!(f.actuation(&rate(1.5)), torque(-3.0));
    // Per joint, on every joint.
    let two = Joints::new(&[1.5, -0.5]).unwrap();
    assert_eq!(
        f.actuation(&two),
        JointsCommand::Torque {
            torque_nm: Joints::new(&[-3.0, 1.0]).unwrap()
        }
    );
    assert_eq!(
        Fallback::Zero.actuation(&two),
        JointsCommand::Torque {
            torque_nm: Joints::new(&[0.0, 0.0]).unwrap()
        }
    );
    assert_eq!(
        Fallback::parse("brake", 1.0),
        Err(FallbackError::Unknown("brake".into()))
    );
    assert!(matches!(
        Fallback::parse("damp", f64::NAN),
        Err(FallbackError::Damping(g)) if g.is_nan()
    ));
    assert_eq!(Fallback::parse("zero", f64::NAN), Ok(Fallback::Zero));
    assert_eq!(f.name(), "damp");
}

#[test]
fn switch_flips_at_the_tick_boundary_and_rejects_unknown_names() {
    let (mut s, g) = sup("lqr");
    s.begin_tick(0);
    s.offer("lqr", 0, torque(1.0));
    s.offer("gains", 0, torque(2.0));
    s.decide(&rate(0.0));
    let err = g.request("nope").unwrap_err();
    assert!(
        matches!(&err, SwitchError::NotHeard { name, heard } if name == "nope" && heard == &["gains", "lqr"]),
        "{err}"
    );
    assert!(err.to_string().contains("heard: [gains, lqr]"), "{err}");
    g.request("gains").unwrap();
    // Until the boundary the old controller is still in charge.
    assert_eq!(s.active(), "lqr");
    let ev = s.begin_tick(1).unwrap();
    assert_eq!(ev.from, "lqr");
    assert_eq!(ev.to, "gains");
    assert_eq!(s.offer("lqr", 1, torque(1.0)), Offer::Standby);
    assert_eq!(s.offer("gains", 1, torque(2.5)), Offer::Accepted);
    assert_eq!(s.decide(&rate(0.0)).actuation, torque(2.5));
}

#[test]
fn failover_takes_over_after_loss() {
    let (mut s, _gate) = both_heard_with_failover("gains");
    for k in 1..=3 {
        s.begin_tick(k);
        s.offer("gains", k, torque(2.0));
        s.decide(&rate(0.0));
    }
    assert_eq!(s.watchdog(), WatchdogState::Lost);
    let ev = s.begin_tick(4).unwrap();
    assert!(ev.failover);
    assert_eq!(s.active(), "gains");
    s.offer("gains", 4, torque(2.0));
    assert_eq!(s.decide(&rate(0.0)).source, Source::Active);
}

#[test]
fn source_labels_round_trip() {
    for s in Source::ALL {
        assert_eq!(s.label().parse::<Source>(), Ok(s));
    }
    assert!("stale".parse::<Source>().is_err());
}

#[test]
fn an_own_switch_needs_no_registry_entry_and_flips_at_the_boundary() {
    let (mut s, _g) = sup("lqr");
    s.begin_tick(0);
    s.offer("lqr", 0, torque(1.0));
    s.decide(&rate(0.0));
    s.switch_next_tick("cold");
    assert_eq!(s.active(), "lqr");
    let ev = s.begin_tick(1).unwrap();
    assert_eq!(
        (ev.from.as_str(), ev.to.as_str(), ev.failover),
        ("lqr", "cold", false)
    );
    assert_eq!(s.offer("cold", 1, torque(4.0)), Offer::Accepted);
    assert_eq!(s.decide(&rate(0.0)).actuation, torque(4.0));
    assert!(s.begin_tick(2).is_none(), "the switch is made once");
}

#[test]
fn waiting_for_first_command_applies_fallback() {
    let (mut s, _g) = sup("lqr");
    for k in 0..10 {
        s.begin_tick(k);
        let d = s.decide(&rate(0.0));
        assert_eq!(d.source, Source::Fallback);
        assert_eq!(d.watchdog, WatchdogState::WaitingFirstCommand);
    }
}

#[test]
fn a_dead_switch_target_escalates_to_lost_and_fails_over() {
    let (mut s, gate) = both_heard_with_failover("lqr");
    gate.request("gains").unwrap();
    s.begin_tick(1); // flips to gains, which then dies
    s.offer("lqr", 1, torque(1.0));
    let mut lost_at = None;
    for k in 1..6 {
        if k > 1 {
            s.begin_tick(k);
            s.offer("lqr", k, torque(1.0));
        }
        let d = s.decide(&rate(0.0));
        assert_eq!(d.source, Source::Fallback);
        if d.became_lost {
            lost_at = Some(k);
            break;
        }
    }
    assert_eq!(
        lost_at,
        Some(3),
        "lost after command_timeout_ticks stale ticks"
    );
    let ev = s.begin_tick(4).unwrap();
    assert!(ev.failover && ev.to == "lqr");
}

#[test]
fn source_registry_is_bounded_and_spoofed_names_cannot_lock_controllers_out() {
    let (mut s, g) = sup("lqr");
    s.begin_tick(0);
    s.offer("lqr", 0, torque(0.0));
    for k in 1..5 {
        s.begin_tick(k);
        for i in 0..(MAX_SOURCES + 10) {
            s.offer(&format!("fake{k}_{i}"), k, torque(0.0));
        }
    }
    assert_eq!(g.sources().len(), MAX_SOURCES, "bounded");
    assert!(
        g.sources().iter().any(|(n, _, _)| n == "lqr"),
        "the active one is kept"
    );
    // A real controller arriving after the flood is heard and can be switched to.
    s.begin_tick(5);
    assert_eq!(s.offer("gains", 5, torque(0.0)), Offer::Standby);
    g.request("gains").unwrap();
    assert_eq!(s.begin_tick(6).unwrap().to, "gains");
}

#[test]
fn silent_controllers_cannot_be_switched_to() {
    let (mut s, g) = sup("lqr");
    s.begin_tick(0);
    s.offer("gains", 0, torque(0.0));
    for k in 1..100 {
        s.begin_tick(k);
    }
    let err = g.request("gains").unwrap_err();
    assert!(
        matches!(
            err,
            SwitchError::Silent {
                silent_ticks: 99,
                ..
            }
        ),
        "{err}"
    );
}

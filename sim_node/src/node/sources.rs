//! This sim's instance on the wire, and the other sims it can see.
//!
//! Every `/joint_states` carries the instance (`<node name>#<8 hex>`, made at
//! start) as `header.frame_id`; a command answers it by naming it after `@`.
//! Another publisher of the state topic (SEDP-discovered writers besides our
//! own) or a command naming a foreign instance means two sims share the
//! domain: their states carry the same stamps, so a command naming no
//! instance could answer either. While that lasts ([`OtherSims`]) such
//! commands are refused, `/diagnostics` reports it at ERROR and the log says
//! so once per episode.

use std::collections::hash_map::RandomState;
use std::hash::{BuildHasher, Hasher};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use msgs::{DiagnosticStatus, KeyValue};

/// Separates the node name from the random part of an instance.
pub(super) const INSTANCE_MARK: char = '#';

/// How often the tick loop asks discovery for the state topic's writers.
const POLL_EVERY: Duration = Duration::from_millis(500);

/// How long a command naming a foreign instance keeps the episode open.
const FOREIGN_HOLD: Duration = Duration::from_secs(2);

/// Longest foreign instance shown in diagnostics and the log (it comes from
/// the wire; the decode bound already caps it, this keeps the status short).
const MAX_SHOWN: usize = 80;

/// A fresh instance id for a sim named `node_name`: `<node name>#<8 lowercase
/// hex>`, random per process (std's `RandomState` is seeded from the OS).
pub(super) fn new_instance(node_name: &str) -> String {
    let mut h = RandomState::new().build_hasher();
    h.write_u128(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0),
    );
    h.write_u32(std::process::id());
    format!("{node_name}{INSTANCE_MARK}{:08x}", h.finish() as u32)
}

/// Whether the episode of "another sim on this domain" began or ended.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) enum Episode {
    Began,
    Ended,
}

/// What the sim knows of other sims, written by the tick loop and read by
/// the diagnostics thread.
#[derive(Debug)]
pub(super) struct OtherSims {
    instance: String,
    /// Other writers of the state topic, as discovery last reported.
    publishers: AtomicU64,
    inner: Mutex<Inner>,
}

#[derive(Debug, Default)]
struct Inner {
    /// The last foreign instance a command named, and when.
    foreign: Option<(String, Instant)>,
    open: bool,
    next_poll: Option<Instant>,
}

impl OtherSims {
    pub(super) fn new(instance: String) -> Self {
        Self {
            instance,
            publishers: AtomicU64::new(0),
            inner: Mutex::new(Inner::default()),
        }
    }

    fn inner(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// This sim's instance id.
    pub(super) fn instance(&self) -> &str {
        &self.instance
    }

    /// True while another sim is known: a command naming no instance is
    /// then ambiguous.
    pub(super) fn present(&self) -> bool {
        self.inner().open
    }

    /// Is a discovery poll due at `now`? (Then call [`Self::update`].)
    pub(super) fn poll_due(&self, now: Instant) -> bool {
        let mut g = self.inner();
        if g.next_poll.is_some_and(|t| now < t) {
            return false;
        }
        g.next_poll = Some(now + POLL_EVERY);
        true
    }

    /// A command named `instance`, which is not ours.
    pub(super) fn foreign_command(&self, instance: &str, now: Instant) {
        let shown: String = instance.chars().take(MAX_SHOWN).collect();
        self.inner().foreign = Some((shown, now));
    }

    /// Fold in discovery's count of other state writers; returns the change
    /// of episode, if any.
    pub(super) fn update(&self, other_publishers: usize, now: Instant) -> Option<Episode> {
        self.publishers
            .store(other_publishers as u64, Ordering::Relaxed);
        let mut g = self.inner();
        let foreign_recent = g
            .foreign
            .as_ref()
            .is_some_and(|(_, at)| now.saturating_duration_since(*at) < FOREIGN_HOLD);
        let present = other_publishers > 0 || foreign_recent;
        let was = std::mem::replace(&mut g.open, present);
        match (was, present) {
            (false, true) => Some(Episode::Began),
            (true, false) => Some(Episode::Ended),
            _ => None,
        }
    }

    /// One line for the log and the status message.
    pub(super) fn describe(&self) -> String {
        let n = self.publishers.load(Ordering::Relaxed);
        let g = self.inner();
        let foreign = g
            .foreign
            .as_ref()
            .map(|(i, _)| format!("; commands answer instance '{i}'"))
            .unwrap_or_default();
        format!(
            "{n} other publisher(s) of /joint_states besides this sim '{}'{foreign}",
            self.instance
        )
    }

    /// The `/diagnostics` status: ERROR while another sim is known.
    pub(super) fn status(&self, node_name: &str, hardware_id: &str) -> DiagnosticStatus {
        let present = self.present();
        let foreign = self
            .inner()
            .foreign
            .as_ref()
            .map(|(i, _)| i.clone())
            .unwrap_or_default();
        DiagnosticStatus {
            level: if present {
                DiagnosticStatus::ERROR
            } else {
                DiagnosticStatus::OK
            },
            name: format!("{node_name}: instance"),
            message: if present {
                format!("another sim on this domain: {}", self.describe())
            } else {
                format!("sole sim '{}'", self.instance)
            },
            hardware_id: hardware_id.to_owned(),
            values: vec![
                KeyValue::new("instance", &self.instance),
                KeyValue::new(
                    "other_state_publishers",
                    self.publishers.load(Ordering::Relaxed),
                ),
                KeyValue::new("foreign_instance", foreign),
                KeyValue::new("other_sims", present),
            ],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instances_are_named_and_random() {
        let a = new_instance("sim");
        let b = new_instance("sim");
        let (name, hex) = a.split_once(INSTANCE_MARK).unwrap();
        assert_eq!(name, "sim");
        assert_eq!(hex.len(), 8);
        assert!(hex
            .chars()
            .all(|c| c.is_ascii_hexdigit() && !c.is_ascii_uppercase()));
        assert_ne!(a, b);
        assert!(!a.contains(crate::wire::INSTANCE_SEPARATOR));
    }

    #[test]
    fn an_episode_opens_once_and_closes_when_both_signs_are_gone() {
        let o = OtherSims::new("sim#00000001".into());
        let t0 = Instant::now();
        assert_eq!(o.update(0, t0), None);
        assert!(!o.present());
        assert_eq!(o.update(1, t0), Some(Episode::Began));
        assert_eq!(o.update(2, t0), None, "once per episode");
        assert!(o.present());
        o.foreign_command("simb#00000002", t0);
        assert_eq!(o.update(0, t0 + Duration::from_secs(1)), None);
        assert!(o.describe().contains("simb#00000002"));
        assert_eq!(
            o.update(0, t0 + FOREIGN_HOLD + Duration::from_millis(1)),
            Some(Episode::Ended)
        );
        assert!(!o.present());
        assert_eq!(o.status("sim", "ode:ankle").level, DiagnosticStatus::OK);
        o.foreign_command("x", t0 + FOREIGN_HOLD * 2);
        assert_eq!(o.update(0, t0 + FOREIGN_HOLD * 2), Some(Episode::Began));
        assert_eq!(o.status("sim", "ode:ankle").level, DiagnosticStatus::ERROR);
    }

    #[test]
    fn polls_are_spaced() {
        let o = OtherSims::new("s#0".into());
        let t0 = Instant::now();
        assert!(o.poll_due(t0));
        assert!(!o.poll_due(t0 + POLL_EVERY / 2));
        assert!(o.poll_due(t0 + POLL_EVERY));
    }
}

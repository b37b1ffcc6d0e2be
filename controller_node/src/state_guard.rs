//! Which sim a controller answers.
//!
//! A sim names its instance in `header.frame_id` of every `/joint_states`
//! (`<node name>#<8 hex>`). Two sims on one domain stamp their states alike,
//! so a controller answering both would hand each sim commands computed
//! from the other's state. [`StateGuard`] locks onto one instance: it admits
//! that instance's states, refuses any other instance's while the followed
//! one is alive, and follows a new instance once the followed one has been
//! silent for `silence` (a sim restarted with a new instance). A state with
//! an empty frame_id names no instance and is not locked on; the command
//! answering it names none either, which a sim accepts only while it is
//! alone on the domain.
//!
//! Pure: the node calls [`StateGuard::admit`] per state with the time of
//! arrival.

use std::time::{Duration, Instant};

/// Longest frame_id accepted as an instance: it is echoed in the command
/// (`<controller>@<instance>`), so it is bounded as the sim bounds a
/// command's frame_id.
pub const MAX_INSTANCE_LEN: usize = 120;

/// Separates the controller name from the instance in a command's frame_id.
pub const INSTANCE_SEPARATOR: char = '@';

/// What to do with one state.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Admit {
    /// Answer it.
    Answer,
    /// Answer it: it is the first state of a newly followed instance.
    Follow {
        /// The instance followed before, if any.
        from: Option<String>,
    },
    /// Do not answer: another instance is followed and alive.
    Refuse {
        /// True for the first refusal of an episode (log it then, once).
        first: bool,
    },
    /// Do not answer: the frame_id cannot be an instance (too long, control
    /// characters, or contains the separator).
    Malformed,
}

/// Locks a controller onto one sim instance.
#[derive(Debug)]
pub struct StateGuard {
    silence: Duration,
    followed: Option<(String, Instant)>,
    /// When the last refusal happened: a refusal after `silence` without any
    /// opens a new episode.
    last_refusal: Option<Instant>,
    refused: u64,
}

impl StateGuard {
    /// A guard that follows a new instance after `silence` without a state
    /// from the followed one.
    pub fn new(silence: Duration) -> Self {
        Self {
            silence,
            followed: None,
            last_refusal: None,
            refused: 0,
        }
    }

    /// The instance followed, if any.
    pub fn followed(&self) -> Option<&str> {
        self.followed.as_ref().map(|(i, _)| i.as_str())
    }

    /// States refused so far (another instance while the followed one lived).
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// Decide about a state whose frame_id is `instance`, arrived at `now`.
    pub fn admit(&mut self, instance: &str, now: Instant) -> Admit {
        if instance.is_empty() {
            return Admit::Answer;
        }
        if instance.len() > MAX_INSTANCE_LEN
            || instance.contains(INSTANCE_SEPARATOR)
            || instance.chars().any(char::is_control)
        {
            return Admit::Malformed;
        }
        match &mut self.followed {
            Some((i, heard)) if i == instance => {
                *heard = now;
                Admit::Answer
            }
            Some((_, heard)) if now.saturating_duration_since(*heard) < self.silence => {
                self.refused += 1;
                let first = self
                    .last_refusal
                    .is_none_or(|t| now.saturating_duration_since(t) >= self.silence);
                self.last_refusal = Some(now);
                Admit::Refuse { first }
            }
            _ => {
                let from = self
                    .followed
                    .replace((instance.to_owned(), now))
                    .map(|(i, _)| i);
                Admit::Follow { from }
            }
        }
    }
}

/// The frame_id of a command from `controller` answering a state whose
/// frame_id is `instance`: `<controller>@<instance>`, or the plain name when
/// the state named no instance.
pub fn command_frame_id(controller: &str, instance: &str) -> String {
    let mut out = String::new();
    write_command_frame_id(&mut out, controller, instance);
    out
}

/// [`command_frame_id`] written into `out`, replacing its contents: no
/// allocation once `out` has held one as long (the node reuses its
/// command's frame_id from state to state).
pub fn write_command_frame_id(out: &mut String, controller: &str, instance: &str) {
    out.clear();
    out.push_str(controller);
    if !instance.is_empty() {
        out.push(INSTANCE_SEPARATOR);
        out.push_str(instance);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SILENCE: Duration = Duration::from_millis(333);

    #[test]
    fn follows_the_first_instance_and_refuses_others_while_it_lives() {
        let t0 = Instant::now();
        let ms = |n| t0 + Duration::from_millis(n);
        let mut g = StateGuard::new(SILENCE);
        assert_eq!(g.admit("sim#aaaa0001", t0), Admit::Follow { from: None });
        assert_eq!(
            g.admit("sim#bbbb0002", ms(10)),
            Admit::Refuse { first: true }
        );
        assert_eq!(g.admit("sim#aaaa0001", ms(33)), Admit::Answer);
        assert_eq!(
            g.admit("sim#bbbb0002", ms(43)),
            Admit::Refuse { first: false }
        );
        assert_eq!(g.refused(), 2);
        assert_eq!(g.followed(), Some("sim#aaaa0001"));
        // The followed one falls silent: the other is followed.
        assert_eq!(
            g.admit("sim#bbbb0002", ms(33 + 333)),
            Admit::Follow {
                from: Some("sim#aaaa0001".into())
            }
        );
        assert_eq!(
            g.admit("sim#aaaa0001", ms(400)),
            Admit::Refuse { first: true }
        );
    }

    #[test]
    fn unnamed_and_malformed_states() {
        let t0 = Instant::now();
        let mut g = StateGuard::new(SILENCE);
        assert_eq!(g.admit("", t0), Admit::Answer);
        assert_eq!(g.followed(), None);
        assert_eq!(g.admit("a@b", t0), Admit::Malformed);
        assert_eq!(g.admit("a\u{7}", t0), Admit::Malformed);
        assert_eq!(
            g.admit(&"x".repeat(MAX_INSTANCE_LEN + 1), t0),
            Admit::Malformed
        );
        assert_eq!(command_frame_id("lqr", ""), "lqr");
        assert_eq!(command_frame_id("lqr", "sim#00c0ffee"), "lqr@sim#00c0ffee");
    }
}

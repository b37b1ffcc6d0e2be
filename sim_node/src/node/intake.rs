//! The receive path: waiting for the active command, draining what is
//! queued on `/joint_command`, and collecting impulses for a tick.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use futures::{future::Either, StreamExt};
use msgs::JointState;
use ros2_client::Subscription;

use super::{stamp_of, wall_now_ns, Sim};
use crate::schedule;
use crate::stats::{inc, Reject};
use crate::wire;

/// The async stream of `/joint_command` samples.
pub(super) trait CommandStream:
    futures::Stream<Item = ros2_client::ReadResult<(JointState, ros2_client::MessageInfo)>> + Unpin
{
}
impl<T> CommandStream for T where
    T: futures::Stream<Item = ros2_client::ReadResult<(JointState, ros2_client::MessageInfo)>>
        + Unpin
{
}

/// Outcome of waiting for the active command.
pub(super) enum Waited {
    Got,
    Timeout,
    Shutdown,
}

impl Sim {
    /// Validate one decoded command and hand it to the supervisor.
    fn handle_command(&mut self, msg: &JointState) {
        let s = &self.shared.stats;
        match wire::validate_command(msg, self.joint, self.limits) {
            Err(r) => s.reject_command(r),
            Ok(c) => match self.sup.offer(c.source, c.stamp_ns, c.actuation) {
                crate::supervisor::Offer::Accepted => inc(&s.applied_commands),
                crate::supervisor::Offer::Standby => inc(&s.standby_commands),
                crate::supervisor::Offer::Duplicate => s.reject_command(Reject::Duplicate),
                crate::supervisor::Offer::WrongStamp => s.reject_command(Reject::WrongStamp),
                crate::supervisor::Offer::Late => s.reject_command(Reject::Late),
                crate::supervisor::Offer::TooManySources => {
                    s.reject_command(Reject::TooManySources)
                }
            },
        }
    }

    /// Wait for the active controller's command until `deadline`, calling
    /// `on_retry` every `retry` (lockstep republishes the state there).
    pub(super) fn wait_for_command(
        &mut self,
        stream: &mut impl CommandStream,
        deadline: Instant,
        retry: Option<Duration>,
    ) -> Waited {
        if self.sup.active().is_empty() {
            return Waited::Timeout;
        }
        let mut next_retry = retry.map(|r| Instant::now() + r);
        while !self.sup.has_command() {
            if self.shared.shutdown.load(Ordering::Relaxed) {
                return Waited::Shutdown;
            }
            let now = Instant::now();
            if now >= deadline {
                return Waited::Timeout;
            }
            // Wake at least every 100 ms to notice SIGINT.
            let mut wake = deadline.min(now + Duration::from_millis(100));
            if let Some(r) = next_retry {
                wake = wake.min(r);
            }
            let got = smol::block_on(futures::future::select(
                stream.next(),
                smol::Timer::at(wake),
            ));
            match got {
                Either::Left((Some(Ok((msg, _info))), _)) => self.handle_command(&msg),
                Either::Left((Some(Err(e)), _)) => {
                    self.shared.stats.reject_command(Reject::Undecodable);
                    tracing::debug!("undecodable /joint_command sample: {e:?}");
                }
                Either::Left((None, _)) => return Waited::Timeout,
                Either::Right(_) => {
                    if let (Some(r), Some(at)) = (retry, next_retry) {
                        if Instant::now() >= at {
                            self.publish_state();
                            next_retry = Some(Instant::now() + r);
                        }
                    }
                }
            }
        }
        Waited::Got
    }

    /// Drain what is already queued on `/joint_command` without waiting, so
    /// standby traffic never piles up (bounded per tick).
    pub(super) fn drain_commands(&mut self, commands: &Subscription<JointState>) {
        for _ in 0..256 {
            match commands.take() {
                Ok(Some((msg, _))) => self.handle_command(&msg),
                Ok(None) => break,
                Err(_) => self.shared.stats.reject_command(Reject::Undecodable),
            }
        }
    }

    /// World-frame impulse torque for this tick: the topic plus the schedule.
    pub(super) fn collect_impulses(&mut self, tick: u64) -> [f64; 3] {
        let mut total = [0.0; 3];
        let sim_ns = stamp_of(self.last_state.sim_time_s).to_nanos();
        let wall_ns = wall_now_ns();
        for _ in 0..256 {
            match self.ep.impulses.take() {
                Ok(Some((msg, _))) => {
                    match wire::validate_impulse(&msg, sim_ns, wall_ns, self.cfg.max_torque_nm) {
                        Ok(t) => {
                            for i in 0..3 {
                                total[i] += t[i];
                            }
                            inc(&self.shared.stats.impulses_applied);
                        }
                        Err(r) => self.shared.stats.reject_impulse(r),
                    }
                }
                Ok(None) => break,
                Err(_) => self.shared.stats.reject_impulse(Reject::Undecodable),
            }
        }
        let scheduled = schedule::torque_at_tick(&self.cfg.impulses, tick, self.cfg.period_s());
        if scheduled != 0.0 {
            let axis = self.scenario.joint_axis_world();
            for i in 0..3 {
                total[i] += scheduled * axis[i];
            }
            inc(&self.shared.stats.impulses_applied);
        }
        total
    }
}

//! The receive path: waiting for the active command, draining what is
//! queued on `/joint_command`, and taking the `/impulse` messages of a tick.
//!
//! Samples are decoded on the tick thread: RustDDS's event loop only stores
//! a received payload in the reader's cache, and the seed runs over those
//! bytes inside `take_seed` and the stream's `poll_next`, both called here
//! (the stream polled on this thread, see [`super::park`]). So they are decoded
//! with the bounded seeds of [`wire`]: a sample over [`wire::DECODE_LIMITS`]
//! costs a few elements' decoding, is counted under the reason its oversized
//! field earns, and never allocates its full size; a command is decoded in
//! place ([`wire::Command`]) and allocates nothing. A sample over
//! [`msgs::MAX_SAMPLE_BYTES`] never gets that far: DDS refuses it on its first
//! fragment (see `msgs::ros_context`) and reports it, and it is counted here
//! as `too_large`.

use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use futures::StreamExt;
use ros2_client::Subscription;
use tracing::{error, info};

use sim_core::{LinkTorques, SimState, MAX_LINKS};
use sim_loop::Waited;

use super::endpoints::publish_state;
use super::io::NodeIo;
use super::park::Parker;
use super::sources::Episode;
use super::{wall_now_ns, Sim};
use crate::stats::{inc, Reject};
use crate::supervisor::{Offer, Supervisor};
use crate::wire::{self, Command, CommandSeed, OverflowCell, OverflowReject, WrenchStampedSeed};

/// One `/joint_command` sample as the stream yields it.
type CommandSample = ros2_client::ReadResult<(Command, ros2_client::MessageInfo)>;

/// What a wait for the next `/joint_command` sample ended with.
// The stream yields the decoded command by value, so it is moved once more
// here; boxing it would allocate per command on the tick thread.
#[allow(clippy::large_enum_variant)]
pub(super) enum Next {
    Sample(CommandSample),
    /// The subscription is gone.
    Ended,
    Timeout,
}

/// The `/joint_command` samples, waited for on the tick thread.
pub(super) trait CommandStream {
    /// The next sample, or [`Next::Timeout`] once `deadline` passes.
    fn next_until(&mut self, deadline: Instant) -> Next;
}

/// A sample stream polled on the thread that built it, which parks in
/// between ([`Parker`]).
struct Parked<S> {
    stream: S,
    parker: Parker,
}

impl<S: futures::Stream<Item = CommandSample> + Unpin> CommandStream for Parked<S> {
    fn next_until(&mut self, deadline: Instant) -> Next {
        match self.parker.poll_until(&mut self.stream.next(), deadline) {
            Some(Some(s)) => Next::Sample(s),
            Some(None) => Next::Ended,
            None => Next::Timeout,
        }
    }
}

/// The seeds the tick loop decodes its samples with; the cells say which
/// bound a refused sample broke.
#[derive(Clone, Debug)]
pub(super) struct Seeds {
    command: OverflowCell,
    impulse: OverflowCell,
    commands_refused: RefusedTotal,
    impulses_refused: RefusedTotal,
}

/// The running total of samples a subscription's DataReader refused for
/// their size, as its `SampleRejected` status last reported it. The total,
/// not each event, is what counts: the status queue is short and may drop
/// events when many samples are refused between two ticks.
#[derive(Clone, Debug, Default)]
struct RefusedTotal(Arc<AtomicI32>);

impl RefusedTotal {
    /// Drain the subscription's status queue; how many samples were refused
    /// since the previous call.
    fn new_refusals<M: 'static>(&self, sub: &Subscription<M>) -> u64 {
        let mut newest = self.0.load(Ordering::Relaxed);
        let before = newest;
        while let Some(status) = sub.try_recv_status() {
            if let rustdds::DataReaderStatus::SampleRejected { count, .. } = status {
                newest = newest.max(count.count());
            }
        }
        self.0.store(newest, Ordering::Relaxed);
        u64::try_from(newest - before).unwrap_or(0)
    }
}

impl Seeds {
    pub(super) fn new() -> Self {
        Self {
            command: OverflowCell::default(),
            impulse: OverflowCell::default(),
            commands_refused: RefusedTotal::default(),
            impulses_refused: RefusedTotal::default(),
        }
    }

    pub(super) fn command(&self) -> CommandSeed {
        CommandSeed {
            limits: wire::DECODE_LIMITS,
            overflow: self.command.clone(),
        }
    }

    fn impulse(&self) -> WrenchStampedSeed {
        WrenchStampedSeed {
            limits: wire::DECODE_LIMITS,
            overflow: self.impulse.clone(),
        }
    }
}

/// The `/joint_command` stream of the tick loop, decoded within bounds;
/// only the calling thread may wait on it.
pub(super) fn command_stream<'a>(
    commands: &'a Subscription<Command>,
    seeds: &Seeds,
) -> impl CommandStream + 'a {
    Parked {
        stream: Box::pin(commands.async_stream_seed(seeds.command())),
        parker: Parker::for_this_thread(),
    }
}

impl<S: CommandStream> NodeIo<'_, S> {
    /// Validate one decoded command and hand it to the supervisor.
    fn handle_command(&self, sup: &mut Supervisor, msg: &Command) {
        let s = &self.shared.stats;
        let others = &self.shared.other_sims;
        let origin = wire::Origin {
            instance: others.instance(),
            other_sims: others.present(),
        };
        match wire::validate_command(msg, self.joints, self.limits, origin) {
            Err(Reject::OtherSim) => {
                s.reject_command(Reject::OtherSim);
                if let (_, Some(i)) = wire::split_source(msg.frame_id()) {
                    others.foreign_command(i, Instant::now());
                }
            }
            Err(r) => s.reject_command(r),
            Ok(c) => match sup.offer(c.source, c.stamp_ns, c.actuation) {
                Offer::Accepted => inc(&s.applied_commands),
                Offer::Standby => inc(&s.standby_commands),
                Offer::Duplicate => s.reject_command(Reject::Duplicate),
                Offer::WrongStamp => s.reject_command(Reject::WrongStamp),
                Offer::Late => s.reject_command(Reject::Late),
                Offer::TooManySources => s.reject_command(Reject::TooManySources),
            },
        }
    }

    /// Wait for the active controller's command until `wait_until`,
    /// republishing `state` every `retry` (lockstep).
    pub(super) fn wait_for_command(&mut self, sup: &mut Supervisor, state: &SimState) -> Waited {
        if sup.active().is_empty() {
            return Waited::Timeout;
        }
        let deadline = self.wait_until;
        let retry = self.retry;
        let mut next_retry = retry.map(|r| Instant::now() + r);
        while !sup.has_command() {
            if self.shared.shutdown.load(Ordering::Relaxed) {
                return Waited::Stopped;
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
            match self.stream.next_until(wake) {
                Next::Sample(Ok((msg, _info))) => self.handle_command(sup, &msg),
                Next::Sample(Err(e)) => {
                    self.reject_undecodable_command();
                    tracing::debug!("undecodable /joint_command sample: {e:?}");
                }
                Next::Ended => return Waited::Timeout,
                Next::Timeout => {
                    if let (Some(r), Some(at)) = (retry, next_retry) {
                        if Instant::now() >= at {
                            // The latency still counts from the first publish.
                            publish_state(self.ep, self.shared, self.state_msg, state);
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
    pub(super) fn drain_commands(&mut self, sup: &mut Supervisor) {
        for _ in 0..self.seeds.commands_refused.new_refusals(self.commands) {
            self.shared.stats.reject_command(Reject::TooLarge);
        }
        for _ in 0..256 {
            match self.commands.take_seed(self.seeds.command()) {
                Ok(Some((msg, _))) => self.handle_command(sup, &msg),
                Ok(None) => break,
                Err(_) => self.reject_undecodable_command(),
            }
        }
    }

    /// Count a command the bounded decoder refused, under the reason of the
    /// bound it broke (undecodable if it broke none: malformed CDR).
    fn reject_undecodable_command(&self) {
        let r = self
            .seeds
            .command
            .take()
            .map_or(Reject::Undecodable, wire::Overflow::reject_command);
        self.shared.stats.reject_command(r);
    }

    /// World-frame torque per link of the valid `/impulse` messages queued
    /// for the tick whose state is stamped `sim_ns` (bounded per tick).
    pub(super) fn take_impulses(&mut self, sim_ns: i64) -> LinkTorques {
        let mut total = [[0.0; 3]; MAX_LINKS];
        let wall_ns = wall_now_ns();
        for _ in 0..self.seeds.impulses_refused.new_refusals(&self.ep.impulses) {
            self.shared.stats.reject_impulse(Reject::TooLarge);
        }
        for _ in 0..256 {
            match self.ep.impulses.take_seed(self.seeds.impulse()) {
                Ok(Some((msg, _))) => {
                    match wire::validate_impulse(
                        &msg,
                        sim_ns,
                        wall_ns,
                        self.max_torque_nm,
                        self.links,
                    ) {
                        Ok((t, link)) => {
                            for (sum, x) in total[link].iter_mut().zip(t) {
                                *sum += x;
                            }
                            inc(&self.shared.stats.impulses_applied);
                        }
                        Err(r) => self.shared.stats.reject_impulse(r),
                    }
                }
                Ok(None) => break,
                Err(_) => {
                    let r = self
                        .seeds
                        .impulse
                        .take()
                        .map_or(Reject::Undecodable, wire::Overflow::reject_impulse);
                    self.shared.stats.reject_impulse(r);
                }
            }
        }
        total
    }
}

impl Sim {
    /// Between ticks: ask discovery for other writers of the state topic
    /// (at most every few hundred ms) and report a change of episode once.
    pub(super) fn watch_other_sims(&mut self) {
        let now = Instant::now();
        let others = &self.shared.other_sims;
        if !others.poll_due(now) {
            return;
        }
        // Discovery lists this sim's own writer too.
        let n = self.state_writers.publishers().saturating_sub(1);
        match others.update(n, now) {
            Some(Episode::Began) => {
                error!(
                    "another sim on this domain: {}; commands naming no instance are refused",
                    others.describe()
                );
                let _ = self.diag_events.try_send(());
            }
            Some(Episode::Ended) => {
                info!("no other sim on this domain any more");
                let _ = self.diag_events.try_send(());
            }
            None => {}
        }
    }
}

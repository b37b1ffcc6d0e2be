//! The real-time loop: one tick per period on a fixed wall-clock grid, each
//! waiting for the active command until the command deadline.

use std::time::{Duration, Instant};

use crate::wire::Command;
use ros2_client::Subscription;

use sim_loop::Waited;

use super::intake::CommandStream;
use super::services::ControlRequest;
use super::Sim;
use crate::stats::inc;
use crate::timing::{sleep_until, Grid};

impl Sim {
    /// Tick on the wall-clock grid until done, shutdown or a stop request.
    pub(super) fn run_realtime(
        &mut self,
        ctl: &smol::channel::Receiver<ControlRequest>,
        commands: &Subscription<Command>,
        stream: &mut impl CommandStream,
        paused: &mut bool,
        spin: Duration,
    ) -> anyhow::Result<()> {
        let deadline = Duration::from_secs_f64(self.cfg.command_deadline_s);
        let mut grid = Some((Grid::new(Instant::now(), self.period), 0u64));
        loop {
            if !self.serve_controls(ctl, commands, stream, paused, &mut grid) {
                break;
            }
            if self.done() {
                break;
            }
            let (g, k) = grid.as_mut().expect("real-time grid");
            let due = g.due(*k);
            sleep_until(due, spin);
            let lateness = g.lateness(*k, Instant::now());
            self.shared
                .stats
                .tick_jitter
                .record_us(lateness.as_micros() as u64);
            let w = self.one_tick(commands, stream, due + deadline, None, lateness);
            if w == Waited::Stopped {
                break;
            }
            let (g, k) = grid.as_mut().expect("real-time grid");
            *k += 1;
            if Instant::now() > g.due(*k) {
                inc(&self.shared.stats.overruns);
            }
        }
        Ok(())
    }
}

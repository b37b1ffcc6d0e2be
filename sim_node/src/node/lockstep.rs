//! The lockstep loop: each tick waits for the active command (re-publishing
//! the state every retry interval), optionally paced to a real-time factor.

use std::time::{Duration, Instant};

use crate::wire::Command;
use anyhow::bail;
use ros2_client::Subscription;
use tracing::info;

use sim_loop::Waited;

use super::intake::CommandStream;
use super::services::ControlRequest;
use super::Sim;
use crate::timing::{sleep_until, Grid};

impl Sim {
    /// Tick as fast as the active controller answers until done, shutdown or
    /// a stop request.
    pub(super) fn run_lockstep(
        &mut self,
        ctl: &smol::channel::Receiver<ControlRequest>,
        commands: &Subscription<Command>,
        stream: &mut impl CommandStream,
        paused: &mut bool,
    ) -> anyhow::Result<()> {
        let timeout = Duration::from_secs_f64(self.cfg.lockstep_timeout_s);
        let retry = Duration::from_secs_f64(self.cfg.retry_interval_s);
        let mut pace = (self.cfg.real_time_factor > 0.0).then(|| {
            (
                Grid::new(
                    Instant::now(),
                    self.period.div_f64(self.cfg.real_time_factor),
                ),
                0u64,
            )
        });
        let mut first = !self.core.supervisor().active().is_empty();
        let started = Instant::now();
        loop {
            if !self.serve_controls(ctl, commands, stream, paused, &mut pace) {
                break;
            }
            if self.done() {
                break;
            }
            let until = if first {
                started + Duration::from_secs_f64(self.cfg.start_timeout_s)
            } else {
                Instant::now() + timeout
            };
            let w = self.one_tick(commands, stream, until, Some(retry), Duration::ZERO);
            match w {
                Waited::Stopped => break,
                Waited::Timeout if first => bail!(
                    "lockstep: active controller '{}' did not answer the state at t = 0 within {} s \
                     (is it running, with the same ROS_DOMAIN_ID = {}?)",
                    self.core.supervisor().active(),
                    self.cfg.start_timeout_s,
                    self.node.domain_id()
                ),
                _ => {}
            }
            if first {
                info!(
                    "lockstep: '{}' matched both ways after {:.3} s; running",
                    self.core.supervisor().active(),
                    started.elapsed().as_secs_f64()
                );
                first = false;
            }
            if let Some((g, k)) = pace.as_mut() {
                *k += 1;
                sleep_until(g.due(*k), Duration::ZERO);
            }
        }
        Ok(())
    }
}

//! The optional `--latency-log` CSV: one row per tick, kept in memory
//! during the run and written once at the end.

use std::io::Write;
use std::time::Duration;

use anyhow::Context as _;

use super::Sim;
use crate::supervisor::{Decision, Source};

/// One row of the optional `--latency-log` CSV.
#[derive(Clone, Copy)]
pub(super) struct TickRecord {
    tick: u64,
    /// State publish → accepted active command, µs (`u32::MAX`: none in time).
    latency_us: u32,
    /// Tick start after its grid time, µs (real-time mode).
    lateness_us: u32,
    source: Source,
}

impl Sim {
    pub(super) fn record(
        &mut self,
        tick: u64,
        latency: Option<Duration>,
        lateness: Duration,
        d: &Decision,
    ) {
        if let Some(l) = latency {
            self.shared
                .stats
                .command_latency
                .record_us(l.as_micros() as u64);
        }
        if self.log.len() < self.log.capacity() {
            self.log.push(TickRecord {
                tick,
                latency_us: latency
                    .map_or(u32::MAX, |l| l.as_micros().min(u32::MAX as u128 - 1) as u32),
                lateness_us: lateness.as_micros().min(u32::MAX as u128) as u32,
                source: d.source,
            });
        }
    }

    pub(super) fn write_log(&self) -> anyhow::Result<()> {
        let Some(path) = &self.cfg.latency_log else {
            return Ok(());
        };
        let f = std::fs::File::create(path)
            .with_context(|| format!("latency log {}", path.display()))?;
        let mut w = std::io::BufWriter::new(f);
        writeln!(w, "tick,latency_us,lateness_us,source")?;
        for r in &self.log {
            let lat = if r.latency_us == u32::MAX {
                String::new()
            } else {
                r.latency_us.to_string()
            };
            writeln!(
                w,
                "{},{},{},{}",
                r.tick,
                lat,
                r.lateness_us,
                r.source.label()
            )?;
        }
        w.flush()?;
        Ok(())
    }
}

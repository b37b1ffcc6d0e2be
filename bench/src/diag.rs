//! A `/diagnostics` listener on one domain, on a thread of its own.
//!
//! The sim counts overruns itself but writes them only as totals (its last log line, and the
//! cumulative values in `/diagnostics`). To leave the discovery warm-up out of a segment's
//! overrun count, the bench records every diagnostics sample (`ticks`, `overruns`) with its
//! local receive time and subtracts the sample at the start of the measured window. The sim
//! publishes at 1 Hz and at once on watchdog transitions.
//!
//! Each sample names its sim (the status name's node part: `sim`, `robot3/sim`), so one
//! listener serves a domain of many robots.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use msgs::{qos, topics, DiagnosticArray, RosMessage};
use ros2_client::{Name, NodeName, NodeOptions};

/// One received `/diagnostics` sample of the sim's loop status.
#[derive(Debug, Clone)]
pub struct DiagSample {
    /// Local receive time.
    pub at: Instant,
    /// The sim it comes from: its fully qualified node name without the leading `/` (`sim`,
    /// `robot3/sim`), as its status names carry it.
    pub sim: String,
    /// Commands of the active controller applied so far (> 0: the loop has closed).
    pub applied: u64,
    /// Ticks done.
    pub ticks: u64,
    /// Overruns so far.
    pub overruns: u64,
    /// Stale ticks so far.
    pub stale: u64,
    /// Fallback ticks so far.
    pub fallback: u64,
}

/// The running listener; [`DiagListener::finish`] stops it and returns the samples.
pub struct DiagListener {
    stop: Arc<AtomicBool>,
    samples: Arc<Mutex<Vec<DiagSample>>>,
    thread: Option<JoinHandle<anyhow::Result<()>>>,
}

fn value(arr: &DiagnosticArray, name: &str, key: &str) -> Option<u64> {
    arr.status
        .iter()
        .filter(|s| s.name == name)
        .flat_map(|s| s.values.iter())
        .find(|kv| kv.key == key)
        .and_then(|kv| kv.value.parse().ok())
}

fn parse(arr: &DiagnosticArray, at: Instant) -> Option<DiagSample> {
    use msgs::diagnostics::{self as key, status};
    let loop_suffix = format!(": {}", status::LOOP);
    // The sim's array: its loop status names it (every status of one array is one sim's).
    let sim = arr
        .status
        .iter()
        .find_map(|s| s.name.strip_suffix(&loop_suffix))?
        .to_owned();
    let loop_ = format!("{sim}: {}", status::LOOP);
    let commands = format!("{sim}: {}", status::COMMANDS);
    Some(DiagSample {
        at,
        ticks: value(arr, &loop_, key::TICKS)?,
        overruns: value(arr, &loop_, key::OVERRUNS)?,
        stale: value(arr, &commands, key::STALE_TICKS).unwrap_or(0),
        fallback: value(arr, &commands, key::FALLBACK_TICKS).unwrap_or(0),
        applied: value(arr, &commands, key::APPLIED_COMMANDS).unwrap_or(0),
        sim,
    })
}

fn listen(domain: u16, stop: &AtomicBool, out: &Mutex<Vec<DiagSample>>) -> anyhow::Result<()> {
    let ctx = msgs::ros_context_for_domain(domain).context("ROS context")?;
    let mut node = ctx
        .new_node(
            NodeName::new("/", "bench_diagnostics").map_err(|e| anyhow::anyhow!("{e:?}"))?,
            NodeOptions::new(),
        )
        .map_err(|e| anyhow::anyhow!("creating node: {e}"))?;
    let n = Name::parse(topics::DIAGNOSTICS).map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let t = node
        .create_topic(&n, DiagnosticArray::type_name(), &qos::diagnostics())
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let sub = node
        .create_subscription::<DiagnosticArray>(&t, Some(qos::diagnostics()))
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    while !stop.load(Ordering::Relaxed) {
        loop {
            match sub.take() {
                Ok(Some((arr, _))) => {
                    if let Some(s) = parse(&arr, Instant::now()) {
                        out.lock().unwrap_or_else(|e| e.into_inner()).push(s);
                    }
                }
                Ok(None) => break,
                Err(_) => {}
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(())
}

impl DiagListener {
    /// Start listening on `domain` (before the sim starts, so discovery overlaps its start-up).
    pub fn start(domain: u16) -> anyhow::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let samples = Arc::new(Mutex::new(Vec::new()));
        let (s, o) = (Arc::clone(&stop), Arc::clone(&samples));
        let thread = std::thread::Builder::new()
            .name("bench-diag".into())
            .spawn(move || listen(domain, &s, &o))
            .context("spawn diagnostics listener")?;
        Ok(Self {
            stop,
            samples,
            thread: Some(thread),
        })
    }

    /// The samples so far, in arrival order (the listener keeps running).
    pub fn snapshot(&self) -> Vec<DiagSample> {
        self.samples
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// Stop and return the samples in arrival order.
    pub fn finish(mut self) -> anyhow::Result<Vec<DiagSample>> {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            match t.join() {
                Ok(r) => r?,
                Err(_) => anyhow::bail!("diagnostics listener panicked"),
            }
        }
        let v = std::mem::take(&mut *self.samples.lock().unwrap_or_else(|e| e.into_inner()));
        Ok(v)
    }
}

impl Drop for DiagListener {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

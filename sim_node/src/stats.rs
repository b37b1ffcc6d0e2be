//! Lock-free run statistics shared between the tick loop (writer) and the
//! diagnostics publisher (reader): counters and a fixed-bucket latency
//! histogram. Recording is a couple of relaxed atomic adds: no allocation and
//! no lock on the tick's path.

use std::sync::atomic::{AtomicU64, Ordering};

/// Histogram of durations in µs: 1 µs buckets below 1 ms, 10 µs buckets up to
/// 10 ms, 1 ms buckets up to 10 s, then one overflow bucket. Quantiles are
/// reported as the upper edge of their bucket (so within 1 µs below 1 ms);
/// the maximum is exact.
pub struct LatencyHistogram {
    buckets: Vec<AtomicU64>,
    count: AtomicU64,
    max_us: AtomicU64,
    sum_us: AtomicU64,
}

const FINE: u64 = 1_000; // 0..1000 µs, 1 µs wide
const MID: u64 = 900; // 1..10 ms, 10 µs wide
const COARSE: u64 = 9_990; // 10 ms..10 s, 1 ms wide
const NBUCKETS: usize = (FINE + MID + COARSE + 1) as usize;

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self {
            buckets: (0..NBUCKETS).map(|_| AtomicU64::new(0)).collect(),
            count: AtomicU64::new(0),
            max_us: AtomicU64::new(0),
            sum_us: AtomicU64::new(0),
        }
    }
}

fn bucket_of(us: u64) -> usize {
    if us < FINE {
        us as usize
    } else if us < 10_000 {
        (FINE + (us - FINE) / 10) as usize
    } else if us < 10_000_000 {
        (FINE + MID + (us - 10_000) / 1_000) as usize
    } else {
        NBUCKETS - 1
    }
}

fn upper_edge(b: usize) -> u64 {
    let b = b as u64;
    if b < FINE {
        b + 1
    } else if b < FINE + MID {
        FINE + (b - FINE + 1) * 10
    } else if b < FINE + MID + COARSE {
        10_000 + (b - FINE - MID + 1) * 1_000
    } else {
        u64::MAX
    }
}

/// A snapshot of the quantiles, µs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Quantiles {
    /// Samples recorded.
    pub count: u64,
    /// 50th percentile, µs.
    pub p50_us: u64,
    /// 99th percentile, µs.
    pub p99_us: u64,
    /// 99.9th percentile, µs.
    pub p999_us: u64,
    /// Largest sample (exact), µs.
    pub max_us: u64,
    /// Mean, µs.
    pub mean_us: f64,
}

impl LatencyHistogram {
    /// Record one duration, µs (two relaxed atomic adds and a max).
    pub fn record_us(&self, us: u64) {
        self.buckets[bucket_of(us)].fetch_add(1, Ordering::Relaxed);
        self.count.fetch_add(1, Ordering::Relaxed);
        self.sum_us.fetch_add(us, Ordering::Relaxed);
        self.max_us.fetch_max(us, Ordering::Relaxed);
    }

    /// The quantiles of what was recorded so far.
    pub fn quantiles(&self) -> Quantiles {
        let counts: Vec<u64> = self
            .buckets
            .iter()
            .map(|b| b.load(Ordering::Relaxed))
            .collect();
        let total: u64 = counts.iter().sum();
        if total == 0 {
            return Quantiles::default();
        }
        let max_us = self.max_us.load(Ordering::Relaxed);
        let q = |p: f64| -> u64 {
            let rank = ((p * total as f64).ceil() as u64).clamp(1, total);
            let mut acc = 0;
            for (i, c) in counts.iter().enumerate() {
                acc += c;
                if acc >= rank {
                    return upper_edge(i).min(max_us);
                }
            }
            max_us
        };
        Quantiles {
            count: total,
            p50_us: q(0.50),
            p99_us: q(0.99),
            p999_us: q(0.999),
            max_us,
            mean_us: self.sum_us.load(Ordering::Relaxed) as f64 / total as f64,
        }
    }
}

/// Why an incoming message was rejected (counted per reason in /diagnostics).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reject {
    /// Could not be decoded (garbage on the wire).
    Undecodable,
    /// name/position/velocity/effort lengths do not fit the command.
    BadLength,
    /// NaN or ±∞ in a field that is applied.
    NonFinite,
    /// |torque| or |velocity| above the configured limit.
    OutOfRange,
    /// The joint named is not this sim's joint.
    WrongJoint,
    /// Empty frame_id: the sender cannot be identified.
    NoSource,
    /// More distinct sources than the registry keeps.
    TooManySources,
    /// Active controller's command for another tick (late, or from the future).
    WrongStamp,
    /// A second command from the active controller for the same tick.
    Duplicate,
    /// The active controller's command for a tick, after its deadline.
    Late,
    /// A command answering another sim instance's state.
    OtherSim,
    /// A command naming no sim instance while another sim publishes states.
    AmbiguousSource,
    /// An impulse whose frame_id is too long or has control characters.
    BadFrameId,
    /// A sample over `msgs::MAX_SAMPLE_BYTES`, refused by DDS before it was
    /// assembled or decoded.
    TooLarge,
}

impl Reject {
    /// Every reason, in the order of the diagnostics keys.
    pub const ALL: [Reject; 14] = [
        Reject::Undecodable,
        Reject::BadLength,
        Reject::NonFinite,
        Reject::OutOfRange,
        Reject::WrongJoint,
        Reject::NoSource,
        Reject::TooManySources,
        Reject::WrongStamp,
        Reject::Duplicate,
        Reject::Late,
        Reject::OtherSim,
        Reject::AmbiguousSource,
        Reject::BadFrameId,
        Reject::TooLarge,
    ];

    /// The reason's name in the diagnostics keys (`rejected_command_<label>`).
    pub fn label(&self) -> &'static str {
        match self {
            Reject::Undecodable => "undecodable",
            Reject::BadLength => "bad_length",
            Reject::NonFinite => "non_finite",
            Reject::OutOfRange => "out_of_range",
            Reject::WrongJoint => "wrong_joint",
            Reject::NoSource => "no_source",
            Reject::TooManySources => "too_many_sources",
            Reject::WrongStamp => "wrong_stamp",
            Reject::Duplicate => "duplicate",
            Reject::Late => "late",
            Reject::OtherSim => "other_sim",
            Reject::AmbiguousSource => "ambiguous_source",
            Reject::BadFrameId => "bad_frame_id",
            Reject::TooLarge => "too_large",
        }
    }
}

/// Counters of one run; all relaxed atomics (they are statistics, not
/// synchronisation).
#[derive(Default)]
pub struct Stats {
    /// Ticks done.
    pub ticks: AtomicU64,
    /// Ticks that ended after the next one was due (real-time mode).
    pub overruns: AtomicU64,
    /// Ticks that held the active controller's last command.
    pub stale_ticks: AtomicU64,
    /// Ticks that applied the fallback.
    pub fallback_ticks: AtomicU64,
    /// Active controller's commands applied.
    pub applied_commands: AtomicU64,
    /// Valid commands of standby controllers.
    pub standby_commands: AtomicU64,
    /// Impulses applied (topic and schedule).
    pub impulses_applied: AtomicU64,
    /// Times the active controller was declared lost.
    pub lost_events: AtomicU64,
    /// Switches of the active controller.
    pub switches: AtomicU64,
    /// Publishes that failed (a reliable writer still full after its wait).
    pub publish_failures: AtomicU64,
    rejected_commands: [AtomicU64; Reject::ALL.len()],
    rejected_impulses: [AtomicU64; Reject::ALL.len()],
    /// State publish → accepted active command, µs.
    pub command_latency: LatencyHistogram,
    /// Tick start after its grid time, µs.
    pub tick_jitter: LatencyHistogram,
}

impl Stats {
    fn idx(r: Reject) -> usize {
        Reject::ALL.iter().position(|x| *x == r).unwrap_or(0)
    }
    /// Count a rejected command.
    pub fn reject_command(&self, r: Reject) {
        self.rejected_commands[Self::idx(r)].fetch_add(1, Ordering::Relaxed);
    }
    /// Count a rejected impulse.
    pub fn reject_impulse(&self, r: Reject) {
        self.rejected_impulses[Self::idx(r)].fetch_add(1, Ordering::Relaxed);
    }
    /// Commands rejected for `r`.
    pub fn rejected_commands(&self, r: Reject) -> u64 {
        self.rejected_commands[Self::idx(r)].load(Ordering::Relaxed)
    }
    /// Impulses rejected for `r`.
    pub fn rejected_impulses(&self, r: Reject) -> u64 {
        self.rejected_impulses[Self::idx(r)].load(Ordering::Relaxed)
    }
    /// Commands and impulses rejected, all reasons.
    pub fn rejected_total(&self) -> u64 {
        Reject::ALL
            .iter()
            .map(|r| self.rejected_commands(*r) + self.rejected_impulses(*r))
            .sum()
    }
}

/// Shorthand for a relaxed increment.
pub fn inc(c: &AtomicU64) {
    c.fetch_add(1, Ordering::Relaxed);
}

/// Shorthand for a relaxed load.
pub fn get(c: &AtomicU64) -> u64 {
    c.load(Ordering::Relaxed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_a_known_distribution() {
        let h = LatencyHistogram::default();
        for us in 1..=1000 {
            h.record_us(us);
        }
        let q = h.quantiles();
        assert_eq!(q.count, 1000);
        assert!((499..=501).contains(&q.p50_us), "{q:?}");
        assert!((989..=1000).contains(&q.p99_us), "{q:?}");
        assert_eq!(q.max_us, 1000);
    }

    #[test]
    fn huge_values_land_in_overflow_and_max_is_exact() {
        let h = LatencyHistogram::default();
        h.record_us(50_000_000_000);
        h.record_us(3);
        let q = h.quantiles();
        assert_eq!(q.max_us, 50_000_000_000);
        assert_eq!(q.p50_us, 4.min(q.max_us));
    }

    #[test]
    fn empty_histogram_reports_zeros() {
        assert_eq!(
            LatencyHistogram::default().quantiles(),
            Quantiles::default()
        );
    }

    #[test]
    fn bucket_edges_are_monotonic() {
        let mut last = 0;
        for b in 0..NBUCKETS - 1 {
            let e = upper_edge(b);
            assert!(e > last);
            last = e;
        }
        for us in [0, 999, 1000, 9_999, 10_000, 9_999_999] {
            assert!(upper_edge(bucket_of(us)) > us);
        }
    }
}

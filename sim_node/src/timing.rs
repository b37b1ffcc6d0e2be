//! Fixed-grid tick timing: tick k is due at `start + k·period`, computed from
//! the start instant (never `sleep(period)`, which drifts by the work time of
//! every tick). A tick whose work ends after the next grid time is an
//! *overrun*; it is counted, and the next tick starts at once (late) rather
//! than re-anchoring the grid, so sim time and wall time stay in step.

use std::time::{Duration, Instant};

/// The real-time schedule of one run.
#[derive(Clone, Debug)]
pub struct Grid {
    start: Instant,
    period: Duration,
}

impl Grid {
    /// A grid whose tick 0 is due at `start`, one tick per `period`.
    pub fn new(start: Instant, period: Duration) -> Self {
        Self { start, period }
    }

    /// Wall time at which tick `k` is due.
    pub fn due(&self, k: u64) -> Instant {
        // u32 multiplications would overflow after 2^32 ticks; nanos in u128 do not.
        let nanos = self.period.as_nanos() * u128::from(k);
        self.start + Duration::from_nanos(nanos.min(u128::from(u64::MAX)) as u64)
    }

    /// How far `now` is past the due time of tick `k` (zero if early).
    pub fn lateness(&self, k: u64, now: Instant) -> Duration {
        now.saturating_duration_since(self.due(k))
    }

    /// The grid's period.
    pub fn period(&self) -> Duration {
        self.period
    }

    /// Shift the grid so that tick `k` is due at `now` (after a pause: the
    /// paused interval is not an overrun).
    pub fn reanchor(&mut self, k: u64, now: Instant) {
        let offset = Duration::from_nanos((self.period.as_nanos() * u128::from(k)) as u64);
        self.start = now.checked_sub(offset).unwrap_or(now);
    }
}

/// Sleep until `deadline`, the last `spin` of it busy-waiting: `thread::sleep`
/// wakes late by the thread's timer slack plus the scheduler's wake-up time
/// (p50 ≈ 90 µs here at the default 50 µs slack), and a short spin absorbs it
/// at the cost of that much CPU per tick. `spin = 0` only sleeps.
pub fn sleep_until(deadline: Instant, spin: Duration) {
    let now = Instant::now();
    if deadline <= now {
        return;
    }
    let wake = deadline.checked_sub(spin).unwrap_or(now);
    if wake > now {
        std::thread::sleep(wake - now);
    }
    while Instant::now() < deadline {
        std::hint::spin_loop();
    }
}

/// Set the main thread's timer slack (ns) through procfs, without `unsafe`:
/// Linux rounds every sleep of a thread up by its slack (50 µs by default).
/// `/proc/self/timerslack_ns` is the thread-group leader's, i.e. the main
/// thread's — where the tick loop runs; threads started later inherit it.
pub fn set_main_thread_timer_slack_ns(ns: u64) -> std::io::Result<()> {
    std::fs::write("/proc/self/timerslack_ns", ns.max(1).to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn due_times_do_not_accumulate_error() {
        let t0 = Instant::now();
        let g = Grid::new(t0, Duration::from_nanos(33_333_333));
        assert_eq!(
            g.due(3_000_000) - t0,
            Duration::from_nanos(33_333_333 * 3_000_000)
        );
        assert_eq!(g.due(0), t0);
    }

    #[test]
    fn lateness_is_zero_when_early() {
        let t0 = Instant::now();
        let g = Grid::new(t0, Duration::from_millis(10));
        assert_eq!(g.lateness(5, t0), Duration::ZERO);
        assert_eq!(
            g.lateness(1, t0 + Duration::from_millis(12)),
            Duration::from_millis(2)
        );
    }

    #[test]
    fn sleep_until_with_a_spin_tail_is_never_early() {
        for spin_us in [0, 200] {
            let deadline = Instant::now() + Duration::from_millis(2);
            sleep_until(deadline, Duration::from_micros(spin_us));
            assert!(Instant::now() >= deadline);
        }
    }

    #[test]
    fn timer_slack_can_be_set_on_linux() {
        if std::path::Path::new("/proc/self/timerslack_ns").exists() {
            let before = std::fs::read_to_string("/proc/self/timerslack_ns").unwrap();
            set_main_thread_timer_slack_ns(1).unwrap();
            let v = std::fs::read_to_string("/proc/self/timerslack_ns").unwrap();
            assert_eq!(v.trim(), "1");
            std::fs::write("/proc/self/timerslack_ns", before.trim()).unwrap();
        }
    }

    #[test]
    fn reanchor_moves_the_grid() {
        let t0 = Instant::now();
        let mut g = Grid::new(t0, Duration::from_millis(10));
        let later = t0 + Duration::from_secs(5);
        g.reanchor(7, later);
        assert_eq!(g.due(7), later);
        assert_eq!(g.due(8), later + Duration::from_millis(10));
    }
}

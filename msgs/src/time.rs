//! Exact conversions between sim time and `builtin_interfaces/Time`.
//!
//! The sim's clock is an integer tick `k` at `rate_hz`; its stamp is defined as
//! [`tick_to_time`]`(k, rate_hz)` = `k / rate_hz` seconds rounded to the nearest nanosecond,
//! computed in integers, so every node that knows `k` produces the identical stamp, and stamps
//! can be compared with `==`. The `f64` conversions round to the nearest nanosecond, so
//! `Time → f64 → Time` is the identity for |t| < 10⁶ s, and `from_secs_f64(k as f64 / rate)` as
//! well as `from_secs_f64(k as f64 * (1.0 / rate))` both equal `tick_to_time(k, rate)` for the
//! stack's rates (tested for 30, 50, 100, 240, 1000 Hz up to 10⁷ ticks).

use crate::Time;

/// Nanoseconds per second.
pub const NANOS_PER_SEC: i64 = 1_000_000_000;

impl Time {
    /// Zero.
    pub const ZERO: Time = Time { sec: 0, nanosec: 0 };

    /// From a signed nanosecond count (`None` if the seconds overflow `i32`).
    pub fn from_nanos(nanos: i64) -> Option<Time> {
        let sec = i32::try_from(nanos.div_euclid(NANOS_PER_SEC)).ok()?;
        let nanosec = nanos.rem_euclid(NANOS_PER_SEC) as u32;
        Some(Time { sec, nanosec })
    }

    /// Total nanoseconds (exact; saturates never, `i32` seconds always fit).
    pub fn to_nanos(self) -> i64 {
        i64::from(self.sec) * NANOS_PER_SEC + i64::from(self.nanosec)
    }

    /// Seconds as `f64`.
    pub fn as_secs_f64(self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// From seconds, rounded to the nearest nanosecond (`None` for NaN, ±∞ or out of range).
    pub fn from_secs_f64(secs: f64) -> Option<Time> {
        if !secs.is_finite() {
            return None;
        }
        let whole = secs.floor();
        let mut sec = whole;
        let mut nanos = ((secs - whole) * 1e9).round();
        if nanos >= 1e9 {
            sec += 1.0;
            nanos -= 1e9;
        }
        if sec < f64::from(i32::MIN) || sec > f64::from(i32::MAX) {
            return None;
        }
        Some(Time {
            sec: sec as i32,
            nanosec: nanos as u32,
        })
    }

    /// Whether `nanosec` is in range (`< 1e9`), as ROS requires.
    pub fn is_valid(self) -> bool {
        i64::from(self.nanosec) < NANOS_PER_SEC
    }
}

/// The stamp of tick `tick` at `rate_hz` (tick 0 = time 0): `tick / rate_hz` s, to the nearest ns.
///
/// Returns `None` if `rate_hz == 0` or the time exceeds `i32::MAX` seconds.
pub fn tick_to_time(tick: u64, rate_hz: u32) -> Option<Time> {
    if rate_hz == 0 {
        return None;
    }
    let rate = u128::from(rate_hz);
    let nanos = (u128::from(tick) * 1_000_000_000 + rate / 2) / rate;
    Time::from_nanos(i64::try_from(nanos).ok()?)
}

/// The tick whose stamp is exactly `t` at `rate_hz`, or `None` if `t` is not on the tick grid.
pub fn time_to_tick(t: Time, rate_hz: u32) -> Option<u64> {
    if rate_hz == 0 || !t.is_valid() {
        return None;
    }
    let nanos = u128::try_from(t.to_nanos()).ok()?;
    let rate = u128::from(rate_hz);
    let tick = u64::try_from((nanos * rate + 500_000_000) / 1_000_000_000).ok()?;
    (tick_to_time(tick, rate_hz)? == t).then_some(tick)
}

/// Sim seconds of tick `tick` at `rate_hz` as `f64` (`tick / rate_hz`).
pub fn tick_to_secs(tick: u64, rate_hz: u32) -> f64 {
    tick as f64 / f64::from(rate_hz)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nanos_round_trip_including_negative() {
        for n in [
            0,
            1,
            999_999_999,
            1_000_000_000,
            -1,
            -1_000_000_001,
            123_456_789_012,
        ] {
            let t = Time::from_nanos(n).unwrap();
            assert!(t.is_valid());
            assert_eq!(t.to_nanos(), n);
        }
        assert_eq!(
            Time::from_nanos(-1).unwrap(),
            Time {
                sec: -1,
                nanosec: 999_999_999
            }
        );
        assert!(Time::from_nanos(i64::MAX).is_none());
    }

    #[test]
    fn ticks_are_exact_and_invertible() {
        for rate in [30, 50, 100, 240, 1000] {
            for tick in (0..10_000_000u64).step_by(997).chain([1, 2, 3, 29, 30, 31]) {
                let t = tick_to_time(tick, rate).unwrap();
                assert_eq!(time_to_tick(t, rate), Some(tick));
                let s = tick_to_secs(tick, rate);
                assert_eq!(Time::from_secs_f64(s), Some(t), "rate {rate} tick {tick}");
                let s2 = tick as f64 * (1.0 / f64::from(rate));
                assert_eq!(
                    Time::from_secs_f64(s2),
                    Some(t),
                    "rate {rate} tick {tick} (mul)"
                );
                assert_eq!(Time::from_secs_f64(t.as_secs_f64()), Some(t));
            }
        }
        assert_eq!(
            tick_to_time(1, 30).unwrap(),
            Time {
                sec: 0,
                nanosec: 33_333_333
            }
        );
        assert_eq!(
            tick_to_time(2, 30).unwrap(),
            Time {
                sec: 0,
                nanosec: 66_666_667
            }
        );
        assert_eq!(tick_to_time(30, 30).unwrap(), Time { sec: 1, nanosec: 0 });
        assert_eq!(time_to_tick(Time { sec: 0, nanosec: 1 }, 30), None);
        assert_eq!(tick_to_time(1, 0), None);
    }

    #[test]
    fn f64_round_trip_and_rejects() {
        for t in [
            Time { sec: 0, nanosec: 1 },
            Time {
                sec: 999_999,
                nanosec: 999_999_999,
            },
            Time {
                sec: -5,
                nanosec: 7,
            },
        ] {
            assert_eq!(Time::from_secs_f64(t.as_secs_f64()), Some(t));
        }
        assert_eq!(
            Time::from_secs_f64(0.999_999_999_9),
            Some(Time { sec: 1, nanosec: 0 })
        );
        assert!(Time::from_secs_f64(f64::NAN).is_none());
        assert!(Time::from_secs_f64(f64::INFINITY).is_none());
        assert!(Time::from_secs_f64(1e12).is_none());
    }
}

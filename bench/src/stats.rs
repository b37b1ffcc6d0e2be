//! Order statistics (nearest-rank percentiles) of µs samples.

use serde::Serialize;

/// Latency quantiles, µs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Latency {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest sample.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

/// Lateness quantiles, µs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Jitter {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest sample.
    pub max: f64,
}

/// Percentiles over all ticks, counting a tick without a command in time as +∞: `None` when
/// the percentile falls on such a tick (it is then beyond the command deadline).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Censored {
    /// Median.
    pub p50: Option<f64>,
    /// 99th percentile.
    pub p99: Option<f64>,
    /// 99.9th percentile.
    pub p999: Option<f64>,
}

/// [`Censored`] percentiles of sorted in-time `answered` samples plus `missed` ticks.
pub fn censored(answered_sorted: &[u32], missed: u64) -> Censored {
    let n = answered_sorted.len() as u64 + missed;
    let at = |q: f64| -> Option<f64> {
        if n == 0 {
            return None;
        }
        let rank = ((q * n as f64).ceil() as u64).clamp(1, n);
        answered_sorted
            .get((rank - 1) as usize)
            .map(|&x| f64::from(x))
    };
    Censored {
        p50: at(0.5),
        p99: at(0.99),
        p999: at(0.999),
    }
}

/// Nearest-rank percentile `q` (0..=1) of sorted `v` (0 if empty).
pub fn percentile(sorted: &[u32], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    f64::from(sorted[rank.clamp(1, sorted.len()) - 1])
}

/// Quantiles of `v` (sorted in place).
pub fn latency(v: &mut [u32]) -> Latency {
    v.sort_unstable();
    let mean = if v.is_empty() {
        0.0
    } else {
        v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64
    };
    Latency {
        p50: percentile(v, 0.50),
        p99: percentile(v, 0.99),
        p999: percentile(v, 0.999),
        max: v.last().map_or(0.0, |&x| f64::from(x)),
        mean: (mean * 10.0).round() / 10.0,
    }
}

/// p50 / p99 / max of `v` (sorted in place).
pub fn jitter(v: &mut [u32]) -> Jitter {
    v.sort_unstable();
    Jitter {
        p50: percentile(v, 0.50),
        p99: percentile(v, 0.99),
        max: v.last().map_or(0.0, |&x| f64::from(x)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank() {
        let mut v: Vec<u32> = (1..=1000).rev().collect();
        let l = latency(&mut v);
        assert_eq!((l.p50, l.p99, l.p999, l.max), (500.0, 990.0, 999.0, 1000.0));
        assert_eq!(latency(&mut []).p99, 0.0);
        assert_eq!(percentile(&[7], 0.999), 7.0);
        let sorted: Vec<u32> = (1..=99).collect();
        let c = censored(&sorted, 1);
        assert_eq!((c.p50, c.p99, c.p999), (Some(50.0), Some(99.0), None));
    }
}

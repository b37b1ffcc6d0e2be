//! Parsing what the sim writes: the `--latency-log` CSV and its log lines.

use std::path::Path;

use anyhow::{bail, Context as _};
/// Where a tick's command came from (the CSV's `source` column, by its label).
pub use sim_loop::Source;

/// One CSV row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Tick index.
    pub tick: u64,
    /// State publish → active command received, µs (None: not in time).
    pub latency_us: Option<u32>,
    /// Tick start after its grid time, µs.
    pub lateness_us: u32,
    /// Command source.
    pub source: Source,
}

/// Parse the text of a latency CSV (`tick,latency_us,lateness_us,source`).
pub fn parse_csv(text: &str) -> anyhow::Result<Vec<Tick>> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if i == 0 {
            if !line.starts_with("tick,") {
                bail!("unexpected latency CSV header {line:?}");
            }
            continue;
        }
        if line.is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 4 {
            bail!("latency CSV line {}: {line:?}", i + 1);
        }
        let source: Source = f[3]
            .parse()
            .with_context(|| format!("latency CSV line {}", i + 1))?;
        out.push(Tick {
            tick: f[0].parse().with_context(|| format!("line {}", i + 1))?,
            latency_us: if f[1].is_empty() {
                None
            } else {
                Some(f[1].parse().with_context(|| format!("line {}", i + 1))?)
            },
            lateness_us: f[2].parse().with_context(|| format!("line {}", i + 1))?,
            source,
        });
    }
    Ok(out)
}

/// Read and parse a latency CSV file.
pub fn read_csv(path: &Path) -> anyhow::Result<Vec<Tick>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    parse_csv(&text).with_context(|| format!("parsing {}", path.display()))
}

/// Remove ANSI colour escapes (tracing colours its output even into files).
pub fn strip_ansi(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for d in chars.by_ref() {
                if d.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// The sim's totals from its last line
/// (`sim stopped after N ticks: X overruns, Y stale, Z fallback, W rejected`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Totals {
    /// Ticks.
    pub ticks: u64,
    /// Overruns.
    pub overruns: u64,
    /// Stale ticks.
    pub stale: u64,
    /// Fallback ticks.
    pub fallback: u64,
    /// Rejected messages.
    pub rejected: u64,
}

fn number_before(s: &str, word: &str) -> Option<u64> {
    let i = s.find(word)?;
    s[..i].split_whitespace().last()?.parse().ok()
}

/// Find the "sim stopped after" line in a sim log.
pub fn totals(log: &str) -> Option<Totals> {
    let log = strip_ansi(log);
    let line = log
        .lines()
        .rev()
        .find(|l| l.contains("sim stopped after"))?;
    let rest = &line[line.find("sim stopped after")? + "sim stopped after".len()..];
    Some(Totals {
        ticks: number_before(rest, " ticks")?,
        overruns: number_before(rest, " overruns")?,
        stale: number_before(rest, " stale")?,
        fallback: number_before(rest, " fallback")?,
        rejected: number_before(rest, " rejected")?,
    })
}

/// Seconds since midnight (UTC) of a tracing line starting `2026-12-13T10:35:07.455878Z`.
pub fn line_time_s(line: &str) -> Option<f64> {
    let line = strip_ansi(line);
    let t = line.split_whitespace().next()?;
    let time = t.split('T').nth(1)?.trim_end_matches('Z');
    let mut it = time.split(':');
    let h: f64 = it.next()?.parse().ok()?;
    let m: f64 = it.next()?.parse().ok()?;
    let s: f64 = it.next()?.parse().ok()?;
    Some(h * 3600.0 + m * 60.0 + s)
}

/// Time of the first line containing `needle`, s since midnight.
pub fn time_of(log: &str, needle: &str) -> Option<f64> {
    log.lines()
        .find(|l| l.contains(needle))
        .and_then(line_time_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_and_totals() {
        let t = parse_csv("tick,latency_us,lateness_us,source\n0,,1,fallback\n1,250,3,active\n")
            .unwrap();
        assert_eq!(t[1].latency_us, Some(250));
        assert_eq!(t[0].source, Source::Fallback);
        let log = "\u{1b}[2m2026-12-13T10:35:07.455878Z\u{1b}[0m \u{1b}[32m INFO\u{1b}[0m sim: sim stopped \
                   after 5000 ticks: 101 overruns, 294 stale, 159 fallback, 320 rejected\n";
        let tot = totals(log).unwrap();
        assert_eq!(
            (
                tot.ticks,
                tot.overruns,
                tot.stale,
                tot.fallback,
                tot.rejected
            ),
            (5000, 101, 294, 159, 320)
        );
        let s = time_of(log, "stopped").unwrap();
        assert!((s - (10.0 * 3600.0 + 35.0 * 60.0 + 7.455878)).abs() < 1e-6);
    }
}

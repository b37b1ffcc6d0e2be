//! Command-line flags and the durations of a quick / full run (they differ only in durations).

use std::path::{Path, PathBuf};

use clap::Parser;

/// `bench [--quick] [--out bench/results.json] [--python PATH]`.
#[derive(Parser, Debug, Clone)]
#[command(
    name = "bench",
    about = "Benchmarks of the stack over DDS: Rust vs rclpy controller (alternating), latency, \
             jitter, max rate, lockstep throughput, ODE cost, resources"
)]
pub struct Cli {
    /// Short durations (about a minute in all); the full run differs only in durations.
    #[arg(long)]
    pub quick: bool,
    /// Where to write the JSON results.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Markdown file whose results section (between the `<!-- bench:results -->` markers) is
    /// rewritten; default: README.md next to `--out`.
    #[arg(long)]
    pub readme: Option<PathBuf>,
    /// Do not touch any README.
    #[arg(long)]
    pub no_readme: bool,
    /// Python with rclpy for the rclpy controller (else env STACK_PYTHON, else
    /// `<repo>/.venv/bin/python`).
    #[arg(long)]
    pub python: Option<PathBuf>,
    /// Directory with `sim_node` and `controller_node` (else env STACK_BIN_DIR, else the
    /// directory of this executable if it has them, else `<repo>/target/release`).
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
    /// Where child logs and latency CSVs go (default /tmp/bench-logs/<pid>).
    #[arg(long)]
    pub log_dir: Option<PathBuf>,
    /// Run the children (sim and controllers alike) under SCHED_FIFO with this priority (root):
    /// the stack's nodes through their `--thread-priority`, other programs under `chrt -f`.
    #[arg(long)]
    pub rt_prio: Option<u8>,
    /// The sim's tick-thread timer slack, ns (sim_node's --timer-slack-ns; its default is 1).
    #[arg(long)]
    pub timer_slack_ns: Option<u64>,
    /// Run only these sections (comma list of: ode, inproc, 30, 1k, peers, search, max,
    /// lockstep, viz; or `robots`, which runs alone: see `--robots`).
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// The robots scale measurement alone, for these robot counts in order (default with
    /// `--only robots`: 1,2,4,8,16,32): N robots (sim + active controller + standby, 30 Hz, real
    /// time) in /robot1…/robotN on one fresh domain each, stopping at the first N that does not
    /// hold. Writes the `robots` key of `--out` (the other keys are kept) and its own README
    /// section.
    #[arg(long, value_delimiter = ',', value_name = "N,N,...")]
    pub robots: Vec<u32>,
    /// With `--robots`: measure every N of the list, also after one did not hold.
    #[arg(long)]
    pub robots_all: bool,
    /// With `--robots`: seconds between two robots' starts (default 0: all at once).
    #[arg(long, default_value_t = 0.0, value_name = "S")]
    pub robots_stagger_s: f64,
    /// Override the measured length of every real-time segment, s.
    #[arg(long)]
    pub segment_s: Option<f64>,
    /// Skip the rclpy controller (Rust only; no ratio).
    #[arg(long)]
    pub no_rclpy: bool,
    /// The sim's scenario for the DDS runs (`leg`: both joints; the rclpy controller, a
    /// one-joint law, is skipped). The in-process and ODE sections stay on the ankle.
    #[arg(long, value_enum, default_value = "ankle")]
    pub scenario: control::ScenarioKind,
    /// Internal: be the echo side of the UDP ping-pong peer (the bench starts itself so).
    #[arg(long, hide = true)]
    pub udp_echo: bool,
}

/// How long each part runs.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Durations {
    /// Timed ODE ticks per substep count, s.
    pub ode_s: f64,
    /// In-process lockstep, s.
    pub inproc_s: f64,
    /// Sim time given to discovery before the measured window, s.
    pub warmup_s: f64,
    /// 30 Hz: segment length (s) and rounds (each round = one Rust + one rclpy segment).
    pub seg_30_s: f64,
    /// Rounds at 30 Hz.
    pub rounds_30: u32,
    /// 1 kHz segment length, s.
    pub seg_1k_s: f64,
    /// Rounds at 1 kHz.
    pub rounds_1k: u32,
    /// One probe of the max-rate search, s.
    pub probe_s: f64,
    /// Segment length at the max rate found, s.
    pub seg_max_s: f64,
    /// Rounds at the max rate found.
    pub rounds_max: u32,
    /// Lockstep run (wall time after matching), s.
    pub lockstep_s: f64,
    /// Measured window of each live-view (`viz`) segment, s.
    pub viz_s: f64,
}

impl Durations {
    /// `--quick`: about a minute in all.
    pub const QUICK: Durations = Durations {
        ode_s: 0.3,
        inproc_s: 1.0,
        warmup_s: 1.5,
        seg_30_s: 3.0,
        rounds_30: 1,
        seg_1k_s: 2.5,
        rounds_1k: 1,
        probe_s: 1.5,
        seg_max_s: 2.0,
        rounds_max: 1,
        lockstep_s: 2.0,
        viz_s: 3.0,
    };
    /// Full: 60 s per controller at 30 Hz, 1 kHz and the max rate (in 2 or 4 alternating
    /// segments).
    pub const FULL: Durations = Durations {
        ode_s: 2.0,
        inproc_s: 5.0,
        warmup_s: 1.5,
        seg_30_s: 30.0,
        rounds_30: 2,
        seg_1k_s: 15.0,
        rounds_1k: 4,
        probe_s: 10.0,
        seg_max_s: 15.0,
        rounds_max: 4,
        lockstep_s: 10.0,
        viz_s: 20.0,
    };
}

impl Cli {
    /// The JSON output: `--out`, else `bench/results.json` of the repository.
    pub fn out_path(&self) -> PathBuf {
        self.out
            .clone()
            .unwrap_or_else(|| repo_root().join("bench").join("results.json"))
    }

    /// The Markdown file that gets the results section: `--readme`, else `README.md` next to
    /// the JSON output; `None` with `--no-readme`.
    pub fn readme_path(&self) -> Option<PathBuf> {
        (!self.no_readme).then(|| {
            self.readme.clone().unwrap_or_else(|| {
                self.out_path()
                    .parent()
                    .map_or_else(|| PathBuf::from("README.md"), |p| p.join("README.md"))
            })
        })
    }

    /// Where the children's logs go: `--log-dir`, else `/tmp/bench-logs/<pid>`.
    pub fn log_dir_path(&self) -> PathBuf {
        self.log_dir.clone().unwrap_or_else(|| {
            PathBuf::from("/tmp/bench-logs").join(std::process::id().to_string())
        })
    }

    /// Durations of this run (with `--segment-s` applied).
    pub fn durations(&self) -> Durations {
        let mut d = if self.quick {
            Durations::QUICK
        } else {
            Durations::FULL
        };
        if let Some(s) = self.segment_s {
            d.seg_30_s = s;
            d.seg_1k_s = s;
            d.seg_max_s = s;
            d.probe_s = s;
        }
        d
    }

    /// Whether section `name` runs.
    pub fn wants(&self, name: &str) -> bool {
        self.only.is_empty() || self.only.iter().any(|s| s == name)
    }

    /// The robot counts of the robots measurement, if this run is one (`--robots` or
    /// `--only robots`); an error for a run that mixes it with other sections or asks for a
    /// count outside `1..=max`.
    pub fn robot_counts(&self, default: &[u32], max: u32) -> Result<Option<Vec<u32>>, String> {
        let by_only = self.only.iter().any(|s| s == "robots");
        if self.robots.is_empty() && !by_only {
            return Ok(None);
        }
        if self.only.iter().any(|s| s != "robots") {
            return Err(format!(
                "--robots runs alone: drop the other sections from --only ({})",
                self.only.join(",")
            ));
        }
        let list = if self.robots.is_empty() {
            default.to_vec()
        } else {
            self.robots.clone()
        };
        if let Some(bad) = list.iter().find(|n| **n == 0 || **n > max) {
            return Err(format!(
                "--robots {bad}: each count must be 1..={max} (3 DDS participants per robot;                  RustDDS has 120 participant ids per domain and host)"
            ));
        }
        Ok(Some(list))
    }
}

/// The workspace root (this crate's parent directory at build time).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Resolve a path flag, else an environment variable, else a default.
pub fn flag_env_default(flag: &Option<PathBuf>, env: &str, default: PathBuf) -> PathBuf {
    if let Some(p) = flag {
        return p.clone();
    }
    match std::env::var_os(env) {
        Some(v) if !v.is_empty() => PathBuf::from(v),
        _ => default,
    }
}

/// The directory holding `sim_node` / `controller_node`.
pub fn bin_dir(cli: &Cli) -> PathBuf {
    let fallback = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
        .filter(|d| d.join("sim_node").is_file() && d.join("controller_node").is_file())
        .unwrap_or_else(|| repo_root().join("target").join("release"));
    flag_env_default(&cli.bin_dir, "STACK_BIN_DIR", fallback)
}

/// Where a Python with rclpy may be, in order: `--python`, `$STACK_PYTHON`, the `.venv` that
/// `launch_scripts/setup.sh` creates in the workspace this bench was built from, the `.venv` of
/// the checkout around the executable (`<repo>/target/release/bench`), and `./.venv`.
pub fn python_candidates(cli: &Cli) -> Vec<PathBuf> {
    let venv = |root: &Path| root.join(".venv").join("bin").join("python");
    let mut v: Vec<PathBuf> = Vec::new();
    if let Some(p) = &cli.python {
        v.push(p.clone());
    }
    if let Some(p) = std::env::var_os("STACK_PYTHON").filter(|p| !p.is_empty()) {
        v.push(PathBuf::from(p));
    }
    v.push(venv(&repo_root()));
    if let Some(root) = std::env::current_exe()
        .ok()
        .as_deref()
        .and_then(Path::parent)
        .and_then(Path::parent)
        .and_then(Path::parent)
    {
        v.push(venv(root));
    }
    v.push(venv(Path::new(".")));
    v.dedup();
    v
}

/// The first of [`python_candidates`] that imports rclpy, or one line saying what was tried and
/// how to get one.
pub fn find_python(cli: &Cli) -> Result<PathBuf, String> {
    let tried = python_candidates(cli);
    // An explicit choice is the only one tried: a wrong `--python` is not silently replaced.
    let explicit = cli.python.is_some();
    for p in tried.iter().take(if explicit { 1 } else { tried.len() }) {
        let imports = p.is_file()
            && std::process::Command::new(p)
                .args(["-c", "import rclpy"])
                .stdin(std::process::Stdio::null())
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .status()
                .is_ok_and(|s| s.success());
        if imports {
            return Ok(p.clone());
        }
    }
    let shown: Vec<String> = tried
        .iter()
        .take(if explicit { 1 } else { tried.len() })
        .map(|p| p.display().to_string())
        .collect();
    Err(format!(
        "no Python with rclpy (tried {}): run launch_scripts/setup.sh (it creates .venv), or pass \
         --python PATH / set STACK_PYTHON",
        shown.join(", ")
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_explicit_python_without_rclpy_is_refused_in_one_line_naming_it() {
        let cli = Cli::parse_from(["bench", "--python", "/nonexistent/python"]);
        assert_eq!(
            python_candidates(&cli)[0],
            PathBuf::from("/nonexistent/python")
        );
        let why = find_python(&cli).expect_err("no such interpreter");
        assert!(why.contains("/nonexistent/python"), "{why}");
        assert!(why.contains("launch_scripts/setup.sh"), "{why}");
        assert!(!why.contains('\n'), "{why}");
    }

    #[test]
    fn robot_counts_come_from_robots_or_only_and_run_alone() {
        let counts = |args: &[&str]| {
            let mut v = vec!["bench"];
            v.extend_from_slice(args);
            Cli::parse_from(v).robot_counts(&[1, 2, 4], 39)
        };
        assert_eq!(counts(&[]), Ok(None));
        assert_eq!(counts(&["--only", "30"]), Ok(None));
        assert_eq!(counts(&["--robots", "1,8,16"]), Ok(Some(vec![1, 8, 16])));
        assert_eq!(counts(&["--only", "robots"]), Ok(Some(vec![1, 2, 4])));
        assert_eq!(
            counts(&["--only", "robots", "--robots", "3"]),
            Ok(Some(vec![3]))
        );
        for bad in [
            &["--robots", "0"][..],
            &["--robots", "2,40"],
            &["--robots", "2", "--only", "30,robots"],
        ] {
            let why = counts(bad).expect_err("refused");
            assert!(why.contains("--robots"), "{why}");
        }
    }

    #[test]
    fn the_setup_venv_is_a_candidate() {
        let cli = Cli::parse_from(["bench"]);
        let venv = repo_root().join(".venv").join("bin").join("python");
        assert!(python_candidates(&cli).contains(&venv));
    }
}

//! Child processes that never outlive the bench.
//!
//! Every child runs in its own process group (so a terminal ^C reaches only the bench, which
//! then stops them in order) with `PR_SET_PDEATHSIG = SIGKILL` (so they die even if the bench is
//! killed with SIGKILL). [`Child`]'s `Drop` sends SIGINT to the group, waits up to 3 s, then
//! SIGKILLs it: children are stopped on success, on error (`?` unwinds the guards) and on
//! SIGINT/SIGTERM (every wait loop polls [`interrupted`] and returns an error).
//!
//! Children must be spawned from the main thread: the parent-death signal fires when the
//! *thread* that forked them exits.

use std::fs::File;
use std::io::Read;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _};

static STOP: OnceLock<Arc<AtomicBool>> = OnceLock::new();

/// Route SIGINT/SIGTERM to a flag that every wait loop checks.
pub fn install_signal_handlers() -> anyhow::Result<()> {
    let flag = STOP.get_or_init(|| Arc::new(AtomicBool::new(false)));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(flag)).context("signal handler")?;
    }
    Ok(())
}

/// Whether SIGINT/SIGTERM arrived.
pub fn interrupted() -> bool {
    STOP.get().is_some_and(|f| f.load(Ordering::Relaxed))
}

/// Fail with "interrupted" if SIGINT/SIGTERM arrived.
pub fn check_interrupted() -> anyhow::Result<()> {
    if interrupted() {
        bail!("interrupted");
    }
    Ok(())
}

/// Sleep up to `d`, returning early (with an error) on SIGINT.
pub fn sleep_checked(d: Duration) -> anyhow::Result<()> {
    let end = Instant::now() + d;
    loop {
        check_interrupted()?;
        let now = Instant::now();
        if now >= end {
            return Ok(());
        }
        std::thread::sleep((end - now).min(Duration::from_millis(50)));
    }
}

/// Scheduling applied to a child between fork and exec.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Sched {
    /// SCHED_FIFO priority (1..=99), if any.
    pub rt_prio: Option<u8>,
    /// Timer slack of the sim's tick thread, ns (passed as `--timer-slack-ns`).
    pub timer_slack_ns: Option<u64>,
}

/// Whether `program` is one of the stack's nodes, which take `--thread-priority`.
fn is_stack_node(program: &Path) -> bool {
    matches!(
        program.file_name().and_then(|n| n.to_str()),
        Some("sim_node" | "controller_node")
    )
}

/// A running child process (see the module docs for how it is stopped).
#[derive(Debug)]
pub struct Child {
    /// Short name, for messages.
    pub name: String,
    /// Its combined stdout/stderr.
    pub log_path: PathBuf,
    child: std::process::Child,
    status: Option<ExitStatus>,
}

impl Child {
    /// Start `program args` with `env` added, output to `<log_dir>/<name>.log`.
    pub fn spawn(
        name: &str,
        program: &Path,
        args: &[String],
        env: &[(String, String)],
        log_dir: &Path,
        sched: Sched,
    ) -> anyhow::Result<Child> {
        std::fs::create_dir_all(log_dir).with_context(|| format!("{}", log_dir.display()))?;
        let log_path = log_dir.join(format!("{name}.log"));
        let out = File::create(&log_path).with_context(|| format!("{}", log_path.display()))?;
        let err = out.try_clone()?;
        // No `unsafe` pre-exec hook: util-linux does it. `setpriv --pdeathsig KILL`
        // kills the child if the bench dies; it execs in place, so the pid (and
        // process group) is the program's. SCHED_FIFO: the stack's nodes set it
        // themselves (`--thread-priority`, the flag a user would give; before
        // the rest, which may end in `--ros-args`), any other program runs
        // under `chrt -f P`, which also execs in place.
        let node_flag = sched.rt_prio.filter(|_| is_stack_node(program));
        let mut cmd = Command::new("setpriv");
        cmd.args(["--pdeathsig", "KILL", "--"]);
        if let (Some(p), None) = (sched.rt_prio, node_flag) {
            cmd.args(["chrt", "-f", &p.to_string()]);
        }
        cmd.arg(program);
        if let Some(p) = node_flag {
            cmd.args(["--thread-priority", &p.to_string()]);
        }
        cmd.args(args)
            .envs(env.iter().map(|(k, v)| (k, v)))
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .process_group(0);
        let child = cmd
            .spawn()
            .with_context(|| format!("starting {name} ({})", program.display()))?;
        Ok(Child {
            name: name.to_owned(),
            log_path,
            child,
            status: None,
        })
    }

    /// Its pid.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The exit status if it has exited (non-blocking).
    pub fn try_status(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            self.status = self.child.try_wait().ok().flatten();
        }
        self.status
    }

    /// Whether it is still running.
    pub fn alive(&mut self) -> bool {
        self.try_status().is_none()
    }

    /// Send `sig` (a name: "INT", "KILL", ...) to its process group, via kill(1).
    pub fn signal(&mut self, sig: &str) {
        if self.alive() {
            let _ = Command::new("kill")
                .args(["-s", sig, "--", &format!("-{}", self.child.id())])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status();
        }
    }

    /// Wait up to `timeout` for it to exit.
    pub fn wait_timeout(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let end = Instant::now() + timeout;
        loop {
            if let Some(s) = self.try_status() {
                return Some(s);
            }
            if Instant::now() >= end {
                return None;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// SIGINT, then SIGKILL after `grace`. Returns the exit status.
    pub fn stop(&mut self, grace: Duration) -> Option<ExitStatus> {
        self.signal("INT");
        if let Some(s) = self.wait_timeout(grace) {
            return Some(s);
        }
        self.signal("KILL");
        self.wait_timeout(Duration::from_secs(5))
    }

    /// Its log so far.
    pub fn output(&self) -> String {
        let mut s = String::new();
        if let Ok(mut f) = File::open(&self.log_path) {
            let _ = f.read_to_string(&mut s);
        }
        s
    }

    /// The last `n` lines of its log (for error messages).
    pub fn tail(&self, n: usize) -> String {
        let out = self.output();
        let lines: Vec<&str> = out.lines().collect();
        lines[lines.len().saturating_sub(n)..].join("\n")
    }

    /// Poll its log until it contains `needle` (error if it exits, times out or SIGINT).
    pub fn wait_for_line(&mut self, needle: &str, timeout: Duration) -> anyhow::Result<()> {
        let end = Instant::now() + timeout;
        loop {
            check_interrupted()?;
            if self.output().contains(needle) {
                return Ok(());
            }
            if let Some(s) = self.try_status() {
                bail!(
                    "{} exited ({s}) before printing {needle:?}:\n{}",
                    self.name,
                    self.tail(20)
                );
            }
            if Instant::now() >= end {
                bail!(
                    "{} did not print {needle:?} within {timeout:?}:\n{}",
                    self.name,
                    self.tail(20)
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Child {
    fn drop(&mut self) {
        if self.alive() {
            self.stop(Duration::from_secs(3));
        }
    }
}

/// CPU time and RSS of one process at one instant, from `/proc/PID/{stat,status}`.
#[derive(Debug, Clone, Copy)]
pub struct ProcSample {
    /// When it was read.
    pub at: Instant,
    /// utime + stime, clock ticks.
    pub cpu_ticks: u64,
    /// VmRSS, kB.
    pub rss_kb: u64,
    /// Threads of the process.
    pub threads: u32,
}

/// Read `/proc/PID/stat` and `/proc/PID/status` (None if the process is gone).
pub fn sample_proc(pid: u32) -> Option<ProcSample> {
    let at = Instant::now();
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name "(...)": state is field 3; utime, stime are 14, 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: u64 = f.get(11)?.parse().ok()?;
    let stime: u64 = f.get(12)?.parse().ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| -> u64 {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    };
    Some(ProcSample {
        at,
        cpu_ticks: utime + stime,
        rss_kb: field("VmRSS:"),
        threads: u32::try_from(field("Threads:")).unwrap_or(u32::MAX),
    })
}

/// Open file descriptors of a process (sockets included), from `/proc/PID/fd`.
pub fn open_fds(pid: u32) -> Option<usize> {
    Some(std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?.count())
}

/// Clock ticks per second for `/proc/PID/stat` times.
pub fn clk_tck() -> f64 {
    static TCK: std::sync::OnceLock<f64> = std::sync::OnceLock::new();
    *TCK.get_or_init(|| {
        Command::new("getconf")
            .arg("CLK_TCK")
            .output()
            .ok()
            .and_then(|o| String::from_utf8(o.stdout).ok())
            .and_then(|s| s.trim().parse::<f64>().ok())
            .filter(|t| *t > 0.0)
            .unwrap_or(100.0) // Linux's USER_HZ on every mainstream architecture
    })
}

/// CPU% (of one core) and max RSS over the samples taken at or after `from`.
pub fn usage_since(samples: &[ProcSample], from: Instant) -> Option<(f64, u64)> {
    let w: Vec<&ProcSample> = samples.iter().filter(|s| s.at >= from).collect();
    let (first, last) = (w.first()?, w.last()?);
    let dt = last.at.duration_since(first.at).as_secs_f64();
    if dt <= 0.0 {
        return None;
    }
    let cpu = (last.cpu_ticks.saturating_sub(first.cpu_ticks)) as f64 / clk_tck() / dt * 100.0;
    let rss = w.iter().map(|s| s.rss_kb).max().unwrap_or(0);
    Some((cpu, rss))
}

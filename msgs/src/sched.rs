//! Real-time scheduling of a node: the `thread_priority` parameter both nodes
//! share (ros2_control's controller manager has the same name and range).
//!
//! A priority of 1..=99 puts the node under `SCHED_FIFO` at that priority
//! before it starts any thread: Linux threads inherit their creator's policy,
//! so the tick loop, the DDS receive and event-loop threads and the node's
//! own helper threads all run under it. That is what the loop needs, because
//! its latency is the sum of the tick thread's wake-up and the DDS threads'
//! hand-offs, and one preempted hop makes a tick stale. 0 (the default)
//! leaves the process on the default scheduler: on a non-real-time kernel
//! with two CPUs a FIFO process can delay everything else on the host, so it
//! is the operator's choice, as `chrt -f` would be.
//!
//! The node's helper threads, off the loop's path (parameter and service
//! servers, diagnostics), start through [`spawn_helper`] and go back to the
//! default scheduler: threads of one FIFO priority do not preempt each other,
//! so a helper busy for a few milliseconds would otherwise hold a CPU against
//! the loop, as ros2_control keeps only its update thread real-time.
//!
//! When the kernel refuses (no `CAP_SYS_NICE`, `RLIMIT_RTPRIO` too low) the
//! node says so in one warning and runs on the default scheduler, as
//! ros2_control does: a node that cannot get real-time priority still works,
//! only with the default scheduler's latency.

use crate::param_table::{spec, Access, Default, ParamKind, ParamSpec, Rule};

/// The parameter's name (and, with `-` for `_`, its flag).
pub const THREAD_PRIORITY: &str = "thread_priority";

/// The highest `SCHED_FIFO` priority Linux accepts.
pub const MAX_PRIORITY: u8 = 99;

/// The `thread_priority` row of a node's parameter table, applied as `apply`.
pub const fn thread_priority_spec<A>(apply: A) -> ParamSpec<A> {
    spec(
        THREAD_PRIORITY,
        ParamKind::Integer,
        Default::Integer(0),
        "",
        "SCHED_FIFO priority of all the node's threads, set before they start (1..99; 0: the default scheduler); refused by the kernel: a warning, and the default scheduler",
        Rule::IntRange {
            min: 0,
            max: MAX_PRIORITY as i64,
        },
        Access::ReadOnly,
        false,
        apply,
    )
}

/// The scheduling a node ended up with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scheduling {
    /// The default scheduler (`thread_priority` 0).
    Default,
    /// `SCHED_FIFO` at this priority.
    Fifo(u8),
}

/// Why the kernel refused the priority.
#[derive(Debug, thiserror::Error)]
#[error("SCHED_FIFO priority {priority} refused: {reason}")]
pub struct SchedError {
    /// The priority asked for.
    pub priority: u8,
    /// What the kernel or the priority's range said.
    pub reason: String,
}

/// Put the calling thread, and every thread it starts afterwards, under
/// `SCHED_FIFO` at `priority` (0: leave it on the default scheduler). Call it
/// before the node starts a thread.
pub fn set_thread_priority(priority: u8) -> Result<Scheduling, SchedError> {
    use thread_priority::{
        set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy,
        ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
    };
    if priority == 0 {
        return Ok(Scheduling::Default);
    }
    let refused = |reason: String| SchedError { priority, reason };
    let value = ThreadPriorityValue::try_from(priority).map_err(refused)?;
    set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    )
    .map_err(|e| match e {
        thread_priority::Error::OS(code) => refused(format!(
            "{} (needs root, CAP_SYS_NICE or an RLIMIT_RTPRIO of at least {priority})",
            std::io::Error::from_raw_os_error(code)
        )),
        other => refused(other.to_string()),
    })?;
    Ok(Scheduling::Fifo(priority))
}

/// Apply a node's `thread_priority` and log the outcome: one info line when
/// it is set, one warning when the kernel refuses it (the node goes on with
/// the default scheduler).
pub fn apply_thread_priority(priority: u8) -> Scheduling {
    match set_thread_priority(priority) {
        Ok(Scheduling::Default) => Scheduling::Default,
        Ok(s) => {
            tracing::info!("{THREAD_PRIORITY} {priority}: all threads run under SCHED_FIFO");
            s
        }
        Err(e) => {
            tracing::warn!("{THREAD_PRIORITY}: {e}; running on the default scheduler");
            Scheduling::Default
        }
    }
}

/// Start a thread off the loop's path, named `name`: it runs `f` on the
/// default scheduler whatever `thread_priority` gave the node (see the
/// module docs).
pub fn spawn_helper<F, T>(name: &str, f: F) -> std::io::Result<std::thread::JoinHandle<T>>
where
    F: FnOnce() -> T + Send + 'static,
    T: Send + 'static,
{
    std::thread::Builder::new()
        .name(name.to_owned())
        .spawn(move || {
            leave_real_time();
            f()
        })
}

/// Put the calling thread back on the default scheduler (nice 0) if it runs
/// under a real-time policy; any other thread is left as it is.
fn leave_real_time() {
    use thread_priority::{
        set_thread_priority_and_policy, thread_native_id, thread_schedule_policy,
        NormalThreadSchedulePolicy, ThreadPriority, ThreadPriorityOsValue, ThreadSchedulePolicy,
    };
    if !matches!(
        thread_schedule_policy(),
        Ok(ThreadSchedulePolicy::Realtime(_))
    ) {
        return;
    }
    if let Err(e) = set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Os(ThreadPriorityOsValue::default()),
        ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Other),
    ) {
        tracing::warn!("a helper thread stays under SCHED_FIFO: {e}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ros2_client::ParameterValue;

    #[test]
    fn the_rule_is_the_kernels_range() {
        let s: ParamSpec<()> = thread_priority_spec(());
        for ok in [0, 1, 50, 99] {
            assert!(s.check(&ParameterValue::Integer(ok)).is_ok(), "{ok}");
        }
        for bad in [-1, 100, 1 << 40] {
            assert!(s.check(&ParameterValue::Integer(bad)).is_err(), "{bad}");
        }
        assert!(s.check(&ParameterValue::Double(50.0)).is_err());
    }

    #[test]
    fn zero_leaves_the_scheduler_alone() {
        assert_eq!(set_thread_priority(0).unwrap(), Scheduling::Default);
    }

    /// (policy, rt_priority) of the calling thread, from /proc (proc(5)).
    fn own_sched() -> (u32, u32) {
        let stat = std::fs::read_to_string("/proc/thread-self/stat").unwrap();
        let f: Vec<&str> = stat[stat.rfind(')').unwrap() + 2..].split(' ').collect();
        (f[41 - 3].parse().unwrap(), f[40 - 3].parse().unwrap())
    }

    /// Under SCHED_FIFO (root), a plain thread inherits it and a helper goes
    /// back to the default scheduler; without the right there is nothing to
    /// leave, and the helper still runs.
    #[test]
    fn helpers_leave_sched_fifo_and_plain_threads_keep_it() {
        std::thread::spawn(|| {
            let fifo = set_thread_priority(9).is_ok();
            let plain = std::thread::spawn(own_sched).join().unwrap();
            let helper = spawn_helper("helper", own_sched).unwrap().join().unwrap();
            assert_eq!(helper, (0, 0));
            if fifo {
                assert_eq!(plain, (1, 9));
            }
        })
        .join()
        .unwrap();
    }

    /// On a thread of its own, so the test runner's threads keep their policy:
    /// as root the policy is set and a thread started afterwards inherits it;
    /// without the right, the refusal says why. Either way nothing panics.
    #[test]
    fn fifo_is_set_and_inherited_or_refused_with_a_reason() {
        std::thread::spawn(|| match set_thread_priority(7) {
            Ok(s) => {
                assert_eq!(s, Scheduling::Fifo(7));
                let child = std::thread::spawn(|| {
                    let stat = std::fs::read_to_string("/proc/thread-self/stat").unwrap();
                    // Fields after the command's closing parenthesis: state is
                    // field 3, rt_priority 40 and policy 41 (proc(5)).
                    let rest = &stat[stat.rfind(')').unwrap() + 2..];
                    let f: Vec<&str> = rest.split(' ').collect();
                    (f[40 - 3].to_owned(), f[41 - 3].to_owned())
                })
                .join()
                .unwrap();
                assert_eq!(
                    child,
                    ("7".to_owned(), "1".to_owned()),
                    "rt_priority, policy"
                );
            }
            Err(e) => {
                assert_eq!(e.priority, 7);
                assert!(e.to_string().contains("refused"), "{e}");
            }
        })
        .join()
        .unwrap();
    }
}

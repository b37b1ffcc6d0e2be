//! Building a ros2-client [`Context`] that honours `ROS_DOMAIN_ID`, and starting a node's
//! spinner thread ([`spawn_spinner`]).
//!
//! ros2-client 0.12's `Context::new()` always joins domain 0; these helpers read the variable
//! like rcl does (unset or empty → 0) and validate it (0..=232, the range for which the RTPS
//! port formula stays below 65535 on Linux). Use one context per node (or per process): two
//! nodes in one context occasionally failed to match in our measurements.
//!
//! The participant receives user data by unicast only (as Fast DDS does by default): it does
//! not join or advertise the user-data multicast group, so traffic that a remote writer sends
//! for one node's readers is not delivered to every participant on the host. Discovery (SPDP)
//! still uses multicast.

use ros2_client::{Context, Node};

/// The largest domain id ROS 2 accepts on Linux.
pub const MAX_DOMAIN_ID: u16 = 232;

/// Why a context could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ContextError {
    /// `ROS_DOMAIN_ID` is not an integer.
    #[error("ROS_DOMAIN_ID={0:?} is not an integer (expected 0..=232)")]
    NotANumber(String),
    /// `ROS_DOMAIN_ID` (or the requested id) is out of range.
    #[error("ROS domain id {0} is out of range (expected 0..=232)")]
    OutOfRange(i64),
    /// `STACK_DDS_LEASE_S` is not a number of seconds in range.
    #[error("STACK_DDS_LEASE_S={0:?} is not a lease in seconds (expected 1..=86400)")]
    BadLease(String),
    /// RustDDS could not create the participant.
    #[error("could not create the DDS participant for domain {domain}: {source}")]
    Dds {
        /// The domain.
        domain: u16,
        /// The cause.
        #[source]
        source: ros2_client::CreateError,
    },
}

/// Parse a `ROS_DOMAIN_ID` value (`None` or empty → 0).
pub fn parse_domain_id(value: Option<&str>) -> Result<u16, ContextError> {
    let Some(raw) = value else { return Ok(0) };
    let trimmed = raw.trim();
    if trimmed.is_empty() {
        return Ok(0);
    }
    let id: i64 = trimmed
        .parse()
        .map_err(|_| ContextError::NotANumber(raw.to_string()))?;
    if !(0..=i64::from(MAX_DOMAIN_ID)).contains(&id) {
        return Err(ContextError::OutOfRange(id));
    }
    Ok(id as u16)
}

/// The domain id from the `ROS_DOMAIN_ID` environment variable (unset or empty → 0).
pub fn domain_id_from_env() -> Result<u16, ContextError> {
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(v) => parse_domain_id(Some(&v)),
        Err(std::env::VarError::NotPresent) => Ok(0),
        Err(std::env::VarError::NotUnicode(v)) => {
            Err(ContextError::NotANumber(v.to_string_lossy().into_owned()))
        }
    }
}

/// Environment variable: the DDS participant lease our nodes announce, in seconds (unset or
/// empty: [`DEFAULT_LEASE_S`]). The SPDP announcement period is a quarter of it
/// ([`announcement_period`]), so a peer notices a dead node within about the lease (plus its
/// own lease check, every 2 s in RustDDS) while up to three lost announcements in a row do not
/// end the lease.
pub const LEASE_ENV: &str = "STACK_DDS_LEASE_S";

/// The lease announced when `STACK_DDS_LEASE_S` is unset, in seconds: a node that died or lost
/// its link is dropped from its peers' discovery in 6–8 s on a LAN.
///
/// Defaults elsewhere: RustDDS 50 s (announced every 10 s), Fast DDS 20 s (every 3 s), Cyclone
/// DDS 10 s. Ours is shorter because the stack recovers from a lease expiry (rediscovery
/// re-matches the endpoints) and the graph (`ros2 node list`, the sim's view of who is there)
/// should stop showing a dead controller within seconds; it is not shorter still because every
/// expiry costs a rediscovery, and a process stalled for a lease (a loaded host, a debugger)
/// is then dropped too. Announcements every 1.5 s cost one ~0.3 kB multicast datagram per node.
pub const DEFAULT_LEASE_S: f64 = 6.0;

/// The shortest lease accepted (four announcements of 0.25 s).
pub const MIN_LEASE_S: f64 = 1.0;
/// The longest lease accepted (one day; DDS allows longer, nothing here needs it).
pub const MAX_LEASE_S: f64 = 86_400.0;

/// Parse a `STACK_DDS_LEASE_S` value (`None` or empty → [`DEFAULT_LEASE_S`]).
pub fn parse_lease(value: Option<&str>) -> Result<std::time::Duration, ContextError> {
    let raw = value.unwrap_or_default();
    let trimmed = raw.trim();
    if trimmed.is_empty() {
        return Ok(std::time::Duration::from_secs_f64(DEFAULT_LEASE_S));
    }
    match trimmed.parse::<f64>() {
        Ok(s) if (MIN_LEASE_S..=MAX_LEASE_S).contains(&s) => {
            Ok(std::time::Duration::from_secs_f64(s))
        }
        _ => Err(ContextError::BadLease(raw.to_string())),
    }
}

/// The SPDP announcement period for a lease: a quarter of it.
pub fn announcement_period(lease: std::time::Duration) -> std::time::Duration {
    lease / 4
}

/// The largest serialized user sample, in bytes, that our nodes' DDS readers
/// accept; a larger one is refused on its first fragment, before anything is
/// allocated or assembled for it, and reported as `SampleRejected` (the sim
/// counts it as `too_large`).
///
/// Without a bound one huge sample costs the participant's single event
/// loop its whole size in reassembly, and under load the repair of its lost
/// fragments floods the socket that the active controller's commands arrive
/// on. 1 MiB is far above any sample of the contract (a 64-joint
/// `JointState`, an 11 kB `/diagnostics`, a parameter request with a 60 kB
/// string) and far below what a hostile sender can publish.
pub const MAX_SAMPLE_BYTES: usize = 1 << 20;

/// A context on the given domain.
pub fn ros_context_for_domain(domain: u16) -> Result<Context, ContextError> {
    if domain > MAX_DOMAIN_ID {
        return Err(ContextError::OutOfRange(i64::from(domain)));
    }
    let lease = parse_lease(std::env::var(LEASE_ENV).ok().as_deref())?;
    rustdds::DomainParticipantBuilder::new(domain)
        .user_traffic_multicast(false)
        .max_sample_size(Some(MAX_SAMPLE_BYTES))
        .participant_lease(lease, announcement_period(lease))
        .build()
        .map_err(ros2_client::CreateError::from)
        .and_then(Context::from_domain_participant)
        .map_err(|source| ContextError::Dds { domain, source })
}

/// A context on the domain named by `ROS_DOMAIN_ID`.
pub fn ros_context() -> Result<Context, ContextError> {
    ros_context_for_domain(domain_id_from_env()?)
}

/// Why a node's spinner thread could not be started.
#[derive(Debug, thiserror::Error)]
pub enum SpinnerError {
    /// ros2-client refused to make a spinner (one already exists for this node).
    #[error("ros2-client spinner: {0:?}")]
    Create(ros2_client::CreateError),
    /// The OS could not start the thread.
    #[error("spawning the ros-spinner thread: {0}")]
    Spawn(#[from] std::io::Error),
}

/// Run the node's ros2-client spinner (graph events, parameter services, `/rosout`) on its own
/// thread, named `ros-spinner` so it is recognisable in `top -H` and in profiles.
///
/// A dedicated OS thread rather than a task on the node's executor: the nodes' control loops
/// block on fixed-grid deadlines, and the spinner must keep answering discovery and parameter
/// requests while they do. It runs until the node is dropped; an error it stops with is logged.
pub fn spawn_spinner(node: &mut Node) -> Result<(), SpinnerError> {
    let spinner = node.spinner().map_err(SpinnerError::Create)?;
    crate::sched::spawn_helper("ros-spinner", move || {
        if let Err(e) = smol::block_on(spinner.spin()) {
            tracing::error!("spinner stopped: {e:?}");
        }
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_domain_ids() {
        assert_eq!(parse_domain_id(None).unwrap(), 0);
        assert_eq!(parse_domain_id(Some("")).unwrap(), 0);
        assert_eq!(parse_domain_id(Some(" 42 ")).unwrap(), 42);
        assert_eq!(parse_domain_id(Some("232")).unwrap(), 232);
        assert!(matches!(
            parse_domain_id(Some("233")),
            Err(ContextError::OutOfRange(233))
        ));
        assert!(matches!(
            parse_domain_id(Some("-1")),
            Err(ContextError::OutOfRange(-1))
        ));
        assert!(matches!(
            parse_domain_id(Some("abc")),
            Err(ContextError::NotANumber(_))
        ));
        assert!(ros_context_for_domain(233).is_err());
    }

    #[test]
    fn parses_leases() {
        let default = std::time::Duration::from_secs_f64(DEFAULT_LEASE_S);
        assert_eq!(parse_lease(None).unwrap(), default);
        assert_eq!(parse_lease(Some(" ")).unwrap(), default);
        assert_eq!(
            parse_lease(Some("3")).unwrap(),
            std::time::Duration::from_secs(3)
        );
        assert_eq!(
            parse_lease(Some("2.5")).unwrap(),
            std::time::Duration::from_millis(2500)
        );
        assert_eq!(
            announcement_period(default),
            std::time::Duration::from_millis(1500)
        );
        for bad in ["0.5", "0", "-3", "NaN", "inf", "1e9", "abc"] {
            assert!(
                matches!(parse_lease(Some(bad)), Err(ContextError::BadLease(_))),
                "{bad}"
            );
        }
    }
}

//! The nodes' log setup: `tracing` to stderr, `RUST_LOG` honoured, and
//! RustDDS / ros2-client kept to errors and warnings by default (they log
//! every discovery event at info); `--log-level` of a `--ros-args` section sets the filter.

/// Install the stderr subscriber (call once, first thing in `main`).
pub fn init() {
    init_with(None)
}

/// Install the stderr subscriber with `filter` (what `--log-level` asks for,
/// [`crate::ros_args::NodeArgs::log_filter`]) when given: an explicit `--log-level` wins over
/// `RUST_LOG`, which wins over the default.
pub fn init_with(filter: Option<String>) {
    let filter = match filter {
        Some(f) => tracing_subscriber::EnvFilter::new(f),
        None => tracing_subscriber::EnvFilter::try_from_default_env()
            .unwrap_or_else(|_| "info,rustdds=error,ros2_client=warn".into()),
    };
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();
}

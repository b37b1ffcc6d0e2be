//! The nodes' log setup: `tracing` to stderr, `RUST_LOG` honoured, and
//! RustDDS / ros2-client kept to errors and warnings by default (they log
//! every discovery event at info).

/// Install the stderr subscriber (call once, first thing in `main`).
pub fn init() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "info,rustdds=error,ros2_client=warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
}

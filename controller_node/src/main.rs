//! `controller_node` binary: parse flags, resolve the law, run.

use controller_node::config::{Cli, ControllerConfig};

fn main() {
    msgs::logging::init();
    let cli: Cli = msgs::cli::parse_or_exit("controller_node");
    let cfg = match ControllerConfig::resolve(&cli) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("controller_node: error: {e}");
            std::process::exit(2);
        }
    };
    if let Err(e) = controller_node::node::run(cfg) {
        eprintln!("controller_node: error: {e:#}");
        std::process::exit(1);
    }
}

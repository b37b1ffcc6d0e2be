//! `sim_node` binary: parse flags, resolve the configuration, run.

use sim_node::config::{Cli, SimConfig};

fn main() {
    msgs::logging::init();
    let cli: Cli = msgs::cli::parse_or_exit("sim_node");
    let cfg = match SimConfig::resolve(&cli) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("sim_node: error: {e}");
            std::process::exit(2);
        }
    };
    if let Err(e) = sim_node::node::run(cfg) {
        eprintln!("sim_node: error: {e:#}");
        std::process::exit(1);
    }
}

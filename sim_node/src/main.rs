//! `sim_node` binary: parse flags and `--ros-args`, resolve the configuration, run.

use sim_node::config::{Cli, SimConfig, FLAG_ALIASES};

fn main() {
    let (cli, node): (Cli, _) = msgs::cli::node_or_exit(
        "sim_node",
        |c| SimConfig::default_node_name(c).to_owned(),
        FLAG_ALIASES,
    );
    let cfg = match SimConfig::resolve_with(&cli, &node) {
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

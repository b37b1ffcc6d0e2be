//! `controller_node` binary: parse flags and `--ros-args`, resolve the law, run.

use controller_node::config::{Cli, ControllerConfig};

fn main() {
    let (cli, node): (Cli, _) =
        msgs::cli::node_or_exit("controller_node", ControllerConfig::default_node_name, &[]);
    let cfg = match ControllerConfig::resolve_with(&cli, &node) {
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

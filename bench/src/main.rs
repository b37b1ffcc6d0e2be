//! `bench` binary: parse flags, run the whole benchmark, write the JSON (and README section),
//! print the table. Exit 1 on error, 130 when interrupted (children are killed either way).

use clap::Parser;

fn main() {
    let cli = bench::cli::Cli::parse();
    if cli.udp_echo {
        if let Err(e) = bench::peers::udp_echo() {
            eprintln!("bench --udp-echo: error: {e:#}");
            std::process::exit(1);
        }
        return;
    }
    if let Err(e) = bench::procs::install_signal_handlers() {
        eprintln!("bench: error: {e:#}");
        std::process::exit(1);
    }
    match bench::plan::run(&cli) {
        Ok(()) => {}
        Err(e) => {
            eprintln!("bench: error: {e:#}");
            let code = if bench::procs::interrupted() { 130 } else { 1 };
            std::process::exit(code);
        }
    }
}

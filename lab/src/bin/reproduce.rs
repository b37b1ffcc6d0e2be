//! `reproduce figN|all [--out DIR]`: regenerate the paper's figures (2, 4, 7, 8, 9, 10, 11, and 12: zoh vs ode design) from
//! the discrete theory and in-process lockstep runs; each writes `DIR/figN.png` (Fig 11 also
//! `DIR/fig11_sweep.csv`) and prints the numbers behind it; `DIR/numbers.txt` gets those numbers
//! (without the wall times), the text a test compares with the committed `docs/figures/`.
//! A progress bar on stderr when it is a terminal. Bad input: one line, exit 2.
#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use lab::figures::{reproduce, write_numbers, FIGURES};

#[derive(Parser, Debug)]
#[command(
    name = "reproduce",
    version,
    about = "Regenerate the paper's figures: fig2 fig4 fig7 fig8 fig9 fig10 fig11 fig12 or all"
)]
struct Cli {
    /// Figures to produce: fig2, fig4, fig7, fig8, fig9, fig10, fig11, fig12, or all.
    #[arg(required = true, value_name = "FIGURE")]
    figures: Vec<String>,
    /// Output directory for the PNGs.
    #[arg(long, default_value = "out/figures")]
    out: PathBuf,
}

fn main() -> ExitCode {
    let cli: Cli = msgs::cli::parse_or_exit("reproduce");
    let mut ids: Vec<String> = Vec::new();
    for f in &cli.figures {
        let f = f.to_ascii_lowercase();
        if f == "all" {
            ids.extend(FIGURES.iter().map(|s| s.to_string()));
        } else {
            let id = if f.starts_with("fig") {
                f
            } else {
                format!("fig{f}")
            };
            ids.push(id);
        }
    }
    for id in &ids {
        if !FIGURES.contains(&id.as_str()) {
            return lab::report_error(
                "reproduce",
                &lab::LabError::input(format!(
                    "unknown figure '{id}'; valid: {}, all",
                    FIGURES.join(", ")
                )),
            );
        }
    }
    // `ProgressBar::new` draws on stderr and hides itself when stderr is not a terminal.
    let bar = ProgressBar::new(ids.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let mut reports = Vec::with_capacity(ids.len());
    for id in &ids {
        bar.set_message(id.clone());
        match reproduce(id, &cli.out) {
            Ok(rep) => {
                let files: Vec<String> =
                    rep.files.iter().map(|p| p.display().to_string()).collect();
                bar.suspend(|| {
                    println!("{} → {}", rep.id, files.join(", "));
                    for l in rep.lines.iter().chain(&rep.timing) {
                        println!("  {l}");
                    }
                });
                reports.push(rep);
                bar.inc(1);
            }
            Err(e) => {
                bar.abandon();
                return lab::report_error("reproduce", &e);
            }
        }
    }
    bar.finish_and_clear();
    match write_numbers(&reports, &cli.out) {
        Ok(p) => println!("numbers → {}", p.display()),
        Err(e) => return lab::report_error("reproduce", &e),
    }
    ExitCode::SUCCESS
}

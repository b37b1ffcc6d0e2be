//! `plot`: a rosbag2 MCAP bag (or an in-process lockstep run with `--run`) → PNG (and SVG with
//! `--svg`) with θ(t) from ODE, the applied torque, the controller in charge shaded, the
//! discrete-theory prediction overlaid from each impulse, and ODE − theory RMS / peak in the
//! caption; prints a short summary (peak |θ| and when, settle time, who held it when).
//! Bad input: one line on stderr, exit 2.
//!
//! ```text
//! plot BAG_DIR [--namespace NS] [--out FILE.png] [--svg] [--law-of NAME=LAW,..] [--k K1,K2]
//!              [--impulse-at T:TORQUE]
//! plot --run [--scenario ankle|falling_body|leg] [--law gains] [--k 320,25] [--impulse-at 0:1]
//!            [--switch-at T:LAW,..] [--duration 5] [--substeps 1] [--no-ground] [--out FILE.png]
//! ```
//!
//! A bag or run of several joints (the leg) gets one θ panel and one torque panel per joint with
//! the MIMO theory; its laws use the leg's own `Q` and `K` (`q` of `--params` is the one-joint
//! one; `--k` takes the leg's 2×4 K, 8 numbers) with the other knobs of `--params`
//! (`design_model`, `r`, …) on every joint.
//!
//! A bag of several robots in namespaces (`record` of `/robot1/joint_states`,
//! `/robot2/joint_states`, …) is plotted one robot at a time: `--namespace /robot2` (or
//! `robot2`); without it such a bag is refused with the namespaces it holds. A bag of one robot
//! needs no flag, whatever its namespace.
#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use control::law::{Law, LawParams};
use lab::analysis::Trace;
use lab::bag::{read_bag, TraceOptions};
use lab::plot::{plot_trace, PlotOptions};
use lab::run::{parse_switches, run_in_process, RunSpec};
use lab::LabError;
use sim_core::{ScenarioConfig, ScenarioKind};
use sim_loop::parse_impulses;

#[derive(Parser, Debug)]
#[command(
    name = "plot",
    version,
    about = "Plot a rosbag2 MCAP bag (or an in-process lockstep run) with the discrete-theory overlay"
)]
struct Cli {
    /// Bag folder (with <name>_0.mcap and metadata.yaml) or .mcap file. Omit with --run.
    #[arg(required_unless_present = "run", conflicts_with = "run")]
    bag: Option<PathBuf>,
    /// Run an in-process lockstep run instead of reading a bag.
    #[arg(long)]
    run: bool,
    /// Bag: the robot to plot, by its namespace (`/robot2` or `robot2`: the topics
    /// `/robot2/joint_states`, ...; `/` for the root namespace). Needed when the bag holds
    /// several robots.
    #[arg(long, visible_alias = "ns", value_name = "NS", conflicts_with = "run")]
    namespace: Option<String>,
    /// Output PNG (default: <bag>.png next to the bag, or out/plots/run.png).
    #[arg(long, short)]
    out: Option<PathBuf>,
    /// Also write an SVG next to the PNG.
    #[arg(long)]
    svg: bool,
    /// Scenario (run: what to simulate; bag: which plant the theory uses, default from the joint).
    #[arg(long, value_enum)]
    scenario: Option<ScenarioKind>,
    /// Law (run: the first law in charge, default gains; bag: force this law for every controller).
    #[arg(long)]
    law: Option<String>,
    /// Bag: map controller names that are not law names, NAME=LAW[,NAME=LAW…].
    #[arg(long)]
    law_of: Option<String>,
    /// Gain K of the gains law, row-major: K1,K2 for one joint, the 2×4 K (8 numbers) for the leg.
    #[arg(long)]
    k: Option<String>,
    /// Law parameters as JSON (control::LawParams, e.g. '{"q": [[10,0],[0,1]], "r": 0.1}').
    #[arg(long)]
    params: Option<String>,
    /// Impulses T:TORQUE[,…] (N·m for one tick). Run default 0:1; for a bag this replaces
    /// /impulse and the inference.
    #[arg(long)]
    impulse_at: Option<String>,
    /// Run: controller switches T:LAW[,…].
    #[arg(long)]
    switch_at: Option<String>,
    /// Run: sim duration (s).
    #[arg(long, default_value_t = 5.0)]
    duration: f64,
    /// Run: ODE substeps per tick.
    #[arg(long, default_value_t = 1)]
    substeps: u32,
    /// Run: control rate (Hz).
    #[arg(long, default_value_t = 30.0)]
    rate: f64,
    /// Run: no ground plane under the ankle or the leg.
    #[arg(long)]
    no_ground: bool,
    /// Settle threshold (rad).
    #[arg(long, default_value_t = lab::analysis::SETTLE_RAD)]
    settle_rad: f64,
    /// Title.
    #[arg(long)]
    title: Option<String>,
}

fn law_arg(s: &str) -> lab::Result<Law> {
    s.parse()
        .map_err(|e: control::ControlError| LabError::input(format!("--law: {e}")))
}

fn params_from(cli: &Cli) -> lab::Result<LawParams> {
    let p = match &cli.params {
        Some(j) => serde_json::from_str::<LawParams>(j)
            .map_err(|e| LabError::input(format!("--params: {e}")))?,
        None => LawParams::default(),
    };
    Ok(p)
}

/// `--k`: the numbers of K row-major (2 for one joint, 8 for the leg; the count is checked
/// against the plant's joints).
fn gain_k_from(cli: &Cli) -> lab::Result<Option<Vec<f64>>> {
    let Some(k) = &cli.k else {
        return Ok(None);
    };
    let v: Vec<f64> = k
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| LabError::input(format!("--k '{k}' is not a list of numbers")))?;
    if !v.iter().all(|x| x.is_finite()) {
        return Err(LabError::input(format!("--k '{k}' must be finite numbers")));
    }
    Ok(Some(v))
}

fn scenario_of(cli: &Cli) -> lab::Result<ScenarioConfig> {
    let mut sc = ScenarioConfig::default_for(cli.scenario.unwrap_or(ScenarioKind::Ankle));
    match &mut sc {
        ScenarioConfig::Ankle(a) => a.ground = !cli.no_ground,
        ScenarioConfig::Leg(l) => l.ground = !cli.no_ground,
        ScenarioConfig::FallingBody(_) => {}
    }
    if !(cli.rate.is_finite() && cli.rate > 0.0) {
        return Err(LabError::input(format!(
            "--rate must be > 0, got {}",
            cli.rate
        )));
    }
    let c = sc.common_mut();
    c.substeps = cli.substeps;
    c.control_period_s = 1.0 / cli.rate;
    sc.validate()?;
    Ok(sc)
}

fn run(cli: &Cli) -> lab::Result<String> {
    let params = params_from(cli)?;
    let gain_k = gain_k_from(cli)?;
    let opt = PlotOptions {
        title: cli.title.clone(),
        settle_rad: cli.settle_rad,
        ..PlotOptions::default()
    };
    if !(cli.settle_rad.is_finite() && cli.settle_rad > 0.0) {
        return Err(LabError::input(format!(
            "--settle-rad must be > 0, got {}",
            cli.settle_rad
        )));
    }
    let (trace, default_out): (Trace, PathBuf) = if cli.run {
        let sc = scenario_of(cli)?;
        let law = cli
            .law
            .as_deref()
            .map(law_arg)
            .transpose()?
            .unwrap_or(Law::Gains);
        let impulses = parse_impulses(cli.impulse_at.as_deref().unwrap_or("0:1"))?;
        let switches = parse_switches(cli.switch_at.as_deref().unwrap_or(""), &params)?;
        let spec = RunSpec {
            params,
            gain_k,
            switches,
            impulses,
            ..RunSpec::new(sc, law, 0.0, cli.duration)
        };
        let r = run_in_process(&spec)?;
        let label = format!(
            "in-process lockstep run ({}, {} substep{})",
            match sc.kind() {
                ScenarioKind::Ankle => "ankle",
                ScenarioKind::FallingBody => "falling body",
                ScenarioKind::Leg => "leg",
            },
            cli.substeps,
            if cli.substeps == 1 { "" } else { "s" }
        );
        (
            Trace::from_run(&r, label),
            PathBuf::from("out/plots/run.png"),
        )
    } else {
        let path = cli
            .bag
            .clone()
            .ok_or_else(|| LabError::input("give a bag folder or --run"))?;
        let bag = read_bag(&path, cli.namespace.as_deref())?;
        for w in &bag.warnings {
            eprintln!("plot: warning: {w}");
        }
        let mut law_of = Vec::new();
        for item in cli
            .law_of
            .as_deref()
            .unwrap_or("")
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
        {
            let (n, l) = item
                .split_once('=')
                .ok_or_else(|| LabError::input(format!("--law-of '{item}' is not NAME=LAW")))?;
            law_of.push((n.trim().to_string(), law_arg(l.trim())?));
        }
        let topt = TraceOptions {
            scenario: cli.scenario.map(ScenarioConfig::default_for),
            params,
            gain_k,
            law_of,
            law: cli.law.as_deref().map(law_arg).transpose()?,
            impulses: cli.impulse_at.as_deref().map(parse_impulses).transpose()?,
            joint: None,
        };
        let trace = bag.to_trace(&topt)?;
        let name = path.file_name().map_or("bag".to_string(), |n| {
            n.to_string_lossy().trim_end_matches(".mcap").to_string()
        });
        // One image per robot: `bag_robot2.png` next to `bag`.
        let robot = bag.robot().map_or(String::new(), |ns| {
            format!("_{}", ns.trim_start_matches('/').replace('/', "_"))
        });
        let out = path.with_file_name(format!("{name}{robot}.png"));
        (trace, out)
    };
    let png = cli.out.clone().unwrap_or(default_out);
    let svg = cli.svg.then(|| png.with_extension("svg"));
    plot_trace(&trace, &png, svg.as_deref(), &opt)
}

fn main() -> ExitCode {
    let cli: Cli = msgs::cli::parse_or_exit("plot");
    match run(&cli) {
        Ok(summary) => {
            print!("{summary}");
            ExitCode::SUCCESS
        }
        Err(e) => lab::report_error("plot", &e),
    }
}

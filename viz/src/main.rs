//! `viz`: a live view of the stack. A ROS 2 node (over DDS, like `record`) that reads
//! `/joint_states`, `/joint_command`, `/active_controller` and `/diagnostics` and serves them
//! with the **Foxglove WebSocket protocol** (official `foxglove` crate) on `ws://HOST:8765`,
//! plus a 3D scene of the bodies (`/viz/scene`, `foxglove.SceneUpdate`) redrawn on every state;
//! and a self-contained page on `http://HOST:8080/` that draws the body and a scrolling θ/τ plot
//! from the same WebSocket, with buttons to push (impulse) and to switch the active controller.
//!
//! Read-only by default. `--allow-publish` advertises the protocol's client-publish capability
//! for a JSON `/impulse` channel only; viz validates each impulse and forwards it as a
//! `geometry_msgs/msg/WrenchStamped` on `/impulse`. A controller switch goes through the sim's
//! `active_controller` parameter (rcl_interfaces SetParameters), so the sim's refusal reason is
//! what the page shows.
//!
//! The geometry comes from the sim's read-only parameters (`scenario`, `length_m`) read at start
//! over its parameter services; without an answer within `--sim-timeout-s`, from the flags (the
//! scenario's defaults otherwise).
#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod channels;
mod dds;
mod http;
mod input;
mod scene;
mod server;

use std::{
    sync::{
        atomic::{AtomicBool, Ordering},
        mpsc, Arc,
    },
    time::{Duration, Instant},
};

use anyhow::{Context as _, Result};
use clap::Parser;
use tracing::{info, warn};

#[derive(Parser, Debug)]
#[command(
    name = "viz",
    about = "Live view: a Foxglove WebSocket server and a browser page for the running stack",
    after_help = "ROS_DOMAIN_ID is honoured. Connect the Foxglove app to ws://HOST:PORT \
                  (Open connection → Foxglove WebSocket); open http://HOST:HTTP_PORT/ in a browser. \
                  Use --host 0.0.0.0 to serve the LAN (no authentication: only on trusted networks)."
)]
struct Cli {
    /// Address to bind both servers to (0.0.0.0 for the LAN).
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// Foxglove WebSocket port (0 = any free port, printed).
    #[arg(long, default_value_t = 8765)]
    port: u16,
    /// Port of the page's HTTP server (0 = any free port, printed).
    #[arg(long, default_value_t = 8080)]
    http_port: u16,
    /// Let clients publish impulses on /impulse (nothing else).
    #[arg(long)]
    allow_publish: bool,
    /// Largest |torque| of a client's impulse (N·m).
    #[arg(long, default_value_t = 20.0)]
    max_impulse_nm: f64,
    /// The sim's node name (its parameter services are /NAME/get_parameters, /NAME/set_parameters).
    #[arg(long, default_value = msgs::nodes::SIM)]
    sim_node: String,
    /// How long to wait for the sim's parameters at start (s) before using the flags.
    #[arg(long, default_value_t = 5.0)]
    sim_timeout_s: f64,
    /// Scenario when the sim does not answer (ankle | falling_body).
    #[arg(long, default_value = "ankle")]
    scenario: String,
    /// Ankle rod length when the sim does not answer (m; default: the sim's default).
    #[arg(long)]
    length_m: Option<f64>,
    /// viz's node name.
    #[arg(long, default_value = "viz")]
    node_name: String,
}

fn main() {
    msgs::logging::init();
    if let Err(e) = run(msgs::cli::parse_or_exit::<Cli>("viz")) {
        eprintln!("viz: error: {e:#}");
        std::process::exit(1);
    }
}

/// The geometry from what the sim answered, else from the flags.
fn geometry(cli: &Cli, sim: Option<&dds::SimParams>) -> Result<scene::Geometry> {
    if let Some(p) = sim {
        if let Some(g) = p
            .scenario
            .as_deref()
            .and_then(|s| scene::Geometry::for_scenario(s, p.length_m))
        {
            return Ok(g);
        }
        warn!(scenario = ?p.scenario, "the sim's scenario is unknown to viz; using the flags");
    }
    scene::Geometry::for_scenario(&cli.scenario, cli.length_m).with_context(|| {
        format!(
            "unknown --scenario {:?} (ankle | falling_body)",
            cli.scenario
        )
    })
}

fn run(cli: Cli) -> Result<()> {
    if !(cli.max_impulse_nm.is_finite() && cli.max_impulse_nm > 0.0) {
        anyhow::bail!("--max-impulse-nm must be finite and > 0");
    }
    if !(cli.sim_timeout_s.is_finite() && cli.sim_timeout_s >= 0.0) {
        anyhow::bail!("--sim-timeout-s must be finite and >= 0");
    }
    input::controller_name(&cli.sim_node).context("--sim-node")?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(sig, 1, Arc::clone(&stop))?;
        signal_hook::flag::register(sig, Arc::clone(&stop))?;
    }

    // Bounded: a client flooding impulses loses them at the listener, memory stays flat.
    let (requests, request_rx) = smol::channel::bounded::<dds::Request>(64);
    let fg_ctx = foxglove::Context::new();

    // The DDS thread owns the node. It reports the sim's parameters (or why not), then waits for
    // the channels (they need the geometry) and runs until `stop`.
    let (params_tx, params_rx) = mpsc::channel();
    let (channels_tx, channels_rx) = mpsc::channel::<Arc<server::Channels>>();
    let dds_stop = Arc::clone(&stop);
    let (node_name, sim_node) = (cli.node_name.clone(), cli.sim_node.clone());
    let timeout = Duration::from_secs_f64(cli.sim_timeout_s);
    let dds_thread = std::thread::Builder::new()
        .name("viz-dds".into())
        .spawn(move || {
            let dds = match dds::Dds::new(&node_name, &sim_node) {
                Ok(d) => d,
                Err(e) => {
                    let _ = params_tx.send(Err(anyhow::Error::new(e)));
                    return;
                }
            };
            let _ = params_tx.send(Ok(dds.read_sim_params(timeout)));
            let Ok(channels) = channels_rx.recv() else {
                return;
            };
            dds.run(move |event| channels.publish(&event), request_rx, dds_stop);
        })?;
    let sim = match params_rx.recv().context("the DDS thread stopped")?? {
        Ok(p) => {
            info!(?p, "read the sim's parameters");
            Some(p)
        }
        Err(e) => {
            warn!(
                "the sim's parameters: {e}; drawing --scenario {} from the flags",
                cli.scenario
            );
            None
        }
    };
    let geometry = geometry(&cli, sim.as_ref())?;
    let channels = Arc::new(server::Channels::new(&fg_ctx, geometry)?);
    channels_tx
        .send(Arc::clone(&channels))
        .map_err(|_| anyhow::anyhow!("the DDS thread stopped"))?;

    let listener = Arc::new(server::Listener::new(
        cli.allow_publish,
        cli.max_impulse_nm,
        requests.clone(),
    ));
    let ws = server::start(
        &fg_ctx,
        &cli.host,
        cli.port,
        cli.allow_publish,
        Arc::clone(&listener),
    )?;
    let http_addr = http::spawn(
        &cli.host,
        cli.http_port,
        http::PageConfig {
            ws_port: ws.port(),
            allow_publish: cli.allow_publish,
            max_impulse_nm: cli.max_impulse_nm,
        },
        requests,
    )
    .with_context(|| {
        format!(
            "binding the page's HTTP server to {}:{}",
            cli.host, cli.http_port
        )
    })?;
    let topics: Vec<&str> = channels::ALL.iter().map(|c| c.topic).collect();
    info!(
        ?geometry,
        ?topics,
        allow_publish = cli.allow_publish,
        "serving"
    );
    // One line for scripts and tests to wait on (the actual ports, also when 0 was asked).
    println!("VIZ ws://{}:{} http://{}/", cli.host, ws.port(), http_addr);

    let mut next_latched = Instant::now();
    while !stop.load(Ordering::Relaxed) && !dds_thread.is_finished() {
        std::thread::sleep(Duration::from_millis(50));
        if Instant::now() >= next_latched {
            next_latched += Duration::from_secs(1);
            channels.republish_latched();
        }
    }
    stop.store(true, Ordering::Relaxed);
    info!(refused = listener.refused(), "stopping");
    ws.stop().wait_blocking();
    let _ = dds_thread.join();
    Ok(())
}

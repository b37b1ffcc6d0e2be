//! `record -o DIR [TOPIC ...]` — record ROS 2 topics into a rosbag2 MCAP bag (see the crate docs).
//!
//! Flags follow `ros2 bag record`: `-o/--output`, topics positional (default `/joint_states
//! /joint_command /impulse /active_controller`), `-a/--all` (every discovered topic whose type
//! `msgs` knows). Stops on SIGINT/SIGTERM (or after `--max-duration`) with the file finished.
//! `record --recover DIR` repairs the bag of a killed recorder. `--ros-args` (`-r __ns:=/robot1`,
//! `-r FROM:=TO`, `--log-level`) resolve the topics as rcl does: the default ones and relative
//! names go under the namespace (`/robot1/joint_states`), `/clock` and absolute names do not.
#![forbid(unsafe_code)]

use std::{
    collections::HashSet,
    path::PathBuf,
    sync::{
        atomic::{AtomicBool, Ordering},
        Arc,
    },
    time::{Duration, Instant, SystemTime, UNIX_EPOCH},
};

use anyhow::{bail, Context as _, Result};
use clap::Parser;
use futures::StreamExt;
use record::{
    bag::DEFAULT_CHUNK_SIZE,
    raw::{RawAdapter, RawCdr},
    BagWriter, TopicSpec,
};
use ros2_client::{
    qos::{Durability, History, QosProfile, Reliability},
    Context, MessageTypeName, Name, NodeName, NodeOptions,
};
use tracing::{info, warn};

const DEFAULT_TOPICS: [&str; 4] = [
    msgs::topics::JOINT_STATES,
    msgs::topics::JOINT_COMMAND,
    msgs::topics::IMPULSE,
    msgs::topics::ACTIVE_CONTROLLER,
];

#[derive(Parser, Debug)]
#[command(
    name = "record",
    about = "Record ROS 2 topics into a rosbag2 MCAP bag (like `ros2 bag record -s mcap`)",
    after_help = "ROS_DOMAIN_ID is honoured. Stop with Ctrl-C (SIGINT) or SIGTERM; the bag is finished and indexed."
)]
struct Cli {
    /// Output bag folder (must not exist or be empty); the file is DIR/<name>_0.mcap.
    #[arg(short, long, required_unless_present = "recover")]
    output: Option<PathBuf>,
    /// Topics to record (default: /joint_states /joint_command /impulse /active_controller).
    topics: Vec<String>,
    /// Record every discovered topic whose type has a known .msg definition.
    #[arg(short, long)]
    all: bool,
    /// Stop after this many seconds.
    #[arg(long, value_name = "S")]
    max_duration: Option<f64>,
    /// MCAP chunk size in bytes.
    #[arg(long, default_value_t = DEFAULT_CHUNK_SIZE)]
    chunk_size: u64,
    /// Close the open chunk and rewrite metadata.yaml at least this often (bounds SIGKILL loss).
    #[arg(long, default_value_t = 500)]
    flush_interval_ms: u64,
    /// Node name.
    #[arg(long, default_value = "record")]
    node_name: String,
    /// Repair the bag folder of a killed recorder instead of recording.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["output", "topics", "all"])]
    recover: Option<PathBuf>,
}

struct Received {
    topic: usize,
    log_ns: u64,
    publish_ns: u64,
    data: Vec<u8>,
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

fn timestamp_ns(ts: rustdds::Timestamp) -> Option<u64> {
    if ts == rustdds::Timestamp::INVALID || ts == rustdds::Timestamp::ZERO {
        return None;
    }
    let ticks = ts.to_ticks();
    let secs = ticks >> 32;
    let frac = ticks & 0xffff_ffff;
    Some(secs * 1_000_000_000 + ((frac * 1_000_000_000) >> 32))
}

/// The QoS the recorder subscribes with for a topic whose publishers offer `offered`: same
/// reliability and durability (so it matches and gets latched values), deeper history.
fn reader_qos(offered: &QosProfile) -> QosProfile {
    let mut q = offered.clone();
    q.history = History::KeepLast { depth: 1000 };
    q
}

/// For topics outside the stack's table: best effort + volatile matches every publisher.
fn permissive_qos() -> QosProfile {
    QosProfile {
        reliability: Reliability::BestEffort,
        durability: Durability::Volatile,
        ..msgs::qos::reliable_volatile_10()
    }
}

/// `std_msgs::msg::dds_::String_` → `std_msgs/msg/String`.
fn ros_type_from_dds(dds: &str) -> Option<String> {
    let (pkg_ns, name) = dds.split_once("::dds_::")?;
    let name = name.strip_suffix('_')?;
    Some(format!("{}/{}", pkg_ns.replace("::", "/"), name))
}

fn split_type(ty: &str) -> Result<(String, String)> {
    let parts: Vec<&str> = ty.split('/').collect();
    match parts.as_slice() {
        [pkg, _, name] | [pkg, name] => Ok((pkg.to_string(), name.to_string())),
        _ => bail!("bad type name {ty:?}"),
    }
}

// Field order = drop order: entities before the context that owns the participant.
struct Recorder {
    node: ros2_client::Node,
    subscriber: rustdds::Subscriber,
    ctx: Context,
}

impl Recorder {
    fn reader(
        &mut self,
        spec: &TopicSpec,
        qos: &QosProfile,
    ) -> Result<rustdds::no_key::SimpleDataReader<RawCdr, RawAdapter>> {
        let (pkg, name) = split_type(&spec.type_name)?;
        let topic = self
            .node
            .create_topic(
                &Name::parse(&spec.name)?,
                MessageTypeName::new(&pkg, &name),
                qos,
            )
            .with_context(|| format!("create topic {}", spec.name))?;
        let reader = self
            .subscriber
            .create_simple_datareader_no_key::<RawCdr, RawAdapter>(
                &topic,
                Some(msgs::qos::to_dds(qos)),
            )
            .with_context(|| format!("create reader for {}", spec.name))?;
        Ok(reader)
    }
}

fn main() {
    let line = msgs::cli::parse_node_or_exit::<Cli>("record");
    let node = match msgs::ros_args::NodeArgs::new(line.split.ros.clone(), &line.cli.node_name) {
        Ok(n) if n.params.is_empty() && line.split.ros.params.is_empty() => n,
        Ok(_) => {
            eprintln!("record: error: --ros-args: record has no parameters (-p, --params-file)");
            std::process::exit(2);
        }
        Err(e) => {
            eprintln!("record: error: {e}");
            std::process::exit(2);
        }
    };
    let filter = match node.log_filter() {
        Some(f) => tracing_subscriber::EnvFilter::new(f),
        None => tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
            tracing_subscriber::EnvFilter::new("info,rustdds=warn,ros2_client=warn")
        }),
    };
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(filter)
        .init();
    if let Err(e) = run(line.cli, &node) {
        eprintln!("record: error: {e:#}");
        std::process::exit(1);
    }
}

/// The name to subscribe for `topic` (resolved and remapped, relative names under the
/// namespace as rcl does) and the stack topic it is, if it is one, under whatever namespace
/// ([`msgs::topics::stack_topic_of`]): the root-namespace name whose type and QoS it has.
fn resolve_topic(
    node: &msgs::ros_args::NodeArgs,
    topic: &str,
) -> Result<(String, Option<&'static str>)> {
    let resolved = node
        .topic(topic)
        .map_err(|e| anyhow::anyhow!("bad topic name {topic:?}: {e}"))?;
    let stack = msgs::topics::stack_topic_of(&resolved);
    Ok((resolved, stack))
}

fn run(cli: Cli, node: &msgs::ros_args::NodeArgs) -> Result<()> {
    if let Some(dir) = &cli.recover {
        let r = record::recover::recover(dir)?;
        println!(
            "recovered {} messages into {} (original kept as {}){}",
            r.messages,
            r.file.display(),
            r.original.display(),
            r.stopped_by
                .map(|s| format!("; stopped at: {s}"))
                .unwrap_or_default()
        );
        return Ok(());
    }
    let Some(output) = cli.output.clone() else {
        bail!("--output is required")
    };

    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        // A second signal while we are finishing kills us the default way.
        signal_hook::flag::register_conditional_shutdown(sig, 1, Arc::clone(&stop))?;
        signal_hook::flag::register(sig, Arc::clone(&stop))?;
    }

    // The default topics are the robot's, relative to the namespace.
    let given: Vec<String> = if cli.topics.is_empty() && !cli.all {
        DEFAULT_TOPICS
            .iter()
            .map(|s| s.trim_start_matches('/').to_string())
            .collect()
    } else {
        cli.topics.clone()
    };
    let mut wanted: Vec<(String, Option<&'static str>)> = Vec::new();
    for t in &given {
        let (name, stack) = resolve_topic(node, t)?;
        Name::parse(&name).map_err(|e| anyhow::anyhow!("bad topic name {t:?}: {e:?}"))?;
        if !wanted.iter().any(|(n, _)| *n == name) {
            wanted.push((name, stack));
        }
    }

    let ctx = msgs::ros_context()?;
    let id = &node.identity;
    let node = ctx
        .new_node(NodeName::new(&id.namespace, &id.name)?, NodeOptions::new())
        .context("create node")?;
    let subscriber = ctx
        .domain_participant()
        .create_subscriber(&msgs::qos::to_dds(&msgs::qos::reliable_volatile_10()))
        .context("create DDS subscriber")?;
    let mut rec = Recorder {
        ctx,
        node,
        subscriber,
    };
    let mut bag = BagWriter::create(&output, cli.chunk_size)?;

    let (tx, rx) = smol::channel::unbounded::<Received>();
    let ex = smol::LocalExecutor::new();
    ex.spawn(rec.node.spinner()?.spin()).detach();

    let mut recorded: HashSet<String> = HashSet::new();
    let mut pending: Vec<String> = Vec::new();
    let start_topic = |rec: &mut Recorder,
                       bag: &mut BagWriter,
                       spec: TopicSpec,
                       qos: QosProfile,
                       recorded: &mut HashSet<String>|
     -> Result<()> {
        let reader = rec.reader(&spec, &qos)?;
        let index = bag.add_topic(spec.clone())?;
        recorded.insert(spec.name.clone());
        info!(topic = %spec.name, r#type = %spec.type_name, "subscribed");
        let tx = tx.clone();
        ex.spawn(async move {
            let stream = reader.as_async_stream();
            futures::pin_mut!(stream);
            while let Some(r) = stream.next().await {
                match r {
                    Ok(dcc) => {
                        let log_ns = now_ns();
                        let publish_ns = dcc
                            .write_options
                            .source_timestamp()
                            .and_then(timestamp_ns)
                            .unwrap_or(log_ns);
                        let msg = Received {
                            topic: index,
                            log_ns,
                            publish_ns,
                            data: dcc.sample.0,
                        };
                        if tx.send(msg).await.is_err() {
                            break;
                        }
                    }
                    Err(e) => warn!("read error: {e:?}"),
                }
            }
        })
        .detach();
        Ok(())
    };

    for (t, stack) in &wanted {
        match stack.and_then(TopicSpec::stack_topic) {
            Some(mut spec) => {
                spec.name = t.clone();
                let qos = if *stack == Some(msgs::topics::CLOCK) {
                    reader_qos(&msgs::qos::clock_subscription())
                } else {
                    reader_qos(&spec.qos)
                };
                start_topic(&mut rec, &mut bag, spec, qos, &mut recorded)?;
            }
            None => pending.push(t.clone()),
        }
    }
    if !pending.is_empty() {
        info!(topics = ?pending, "waiting for these topics to be discovered");
    }
    bag.flush()?;
    println!("RECORDING {}", output.display());

    let started = Instant::now();
    let max = cli
        .max_duration
        .map(|s| Duration::from_secs_f64(s.clamp(0.0, 1e7)));
    let flush_every = Duration::from_millis(cli.flush_interval_ms.max(10));
    let mut next_flush = Instant::now() + flush_every;
    let mut next_discovery = Instant::now();
    let mut warned: HashSet<String> = HashSet::new();

    let result: Result<()> = smol::block_on(ex.run(async {
        loop {
            let got = smol::future::or(async { rx.recv().await.ok() }, async {
                smol::Timer::after(Duration::from_millis(50)).await;
                None
            })
            .await;
            if let Some(m) = got {
                bag.write(m.topic, m.log_ns, m.publish_ns, &m.data)?;
            }
            if stop.load(Ordering::Relaxed) || max.is_some_and(|m| started.elapsed() >= m) {
                break;
            }
            let now = Instant::now();
            if now >= next_flush {
                bag.flush()?;
                next_flush = now + flush_every;
            }
            if (cli.all || !pending.is_empty()) && now >= next_discovery {
                next_discovery = now + Duration::from_millis(500);
                for t in rec.ctx.discovered_topics() {
                    let Some(name) = t.name.strip_prefix("rt").map(str::to_string) else { continue };
                    if recorded.contains(&name) || !(cli.all || pending.contains(&name)) {
                        continue;
                    }
                    let Some(ty) = ros_type_from_dds(&t.type_name) else { continue };
                    if msgs::definitions::definition(&ty).is_none() {
                        if warned.insert(name.clone()) {
                            warn!(topic = %name, r#type = %ty, "no .msg definition known; not recording");
                        }
                        continue;
                    }
                    let spec = TopicSpec { name: name.clone(), type_name: ty, qos: permissive_qos() };
                    start_topic(&mut rec, &mut bag, spec, permissive_qos(), &mut recorded)?;
                    pending.retain(|p| p != &name);
                }
            }
        }
        // Whatever already arrived is written too.
        while let Ok(m) = rx.try_recv() {
            bag.write(m.topic, m.log_ns, m.publish_ns, &m.data)?;
        }
        Ok(())
    }));
    // Orderly teardown without error noise: the node first (its spinner still runs and takes the
    // stop request), then the tasks holding the readers, then the subscriber and the context.
    let Recorder {
        node,
        subscriber,
        ctx,
    } = rec;
    drop(node);
    drop(ex);
    drop(subscriber);
    drop(ctx);
    let info = bag.finish()?;
    result?;
    let per_topic: Vec<String> = info
        .topics_with_message_count
        .iter()
        .map(|t| format!("{}={}", t.topic_metadata.name, t.message_count))
        .collect();
    println!(
        "RECORDED {} messages ({})",
        info.message_count,
        per_topic.join(", ")
    );
    Ok(())
}

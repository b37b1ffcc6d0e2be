//! `msgs_interop_probe` — a **test fixture**, not a product.
//!
//! Drives the `msgs` types over real DDS so `tests/test_msgs_interop.py` can prove interop with
//! rclpy in both directions. Messages are given and printed as JSON (the serde form of the
//! `msgs` structs). Every subcommand honours `ROS_DOMAIN_ID` and exits on its own (count or
//! timeout), so a test can never hang on it.
//!
//! ```text
//! msgs_interop_probe pub   --type sensor_msgs/msg/JointState --topic /joint_states --json '{..}' --count 5
//! msgs_interop_probe echo  --type std_msgs/msg/String --topic /active_controller --count 1
//! msgs_interop_probe clock --rate-hz 50 --start-sec 1000 --duration-s 5
//! msgs_interop_probe serve --duration-s 10
//! msgs_interop_probe cdr   --type sensor_msgs/msg/JointState --json '{..}'
//! msgs_interop_probe schema --type sensor_msgs/msg/JointState
//! ```
#![forbid(unsafe_code)]

use std::{
    io::Write,
    time::{Duration, Instant},
};

use anyhow::{bail, Context as _, Result};
use clap::{Parser, Subcommand};
use futures::{FutureExt, StreamExt};
use msgs::{qos, ros_context, Clock, RosMessage, RosService};
use ros2_client::{Name, Node, NodeName, NodeOptions, QosProfile, ServiceMapping};

#[derive(Parser)]
#[command(
    about = "Test fixture: publish/echo/serve msgs types over DDS for the rclpy interop tests"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Publish `--count` messages given as a JSON template (`{i}` is replaced by the index).
    Pub {
        #[arg(long = "type")]
        ty: String,
        #[arg(long)]
        topic: String,
        #[arg(long)]
        json: String,
        #[arg(long, default_value_t = 1)]
        count: u64,
        #[arg(long, default_value_t = 50)]
        interval_ms: u64,
        /// QoS: state | latched | clock | clock-sub (default: the topic's profile from msgs::qos).
        #[arg(long)]
        qos: Option<String>,
        /// Wait (up to this long) for a matched subscriber before publishing.
        #[arg(long, default_value_t = 10.0)]
        wait_sub_s: f64,
        /// Keep the node alive this long after the last message (for late joiners).
        #[arg(long, default_value_t = 1.0)]
        linger_s: f64,
    },
    /// Print each received message as one JSON line on stdout; exit after `--count` or timeout.
    Echo {
        #[arg(long = "type")]
        ty: String,
        #[arg(long)]
        topic: String,
        #[arg(long, default_value_t = 1)]
        count: u64,
        #[arg(long, default_value_t = 15.0)]
        timeout_s: f64,
        #[arg(long)]
        qos: Option<String>,
    },
    /// Publish /clock at `--rate-hz` starting at `--start-sec` (stamps from msgs::time::tick_to_time).
    Clock {
        #[arg(long, default_value_t = 50)]
        rate_hz: u32,
        #[arg(long, default_value_t = 1000)]
        start_sec: u32,
        #[arg(long, default_value_t = 5.0)]
        duration_s: f64,
    },
    /// Serve std_srvs Trigger on `/probe/trigger` and SetBool on `/probe/set_bool`.
    Serve {
        #[arg(long, default_value_t = 15.0)]
        duration_s: f64,
    },
    /// Print the CDR bytes (with encapsulation header) of a JSON message as hex.
    Cdr {
        #[arg(long = "type")]
        ty: String,
        #[arg(long)]
        json: String,
    },
    /// Print the rosbag2 ros2msg schema of a type.
    Schema {
        #[arg(long = "type")]
        ty: String,
    },
}

/// Call `$body` with `$T` bound to the message struct named by the ROS type string `$ty`.
macro_rules! with_type {
    ($ty:expr, $T:ident => $body:expr) => {{
        match msgs::definitions::normalize(&$ty).as_str() {
            "builtin_interfaces/msg/Time" => {
                type $T = msgs::Time;
                $body
            }
            "std_msgs/msg/Header" => {
                type $T = msgs::Header;
                $body
            }
            "std_msgs/msg/String" => {
                type $T = msgs::StringMsg;
                $body
            }
            "sensor_msgs/msg/JointState" => {
                type $T = msgs::JointState;
                $body
            }
            "geometry_msgs/msg/Vector3" => {
                type $T = msgs::Vector3;
                $body
            }
            "geometry_msgs/msg/Wrench" => {
                type $T = msgs::Wrench;
                $body
            }
            "geometry_msgs/msg/WrenchStamped" => {
                type $T = msgs::WrenchStamped;
                $body
            }
            "rosgraph_msgs/msg/Clock" => {
                type $T = msgs::Clock;
                $body
            }
            "diagnostic_msgs/msg/DiagnosticArray" => {
                type $T = msgs::DiagnosticArray;
                $body
            }
            "diagnostic_msgs/msg/DiagnosticStatus" => {
                type $T = msgs::DiagnosticStatus;
                $body
            }
            "diagnostic_msgs/msg/KeyValue" => {
                type $T = msgs::KeyValue;
                $body
            }
            other => bail!("unknown type {other:?}"),
        }
    }};
}

fn qos_named(name: Option<&str>, topic: &str) -> Result<QosProfile> {
    Ok(match name {
        None => qos::for_topic(topic).unwrap_or_else(qos::reliable_volatile_10),
        Some("state") => qos::state(),
        Some("latched") => qos::active_controller(),
        Some("clock") => qos::clock(),
        Some("clock-sub") => qos::clock_subscription(),
        Some(other) => bail!("unknown qos {other:?}"),
    })
}

fn new_node() -> Result<Node> {
    let ctx = ros_context()?;
    let name = format!("msgs_probe_{}", std::process::id());
    Ok(ctx.new_node(NodeName::new("/", &name)?, NodeOptions::new())?)
}

fn secs(s: f64) -> Duration {
    Duration::from_secs_f64(s.clamp(0.0, 3600.0))
}

fn say(line: &str) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{line}");
    let _ = out.flush();
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Pub {
            ty,
            topic,
            json,
            count,
            interval_ms,
            qos,
            wait_sub_s,
            linger_s,
        } => {
            let q = qos_named(qos.as_deref(), &topic)?;
            with_type!(ty, T => publish::<T>(&topic, &json, count, interval_ms, q, wait_sub_s, linger_s))
        }
        Cmd::Echo {
            ty,
            topic,
            count,
            timeout_s,
            qos,
        } => {
            let q = qos_named(qos.as_deref(), &topic)?;
            with_type!(ty, T => echo::<T>(&topic, count, timeout_s, q))
        }
        Cmd::Clock {
            rate_hz,
            start_sec,
            duration_s,
        } => clock(rate_hz, start_sec, duration_s),
        Cmd::Serve { duration_s } => serve(duration_s),
        Cmd::Cdr { ty, json } => with_type!(ty, T => {
            let v: T = serde_json::from_str(&json).context("parse --json")?;
            let bytes = msgs::cdr::encode(&v)?;
            say(&bytes.iter().map(|b| format!("{b:02x}")).collect::<String>());
            Ok(())
        }),
        Cmd::Schema { ty } => {
            print!("{}", msgs::definitions::ros2msg_schema(&ty)?);
            Ok(())
        }
    }
}

fn publish<T: RosMessage>(
    topic: &str,
    json: &str,
    count: u64,
    interval_ms: u64,
    q: QosProfile,
    wait_sub_s: f64,
    linger_s: f64,
) -> Result<()> {
    let mut node = new_node()?;
    let t = node.create_topic(&Name::parse(topic)?, T::type_name(), &q)?;
    let publisher = node.create_publisher::<T>(&t, Some(q))?;
    let ex = smol::LocalExecutor::new();
    ex.spawn(node.spinner()?.spin()).detach();
    smol::block_on(ex.run(async {
        if wait_sub_s > 0.0 {
            let matched = smol::future::or(
                publisher.wait_for_subscription(&node).map(|_| true),
                async {
                    smol::Timer::after(secs(wait_sub_s)).await;
                    false
                },
            )
            .await;
            say(if matched { "MATCHED" } else { "NO_SUBSCRIBER" });
            // Give the remote reader time to match us too.
            smol::Timer::after(Duration::from_millis(300)).await;
        }
        for i in 0..count {
            let text = json.replace("{i}", &i.to_string());
            let msg: T = serde_json::from_str(&text).with_context(|| format!("parse {text}"))?;
            if let Err(e) = publisher.async_publish(msg).await {
                bail!("publish {i}: {e:?}");
            }
            say(&format!("SENT {i}"));
            smol::Timer::after(Duration::from_millis(interval_ms)).await;
        }
        smol::Timer::after(secs(linger_s)).await;
        Ok(())
    }))
}

fn echo<T: RosMessage>(topic: &str, count: u64, timeout_s: f64, q: QosProfile) -> Result<()> {
    let mut node = new_node()?;
    let t = node.create_topic(&Name::parse(topic)?, T::type_name(), &q)?;
    let sub = node.create_subscription::<T>(&t, Some(q))?;
    let ex = smol::LocalExecutor::new();
    ex.spawn(node.spinner()?.spin()).detach();
    say("READY");
    let got = smol::block_on(ex.run(async {
        let mut got = 0u64;
        let deadline = FutureExt::fuse(smol::Timer::after(secs(timeout_s)));
        let stream = sub.async_stream();
        futures::pin_mut!(stream, deadline);
        while got < count {
            futures::select! {
                r = stream.next() => match r {
                    Some(Ok((msg, _info))) => {
                        say(&serde_json::to_string(&msg).unwrap_or_default());
                        got += 1;
                    }
                    Some(Err(e)) => eprintln!("read error: {e:?}"),
                    None => break,
                },
                _ = deadline => break,
            }
        }
        got
    }));
    if got < count {
        bail!("timeout: received {got} of {count}");
    }
    Ok(())
}

fn clock(rate_hz: u32, start_sec: u32, duration_s: f64) -> Result<()> {
    if rate_hz == 0 {
        bail!("--rate-hz must be > 0");
    }
    let mut node = new_node()?;
    let t = node.create_topic(
        &Name::parse(msgs::topics::CLOCK)?,
        Clock::type_name(),
        &qos::clock(),
    )?;
    let publisher = node.create_publisher::<Clock>(&t, Some(qos::clock()))?;
    let ex = smol::LocalExecutor::new();
    ex.spawn(node.spinner()?.spin()).detach();
    let first = u64::from(start_sec) * u64::from(rate_hz);
    let period = Duration::from_secs_f64(1.0 / f64::from(rate_hz));
    smol::block_on(ex.run(async {
        let start = Instant::now();
        let mut k = 0u64;
        while start.elapsed() < secs(duration_s) {
            let stamp =
                msgs::time::tick_to_time(first + k, rate_hz).context("tick out of range")?;
            if let Err(e) = publisher.async_publish(Clock { clock: stamp }).await {
                eprintln!("publish: {e:?}");
            }
            k += 1;
            // Fixed grid from the start time, no drift.
            let next = start + period * u32::try_from(k).unwrap_or(u32::MAX);
            smol::Timer::at(next).await;
        }
        say(&format!("TICKS {k}"));
        Ok(())
    }))
}

fn serve(duration_s: f64) -> Result<()> {
    let mut node = new_node()?;
    let trigger = node.create_server::<msgs::TriggerRequest, msgs::TriggerResponse>(
        ServiceMapping::Enhanced,
        &Name::parse("/probe/trigger")?,
        &msgs::Trigger::type_name(),
        qos::service(),
        qos::service(),
    )?;
    let set_bool = node.create_server::<msgs::SetBoolRequest, msgs::SetBoolResponse>(
        ServiceMapping::Enhanced,
        &Name::parse("/probe/set_bool")?,
        &msgs::SetBool::type_name(),
        qos::service(),
        qos::service(),
    )?;
    let ex = smol::LocalExecutor::new();
    ex.spawn(node.spinner()?.spin()).detach();
    say("READY");
    smol::block_on(ex.run(async {
        let mut n = 0u64;
        let deadline = FutureExt::fuse(smol::Timer::after(secs(duration_s)));
        let triggers = trigger.receive_request_stream();
        let set_bools = set_bool.receive_request_stream();
        futures::pin_mut!(deadline, triggers, set_bools);
        loop {
            futures::select! {
                r = triggers.next() => if let Some(Ok((id, _req))) = r {
                    n += 1;
                    let resp = msgs::TriggerResponse { success: true, message: format!("triggered {n}") };
                    if let Err(e) = trigger.async_send_response(id, resp).await {
                        eprintln!("trigger response: {e:?}");
                    }
                    say("TRIGGER");
                },
                r = set_bools.next() => if let Some(Ok((id, req))) = r {
                    let resp = msgs::SetBoolResponse { success: req.data, message: format!("data={}", req.data) };
                    if let Err(e) = set_bool.async_send_response(id, resp).await {
                        eprintln!("set_bool response: {e:?}");
                    }
                    say(&format!("SET_BOOL {}", req.data));
                },
                _ = deadline => break,
            }
        }
    }));
    Ok(())
}

//! The DDS shell of a controller: subscribe `/joint_states`, answer each
//! state with one `/joint_command` (hot standby: always, active or not), and
//! follow `/active_controller` to run the law's activate/deactivate hooks.
//!
//! Reconfiguration (a parameter set) builds and configures the new law on the
//! parameter-service thread; the loop only swaps a ready `Box<dyn Controller>`
//! at the next state, so `update` stays allocation-free and never waits.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::Context as _;
use control::law::Controller;
use control::{JointsState, ScenarioKind};
use futures::{FutureExt, StreamExt};

use msgs::seed::{JointStateView, OverflowCell};
use msgs::{qos, JointState, Reused, RosMessage, StringMsg};
use ros2_client::{Name, NodeName, NodeOptions, Publisher};
use tracing::{info, warn};

use crate::adapter::{overflow_reject, set_command, state_from_msg, state_seed, JointNames};
use crate::config::{apply_parameter, build_design, declared, ControllerConfig};
use crate::design::{row_major, Design};
use crate::state_guard::{write_command_frame_id, Admit, StateGuard};

/// A reconfigured law waiting to be swapped in.
#[derive(Default)]
struct Pending {
    controller: Option<Box<dyn Controller>>,
}

struct Shared {
    params: Mutex<Design>,
    pending: Mutex<Pending>,
    has_pending: AtomicBool,
    started: AtomicBool,
}

#[derive(Default)]
struct Counters {
    states: AtomicU64,
    commands: AtomicU64,
    rejected_states: AtomicU64,
    /// States of another sim instance while the followed one is alive.
    refused_states: AtomicU64,
    law_errors: AtomicU64,
}

/// Run the controller until SIGINT/SIGTERM.
pub fn run(cfg: ControllerConfig) -> anyhow::Result<()> {
    // SIGINT/SIGTERM write to a socket the loop waits on beside its topics, so
    // it stops at once without a periodic timer: a registered async-io timer
    // costs an allocation at every turn of the reactor (its timer map is
    // split per turn), that is per state.
    let (signal_rx, signal_tx) = std::os::unix::net::UnixStream::pair().context("signal socket")?;
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let tx = signal_tx.try_clone().context("signal socket")?;
        signal_hook::low_level::pipe::register(sig, tx).context("signal handler")?;
    }
    let signals = smol::Async::new(signal_rx).context("signal socket")?;
    let design = cfg.design();
    let mut controller = build_design(cfg.law, &design).context("building the law")?;
    let k_now = controller.gain_matrix().map(row_major).unwrap_or_else(|| {
        design
            .law_params()
            .map(|p| row_major(&p.k))
            .unwrap_or_default()
    });
    info!(
        "controller '{}': law {} {:?}",
        cfg.name,
        cfg.law,
        controller.describe()
    );

    let shared = Arc::new(Shared {
        params: Mutex::new(design.clone()),
        pending: Mutex::new(Pending::default()),
        has_pending: AtomicBool::new(false),
        started: AtomicBool::new(false),
    });
    let law = cfg.law;
    let mut opts = NodeOptions::new().enable_rosout(true);
    for (spec, v) in declared(&cfg, k_now) {
        opts = opts.declare_parameter_with_descriptor(v, spec.descriptor());
    }
    if cfg.use_sim_time {
        opts = opts.declare_parameter(
            msgs::params::USE_SIM_TIME,
            ros2_client::ParameterValue::Boolean(true),
        );
    }
    let vs = Arc::clone(&shared);
    let acts = Arc::clone(&shared);
    let opts = opts
        .parameter_validator(Box::new(move |name, value| {
            if !vs.started.load(Ordering::Acquire) {
                return Ok(());
            }
            let p = vs.params.lock().unwrap_or_else(|e| e.into_inner()).clone();
            apply_parameter(law, &p, name, value)
                .map(|_| ())
                .map_err(|e| e.to_string())
        }))
        .parameter_set_action(Box::new(move |name, value| {
            if !acts.started.load(Ordering::Acquire) {
                return Ok(());
            }
            let mut p = acts.params.lock().unwrap_or_else(|e| e.into_inner());
            let next = apply_parameter(law, &p, name, value).map_err(|e| e.to_string())?;
            let c = build_design(law, &next).map_err(|e| e.to_string())?;
            info!(
                "parameter {name} = {value:?}: new law ready {:?}",
                c.describe()
            );
            *p = next;
            acts.pending
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .controller = Some(c);
            acts.has_pending.store(true, Ordering::Release);
            Ok(())
        }));

    let ctx = msgs::ros_context().context("ROS context")?;
    let mut node = ctx
        .new_node(
            NodeName::new(&cfg.namespace, &cfg.name).context("node name")?,
            opts,
        )
        .context("creating node")?;

    let topic = |node: &mut ros2_client::Node, name: &str, ty, q: &ros2_client::QosProfile| {
        let n = Name::parse(name).with_context(|| format!("topic {name}"))?;
        node.create_topic(&n, ty, q)
            .with_context(|| format!("topic {name}"))
    };
    let t = topic(
        &mut node,
        &cfg.names.joint_states,
        JointState::type_name(),
        &qos::state(),
    )?;
    // Each state is decoded in place, within bounds (`adapter::state_seed`).
    let states = node
        .create_subscription::<JointStateView>(&t, Some(qos::state()))
        .context("/joint_states subscription")?;
    let t = topic(
        &mut node,
        &cfg.names.joint_command,
        JointState::type_name(),
        &qos::command(),
    )?;
    // One command message, updated in place per state and published by handle.
    let commands: Publisher<Reused<JointState>> = node
        .create_publisher(&t, Some(qos::command()))
        .context("/joint_command publisher")?;
    let t = topic(
        &mut node,
        &cfg.names.active_controller,
        StringMsg::type_name(),
        &qos::active_controller(),
    )?;
    let active_sub = node
        .create_subscription::<StringMsg>(&t, Some(qos::active_controller()))
        .context("/active_controller subscription")?;

    msgs::context::spawn_spinner(&mut node)?;
    shared.started.store(true, Ordering::Release);

    let counters = Counters::default();
    let mut is_active = false;
    let mut model = match (cfg.scenario, &cfg.joint) {
        (ScenarioKind::Leg, _) => JointNames::fixed(ScenarioKind::Leg.joint_names()),
        (_, Some(j)) => JointNames::fixed(&[j.as_str()]),
        (_, None) => JointNames::learned(design.joints()),
    };
    let mut last_state: Option<JointsState> = None;
    let mut command = Reused::new(JointState::default());
    let name = cfg.name.clone();
    // Follow a new sim instance after 10 periods without the followed one.
    let mut guard = StateGuard::new(Duration::from_secs_f64(
        10.0 * shared
            .params
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .one
            .period_s,
    ));

    smol::block_on(async {
        let overflow = OverflowCell::default();
        let mut state_stream =
            std::pin::pin!(states.async_stream_seed(state_seed(overflow.clone())));
        let mut active_stream = std::pin::pin!(active_sub.async_stream());
        let mut stop = std::pin::pin!(signals.readable().fuse());
        loop {
            futures::select_biased! {
                s = state_stream.next() => {
                    let Some(s) = s else { break };
                    let msg = match s {
                        Ok((msg, _)) => msg,
                        Err(e) => {
                            let Some(o) = overflow.take() else {
                                counters.rejected_states.fetch_add(1, Ordering::Relaxed);
                                tracing::debug!("undecodable /joint_states sample: {e:?}");
                                continue;
                            };
                            // A state with a field over the decode limits: rejected as that
                            // field would be after a full decode.
                            counters.states.fetch_add(1, Ordering::Relaxed);
                            if counters.rejected_states.fetch_add(1, Ordering::Relaxed) < 5 {
                                match overflow_reject(o) {
                                    None => warn!("state rejected (malformed frame_id): not answered"),
                                    Some(r) => warn!(
                                        "state rejected ({r:?}): joints over the decode limits ({o:?}) do not match the model's {:?}; not answered",
                                        model.names()
                                    ),
                                }
                            }
                            continue;
                        }
                    };
                    counters.states.fetch_add(1, Ordering::Relaxed);
                    if shared.has_pending.swap(false, Ordering::Acquire) {
                        if let Some(mut c) = shared.pending.lock().unwrap_or_else(|e| e.into_inner()).controller.take() {
                            if let (true, Some(s)) = (is_active, &last_state) {
                                c.activate_joints(s);
                            }
                            controller = c;
                            if let Some(k) = controller.gain_matrix() {
                                info!("law swapped in; K = {:?}", row_major(k));
                            }
                        }
                    }
                    match guard.admit(msg.frame_id(), std::time::Instant::now()) {
                        Admit::Answer => {}
                        Admit::Follow { from } => {
                            model.forget_learned();
                            match from {
                                None => info!("following sim instance '{}'", msg.frame_id()),
                                Some(f) => info!("following sim instance '{}' ('{f}' silent)", msg.frame_id()),
                            }
                        }
                        Admit::Refuse { first } => {
                            counters.refused_states.fetch_add(1, Ordering::Relaxed);
                            if first {
                                warn!(
                                    "another sim on this domain: refusing states of instance '{}' while following '{}'",
                                    msg.frame_id(),
                                    guard.followed().unwrap_or_default()
                                );
                            }
                            continue;
                        }
                        Admit::Malformed => {
                            if counters.rejected_states.fetch_add(1, Ordering::Relaxed) < 5 {
                                warn!("state rejected (malformed frame_id): not answered");
                            }
                            continue;
                        }
                    }
                    let state = match state_from_msg(&msg, &mut model) {
                        Ok(s) => s,
                        Err(r) => {
                            if counters.rejected_states.fetch_add(1, Ordering::Relaxed) < 5 {
                                warn!(
                                    "state rejected ({r:?}): joints {:?} do not match the model's {:?}; not answered",
                                    msgs::param_table::truncate(&format!("{:?}", msg.names()), 120),
                                    model.names()
                                );
                            }
                            continue;
                        }
                    };
                    last_state = Some(state);
                    match controller.update_joints(&state) {
                        Ok(cmd) => {
                            let names = model.names().unwrap_or_default();
                            let m = command.get_mut();
                            write_command_frame_id(&mut m.header.frame_id, &name, msg.frame_id());
                            set_command(m, msg.stamp, names, &cmd);
                            if let Err(e) = commands.publish(command.share()) {
                                warn!("publishing /joint_command failed: {e:?}");
                            } else {
                                counters.commands.fetch_add(1, Ordering::Relaxed);
                            }
                        }
                        Err(e) => {
                            if counters.law_errors.fetch_add(1, Ordering::Relaxed) < 5 {
                                warn!("law refused the state: {e}");
                            }
                        }
                    }
                }
                a = active_stream.next() => {
                    if let Some(Ok((msg, _))) = a {
                        let now_active = msg.data == name;
                        if now_active && !is_active {
                            if let Some(s) = &last_state {
                                controller.activate_joints(s);
                            }
                            info!("now active");
                        } else if !now_active && is_active {
                            controller.deactivate();
                            info!("now standby ('{}' is active)", msg.data);
                        }
                        is_active = now_active;
                    }
                }
                _ = stop => break,
            }
        }
    });
    info!(
        "controller '{}' stopped: {} states, {} commands, {} states rejected, {} of another sim refused, {} law errors",
        cfg.name,
        counters.states.load(Ordering::Relaxed),
        counters.commands.load(Ordering::Relaxed),
        counters.rejected_states.load(Ordering::Relaxed),
        counters.refused_states.load(Ordering::Relaxed),
        counters.law_errors.load(Ordering::Relaxed)
    );
    drop(node);
    Ok(())
}

//! The DDS shell of a controller: subscribe `/joint_states`, answer each
//! state with one `/joint_command` (hot standby: always, active or not), and
//! follow `/active_controller` to run the law's activate/deactivate hooks.
//!
//! The answering is [`Step`]'s. It runs on the DDS participant's receive
//! thread, from the `/joint_states` reader's data-available listener, as each
//! state lands in the reader's cache; the node's own thread follows
//! `/active_controller` and the stop signal, and locks the same step for the
//! hooks. Since the receive thread also processes the acknowledgements of
//! `/joint_command`, the command writer never waits for room in its reliable
//! window (`WhenFull::Fail`): a command that does not fit is dropped and
//! counted.
//!
//! Reconfiguration (a parameter set) builds and configures the new law on the
//! parameter-service thread and offers it through [`PendingLaw`]; the step
//! swaps it in at the next state, so `update` stays allocation-free and never
//! waits.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use control::ScenarioKind;
use futures::{FutureExt, StreamExt};

use msgs::seed::{JointStateSeed, JointStateView, OverflowCell};
use msgs::{qos, JointState, Reused, RosMessage, StringMsg};
use ros2_client::qos::WhenFull;
use ros2_client::{Name, NodeName, NodeOptions, Publisher, Subscription, WriteError};
use tracing::info;

use crate::adapter::{state_seed, JointNames};
use crate::config::{apply_parameter, build_design, declared, ControllerConfig};
use crate::design::{row_major, Design};
use crate::step::{PendingLaw, PublishError, Step};

struct Shared {
    params: Mutex<Design>,
    pending: Arc<PendingLaw>,
    started: AtomicBool,
}

/// What answers the states: the step, and the reader and writer it answers
/// through.
struct Answerer {
    step: Mutex<Step>,
    seed: JointStateSeed,
    states: Subscription<JointStateView>,
    commands: Publisher<Reused<JointState>>,
}

impl Answerer {
    fn lock_step(&self) -> MutexGuard<'_, Step> {
        self.step.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Answer every state in the reader's cache, in order.
    fn answer_available(&self) {
        let mut step = self.lock_step();
        loop {
            let sample = match self.states.take_seed(self.seed.clone()) {
                Ok(None) => return,
                Ok(Some((msg, _))) => Ok(msg),
                Err(e) => Err(e),
            };
            step.answer(sample, Instant::now(), |command| {
                self.commands.publish(command).map_err(|e| match e {
                    WriteError::WouldBlock { .. } => PublishError::Full,
                    e => PublishError::Other(e),
                })
            });
        }
    }
}

/// Run the controller until SIGINT/SIGTERM.
pub fn run(cfg: ControllerConfig) -> anyhow::Result<()> {
    // Before any thread starts, so that every thread inherits it.
    msgs::sched::apply_thread_priority(cfg.thread_priority);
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
    let controller = build_design(cfg.law, &design).context("building the law")?;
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
        pending: Arc::default(),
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
            acts.pending.offer(c);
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
    // Each state is decoded in place, within bounds (`adapter::state_seed`),
    // by the answerer.
    let states = node
        .create_subscription::<JointStateView>(&t, Some(qos::state()))
        .context("/joint_states subscription")?;
    let t = topic(
        &mut node,
        &cfg.names.joint_command,
        JointState::type_name(),
        &qos::command(),
    )?;
    // One command message, updated in place per state and published by
    // handle, from the receive thread: never waits for a full window (the
    // QoS policy is the contract's otherwise; how long a write blocks is
    // local and does not take part in matching).
    let commands: Publisher<Reused<JointState>> = node
        .create_publisher(
            &t,
            Some(qos::command().reliability_reliable(WhenFull::Fail)),
        )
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

    let model = match (cfg.scenario, &cfg.joint) {
        (ScenarioKind::Leg, _) => JointNames::fixed(ScenarioKind::Leg.joint_names()),
        (_, Some(j)) => JointNames::fixed(&[j.as_str()]),
        (_, None) => JointNames::learned(design.joints()),
    };
    let overflow = OverflowCell::default();
    // Follow a new sim instance after 10 periods without the followed one.
    let silence = Duration::from_secs_f64(
        10.0 * shared
            .params
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .one
            .period_s,
    );
    let answerer = Arc::new(Answerer {
        step: Mutex::new(Step::new(
            &cfg.name,
            controller,
            Arc::clone(&shared.pending),
            model,
            overflow.clone(),
            silence,
        )),
        seed: state_seed(overflow),
        states,
        commands,
    });
    // Each state is answered on the participant's receive thread, as it
    // lands in the reader's cache (no wake-up of another thread per state).
    // The listener holds the answerer weakly: the reader it is set on is the
    // answerer's own.
    let weak = Arc::downgrade(&answerer);
    answerer
        .states
        .set_on_data_available(Some(Arc::new(move || {
            if let Some(a) = weak.upgrade() {
                a.answer_available();
            }
        })));
    // States that arrived before the listener was set.
    answerer.answer_available();

    smol::block_on(async {
        let mut active_stream = std::pin::pin!(active_sub.async_stream());
        let mut stop = std::pin::pin!(signals.readable().fuse());
        loop {
            futures::select_biased! {
                a = active_stream.next() => {
                    if let Some(Ok((msg, _))) = a {
                        answerer.lock_step().follow_active_controller(&msg.data);
                    }
                }
                _ = stop => break,
            }
        }
    });
    answerer.states.set_on_data_available(None);
    let c = answerer.lock_step().counters();
    info!(
        "controller '{}' stopped: {} states, {} commands, {} states rejected, {} of another sim refused, {} law errors, {} commands dropped on a full writer",
        cfg.name, c.states, c.commands, c.rejected_states, c.refused_states, c.law_errors, c.full_publishes
    );
    drop(node);
    Ok(())
}

//! viz's ROS 2 side: a node that reads the stack's topics with the contract's QoS, forwards
//! validated impulses to `/impulse`, and talks to the sim's parameter services (read its
//! geometry at start, set `active_controller` on request).
//!
//! viz is just another DDS reader: each subscription is drained by its own task on viz's DDS
//! thread and handed to a callback that never blocks (the Foxglove server queues per client and
//! drops for slow ones), so no browser or Foxglove client can slow a reader down, let alone the
//! sim's writers.

use std::{
    rc::Rc,
    sync::{
        atomic::{AtomicBool, Ordering},
        Arc,
    },
    time::Duration,
};

use futures::StreamExt;
use msgs::{qos, topics, DiagnosticArray, JointState, RosMessage, StringMsg, WrenchStamped};
use ros2_client::{
    parameters::raw::{self as param, ParameterType},
    rcl_interfaces::{
        GetParametersRequest, GetParametersResponse, SetParametersRequest, SetParametersResponse,
    },
    Client, Name, Node, NodeName, NodeOptions, Publisher, ServiceMapping, ServiceTypeName,
};
use tracing::{debug, info, warn};

/// A sample with the wall time its writer published it (DDS source timestamp, ns since the Unix
/// epoch; `None` when the writer sent none).
#[derive(Debug, Clone)]
pub struct Received {
    /// What arrived.
    pub event: Event,
    /// When the writer published it.
    pub published_ns: Option<u64>,
}

/// Something that arrived on one of the stack's topics.
#[derive(Debug, Clone)]
pub enum Event {
    /// `/joint_states`.
    State(JointState),
    /// `/joint_command`.
    Command(JointState),
    /// `/active_controller`.
    Active(StringMsg),
    /// `/diagnostics`.
    Diagnostics(DiagnosticArray),
}

/// The sim's answer to a parameter set.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SetOutcome {
    /// Whether the sim accepted the value.
    pub successful: bool,
    /// The sim's reason (empty when accepted).
    pub reason: String,
}

/// Why a call to the sim's parameter service did not produce an answer.
#[derive(Debug, thiserror::Error)]
pub enum CallError {
    /// No answer within the timeout (the sim is not running or not discovered yet).
    #[error("no answer from {service} within {timeout_s} s")]
    Timeout {
        /// The service.
        service: String,
        /// The timeout (s).
        timeout_s: f64,
    },
    /// ros2-client could not send the request or read the answer.
    #[error("calling {service}: {detail}")]
    Call {
        /// The service.
        service: String,
        /// ros2-client's error (it implements Debug only).
        detail: String,
    },
}

/// Requests to the DDS thread.
pub enum Request {
    /// Publish this (already validated) impulse on `/impulse`.
    Impulse(WrenchStamped),
    /// Set the sim's `active_controller` parameter; the answer goes back on `reply`.
    SetController {
        /// The (validated) controller name.
        name: String,
        /// Where the outcome goes.
        reply: smol::channel::Sender<Result<SetOutcome, CallError>>,
    },
}

/// Why viz's node could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// No ROS context.
    #[error(transparent)]
    Context(#[from] msgs::ContextError),
    /// A name, topic, reader, writer or client could not be created.
    #[error("creating {what}: {detail}")]
    Create {
        /// What.
        what: String,
        /// ros2-client's error (Debug only).
        detail: String,
    },
    /// The spinner thread.
    #[error(transparent)]
    Spinner(#[from] msgs::context::SpinnerError),
}

fn create<T, E: std::fmt::Debug>(what: &str, r: Result<T, E>) -> Result<T, SetupError> {
    r.map_err(|e| SetupError::Create {
        what: what.into(),
        detail: format!("{e:?}"),
    })
}

/// What viz read from the sim's read-only parameters.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SimParams {
    /// `scenario` (`ankle` | `falling_body`).
    pub scenario: Option<String>,
    /// `length_m` (ankle only).
    pub length_m: Option<f64>,
    /// `rate_hz`.
    pub rate_hz: Option<f64>,
}

type GetClient = Client<GetParametersRequest, GetParametersResponse>;
type SetClient = Client<SetParametersRequest, SetParametersResponse>;

/// viz's node with its readers, writer and parameter clients.
pub struct Dds {
    // Field order = drop order: entities before the node, the node before the context.
    states: ros2_client::Subscription<JointState>,
    commands: ros2_client::Subscription<JointState>,
    active: ros2_client::Subscription<StringMsg>,
    diagnostics: ros2_client::Subscription<DiagnosticArray>,
    impulses: Publisher<WrenchStamped>,
    get_params: GetClient,
    set_params: SetClient,
    sim_node: String,
    node: Node,
    _ctx: ros2_client::Context,
}

impl Dds {
    /// Create the node `node_name` talking to the sim node `sim_node` (e.g. `sim`).
    pub fn new(node_name: &str, sim_node: &str) -> Result<Dds, SetupError> {
        let ctx = msgs::ros_context()?;
        let mut node = create(
            "node",
            ctx.new_node(
                create("node name", NodeName::new("/", node_name))?,
                NodeOptions::new(),
            ),
        )?;
        fn topic<M: RosMessage>(
            node: &mut Node,
            name: &str,
            q: &ros2_client::QosProfile,
        ) -> Result<rustdds::Topic, SetupError> {
            let n = create(name, Name::parse(name))?;
            create(name, node.create_topic(&n, M::type_name(), q))
        }
        macro_rules! sub {
            ($t:ty, $name:expr, $q:expr) => {{
                let t = topic::<$t>(&mut node, $name, &$q)?;
                create($name, node.create_subscription::<$t>(&t, Some($q)))?
            }};
        }
        // The sim's parameter service `/{sim_node}/{suffix}` of rcl_interfaces type `ty`.
        fn client<Req, Resp>(
            node: &mut Node,
            sim_node: &str,
            suffix: &str,
            ty: &str,
        ) -> Result<Client<Req, Resp>, SetupError>
        where
            Req: ros2_client::Message + Clone + 'static,
            Resp: ros2_client::Message + 'static,
        {
            let name = format!("/{sim_node}/{suffix}");
            let parsed = create(&name, Name::parse(&name))?;
            create(
                &name,
                node.create_client(
                    ServiceMapping::Enhanced,
                    &parsed,
                    &ServiceTypeName::new("rcl_interfaces", ty),
                    qos::service(),
                    qos::service(),
                ),
            )
        }
        // Created in field order.
        let mut dds = Dds {
            states: sub!(JointState, topics::JOINT_STATES, qos::state()),
            commands: sub!(JointState, topics::JOINT_COMMAND, qos::command()),
            active: sub!(
                StringMsg,
                topics::ACTIVE_CONTROLLER,
                qos::active_controller()
            ),
            diagnostics: sub!(DiagnosticArray, topics::DIAGNOSTICS, qos::diagnostics()),
            impulses: {
                let t = topic::<WrenchStamped>(&mut node, topics::IMPULSE, &qos::impulse())?;
                create(
                    topics::IMPULSE,
                    node.create_publisher::<WrenchStamped>(&t, Some(qos::impulse())),
                )?
            },
            get_params: client(&mut node, sim_node, "get_parameters", "GetParameters")?,
            set_params: client(&mut node, sim_node, "set_parameters", "SetParameters")?,
            sim_node: sim_node.into(),
            node,
            _ctx: ctx,
        };
        msgs::context::spawn_spinner(&mut dds.node)?;
        Ok(dds)
    }

    /// Read the sim's `scenario`, `length_m` and `rate_hz` (parameters it does not have, such as
    /// `length_m` of the falling body, stay `None`).
    pub fn read_sim_params(&self, timeout: Duration) -> Result<SimParams, CallError> {
        let service = format!("/{}/get_parameters", self.sim_node);
        let names = ["scenario", "length_m", "rate_hz"]
            .map(String::from)
            .to_vec();
        let values = smol::block_on(with_timeout(&service, timeout, async {
            self.get_params.wait_for_service(&self.node).await;
            self.get_params
                .async_call_service(GetParametersRequest { names })
                .await
                .map_err(|e| CallError::Call {
                    service: service.clone(),
                    detail: format!("{e:?}"),
                })
        }))?
        .values;
        let value = |i: usize| values.get(i);
        Ok(SimParams {
            scenario: value(0)
                .filter(|v| v.ptype == ParameterType::STRING)
                .map(|v| v.string_value.clone()),
            length_m: value(1)
                .filter(|v| v.ptype == ParameterType::DOUBLE)
                .map(|v| v.double_value),
            rate_hz: value(2)
                .filter(|v| v.ptype == ParameterType::DOUBLE)
                .map(|v| v.double_value),
        })
    }

    /// Run until `stop`: every reader's samples go to `on_event`, requests are served.
    pub fn run(
        self,
        on_event: impl Fn(Received) + 'static,
        requests: smol::channel::Receiver<Request>,
        stop: Arc<AtomicBool>,
    ) {
        let ex = smol::LocalExecutor::new();
        let on_event = Rc::new(on_event);
        macro_rules! drain {
            ($sub:expr, $variant:path, $topic:expr) => {{
                let on_event = Rc::clone(&on_event);
                let sub = $sub;
                ex.spawn(async move {
                    let stream = sub.async_stream();
                    futures::pin_mut!(stream);
                    let mut undecodable = 0u64;
                    while let Some(r) = stream.next().await {
                        match r {
                            Ok((msg, info)) => on_event(Received {
                                event: $variant(msg),
                                published_ns: info
                                    .source_timestamp()
                                    .and_then(|t| u64::try_from(t.to_nanos()).ok())
                                    .filter(|ns| *ns > 0),
                            }),
                            Err(e) => {
                                undecodable += 1;
                                if undecodable <= 5 {
                                    warn!(topic = $topic, "undecodable sample: {e:?}");
                                }
                            }
                        }
                    }
                })
                .detach();
            }};
        }
        let Dds {
            states,
            commands,
            active,
            diagnostics,
            impulses,
            get_params,
            set_params,
            sim_node,
            node,
            _ctx,
        } = self;
        drain!(states, Event::State, topics::JOINT_STATES);
        drain!(commands, Event::Command, topics::JOINT_COMMAND);
        drain!(active, Event::Active, topics::ACTIVE_CONTROLLER);
        drain!(diagnostics, Event::Diagnostics, topics::DIAGNOSTICS);
        let service = format!("/{sim_node}/set_parameters");
        ex.spawn(async move {
            while let Ok(req) = requests.recv().await {
                match req {
                    Request::Impulse(msg) => match impulses.async_publish(msg.clone()).await {
                        Ok(()) => info!(
                            torque_nm = ?[msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z],
                            frame_id = %msg.header.frame_id,
                            "impulse forwarded to /impulse"
                        ),
                        Err(e) => warn!("publishing /impulse failed: {e:?}"),
                    },
                    Request::SetController { name, reply } => {
                        let outcome = set_controller(&set_params, &service, &name).await;
                        match &outcome {
                            Ok(o) => info!(controller = %name, successful = o.successful, reason = %o.reason, "active_controller set"),
                            Err(e) => warn!(controller = %name, "active_controller set: {e}"),
                        }
                        // The asker may have given up (HTTP client gone); nothing to do then.
                        let _ = reply.send(outcome).await;
                    }
                }
            }
            debug!("request channel closed");
        })
        .detach();
        smol::block_on(ex.run(async {
            while !stop.load(Ordering::Relaxed) {
                smol::Timer::after(Duration::from_millis(50)).await;
            }
        }));
        // The tasks (holding the readers, the writer and the clients) before the node.
        drop(ex);
        drop(get_params);
        drop(node);
    }
}

/// How long viz waits for the sim to answer a parameter set.
pub const SET_TIMEOUT: Duration = Duration::from_secs(5);

async fn with_timeout<T>(
    service: &str,
    timeout: Duration,
    fut: impl std::future::Future<Output = Result<T, CallError>>,
) -> Result<T, CallError> {
    smol::future::or(fut, async {
        smol::Timer::after(timeout).await;
        Err(CallError::Timeout {
            service: service.into(),
            timeout_s: timeout.as_secs_f64(),
        })
    })
    .await
}

async fn set_controller(
    client: &SetClient,
    service: &str,
    name: &str,
) -> Result<SetOutcome, CallError> {
    let request = SetParametersRequest {
        parameter: vec![param::Parameter {
            name: "active_controller".into(),
            value: param::ParameterValue {
                ptype: ParameterType::STRING,
                boolean_value: false,
                int_value: 0,
                double_value: 0.0,
                string_value: name.into(),
                byte_array: vec![],
                bool_array: vec![],
                int_array: vec![],
                double_array: vec![],
                string_array: vec![],
            },
        }],
    };
    let response = with_timeout(service, SET_TIMEOUT, async {
        client
            .async_call_service(request)
            .await
            .map_err(|e| CallError::Call {
                service: service.into(),
                detail: format!("{e:?}"),
            })
    })
    .await?;
    let r = response
        .results
        .into_iter()
        .next()
        .ok_or_else(|| CallError::Call {
            service: service.into(),
            detail: "empty SetParametersResponse".into(),
        })?;
    Ok(SetOutcome {
        successful: r.successful,
        reason: r.reason,
    })
}

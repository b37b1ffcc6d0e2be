//! The Foxglove WebSocket server (the official `foxglove` crate): viz's channels, what each DDS
//! event becomes on them, and the listener that validates what clients publish.
//!
//! The server runs on the crate's own tokio runtime; logging to a channel only queues the frame
//! for each subscribed client (a slow client loses frames, it never blocks the caller).
//! Refusals: the crate itself refuses frames it cannot parse and data on channels a client did
//! not advertise (logged at error, the client gets an error status); viz's listener refuses
//! every advertised channel but a JSON `/impulse` one with `--allow-publish`, and every payload
//! that is not a valid impulse (logged at warn, the client gets an error status).

use std::sync::{
    atomic::{AtomicU64, Ordering},
    Arc, Mutex,
};

use foxglove::{
    websocket::{Capability, Client, ClientChannel, ServerListener, Status},
    ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer,
    WebSocketServerHandle,
};
use tracing::{info, warn};

use crate::{
    channels::{self, ChannelSpec},
    dds::{Event, Received, Request},
    input,
    scene::{self, Geometry},
};

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// A channel could not be created.
    #[error("creating the Foxglove channel {topic}: {source}")]
    Channel {
        /// The topic.
        topic: &'static str,
        /// The cause.
        #[source]
        source: foxglove::FoxgloveError,
    },
    /// The server could not bind or start.
    #[error("starting the Foxglove WebSocket server on {host}:{port}: {source}")]
    Start {
        /// The host.
        host: String,
        /// The port.
        port: u16,
        /// The cause.
        #[source]
        source: foxglove::FoxgloveError,
    },
}

/// viz's channels; [`Channels::publish`] turns a DDS event into frames on them.
pub struct Channels {
    states: Arc<RawChannel>,
    commands: Arc<RawChannel>,
    active: Arc<RawChannel>,
    diagnostics: Arc<RawChannel>,
    scene: Arc<RawChannel>,
    geometry: Geometry,
    /// The last `/active_controller` (JSON), re-sent by [`Channels::republish_latched`].
    last_active: Mutex<Option<Vec<u8>>>,
}

fn channel(ctx: &Arc<Context>, spec: &ChannelSpec) -> Result<Arc<RawChannel>, ServerError> {
    let schema = serde_json::to_vec(&channels::json_schema(spec)).unwrap_or_default();
    ChannelBuilder::new(spec.topic)
        .context(ctx)
        .message_encoding(channels::ENCODING)
        .schema(Schema::new(
            spec.schema_name,
            channels::SCHEMA_ENCODING,
            schema,
        ))
        .build_raw()
        .map_err(|source| ServerError::Channel {
            topic: spec.topic,
            source,
        })
}

impl Channels {
    /// Create every channel of [`channels::ALL`] in `ctx`; the scene is drawn from `geometry`.
    pub fn new(ctx: &Arc<Context>, geometry: Geometry) -> Result<Channels, ServerError> {
        Ok(Channels {
            states: channel(ctx, &channels::JOINT_STATES)?,
            commands: channel(ctx, &channels::JOINT_COMMAND)?,
            active: channel(ctx, &channels::ACTIVE_CONTROLLER)?,
            diagnostics: channel(ctx, &channels::DIAGNOSTICS)?,
            scene: channel(ctx, &channels::SCENE)?,
            geometry,
            last_active: Mutex::new(None),
        })
    }

    /// Put one DDS sample on its channel(s); a state also redraws the scene. The frames' log time
    /// is the writer's publish time (so a client sees the whole delay from the sim's publish),
    /// the time of arrival when the writer gave none.
    pub fn publish(&self, received: &Received) {
        let meta = PartialMetadata {
            log_time: received.published_ns,
        };
        match &received.event {
            Event::State(s) => {
                self.states.log_with_meta(&channels::to_json(s), meta);
                let theta = s.position.first().copied().unwrap_or(f64::NAN);
                let stamp_ns = s.header.stamp.to_nanos();
                let scene = scene::scene_update(&self.geometry, theta, stamp_ns);
                self.scene.log_with_meta(&channels::to_json(&scene), meta);
            }
            Event::Command(c) => self.commands.log_with_meta(&channels::to_json(c), meta),
            Event::Active(a) => {
                let json = channels::to_json(a);
                self.active.log_with_meta(&json, meta);
                *self.last_active.lock().unwrap_or_else(|e| e.into_inner()) = Some(json);
            }
            Event::Diagnostics(d) => self.diagnostics.log_with_meta(&channels::to_json(d), meta),
        }
    }

    /// Re-send the last `/active_controller`: the Foxglove protocol has no latched channels, and a
    /// client that connects later must still learn who is in charge.
    pub fn republish_latched(&self) {
        if let Some(json) = self
            .last_active
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .as_ref()
        {
            self.active.log(json);
        }
    }
}

/// Validates what clients publish and forwards accepted impulses to the DDS thread.
pub struct Listener {
    allow_publish: bool,
    max_impulse_nm: f64,
    requests: smol::channel::Sender<Request>,
    refused: AtomicU64,
}

/// How many refusals are logged one by one before only every 1000th is (a flooding client must
/// not flood the log too).
const LOGGED_REFUSALS: u64 = 100;

impl Listener {
    /// A listener; accepted impulses go to `requests`.
    pub fn new(
        allow_publish: bool,
        max_impulse_nm: f64,
        requests: smol::channel::Sender<Request>,
    ) -> Self {
        Listener {
            allow_publish,
            max_impulse_nm,
            requests,
            refused: AtomicU64::new(0),
        }
    }

    /// How many client channels and messages were refused so far.
    pub fn refused(&self) -> u64 {
        self.refused.load(Ordering::Relaxed)
    }

    fn refuse(&self, client: &Client, refusal: &input::Refusal) {
        let n = self.refused.fetch_add(1, Ordering::Relaxed) + 1;
        if n <= LOGGED_REFUSALS || n.is_multiple_of(1000) {
            warn!(client = ?client.id(), refused_total = n, "refused client input: {refusal}");
        }
        client.send_status(Status::error(refusal.to_string()));
    }
}

impl ServerListener for Listener {
    fn on_client_advertise(&self, client: Client, channel: &ClientChannel) {
        match input::check_channel(self.allow_publish, &channel.topic, &channel.encoding) {
            Ok(()) => {
                info!(client = ?client.id(), topic = %channel.topic, "client advertised an impulse channel")
            }
            Err(r) => self.refuse(&client, &r),
        }
    }

    fn on_message_data(&self, client: Client, channel: &ClientChannel, payload: &[u8]) {
        let checked = input::check_channel(self.allow_publish, &channel.topic, &channel.encoding)
            .and_then(|()| input::impulse(payload, self.max_impulse_nm));
        match checked {
            Ok(msg) => {
                // Bounded queue: a client publishing faster than DDS takes them loses impulses.
                if self.requests.try_send(Request::Impulse(msg)).is_err() {
                    warn!(client = ?client.id(), "impulse dropped: the DDS thread is busy or gone");
                }
            }
            Err(r) => self.refuse(&client, &r),
        }
    }

    fn on_client_connect(&self) {
        info!("Foxglove client connected");
    }

    fn on_client_disconnect(&self) {
        info!("Foxglove client disconnected");
    }
}

/// Start the server on `host:port` with viz's channels in `ctx`; client publishing is advertised
/// only with `allow_publish`.
pub fn start(
    ctx: &Arc<Context>,
    host: &str,
    port: u16,
    allow_publish: bool,
    listener: Arc<Listener>,
) -> Result<WebSocketServerHandle, ServerError> {
    let mut caps = vec![];
    let mut encodings = vec![];
    if allow_publish {
        caps.push(Capability::ClientPublish);
        encodings.push(channels::ENCODING);
    }
    WebSocketServer::new()
        .name("viz (ode-ros2-control)")
        .context(ctx)
        .bind(host, port)
        .capabilities(caps)
        .supported_encodings(encodings)
        .listener(listener)
        .start_blocking()
        .map_err(|source| ServerError::Start {
            host: host.into(),
            port,
            source,
        })
}

#[cfg(test)]
mod tests {
    use std::net::TcpStream;
    use std::os::linux::net::TcpStreamExt;
    use std::time::{Duration, Instant};

    use msgs::{Header, JointState, Time};
    use tungstenite::{Message, WebSocket};

    use bench::viz::{channel_id, connect, message_header, subscribe};

    use super::*;

    /// Publish state `k`; the time between the arrivals of its two frames, or `None` if they
    /// did not both arrive within the read timeout.
    fn pair(ws: &mut WebSocket<TcpStream>, channels: &Channels, k: u32) -> Option<Duration> {
        channels.publish(&Received {
            event: Event::State(JointState {
                header: Header::new(Time { sec: 1, nanosec: k }, "sim"),
                name: vec!["ankle".into()],
                position: vec![0.01],
                velocity: vec![0.0],
                effort: vec![0.0],
            }),
            published_ns: None,
        });
        let mut first = None;
        loop {
            match ws.read() {
                // Message data; the others (status, advertise) are not frames of a state.
                Ok(Message::Binary(b)) if message_header(&b).is_some() => match first {
                    None => first = Some(Instant::now()),
                    Some(t) => return Some(t.elapsed()),
                },
                Ok(_) => {}
                Err(_) => return None,
            }
        }
    }

    /// Each state is logged as two frames back to back, `/joint_states` and `/scene`. A client
    /// that has sent anything (every client sends its subscribe) may acknowledge in delayed
    /// mode, for up to 40 ms; the second frame must not wait for that ACK behind the first
    /// (Nagle's algorithm). The client is put in delayed-ACK mode before each state, so a held
    /// frame is held every time: the fastest of five pairs says whether any was sent at once.
    #[test]
    fn a_frame_written_behind_another_goes_out_without_waiting_for_the_clients_ack() {
        let ctx = Context::new();
        let channels = Channels::new(&ctx, scene::Geometry::ankle(Some(1.0))).unwrap();
        let (tx, _rx) = smol::channel::bounded(1);
        let listener = Arc::new(Listener::new(false, 1.0, tx));
        let server = start(&ctx, "127.0.0.1", 0, false, listener).unwrap();
        let addr = format!("127.0.0.1:{}", server.port());
        let mut ws = connect(&addr, Duration::from_secs(5)).unwrap();

        let mut ids = None;
        while ids.is_none() {
            if let Message::Text(t) = ws.read().unwrap() {
                ids = channel_id(t.as_str(), channels::JOINT_STATES.topic)
                    .zip(channel_id(t.as_str(), channels::SCENE.topic));
            }
        }
        let (states, scene) = ids.unwrap();
        ws.send(subscribe(&[(1, states), (2, scene)])).unwrap();

        // The subscription is in place once a state's frames arrive.
        let start = Instant::now();
        let mut k = 0;
        ws.get_ref()
            .set_read_timeout(Some(Duration::from_millis(100)))
            .unwrap();
        loop {
            k += 1;
            if pair(&mut ws, &channels, k).is_some() {
                break;
            }
            assert!(
                start.elapsed() < Duration::from_secs(10),
                "never subscribed"
            );
        }
        ws.get_ref()
            .set_read_timeout(Some(Duration::from_secs(5)))
            .unwrap();
        let mut gaps = Vec::new();
        for _ in 0..5 {
            // Let the earlier frames be acknowledged, then acknowledge in delayed mode.
            std::thread::sleep(Duration::from_millis(60));
            ws.get_ref().set_quickack(false).unwrap();
            k += 1;
            gaps.push(pair(&mut ws, &channels, k).expect("both frames of a state arrive"));
        }
        let fastest = gaps.iter().min().unwrap();
        assert!(
            *fastest < Duration::from_millis(20),
            "the second frame of every state waited for the client's ACK: {gaps:?}"
        );
    }
}

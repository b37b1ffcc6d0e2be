//! The sim's tick must not allocate once warm: it runs at up to kHz rates. A
//! global allocator counts this thread's allocations around whole ticks of
//! the node's work — the tick sequence ([`TickCore::tick`]), the state
//! message updated in place ([`wire::update_state`]) and serialized as its
//! writer serializes it, `/clock`, and every command of the tick decoded in
//! place ([`wire::CommandSeed`]), validated and offered to the supervisor —
//! for the ankle (one joint) and the leg (two).
//!
//! What RustDDS itself allocates to write and take a sample (its payload
//! buffer, history, hand-offs to its event loop) is outside the node's code;
//! [`what_dds_allocates_per_sample_is_counted`] counts it so the number is
//! known.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use control::Joints;
use msgs::{Clock, Header, JointState, Reused, Time};
use sim_core::{AnkleConfig, LegConfig, ScenarioConfig, Sim, SimState};
use sim_loop::{Supervisor, SwitchGate, TickCore, TickIo, Waited, WatchdogConfig};
use sim_node::wire::{self, Command, CommandSeed, Limits, Origin, OverflowCell};

thread_local! {
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

/// Allocations of every thread (RustDDS's own threads included).
static ALL_ALLOCS: AtomicUsize = AtomicUsize::new(0);

struct Counting;

// SAFETY: every call goes to the system allocator unchanged; allocations are
// only counted (a `const` thread-local never allocates itself).
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        ALL_ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's contract, forwarded.
        unsafe { System.alloc(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        ALL_ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's contract, forwarded.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract, forwarded.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const INSTANCE: &str = "sim#0123abcd";
const LIMITS: Limits = Limits {
    max_torque_nm: 100.0,
    max_velocity_rad_s: 50.0,
};
const ORIGIN: Origin = Origin {
    instance: INSTANCE,
    other_sims: false,
};

fn allocations<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = ALLOCS.with(Cell::get);
    let r = f();
    (r, ALLOCS.with(Cell::get) - before)
}

fn seed() -> CommandSeed {
    CommandSeed {
        limits: wire::DECODE_LIMITS,
        overflow: OverflowCell::default(),
    }
}

/// Decode header-prefixed CDR bytes as the node's subscription does.
fn decode(seed: CommandSeed, bytes: &[u8]) -> Command {
    use ros2_client::dds::rustdds::serialization as ser;
    ser::deserialize_from_cdr_with_decoder_and_rep_id(
        &bytes[4..],
        ser::RepresentationIdentifier::CDR_LE,
        seed,
    )
    .map(|(v, _)| v)
    .expect("a valid command decodes")
}

/// One controller's command message, built once and updated in place per
/// state, as a sender that does not allocate would.
struct Sender {
    msg: JointState,
    bytes: Vec<u8>,
}

impl Sender {
    fn new(name: &str, joints: &[&str]) -> Self {
        Self {
            msg: JointState {
                header: Header::new(Time::ZERO, format!("{name}@{INSTANCE}")),
                name: joints.iter().map(|j| (*j).to_owned()).collect(),
                position: vec![],
                velocity: vec![],
                effort: vec![0.0; joints.len()],
            },
            bytes: Vec::new(),
        }
    }

    /// The bytes of a torque command answering the state stamped `stamp`.
    fn command(&mut self, stamp: Time, torque_nm: &[f64]) -> &[u8] {
        self.msg.header.stamp = stamp;
        self.msg.effort.copy_from_slice(torque_nm);
        msgs::cdr::encode_into(&self.msg, &mut self.bytes).expect("encodes");
        &self.bytes
    }
}

/// The node's wire work around the tick, without the DDS calls: the state
/// and `/clock` serialized into buffers the way their writers serialize
/// them, two controllers in hot standby (the standby one silent every third
/// tick) whose commands go through the node's decode, validation and offer.
struct WireIo {
    joints: &'static [&'static str],
    seed: CommandSeed,
    state: Reused<JointState>,
    state_bytes: Vec<u8>,
    clock_bytes: Vec<u8>,
    stamp: Time,
    /// The last state published.
    published: Option<SimState>,
    active: Sender,
    standby: Sender,
    k: u64,
    accepted: u64,
}

impl WireIo {
    fn new(joints: &'static [&'static str]) -> Self {
        Self {
            joints,
            seed: seed(),
            state: Reused::new(wire::state_message(INSTANCE, joints)),
            state_bytes: Vec::new(),
            clock_bytes: Vec::new(),
            stamp: Time::ZERO,
            published: None,
            active: Sender::new("pd", joints),
            standby: Sender::new("standby", joints),
            k: 0,
            accepted: 0,
        }
    }
}

/// u = −K·x with a stabilising K: [30, 10] for one joint, the leg's
/// documented gains for two.
fn pd(s: &SimState) -> Joints {
    let n = s.position_rad.len();
    let mut torque_nm = Joints::filled(n, 0.0).unwrap();
    for i in 0..n {
        let k: &[f64] = if n == 1 {
            &[30.0, 10.0]
        } else {
            &control::leg::DEFAULT_GAINS_K[i]
        };
        for j in 0..n {
            torque_nm[i] -= k[j] * s.position_rad[j] + k[n + j] * s.velocity_rad_s[j];
        }
    }
    torque_nm
}

impl TickIo for WireIo {
    fn publish_state(&mut self, state: &SimState, _stamp_ns: i64) {
        wire::update_state(self.state.get_mut(), state);
        self.stamp = self.state.header.stamp;
        self.published = Some(*state);
        // The writer gets a handle, serializes the message and drops the handle.
        let published = self.state.share();
        msgs::cdr::encode_into(&published, &mut self.state_bytes).expect("encodes");
        drop(published);
        let clock = Clock { clock: self.stamp };
        msgs::cdr::encode_into(&clock, &mut self.clock_bytes).expect("encodes");
    }

    fn offer_commands(&mut self, sup: &mut Supervisor, s: &SimState, _stamp: i64) -> Waited {
        let torque = pd(s);
        let zero = Joints::filled(s.position_rad.len(), 0.0).unwrap();
        let standby_speaks = !self.k.is_multiple_of(3);
        self.k += 1;
        let senders = [
            (&mut self.active, torque, true),
            (&mut self.standby, zero, standby_speaks),
        ];
        for (sender, torque, speaks) in senders {
            if !speaks {
                continue;
            }
            let bytes = sender.command(self.stamp, torque.as_slice());
            let decoded = decode(self.seed.clone(), bytes);
            let c = wire::validate_command(&decoded, self.joints, LIMITS, ORIGIN).expect("valid");
            if sup.offer(c.source, c.stamp_ns, c.actuation) == sim_loop::Offer::Accepted {
                self.accepted += 1;
            }
        }
        Waited::Got
    }
}

fn warm_ticks_do_not_allocate(cfg: ScenarioConfig) {
    let scenario = Sim::new(&cfg).unwrap();
    let joints = scenario.joint_names();
    let gate = SwitchGate::new(30);
    let sup = Supervisor::new(WatchdogConfig::default(), Arc::clone(&gate), "pd");
    let mut core = TickCore::new(scenario, sup, Vec::new());
    let mut io = WireIo::new(joints);
    // Warm-up: both sources get their registry entry, the buffers their size.
    for _ in 0..5 {
        core.tick(&mut io);
    }
    let (_, n) = allocations(|| {
        for _ in 0..300 {
            let r = core.tick(&mut io);
            assert!(r.decision.is_some() && r.refused.is_none(), "{r:?}");
        }
    });
    assert_eq!(io.accepted, 305, "the active controller's every command");
    assert_eq!(
        n,
        0,
        "allocations in 300 warm ticks of the node's work ({} joints)",
        joints.len()
    );
    // The last state went out as the message the node publishes.
    let sent: JointState = msgs::cdr::decode(&io.state_bytes).unwrap();
    let st = io.published.unwrap();
    assert_eq!(sent.name, joints);
    assert_eq!(
        sent.header,
        Header::new(wire::state_stamp(st.sim_time_s), INSTANCE)
    );
    assert_eq!(sent.position, st.position_rad.as_slice());
    assert!(
        st.position_rad.as_slice().iter().all(|q| q.abs() < 0.1),
        "{st:?}"
    );
}

#[test]
fn a_warm_ankle_tick_allocates_nothing() {
    let mut a = AnkleConfig::default();
    a.common.initial_angle_rad = 0.05;
    warm_ticks_do_not_allocate(ScenarioConfig::Ankle(a));
}

#[test]
fn a_warm_leg_tick_allocates_nothing() {
    let leg = LegConfig {
        initial_angles_rad: [0.02, -0.01],
        ..LegConfig::default()
    };
    warm_ticks_do_not_allocate(ScenarioConfig::Leg(leg));
}

/// A command rejected after it decoded costs nothing either (a flood of
/// wrong commands is handled on the tick thread too).
#[test]
fn rejecting_a_decoded_command_allocates_nothing() {
    use sim_node::stats::Reject;
    const JOINTS: &[&str] = &["ankle"];
    let mut sender = Sender::new("pd", JOINTS);
    let mut wrong = Sender::new("pd", &["hip"]);
    let s = seed();
    let check = |bytes: &[u8]| {
        wire::validate_command(&decode(s.clone(), bytes), JOINTS, LIMITS, ORIGIN).map(|_| ())
    };
    let stamp = Time { sec: 1, nanosec: 0 };
    // Warm-up: the buffers get their size.
    check(sender.command(stamp, &[0.0])).unwrap();
    check(wrong.command(stamp, &[0.0])).unwrap_err();
    let (_, n) = allocations(|| {
        for k in 1..=100 {
            let stamp = Time { sec: 1, nanosec: k };
            assert_eq!(
                check(sender.command(stamp, &[1e9])),
                Err(Reject::OutOfRange)
            );
            assert_eq!(
                check(sender.command(stamp, &[f64::NAN])),
                Err(Reject::NonFinite)
            );
            assert_eq!(check(wrong.command(stamp, &[1.0])), Err(Reject::WrongJoint));
        }
    });
    assert_eq!(n, 0, "allocations while rejecting 300 commands");
}

/// RustDDS's part, counted and printed, not asserted: one reliable writer
/// and reader of the node's `/joint_command` QoS, the sample a command; per
/// sample, what `publish` allocates on the writing thread, what `take`
/// (decode included, in place) allocates on the reading thread, and what the
/// whole process allocates (RustDDS's event loops sending, receiving,
/// acknowledging). Twice: writer and reader in one participant (the event
/// loop sends, a reader of the writer's own participant), and in two, as the
/// nodes run (the writing thread sends each sample itself).
#[test]
fn what_dds_allocates_per_sample_is_counted() {
    count_dds_allocations_per_sample(false);
    count_dds_allocations_per_sample(true);
}

/// A node named `name` in its own participant, on the test's domain
/// (`ROS_DOMAIN_ID`, else one derived from the process id).
fn probe_node(name: &str) -> ros2_client::Node {
    let domain = std::env::var("ROS_DOMAIN_ID")
        .ok()
        .and_then(|d| d.parse().ok())
        .unwrap_or(100 + (std::process::id() % 100) as u16);
    msgs::ros_context_for_domain(domain)
        .expect("context")
        .new_node(
            ros2_client::NodeName::new("/", name).unwrap(),
            ros2_client::NodeOptions::new(),
        )
        .expect("node")
}

fn count_dds_allocations_per_sample(two_participants: bool) {
    const JOINTS: &[&str] = &["ankle"];
    let name = format!(
        "alloc_probe_{}_{}",
        std::process::id(),
        u8::from(two_participants)
    );
    let new_node = |role: &str| probe_node(&format!("{name}_{role}"));
    let mut node = new_node("writer");
    let mut reader_node = two_participants.then(|| new_node("reader"));
    let topic_name = ros2_client::Name::parse(&format!("/{name}")).unwrap();
    let topic_of = |node: &mut ros2_client::Node| {
        node.create_topic(
            &topic_name,
            <JointState as msgs::RosMessage>::type_name(),
            &msgs::qos::command(),
        )
        .unwrap()
    };
    let topic = topic_of(&mut node);
    let publisher: ros2_client::Publisher<Reused<JointState>> = node
        .create_publisher(&topic, Some(msgs::qos::command()))
        .unwrap();
    let reader_node = reader_node.as_mut().unwrap_or(&mut node);
    let reader_topic = topic_of(reader_node);
    let subscription: ros2_client::Subscription<Command> = reader_node
        .create_subscription(&reader_topic, Some(msgs::qos::command_reader()))
        .unwrap();
    let mut msg = Reused::new(Sender::new("pd", JOINTS).msg);
    let s = seed();

    // One sample written and taken; None if it did not arrive within `wait`.
    let mut round = |k: u32, counts: &mut [usize; 3], wait: Duration| -> Option<Command> {
        msg.get_mut().header.stamp = Time { sec: 1, nanosec: k };
        msg.get_mut().effort[0] = f64::from(k) * 1e-3;
        let all = ALL_ALLOCS.load(Ordering::Relaxed);
        let (r, w) = allocations(|| publisher.publish(msg.share()));
        r.expect("publish");
        let deadline = Instant::now() + wait;
        let got = loop {
            let (r, t) = allocations(|| subscription.take_seed(s.clone()));
            if let Some((c, _)) = r.expect("take") {
                counts[1] += t;
                break Some(c);
            }
            if Instant::now() > deadline {
                break None;
            }
            std::thread::sleep(Duration::from_micros(200));
        };
        counts[0] += w;
        counts[2] += ALL_ALLOCS.load(Ordering::Relaxed) - all;
        got
    };
    // Until matched (a sample written before is not delivered), then warm.
    let start = Instant::now();
    let mut k = 0;
    let mut scratch = [0; 3];
    while round(k, &mut scratch, Duration::from_millis(200)).is_none() {
        k += 1;
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "writer and reader never matched"
        );
    }
    // Each sample arrives before the next is written: a reliable pair on
    // one host delivers every sample, so a generous wait only absorbs load.
    let wait = Duration::from_secs(10);
    for _ in 0..200 {
        k += 1;
        round(k, &mut scratch, wait).expect("a warm-up sample arrives");
    }
    const N: u32 = 1000;
    let mut counts = [0; 3];
    let mut arrived = 0;
    for _ in 0..N {
        k += 1;
        if let Some(c) = round(k, &mut counts, wait) {
            let v = wire::validate_command(&c, JOINTS, LIMITS, ORIGIN).expect("valid");
            assert_eq!(v.stamp_ns, 1_000_000_000 + i64::from(k));
            arrived += 1;
        }
    }
    assert_eq!(arrived, N, "every sample arrives");
    let per = |c: usize| c as f64 / f64::from(N);
    eprintln!(
        "RustDDS allocations per sample (reliable, 1 joint command, {}): publish {:.1} on the \
         writing thread, take {:.1} on the reading thread, {:.1} in the whole process",
        if two_participants {
            "two participants"
        } else {
            "one participant"
        },
        per(counts[0]),
        per(counts[1]),
        per(counts[2]),
    );
}

/// Between ticks, a few times a second, the tick thread asks discovery how
/// many writers the state topic has (another sim on the domain?). The
/// counter is prepared once, so a count allocates nothing; it sees the
/// node's own writer, as `publisher_count` does.
#[test]
fn counting_the_state_topics_writers_allocates_nothing() {
    let name = format!("alloc_graph_{}", std::process::id());
    let mut node = probe_node(&name);
    let topic_name = format!("/{name}");
    let topic = node
        .create_topic(
            &ros2_client::Name::parse(&topic_name).unwrap(),
            <JointState as msgs::RosMessage>::type_name(),
            &msgs::qos::state(),
        )
        .unwrap();
    let _publisher: ros2_client::Publisher<JointState> = node
        .create_publisher(&topic, Some(msgs::qos::state()))
        .unwrap();
    let writers = node.topic_counter(&topic_name);
    let start = Instant::now();
    while writers.publishers() == 0 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the node's own writer was never discovered"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let ((fewest, most), n) = allocations(|| {
        (0..100)
            .map(|_| writers.publishers())
            .fold((usize::MAX, 0), |(lo, hi), c| (lo.min(c), hi.max(c)))
    });
    assert_eq!(n, 0, "allocations while counting 100 times");
    assert_eq!((fewest, most), (1, 1));
    assert_eq!(node.publisher_count(&topic_name), 1);
}

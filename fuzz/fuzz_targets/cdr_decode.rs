//! Arbitrary bytes as the serialized payload (4-byte encapsulation header +
//! CDR body) of every message type the stack accepts off the wire, then the
//! same validation the nodes apply before anything reaches the physics or a
//! control law.
//!
//! Properties checked (a violation aborts, libFuzzer saves the input):
//! * decoding never panics, hangs or allocates without bound (libFuzzer's
//!   -rss_limit_mb / -timeout catch the last two);
//! * anything that decodes re-encodes to bytes that decode to the same bytes
//!   again (encode ∘ decode is idempotent after one round: compared as bytes,
//!   so NaN payloads are fine);
//! * the bounded in-place decoders of the hot path (`msgs::seed`, with the
//!   sim's and the controller's limits) never panic either;
//! * whatever `sim_node::wire::validate_command` / `validate_impulse` accept is
//!   finite and within the limits, for a whole `JointState` and for a command
//!   decoded in place alike; whatever the controller's `state_from_msg`
//!   accepts of a state decoded in place is finite.
#![no_main]

use control::{JointsCommand, ScenarioKind};
use controller_node::adapter::{state_from_msg, state_seed, JointNames};
use libfuzzer_sys::fuzz_target;
use msgs::cdr::{decode, encode};
use msgs::seed::{decode_seeded, OverflowCell};
use msgs::*;
use serde::{de::DeserializeOwned, Serialize};
use sim_node::wire::{
    validate_command, validate_impulse, CommandFields, CommandSeed, Limits, Origin, DECODE_LIMITS,
    MAX_SOURCE_LEN,
};

const LIMITS: Limits = Limits {
    max_torque_nm: 1000.0,
    max_velocity_rad_s: 1000.0,
};

const ORIGIN: Origin = Origin {
    instance: "sim#00000000",
    other_sims: false,
};

/// Decode; if it decodes, check the byte-level round trip.
fn roundtrip<T: Serialize + DeserializeOwned + 'static>(data: &[u8]) -> Option<T> {
    let v: T = decode(data).ok()?;
    let once = encode(&v).expect("a decoded value must re-encode");
    let back: T = decode(&once).expect("re-encoded bytes must decode");
    let twice = encode(&back).expect("re-encode");
    assert_eq!(
        once, twice,
        "encode(decode(encode(decode(x)))) != encode(decode(x))"
    );
    Some(v)
}

fn within(v: &[f64], max: f64) -> bool {
    v.iter().all(|x| x.is_finite() && x.abs() <= max)
}

/// What `validate_command` accepts is a well-formed command for the joints.
fn check_command<C: CommandFields + ?Sized>(cmd: &C) {
    for kind in ScenarioKind::ALL {
        let joints = kind.joint_names();
        if let Ok(c) = validate_command(cmd, joints, LIMITS, ORIGIN) {
            assert!(!c.source.is_empty() && c.source.len() <= MAX_SOURCE_LEN);
            assert!(!c.source.chars().any(char::is_control));
            assert!(cmd.slots(joints).is_ok());
            match c.actuation {
                JointsCommand::Torque { torque_nm } => {
                    assert_eq!(torque_nm.len(), joints.len());
                    assert!(within(torque_nm.as_slice(), LIMITS.max_torque_nm));
                }
                JointsCommand::Motor {
                    velocity_rad_s,
                    max_torque_nm,
                } => {
                    assert!(within(velocity_rad_s.as_slice(), LIMITS.max_velocity_rad_s));
                    assert!(within(max_torque_nm.as_slice(), LIMITS.max_torque_nm));
                    assert!(max_torque_nm.as_slice().iter().all(|t| *t >= 0.0));
                }
            }
        }
    }
}

/// The sim's in-place command decode and the controller's in-place state
/// decode, as the nodes run them, then their validation.
fn check_seeded(data: &[u8]) {
    let seed = CommandSeed {
        limits: DECODE_LIMITS,
        overflow: OverflowCell::default(),
    };
    if let Ok(view) = decode_seeded(seed, data) {
        check_command(&view);
    }
    if let Ok(view) = decode_seeded(state_seed(OverflowCell::default()), data) {
        let mut models: Vec<JointNames> = ScenarioKind::ALL
            .iter()
            .map(|k| JointNames::fixed(k.joint_names()))
            .collect();
        models.push(JointNames::learned(1));
        for model in &mut models {
            if let Ok(s) = state_from_msg(&view, model) {
                assert!(
                    s.position_rad.is_finite()
                        && s.velocity_rad_s.is_finite()
                        && s.stamp_s.is_finite()
                );
            }
        }
    }
}

fn check_impulse(w: &WrenchStamped) {
    // Sim time 5 s, wall clock ~2023: the two reference clocks of the sim.
    for (sim_ns, wall_ns) in [(5_000_000_000_i64, 1_700_000_000_000_000_000_i64), (0, 0)] {
        if let Ok((t, link)) = validate_impulse(
            w,
            sim_ns,
            wall_ns,
            LIMITS.max_torque_nm,
            &sim_core::ALL_LINKS,
        ) {
            assert!(link < sim_core::ALL_LINKS.len());
            assert!(t.iter().all(|c| c.is_finite()));
            assert!(t.iter().map(|c| c * c).sum::<f64>().sqrt() <= LIMITS.max_torque_nm);
        }
    }
}

fuzz_target!(|data: &[u8]| {
    // Subscribed by sim_node.
    if let Some(js) = roundtrip::<JointState>(data) {
        check_command(&js);
    }
    check_seeded(data);
    if let Some(w) = roundtrip::<WrenchStamped>(data) {
        check_impulse(&w);
    }
    // Service requests sim_node serves, and what clients decode.
    let _ = roundtrip::<SetBoolRequest>(data);
    let _ = roundtrip::<SetBoolResponse>(data);
    let _ = roundtrip::<TriggerRequest>(data);
    let _ = roundtrip::<TriggerResponse>(data);
    // Subscribed by controller_node (/active_controller) and by tools.
    let _ = roundtrip::<StringMsg>(data);
    let _ = roundtrip::<Clock>(data);
    let _ = roundtrip::<DiagnosticArray>(data);
    let _ = roundtrip::<Header>(data);
    let _ = roundtrip::<Time>(data);
    let _ = roundtrip::<Vector3>(data);
    let _ = roundtrip::<Wrench>(data);
});

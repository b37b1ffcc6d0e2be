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
//! * whatever `sim_node::wire::validate_command` / `validate_impulse` accept is
//!   finite and within the limits; whatever the controller's
//!   `state_from_msg` accepts is finite.
#![no_main]

use libfuzzer_sys::fuzz_target;
use msgs::cdr::{decode, encode};
use msgs::*;
use serde::{de::DeserializeOwned, Serialize};
use sim_core::Actuation;
use sim_node::wire::{validate_command, validate_impulse, Limits, Origin, MAX_SOURCE_LEN};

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
    assert_eq!(once, twice, "encode(decode(encode(decode(x)))) != encode(decode(x))");
    Some(v)
}

fn check_command(js: &JointState) {
    for joint in joints::ALL {
        if let Ok(c) = validate_command(js, joint, LIMITS, ORIGIN) {
            assert!(!c.source.is_empty() && c.source.len() <= MAX_SOURCE_LEN);
            assert!(!c.source.chars().any(char::is_control));
            assert_eq!(js.name.len(), 1);
            assert_eq!(js.name[0], joint);
            match c.actuation {
                Actuation::Torque { torque_nm } => {
                    assert!(torque_nm.is_finite() && torque_nm.abs() <= LIMITS.max_torque_nm)
                }
                Actuation::Motor {
                    velocity_rad_s,
                    max_torque_nm,
                } => {
                    assert!(velocity_rad_s.is_finite());
                    assert!(velocity_rad_s.abs() <= LIMITS.max_velocity_rad_s);
                    assert!(max_torque_nm.is_finite());
                    assert!((0.0..=LIMITS.max_torque_nm).contains(&max_torque_nm));
                }
            }
        }
    }
    if let Ok(s) = controller_node::adapter::state_from_msg(js, None) {
        assert!(s.position_rad.is_finite() && s.velocity_rad_s.is_finite() && s.stamp_s.is_finite());
    }
}

fn check_impulse(w: &WrenchStamped) {
    // Sim time 5 s, wall clock ~2023: the two reference clocks of the sim.
    for (sim_ns, wall_ns) in [(5_000_000_000_i64, 1_700_000_000_000_000_000_i64), (0, 0)] {
        if let Ok(t) = validate_impulse(w, sim_ns, wall_ns, LIMITS.max_torque_nm) {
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

//! Per-joint values of an N-joint mechanism, in fixed-capacity storage.
//!
//! # Conventions
//! - Joints are numbered `0..N` in the order of the plant's model; a state is
//!   `x = [q₀ … q_{N−1}, q̇₀ … q̇_{N−1}]` (rad, rad/s) and an input `u = [τ₀ … τ_{N−1}]` (N·m),
//!   see [`crate::mechanical`].
//! - `N` is at most [`MAX_JOINTS`].
//!
//! # Why fixed capacity
//! States and commands cross the real-time path once per tick, by value, between the node and
//! [`crate::law::Controller::update_joints`]. A `[f64; MAX_JOINTS]` with a length is `Copy`, lives
//! on the stack and never touches the allocator, whereas a `DVector` returned by value would
//! allocate on every tick (and handing out references into a controller's own buffers would tie
//! the command's lifetime to the controller). Eight joints cover a leg (two or three joints) and
//! a small arm; the per-tick work (`N × 2N` multiply-adds) is negligible at that size.

use serde::{Deserialize, Serialize};

/// Largest number of joints a state, command or law handles.
pub const MAX_JOINTS: usize = 8;

/// A joint count outside `1..=MAX_JOINTS`, or two per-joint values of different lengths.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum JointCountError {
    /// `len` joints is not in `1..=MAX_JOINTS`.
    #[error("{len} joints is outside 1..={MAX_JOINTS}")]
    OutOfRange {
        /// The count given.
        len: usize,
    },
    /// A per-joint value has another length than the model's joint count.
    #[error("expected {expected} joints, got {got}")]
    Mismatch {
        /// The model's joint count.
        expected: usize,
        /// The count given.
        got: usize,
    },
}

/// One `f64` per joint (`1..=MAX_JOINTS` of them), `Copy` and allocation-free.
#[derive(Clone, Copy, PartialEq)]
pub struct Joints {
    len: usize,
    v: [f64; MAX_JOINTS],
}

impl Joints {
    /// The values of `values` (1 to [`MAX_JOINTS`] of them).
    pub fn new(values: &[f64]) -> Result<Self, JointCountError> {
        let mut j = Self::filled(values.len(), 0.0)?;
        j.v[..values.len()].copy_from_slice(values);
        Ok(j)
    }

    /// `len` copies of `value`.
    pub fn filled(len: usize, value: f64) -> Result<Self, JointCountError> {
        if !(1..=MAX_JOINTS).contains(&len) {
            return Err(JointCountError::OutOfRange { len });
        }
        let mut v = [0.0; MAX_JOINTS];
        v[..len].fill(value);
        Ok(Self { len, v })
    }

    /// One joint with value `x` (the one-joint stack).
    pub fn one(x: f64) -> Self {
        let mut v = [0.0; MAX_JOINTS];
        v[0] = x;
        Self { len: 1, v }
    }

    /// Number of joints.
    #[allow(clippy::len_without_is_empty)] // never empty: 1..=MAX_JOINTS by construction
    pub fn len(&self) -> usize {
        self.len
    }

    /// The values, joint 0 first.
    pub fn as_slice(&self) -> &[f64] {
        &self.v[..self.len]
    }

    /// The values, mutable.
    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        &mut self.v[..self.len]
    }

    /// Whether every value is finite.
    pub fn is_finite(&self) -> bool {
        self.as_slice().iter().all(|x| x.is_finite())
    }

    /// `Err(Mismatch)` unless there are `expected` joints.
    pub fn expect_len(&self, expected: usize) -> Result<(), JointCountError> {
        if self.len == expected {
            Ok(())
        } else {
            Err(JointCountError::Mismatch {
                expected,
                got: self.len,
            })
        }
    }
}

impl std::ops::Index<usize> for Joints {
    type Output = f64;
    fn index(&self, i: usize) -> &f64 {
        &self.as_slice()[i]
    }
}

impl std::ops::IndexMut<usize> for Joints {
    fn index_mut(&mut self, i: usize) -> &mut f64 {
        &mut self.as_mut_slice()[i]
    }
}

impl std::fmt::Debug for Joints {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.as_slice()).finish()
    }
}

impl Serialize for Joints {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.as_slice().serialize(s)
    }
}

impl<'de> Deserialize<'de> for Joints {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = Vec::<f64>::deserialize(d)?;
        Joints::new(&v).map_err(serde::de::Error::custom)
    }
}

/// Why a list of joint names is not a model's joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum NameMismatch {
    /// Another number of names than the model's joints.
    #[error("{got} joint names for {expected} joints")]
    Count {
        /// The model's joint count.
        expected: usize,
        /// The count given.
        got: usize,
    },
    /// A name the model does not have, or one given twice.
    #[error("joint name {index} is not one of the model's joints, or repeats one")]
    Unknown {
        /// Its position in the list given.
        index: usize,
    },
}

/// Match `given` names (a message's, in its order) to the `model`'s joints: `slot[k]` is the
/// model's index of `given[k]`. `given` must name each of the model's joints exactly once, in
/// any order. Allocation-free (the node calls it per message).
pub fn match_names<G: AsRef<str>, M: AsRef<str>>(
    given: &[G],
    model: &[M],
) -> Result<[usize; MAX_JOINTS], NameMismatch> {
    let n = model.len();
    if given.len() != n || n > MAX_JOINTS {
        return Err(NameMismatch::Count {
            expected: n,
            got: given.len(),
        });
    }
    let mut slot = [0usize; MAX_JOINTS];
    let mut seen = [false; MAX_JOINTS];
    for (k, name) in given.iter().enumerate() {
        match model.iter().position(|m| m.as_ref() == name.as_ref()) {
            Some(i) if !seen[i] => {
                seen[i] = true;
                slot[k] = i;
            }
            _ => return Err(NameMismatch::Unknown { index: k }),
        }
    }
    Ok(slot)
}

/// A measured state of all joints.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JointsState {
    /// Measurement time (s, sim time).
    pub stamp_s: f64,
    /// Joint angles `q` (rad).
    pub position_rad: Joints,
    /// Joint velocities `q̇` (rad/s), same joints in the same order.
    pub velocity_rad_s: Joints,
}

impl JointsState {
    /// Number of joints (of the positions; [`crate::law`] checks the velocities match).
    pub fn joints(&self) -> usize {
        self.position_rad.len()
    }
}

/// What a law asks the actuators of all joints to do for one tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum JointsCommand {
    /// Apply these joint torques (N·m, positive along each `+q`) for the tick.
    Torque {
        /// Torque per joint.
        torque_nm: Joints,
    },
    /// Drive each joint motor at a target velocity with a torque bound.
    Motor {
        /// Motor target velocity per joint (rad/s).
        velocity_rad_s: Joints,
        /// Motor max torque per joint (N·m, > 0).
        max_torque_nm: Joints,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn construction_bounds_and_serde() {
        assert_eq!(
            Joints::new(&[]),
            Err(JointCountError::OutOfRange { len: 0 })
        );
        assert!(Joints::new(&[0.0; MAX_JOINTS + 1]).is_err());
        let j = Joints::new(&[1.0, -2.0]).unwrap();
        assert_eq!(j.len(), 2);
        assert_eq!(j[1], -2.0);
        assert_eq!(serde_json::to_string(&j).unwrap(), "[1.0,-2.0]");
        let back: Joints = serde_json::from_str("[1.0,-2.0]").unwrap();
        assert_eq!(back, j);
        assert!(serde_json::from_str::<Joints>("[]").is_err());
        assert_eq!(
            j.expect_len(3),
            Err(JointCountError::Mismatch {
                expected: 3,
                got: 2
            })
        );
        assert_eq!(Joints::one(4.0).as_slice(), &[4.0]);
        assert!(!Joints::new(&[1.0, f64::NAN]).unwrap().is_finite());
        // Equality sees only the live values.
        let mut a = Joints::filled(2, 0.0).unwrap();
        a[0] = 1.0;
        a[1] = -2.0;
        assert_eq!(a, j);
    }

    #[test]
    fn names_match_in_any_order_once_each() {
        let model = ["ankle", "hip"];
        assert_eq!(match_names(&["hip", "ankle"], &model).unwrap()[..2], [1, 0]);
        assert_eq!(match_names(&["ankle", "hip"], &model).unwrap()[..2], [0, 1]);
        assert_eq!(
            match_names(&["ankle"], &model),
            Err(NameMismatch::Count {
                expected: 2,
                got: 1
            })
        );
        assert_eq!(
            match_names(&["ankle", "ankle"], &model),
            Err(NameMismatch::Unknown { index: 1 })
        );
        assert_eq!(
            match_names(&["knee", "hip"], &model),
            Err(NameMismatch::Unknown { index: 0 })
        );
    }
}

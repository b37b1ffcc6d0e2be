//! [`Sim`]: any scenario — one joint or the leg — behind one N-joint tick, the interface the sim
//! loop, the node and the lab tools drive.
//!
//! A tick takes a [`SimInput`]: a [`JointsCommand`] with one entry per joint (in
//! [`Sim::joint_names`] order) and an impulse torque on one of [`Sim::link_names`]; it returns a
//! [`SimState`] with the joints' angles, rates and applied torques in the same order. The
//! one-joint scenarios are exactly [`Scenario::tick`] (same bits), the leg is [`Leg::tick`].

use control::leg::Link;
use control::{Joints, JointsCommand, JointsState, ScenarioKind};
use serde::{Deserialize, Serialize};

use crate::leg::check_leg_parts;
use crate::{
    Actuation, BodyPose, Leg, LegTickOutput, Scenario, ScenarioConfig, SimError, TickInput,
    TickOutput,
};

/// Most links of any scenario (the leg's two), the size of [`LinkTorques`].
pub const MAX_LINKS: usize = 2;

/// An external torque (world frame, N·m) per link, indexed as [`Sim::link_names`]; entries past
/// the scenario's links must be zero.
pub type LinkTorques = [[f64; 3]; MAX_LINKS];

/// Input of one tick of any scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimInput {
    /// One actuator command per joint, in [`Sim::joint_names`] order.
    pub command: JointsCommand,
    /// Extra external torque on each link during this tick only (every substep): angular
    /// impulse `torque × control_period_s`.
    pub impulse_torque_nm: LinkTorques,
}

impl SimInput {
    /// Zero torque on each of `joints` joints and no impulse: the safe input.
    pub fn zero_torque(joints: usize) -> Self {
        SimInput {
            command: JointsCommand::Torque {
                torque_nm: Joints::filled(joints, 0.0).unwrap_or(Joints::one(0.0)),
            },
            impulse_torque_nm: [[0.0; 3]; MAX_LINKS],
        }
    }
}

/// State of any scenario after a tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SimState {
    /// Number of ticks done since construction / reset.
    pub tick: u64,
    /// `tick × control_period_s` (computed from the integer tick, never accumulated).
    pub sim_time_s: f64,
    /// Joint angles (rad, unwrapped), in [`Sim::joint_names`] order.
    pub position_rad: Joints,
    /// Joint rates (rad/s).
    pub velocity_rad_s: Joints,
    /// Per joint, the actuator torque averaged over the tick's substeps (N·m; the commanded
    /// torque, or what the motor exerted). Excludes the impulse.
    pub applied_torque_nm: Joints,
    /// Whether a body touched the ground during this tick.
    pub contact: bool,
    /// Largest contact depth during this tick (m), 0 if none.
    pub penetration_m: f64,
}

impl SimState {
    /// The measurement a controller gets: stamp, angles and rates.
    pub fn joints_state(&self) -> JointsState {
        JointsState {
            stamp_s: self.sim_time_s,
            position_rad: self.position_rad,
            velocity_rad_s: self.velocity_rad_s,
        }
    }
}

impl From<TickOutput> for SimState {
    fn from(o: TickOutput) -> Self {
        SimState {
            tick: o.tick,
            sim_time_s: o.sim_time_s,
            position_rad: Joints::one(o.theta_rad),
            velocity_rad_s: Joints::one(o.omega_rad_s),
            applied_torque_nm: Joints::one(o.applied_torque_nm),
            contact: o.contact,
            penetration_m: o.penetration_m,
        }
    }
}

impl From<LegTickOutput> for SimState {
    fn from(o: LegTickOutput) -> Self {
        let two = |v: [f64; 2]| Joints::new(&v).expect("two joints");
        SimState {
            tick: o.tick,
            sim_time_s: o.sim_time_s,
            position_rad: two(o.angles_rad),
            velocity_rad_s: two(o.rates_rad_s),
            applied_torque_nm: two(o.applied_torque_nm),
            contact: o.contact,
            penetration_m: o.penetration_m,
        }
    }
}

/// Joint `i`'s actuation of an N-joint command (a motor per joint, or a torque).
fn actuation(cmd: &JointsCommand, i: usize) -> Actuation {
    match cmd {
        JointsCommand::Torque { torque_nm } => Actuation::Torque {
            torque_nm: torque_nm[i],
        },
        JointsCommand::Motor {
            velocity_rad_s,
            max_torque_nm,
        } => Actuation::Motor {
            velocity_rad_s: velocity_rad_s[i],
            max_torque_nm: max_torque_nm[i],
        },
    }
}

/// Links an impulse can act on, per scenario; the last is the default (the top of the chain).
const ANKLE_LINKS: [&str; 1] = ["sphere"];
const FALLING_BODY_LINKS: [&str; 1] = ["leg"];
const LEG_LINKS: [&str; 2] = [Link::Lower.name(), Link::Upper.name()];

/// Every link name of every scenario (for a check made without knowing the scenario, such as
/// the live view's; the sim checks against its own [`Sim::link_names`]).
pub const ALL_LINKS: [&str; 4] = [
    ANKLE_LINKS[0],
    FALLING_BODY_LINKS[0],
    LEG_LINKS[0],
    LEG_LINKS[1],
];

/// Any scenario, driven one N-joint tick at a time. `Send` but not `Sync`.
#[derive(Debug)]
pub enum Sim {
    /// The ankle or the falling body (one joint).
    Single(Scenario),
    /// The two-link leg.
    Leg(Leg),
}

impl Sim {
    /// Validate `cfg` and build its scenario at tick 0.
    pub fn new(cfg: &ScenarioConfig) -> Result<Self, SimError> {
        Ok(match cfg {
            ScenarioConfig::Leg(l) => Sim::Leg(Leg::new(l)?),
            one => Sim::Single(Scenario::new(one)?),
        })
    }

    /// Advance one control period. A refused input (wrong joint count, NaN/∞/absurd) returns
    /// an error and leaves the world and the state untouched.
    pub fn tick(&mut self, input: &SimInput) -> Result<SimState, SimError> {
        let n = self.joints();
        let counts = match &input.command {
            JointsCommand::Torque { torque_nm } => [torque_nm.len(); 2],
            JointsCommand::Motor {
                velocity_rad_s,
                max_torque_nm,
            } => [velocity_rad_s.len(), max_torque_nm.len()],
        };
        if counts != [n; 2] {
            return Err(SimError::InvalidInput {
                field: "command",
                reason: format!("has {counts:?} entries for {n} joints"),
            });
        }
        let links = self.link_names().len();
        if input.impulse_torque_nm[links..]
            .iter()
            .any(|t| *t != [0.0; 3])
        {
            return Err(SimError::InvalidInput {
                field: "impulse_torque_nm",
                reason: format!("pushes a link past the scenario's {links}"),
            });
        }
        let per_joint = |i| TickInput {
            actuation: actuation(&input.command, i),
            impulse_torque_nm: [0.0; 3],
        };
        Ok(match self {
            Sim::Single(s) => s
                .tick(&TickInput {
                    impulse_torque_nm: input.impulse_torque_nm[0],
                    ..per_joint(0)
                })?
                .into(),
            Sim::Leg(l) => {
                let actuation = [per_joint(0).actuation, per_joint(1).actuation];
                check_leg_parts(&actuation, &input.impulse_torque_nm)?;
                l.tick_links(actuation, input.impulse_torque_nm)?.into()
            }
        })
    }

    /// The current state (tick 0 right after [`Self::new`] / [`Self::reset`]).
    pub fn state(&self) -> SimState {
        match self {
            Sim::Single(s) => s.state().into(),
            Sim::Leg(l) => l.state().into(),
        }
    }

    /// Back to the initial state at sim time 0, bit-identical to a freshly built one.
    pub fn reset(&mut self) {
        match self {
            Sim::Single(s) => s.reset(),
            Sim::Leg(l) => l.reset(),
        }
    }

    /// The joints, in state and command order: `[ankle]`, `[hip]` or `[ankle, hip]`.
    pub fn joint_names(&self) -> &'static [&'static str] {
        match self {
            Sim::Single(s) => s.config().kind().joint_names(),
            Sim::Leg(_) => ScenarioKind::Leg.joint_names(),
        }
    }

    /// Number of joints.
    pub fn joints(&self) -> usize {
        self.joint_names().len()
    }

    /// The bodies an impulse can push (`/impulse`'s `header.frame_id`): `sphere` (ankle),
    /// `leg` (falling body) or `lower`, `upper` (leg). The last is the default.
    pub fn link_names(&self) -> &'static [&'static str] {
        match self {
            Sim::Single(s) => match s.config() {
                ScenarioConfig::FallingBody(_) => &FALLING_BODY_LINKS,
                _ => &ANKLE_LINKS,
            },
            Sim::Leg(_) => &LEG_LINKS,
        }
    }

    /// The index of the default impulse link (the top of the chain).
    pub fn default_link(&self) -> usize {
        self.link_names().len() - 1
    }

    /// The axis (world frame) about which a scheduled impulse (`--impulse-at T:TORQUE`) acts:
    /// the joint axis (+y; the falling body's hip axis as it is now).
    pub fn impulse_axis_world(&self) -> [f64; 3] {
        match self {
            Sim::Single(s) => s.joint_axis_world(),
            Sim::Leg(_) => [0.0, 1.0, 0.0],
        }
    }

    /// The configuration it was built from.
    pub fn config(&self) -> ScenarioConfig {
        match self {
            Sim::Single(s) => *s.config(),
            Sim::Leg(l) => ScenarioConfig::Leg(*l.config()),
        }
    }

    /// The control period h (s).
    pub fn period_s(&self) -> f64 {
        match self {
            Sim::Single(s) => s.config().common().control_period_s,
            Sim::Leg(l) => l.config().common.control_period_s,
        }
    }

    /// The ODE step (s) = control period / substeps.
    pub fn ode_step_s(&self) -> f64 {
        match self {
            Sim::Single(s) => s.ode_step_s(),
            Sim::Leg(l) => l.ode_step_s(),
        }
    }

    /// Poses of the bodies, for visualisation.
    pub fn body_poses(&self) -> Vec<BodyPose> {
        match self {
            Sim::Single(s) => s.body_poses(),
            Sim::Leg(l) => l.body_poses(),
        }
    }

    /// The one-joint scenario, for what only it offers (its plant, angular momentum).
    pub fn as_single(&self) -> Option<&Scenario> {
        match self {
            Sim::Single(s) => Some(s),
            Sim::Leg(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{AnkleConfig, LegConfig};

    #[test]
    fn one_joint_ticks_are_the_scenarios_bit_for_bit() {
        let mut a = AnkleConfig::default();
        a.common.initial_angle_rad = 0.05;
        let cfg = ScenarioConfig::Ankle(a);
        let mut direct = Scenario::new(&cfg).unwrap();
        let mut sim = Sim::new(&cfg).unwrap();
        for k in 0..40 {
            let tau = (k as f64 * 0.3).sin();
            let d = direct
                .tick(&TickInput {
                    actuation: Actuation::Torque { torque_nm: tau },
                    impulse_torque_nm: [0.0, 0.5, 0.0],
                })
                .unwrap();
            let s = sim
                .tick(&SimInput {
                    command: JointsCommand::Torque {
                        torque_nm: Joints::one(tau),
                    },
                    impulse_torque_nm: [[0.0, 0.5, 0.0], [0.0; 3]],
                })
                .unwrap();
            assert_eq!(s, SimState::from(d));
        }
        assert_eq!(sim.joint_names(), ["ankle"]);
    }

    #[test]
    fn the_leg_takes_two_joints_and_refuses_other_counts() {
        let mut sim = Sim::new(&ScenarioConfig::Leg(LegConfig::default())).unwrap();
        assert_eq!(sim.joint_names(), ["ankle", "hip"]);
        assert_eq!(sim.link_names()[sim.default_link()], "upper");
        let before = sim.state();
        let one = SimInput::zero_torque(1);
        assert!(matches!(
            sim.tick(&one),
            Err(SimError::InvalidInput {
                field: "command",
                ..
            })
        ));
        let mut push = SimInput::zero_torque(2);
        push.impulse_torque_nm[1] = [0.0, f64::NAN, 0.0];
        assert!(sim.tick(&push).is_err());
        assert_eq!(sim.state(), before, "refused inputs leave the state");
        push.impulse_torque_nm = [[0.0, 5.0, 0.0], [0.0; 3]];
        let s = sim.tick(&push).unwrap();
        assert_eq!(s.tick, 1);
        assert!(s.velocity_rad_s[0] > 0.0, "the lower link was pushed");
    }

    #[test]
    fn leg_ticks_are_the_legs_bit_for_bit() {
        let cfg = LegConfig {
            initial_angles_rad: [0.02, -0.01],
            ..LegConfig::default()
        };
        let mut direct = Leg::new(&cfg).unwrap();
        let mut sim = Sim::new(&ScenarioConfig::Leg(cfg)).unwrap();
        for k in 0..30 {
            let tau = [(k as f64).sin(), -(k as f64 * 0.5).cos()];
            let link = Link::ALL[k % 2];
            let d = direct
                .tick(&crate::LegTickInput {
                    actuation: tau.map(|torque_nm| Actuation::Torque { torque_nm }),
                    impulse_torque_nm: [0.0, 0.7, 0.0],
                    impulse_link: link,
                })
                .unwrap();
            let mut impulse_torque_nm = [[0.0; 3]; MAX_LINKS];
            impulse_torque_nm[k % 2] = [0.0, 0.7, 0.0];
            let s = sim
                .tick(&SimInput {
                    command: JointsCommand::Torque {
                        torque_nm: Joints::new(&tau).unwrap(),
                    },
                    impulse_torque_nm,
                })
                .unwrap();
            assert_eq!(s, SimState::from(d), "tick {k}");
        }
    }
}

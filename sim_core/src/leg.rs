//! [`Leg`]: the two-link leg (a double inverted pendulum) in its own [`ode::World`], advanced
//! one control tick at a time like [`crate::Scenario`].
//!
//! The bodies are built from [`LegGeometry`], the same struct [`control::leg`] linearises
//! (module docs there: coordinates, torques, `M q̈ = G q + τ`):
//!
//! * **lower** link: a body whose centre of mass is `lower.com_m()` above the `ankle` hinge,
//!   which joins it to the static world at `(0, 0, anchor_height_m)`;
//! * **upper** link: a body whose centre of mass is `upper.com_m()` above the `hip` hinge,
//!   which joins it to the lower link `lower.length_m` above the ankle.
//!
//! Both hinges turn about +y. Each body's mass is `mass_kg` with the principal moments
//! `[I, I, m·w²/6]` about its centre of mass (`I = inertia_kgm2()` about x and y, the
//! square-section box's moment about its long axis z), set exactly with
//! [`ode::Mass::principal`]. With `ground` on, a plane z = 0 and one box `w × w × l` per link
//! (centred on the link, offset from the centre of mass when that is not the middle) collide;
//! the two links never collide with each other (they are jointed).
//!
//! Angles: `angles_rad = [θ_ankle, θ_hip]`, the hinges' own angles (`dJointGetHingeAngle`,
//! relative to the upright build pose), unwrapped; `θ_hip` is the upper link relative to the
//! lower one. Per tick, as in [`crate::Scenario`]: the input is validated first (a refused
//! input leaves the world untouched), then for each of the `substeps` ODE steps the joint
//! torques and the impulse torque are added, the ground collided, the world stepped, the joint
//! feedback read and the angles updated.

use control::leg::{LegGeometry, LegLinearisation, Link, JOINT_NAMES};
use ode::{BodyId, HingeJoint, JointParam, Mass, Surface, World};
use serde::{Deserialize, Serialize};

use crate::config::{validate_common, CommonConfig, MAX_ANGLE_RAD, MAX_RATE_RAD_S, V};
use crate::scenario::{
    add, check_input, cross, dot, mat_vec, new_world, rot_y, scale, step_world, sub, unwrap,
};
use crate::{Actuation, BodyPose, SimError, TickInput};

/// The leg's configuration: the shared parameters, the geometry and the world around it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LegConfig {
    /// Shared parameters. `initial_angle_rad` / `initial_rate_rad_s` must stay 0: the leg has
    /// one per joint ([`Self::initial_angles_rad`], [`Self::initial_rates_rad_s`]).
    pub common: CommonConfig,
    /// Links (defaults: [`LegGeometry::default`]).
    pub geometry: LegGeometry,
    /// Gravity g (m/s², acting along −z), in [0, 1e4] (default 9.81).
    pub gravity_m_s2: f64,
    /// Ground plane z = 0 with contacts (default on).
    pub ground: bool,
    /// Height of the ankle above the ground (m), in [0, 1e3] (default 0.1, as the ankle
    /// scenario's anchor).
    pub anchor_height_m: f64,
    /// Initial `[θ_ankle, θ_hip]` (rad; the hip relative to the lower link), default 0.
    pub initial_angles_rad: [f64; 2],
    /// Initial `[θ̇_ankle, θ̇_hip]` (rad/s), default 0.
    pub initial_rates_rad_s: [f64; 2],
}

impl Default for LegConfig {
    fn default() -> Self {
        LegConfig {
            common: CommonConfig::default(),
            geometry: LegGeometry::default(),
            gravity_m_s2: control::model::STANDARD_GRAVITY_M_S2,
            ground: true,
            anchor_height_m: 0.1,
            initial_angles_rad: [0.0; 2],
            initial_rates_rad_s: [0.0; 2],
        }
    }
}

impl LegConfig {
    /// Check every field; the error names the first offending field (`leg.…`, or the link
    /// field for the geometry).
    pub fn validate(&self) -> Result<(), SimError> {
        let v = &mut V::new("leg");
        validate_common(v, &self.common)?;
        if self.common.initial_angle_rad != 0.0 || self.common.initial_rate_rad_s != 0.0 {
            return Err(v.err(
                "common.initial_angle_rad",
                "must be 0 for the leg (with initial_rate_rad_s): set initial_angles_rad / \
                 initial_rates_rad_s per joint",
            ));
        }
        self.geometry.validate()?;
        v.range("gravity_m_s2", self.gravity_m_s2, 0.0, 1e4)?;
        v.range("anchor_height_m", self.anchor_height_m, 0.0, 1e3)?;
        for (field, a) in ["initial_angles_rad[0]", "initial_angles_rad[1]"]
            .into_iter()
            .zip(self.initial_angles_rad)
        {
            v.range(field, a, -MAX_ANGLE_RAD, MAX_ANGLE_RAD)?;
        }
        for (field, r) in ["initial_rates_rad_s[0]", "initial_rates_rad_s[1]"]
            .into_iter()
            .zip(self.initial_rates_rad_s)
        {
            v.range(field, r, -MAX_RATE_RAD_S, MAX_RATE_RAD_S)?;
        }
        if self.ground {
            let [q1, q2] = self.initial_angles_rad;
            let hip_z = self.anchor_height_m + self.geometry.lower.length_m * q1.cos();
            let top_z = hip_z + self.geometry.upper.length_m * (q1 + q2).cos();
            let lowest = hip_z.min(top_z);
            if lowest < 0.0 {
                return Err(v.err(
                    "initial_angles_rad",
                    format!(
                        "put a link end {:.3} m below the ground (set ground: false)",
                        -lowest
                    ),
                ));
            }
        }
        Ok(())
    }

    /// `M` and `G` of this leg about upright ([`LegGeometry::linearise`] under this gravity).
    pub fn linearisation(&self) -> Result<LegLinearisation, SimError> {
        Ok(self.geometry.linearise(self.gravity_m_s2)?)
    }
}

/// Input of one control tick of the leg.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LegTickInput {
    /// Per joint `[ankle, hip]`: a torque held for the tick or the hinge's velocity motor.
    pub actuation: [Actuation; 2],
    /// Extra external torque (world frame, N·m) on `impulse_link`, applied during this tick
    /// only (every substep): angular impulse `impulse_torque_nm × control_period_s`.
    pub impulse_torque_nm: [f64; 3],
    /// The link the impulse torque acts on (default the top link, `upper`).
    pub impulse_link: Link,
}

/// State of the leg after a tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LegTickOutput {
    /// Number of ticks done since construction / reset.
    pub tick: u64,
    /// `tick × control_period_s` (computed from the integer tick, never accumulated).
    pub sim_time_s: f64,
    /// `[θ_ankle, θ_hip]` (rad, unwrapped; the hip relative to the lower link).
    pub angles_rad: [f64; 2],
    /// `[θ̇_ankle, θ̇_hip]` (rad/s).
    pub rates_rad_s: [f64; 2],
    /// Per joint, the actuator torque about +y averaged over the tick's substeps (the commanded
    /// torque, or what the motor exerted from `dJointFeedback`). Excludes the impulse.
    pub applied_torque_nm: [f64; 2],
    /// Whether a link touched the ground during this tick.
    pub contact: bool,
    /// Largest contact depth during this tick (m), 0 if none.
    pub penetration_m: f64,
}

/// The two-link leg in its own ODE world. `Send` but not `Sync`.
#[derive(Debug)]
pub struct Leg {
    cfg: LegConfig,
    world: World,
    lower: BodyId,
    upper: BodyId,
    ankle: HingeJoint,
    hip: HingeJoint,
    h: f64,
    stepper: ode::Stepper,
    surface: Surface,
    max_contacts: usize,
    state: LegTickOutput,
}

const AXIS_Y: [f64; 3] = [0.0, 1.0, 0.0];
const UP: [f64; 3] = [0.0, 0.0, 1.0];

/// The field names of joint `i`'s actuation, for errors.
fn joint_field(i: usize, field: &'static str) -> &'static str {
    match (i, field) {
        (0, "actuation.torque_nm") => "actuation[0].torque_nm",
        (0, "actuation.velocity_rad_s") => "actuation[0].velocity_rad_s",
        (0, "actuation.max_torque_nm") => "actuation[0].max_torque_nm",
        (1, "actuation.torque_nm") => "actuation[1].torque_nm",
        (1, "actuation.velocity_rad_s") => "actuation[1].velocity_rad_s",
        (1, "actuation.max_torque_nm") => "actuation[1].max_torque_nm",
        _ => field,
    }
}

fn check_leg_input(input: &LegTickInput) -> Result<(), SimError> {
    check_leg_parts(&input.actuation, &[input.impulse_torque_nm])
}

/// Check the per-joint actuation and the impulse torques (one per link pushed) of a leg tick;
/// an error names the joint.
pub(crate) fn check_leg_parts(
    actuation: &[Actuation; 2],
    impulses_nm: &[[f64; 3]],
) -> Result<(), SimError> {
    for (i, a) in actuation.iter().enumerate() {
        check_input(&TickInput {
            actuation: *a,
            impulse_torque_nm: [0.0; 3],
        })
        .map_err(|e| match e {
            SimError::InvalidInput { field, reason } => SimError::InvalidInput {
                field: joint_field(i, field),
                reason,
            },
            e => e,
        })?;
    }
    for t in impulses_nm {
        check_input(&TickInput {
            actuation: Actuation::default(),
            impulse_torque_nm: *t,
        })?;
    }
    Ok(())
}

impl Leg {
    /// Validate `cfg` and build the leg at tick 0.
    pub fn new(cfg: &LegConfig) -> Result<Self, SimError> {
        cfg.validate()?;
        Self::build(*cfg)
    }

    fn build(cfg: LegConfig) -> Result<Self, SimError> {
        let common = cfg.common;
        let geo = cfg.geometry;
        let h = common.ode_step_s();
        let (mut world, surface, stepper) = new_world(&common)?;
        world.set_gravity([0.0, 0.0, -cfg.gravity_m_s2]);

        let link_body = |world: &mut World, link: Link| -> Result<BodyId, SimError> {
            let g = geo.link(link);
            let b = world.create_body()?;
            let i = g.inertia_kgm2();
            let i_long = g.mass_kg * g.width_m * g.width_m / 6.0;
            world.body_set_mass(b, &Mass::principal(g.mass_kg, [i, i, i_long])?)?;
            if cfg.ground {
                let geom = world.create_box([g.width_m, g.width_m, g.length_m])?;
                world.geom_set_body(geom, Some(b))?;
                world.geom_set_offset_position(geom, [0.0, 0.0, g.length_m / 2.0 - g.com_m()])?;
            }
            Ok(b)
        };
        let lower = link_body(&mut world, Link::Lower)?;
        let upper = link_body(&mut world, Link::Upper)?;
        if cfg.ground {
            world.create_plane(UP, 0.0)?;
        }

        // Build upright, create the hinges (their angles are 0 in this pose), then move the
        // links into the initial pose.
        let ankle_at = [0.0, 0.0, cfg.anchor_height_m];
        let hip_up = add(ankle_at, scale(UP, geo.lower.length_m));
        world.body_set_position(lower, add(ankle_at, scale(UP, geo.lower.com_m())));
        world.body_set_position(upper, add(hip_up, scale(UP, geo.upper.com_m())));
        let ankle = world.create_hinge(lower, None)?;
        world.hinge_set_anchor(ankle, ankle_at);
        world.hinge_set_axis(ankle, AXIS_Y)?;
        let hip = world.create_hinge(upper, Some(lower))?;
        world.hinge_set_anchor(hip, hip_up);
        world.hinge_set_axis(hip, AXIS_Y)?;
        for j in [ankle, hip] {
            world.joint_enable_feedback(j);
            world.hinge_set_param(j, JointParam::FMax, 0.0);
        }

        let [q1, q2] = cfg.initial_angles_rad;
        let [w1, w2] = cfg.initial_rates_rad_s;
        let (r1, r2) = (rot_y(q1), rot_y(q1 + q2));
        let to_com1 = mat_vec(r1, scale(UP, geo.lower.com_m()));
        let to_hip = mat_vec(r1, scale(UP, geo.lower.length_m));
        let to_com2 = mat_vec(r2, scale(UP, geo.upper.com_m()));
        let hip_at = add(ankle_at, to_hip);
        let (omega1, omega2) = (scale(AXIS_Y, w1), scale(AXIS_Y, w1 + w2));
        world.body_set_position(lower, add(ankle_at, to_com1));
        world.body_set_rotation(lower, r1);
        world.body_set_angular_vel(lower, omega1);
        world.body_set_linear_vel(lower, cross(omega1, to_com1));
        world.body_set_position(upper, add(hip_at, to_com2));
        world.body_set_rotation(upper, r2);
        world.body_set_angular_vel(upper, omega2);
        world.body_set_linear_vel(upper, add(cross(omega1, to_hip), cross(omega2, to_com2)));

        let mut leg = Leg {
            cfg,
            world,
            lower,
            upper,
            ankle,
            hip,
            h,
            stepper,
            surface,
            max_contacts: common.contact.max_contacts as usize,
            state: LegTickOutput::default(),
        };
        let (angles, rates) = leg.measure(cfg.initial_angles_rad);
        leg.state = LegTickOutput {
            angles_rad: angles,
            rates_rad_s: rates,
            ..LegTickOutput::default()
        };
        Ok(leg)
    }

    fn joints(&self) -> [HingeJoint; 2] {
        [self.ankle, self.hip]
    }

    /// (angles unwrapped around `prev`, rates) from the hinges.
    fn measure(&self, prev: [f64; 2]) -> ([f64; 2], [f64; 2]) {
        let j = self.joints();
        (
            [0, 1].map(|i| unwrap(prev[i], self.world.hinge_angle(j[i]))),
            [0, 1].map(|i| self.world.hinge_rate(j[i])),
        )
    }

    /// Advance one control period (`substeps` ODE steps). A refused input (NaN/∞/absurd)
    /// returns an error naming the field and leaves the world and the state untouched.
    pub fn tick(&mut self, input: &LegTickInput) -> Result<LegTickOutput, SimError> {
        check_leg_input(input)?;
        let mut per_link = [[0.0; 3]; 2];
        per_link[input.impulse_link as usize] = input.impulse_torque_nm;
        self.tick_links(input.actuation, per_link)
    }

    /// [`Self::tick`] with an impulse torque (world frame, N·m) on each link, indexed as
    /// [`Link::ALL`]; the caller validated the inputs.
    pub(crate) fn tick_links(
        &mut self,
        actuation: [Actuation; 2],
        impulse_nm: [[f64; 3]; 2],
    ) -> Result<LegTickOutput, SimError> {
        let joints = self.joints();
        // Body 1 of each hinge: the body its motor feedback refers to.
        let driven = [self.lower, self.upper];
        let mut torque = [0.0; 2];
        let mut motor = [false; 2];
        for i in 0..2 {
            // Motor parameters hold for the whole tick; FMax = 0 switches the motor off.
            let (vel, fmax) = match actuation[i] {
                Actuation::Torque { torque_nm } => {
                    torque[i] = torque_nm;
                    (0.0, 0.0)
                }
                Actuation::Motor {
                    velocity_rad_s,
                    max_torque_nm,
                } => {
                    motor[i] = true;
                    (velocity_rad_s, max_torque_nm)
                }
            };
            self.world.hinge_set_param(joints[i], JointParam::Vel, vel);
            self.world
                .hinge_set_param(joints[i], JointParam::FMax, fmax);
        }

        let substeps = self.cfg.common.substeps;
        let mut angles = self.state.angles_rad;
        let mut rates = self.state.rates_rad_s;
        let mut applied_sum = [0.0; 2];
        let mut contact = false;
        let mut depth: f64 = 0.0;
        for _ in 0..substeps {
            for i in 0..2 {
                if torque[i] != 0.0 {
                    // On body 1 about +y (and the opposite on body 2, the lower link, for the
                    // hip): exactly the joint torque of the model.
                    self.world.hinge_add_torque(joints[i], torque[i]);
                }
            }
            for (body, t) in driven.into_iter().zip(impulse_nm) {
                if t != [0.0; 3] {
                    self.world.body_add_torque(body, t);
                }
            }
            let anchors = joints.map(|j| self.world.hinge_anchor(j));
            let coms = driven.map(|b| self.world.body_position(b));
            let ground = self.cfg.ground.then_some((self.surface, self.max_contacts));
            if let Some(d) = step_world(&mut self.world, self.h, self.stepper, ground)? {
                contact = true;
                depth = depth.max(d);
            }
            for i in 0..2 {
                applied_sum[i] += if motor[i] {
                    // The motor's torque on body 1 about the anchor, on the axis: t1 is about
                    // body 1's centre of mass, so move it to the anchor with r × f (the hinge's
                    // reaction force passes through the anchor and drops out).
                    let fb = self.world.joint_feedback(joints[i]).unwrap_or_default();
                    let about_anchor = add(fb.torque1, cross(sub(coms[i], anchors[i]), fb.force1));
                    dot(about_anchor, AXIS_Y)
                } else {
                    torque[i]
                };
            }
            (angles, rates) = self.measure(angles);
        }
        let tick = self.state.tick + 1;
        self.state = LegTickOutput {
            tick,
            sim_time_s: tick as f64 * self.cfg.common.control_period_s,
            angles_rad: angles,
            rates_rad_s: rates,
            applied_torque_nm: applied_sum.map(|s| s / f64::from(substeps)),
            contact,
            penetration_m: depth,
        };
        Ok(self.state)
    }

    /// The current state (tick 0 right after [`Self::new`] / [`Self::reset`]).
    pub fn state(&self) -> LegTickOutput {
        self.state
    }

    /// Back to the initial state at sim time 0, bit-identical to a freshly built leg (the
    /// world is rebuilt from the configuration).
    ///
    /// # Panics
    /// Only if ODE cannot allocate the new world (out of memory).
    pub fn reset(&mut self) {
        *self = Self::build(self.cfg).expect("rebuilding a validated leg");
    }

    /// `["ankle", "hip"]`, in state order.
    pub fn joint_names(&self) -> [&'static str; 2] {
        JOINT_NAMES
    }

    /// `M` and `G` of this leg about upright (from the same geometry the bodies were built
    /// from).
    pub fn linearisation(&self) -> LegLinearisation {
        self.cfg
            .linearisation()
            .expect("the configuration was validated")
    }

    /// The configuration this leg was built from.
    pub fn config(&self) -> &LegConfig {
        &self.cfg
    }

    /// The ODE step `h` (s) = control period / substeps.
    pub fn ode_step_s(&self) -> f64 {
        self.h
    }

    /// The ODE mass parameters of a link's body (for checking them against the geometry).
    pub fn link_mass(&self, link: Link) -> Mass {
        self.world.body_mass(self.body(link))
    }

    fn body(&self, link: Link) -> BodyId {
        match link {
            Link::Lower => self.lower,
            Link::Upper => self.upper,
        }
    }

    /// Poses of the links' centres of mass, `lower` then `upper`.
    pub fn body_poses(&self) -> Vec<BodyPose> {
        Link::ALL
            .into_iter()
            .map(|link| {
                let b = self.body(link);
                BodyPose {
                    name: link.name(),
                    position: self.world.body_position(b),
                    rotation: self.world.body_rotation(b),
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn input_errors_name_the_joint() {
        let mut input = LegTickInput::default();
        input.actuation[1] = Actuation::Torque {
            torque_nm: f64::NAN,
        };
        let e = check_leg_input(&input).unwrap_err();
        assert!(matches!(
            e,
            SimError::InvalidInput {
                field: "actuation[1].torque_nm",
                ..
            }
        ));
        let mut input = LegTickInput::default();
        input.actuation[0] = Actuation::Motor {
            velocity_rad_s: 1.0,
            max_torque_nm: -1.0,
        };
        assert!(matches!(
            check_leg_input(&input),
            Err(SimError::InvalidInput {
                field: "actuation[0].max_torque_nm",
                ..
            })
        ));
        let input = LegTickInput {
            impulse_torque_nm: [0.0, f64::INFINITY, 0.0],
            ..LegTickInput::default()
        };
        assert!(matches!(
            check_leg_input(&input),
            Err(SimError::InvalidInput {
                field: "impulse_torque_nm",
                ..
            })
        ));
    }

    #[test]
    fn leg_is_send() {
        fn send<T: Send>() {}
        send::<Leg>();
    }
}

//! [`Scenario`]: one of the two experiments built in an [`ode::World`], advanced one control
//! tick at a time.
//!
//! Per tick: the input is validated first (a refused input leaves the world untouched); then,
//! for each of the `substeps` ODE steps: add the actuation torque and the impulse torque (ODE
//! clears forces at every step), `dSpaceCollide` with the ground, step, empty the contact
//! group, read the joint feedback, update the unwrapped angle.

use std::f64::consts::PI;

use control::{Command, Plant};
use ode::{AMotorJoint, Axis, BodyId, HingeJoint, JointParam, Mass, Surface, World};
use serde::{Deserialize, Serialize};

use crate::config::{AnkleJoint, CommonConfig, ScenarioConfig, Stepper};
use crate::SimError;

/// Largest accepted |torque| of any input (N·m); larger inputs are refused as absurd.
pub const MAX_ABS_TORQUE_NM: f64 = 1e6;
/// Largest accepted |motor target velocity| (rad/s).
pub const MAX_ABS_VELOCITY_RAD_S: f64 = 1e4;

/// The actuator command for one tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Actuation {
    /// A torque about the joint axis (N·m), held for the whole tick (re-applied every substep).
    Torque {
        /// Torque about +y (positive increases θ).
        torque_nm: f64,
    },
    /// The joint's velocity motor (`dParamVel`, `dParamFMax`) for the whole tick.
    Motor {
        /// Target joint rate (rad/s).
        velocity_rad_s: f64,
        /// Largest torque the motor may exert (N·m), ≥ 0.
        max_torque_nm: f64,
    },
}

impl Default for Actuation {
    fn default() -> Self {
        Actuation::Torque { torque_nm: 0.0 }
    }
}

/// What the sim does with a control law's command: the torque held for the tick, or the joint
/// motor driven at the commanded velocity (a `/joint_command` maps the same way).
impl From<Command> for Actuation {
    fn from(cmd: Command) -> Self {
        match cmd {
            Command::Torque { torque_nm } => Actuation::Torque { torque_nm },
            Command::Motor {
                velocity_rad_s,
                max_torque_nm,
            } => Actuation::Motor {
                velocity_rad_s,
                max_torque_nm,
            },
        }
    }
}

/// Input of one control tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TickInput {
    /// Actuator command.
    pub actuation: Actuation,
    /// Extra external torque (world frame, N·m) on the ankle sphere / the falling body's leg,
    /// applied during this tick only (every substep), so its angular impulse is
    /// `impulse_torque_nm × control_period_s` whatever the substep count.
    pub impulse_torque_nm: [f64; 3],
}

/// State after a tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TickOutput {
    /// Number of ticks done since construction / reset.
    pub tick: u64,
    /// `tick × control_period_s` (computed from the integer tick, never accumulated).
    pub sim_time_s: f64,
    /// Joint angle θ (rad, unwrapped).
    pub theta_rad: f64,
    /// Joint rate θ̇ (rad/s).
    pub omega_rad_s: f64,
    /// Torque about the joint axis exerted by the actuator, averaged over the tick's substeps
    /// (the commanded torque, or what the motor actually exerted from `dJointFeedback`). Does
    /// not include the impulse torque.
    pub applied_torque_nm: f64,
    /// Whether the sphere touched the ground during this tick.
    pub contact: bool,
    /// Largest contact depth during this tick (m), 0 if none.
    pub penetration_m: f64,
}

/// Pose of one body, for visualisation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BodyPose {
    /// "sphere", "body" or "leg".
    pub name: &'static str,
    /// Centre of mass, world frame (m).
    pub position: [f64; 3],
    /// Rotation matrix, row-major.
    pub rotation: [[f64; 3]; 3],
}

#[derive(Debug, Clone, Copy)]
enum AnkleJointIds {
    Hinge(HingeJoint),
    /// The ball joint itself is owned by the world; only its motor is driven.
    Ball(AMotorJoint),
}

#[derive(Debug, Clone, Copy)]
enum Model {
    Ankle {
        sphere: BodyId,
        joint: AnkleJointIds,
        anchor: [f64; 3],
        ground: bool,
    },
    FallingBody {
        body: BodyId,
        leg: BodyId,
        hip: HingeJoint,
        b: f64,
    },
}

/// One scenario in its own ODE world. `Send` (it can move to another thread) but not `Sync`.
#[derive(Debug)]
pub struct Scenario {
    cfg: ScenarioConfig,
    world: World,
    model: Model,
    h: f64,
    stepper: ode::Stepper,
    surface: Surface,
    max_contacts: usize,
    state: TickOutput,
}

const AXIS_Y: [f64; 3] = [0.0, 1.0, 0.0];

pub(crate) fn rot_y(a: f64) -> [[f64; 3]; 3] {
    let (s, c) = a.sin_cos();
    [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
}

pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub(crate) fn scale(a: [f64; 3], k: f64) -> [f64; 3] {
    [a[0] * k, a[1] * k, a[2] * k]
}

pub(crate) fn mat_vec(m: [[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

fn transpose(m: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut t = [[0.0; 3]; 3];
    for (i, row) in m.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            t[j][i] = *v;
        }
    }
    t
}

/// Wrap to (−π, π].
fn wrap_pi(a: f64) -> f64 {
    let w = a.rem_euclid(2.0 * PI);
    if w > PI {
        w - 2.0 * PI
    } else {
        w
    }
}

/// Continue `prev` by the wrapped difference to `raw` (valid while one ODE step moves the
/// angle by less than π).
pub(crate) fn unwrap(prev: f64, raw: f64) -> f64 {
    prev + wrap_pi(raw - prev)
}

pub(crate) fn check_input(input: &TickInput) -> Result<(), SimError> {
    let torque = |field: &'static str, v: f64| {
        if !v.is_finite() {
            Err(SimError::InvalidInput {
                field,
                reason: format!("must be finite, got {v}"),
            })
        } else if v.abs() > MAX_ABS_TORQUE_NM {
            Err(SimError::InvalidInput {
                field,
                reason: format!("|{v}| exceeds {MAX_ABS_TORQUE_NM} N·m"),
            })
        } else {
            Ok(())
        }
    };
    match input.actuation {
        Actuation::Torque { torque_nm } => torque("actuation.torque_nm", torque_nm)?,
        Actuation::Motor {
            velocity_rad_s,
            max_torque_nm,
        } => {
            if !velocity_rad_s.is_finite() || velocity_rad_s.abs() > MAX_ABS_VELOCITY_RAD_S {
                return Err(SimError::InvalidInput {
                    field: "actuation.velocity_rad_s",
                    reason: format!(
                        "must be finite with |v| <= {MAX_ABS_VELOCITY_RAD_S}, got {velocity_rad_s}"
                    ),
                });
            }
            torque("actuation.max_torque_nm", max_torque_nm)?;
            if max_torque_nm < 0.0 {
                return Err(SimError::InvalidInput {
                    field: "actuation.max_torque_nm",
                    reason: format!("must be >= 0, got {max_torque_nm}"),
                });
            }
        }
    }
    for v in input.impulse_torque_nm {
        torque("impulse_torque_nm", v)?;
    }
    Ok(())
}

impl Scenario {
    /// Validate `cfg` and build the scenario at tick 0.
    pub fn new(cfg: &ScenarioConfig) -> Result<Self, SimError> {
        cfg.validate()?;
        Self::build(*cfg)
    }

    fn build(cfg: ScenarioConfig) -> Result<Self, SimError> {
        let common = *cfg.common();
        let h = common.ode_step_s();
        let (mut world, surface, stepper) = new_world(&common)?;
        let theta0 = common.initial_angle_rad;
        let omega0 = common.initial_rate_rad_s;

        let model = match &cfg {
            ScenarioConfig::Ankle(a) => {
                world.set_gravity([0.0, 0.0, -a.gravity_m_s2]);
                let anchor = [0.0, 0.0, a.anchor_height_m];
                let sphere = world.create_body()?;
                world.body_set_mass(sphere, &Mass::sphere(a.mass_kg, a.radius_m)?)?;
                // Build upright, create the joint, then rotate into the initial pose.
                world.body_set_position(sphere, add(anchor, [0.0, 0.0, a.length_m]));
                let joint = match a.joint {
                    AnkleJoint::Hinge => {
                        let j = world.create_hinge(sphere, None)?;
                        world.hinge_set_anchor(j, anchor);
                        world.hinge_set_axis(j, AXIS_Y)?;
                        world.joint_enable_feedback(j);
                        world.hinge_set_param(j, JointParam::FMax, 0.0);
                        AnkleJointIds::Hinge(j)
                    }
                    AnkleJoint::Ball => {
                        let j = world.create_ball(sphere, None)?;
                        world.ball_set_anchor(j, anchor);
                        let m = world.create_amotor(sphere, None, AXIS_Y)?;
                        world.joint_enable_feedback(m);
                        world.amotor_set_param(m, JointParam::FMax, 0.0);
                        AnkleJointIds::Ball(m)
                    }
                };
                let r = scale([theta0.sin(), 0.0, theta0.cos()], a.length_m);
                world.body_set_position(sphere, add(anchor, r));
                world.body_set_rotation(sphere, rot_y(theta0));
                let w = scale(AXIS_Y, omega0);
                world.body_set_angular_vel(sphere, w);
                world.body_set_linear_vel(sphere, cross(w, r));
                if a.ground {
                    world.create_plane([0.0, 0.0, 1.0], 0.0)?;
                    let g = world.create_sphere(a.radius_m)?;
                    world.geom_set_body(g, Some(sphere))?;
                }
                Model::Ankle {
                    sphere,
                    joint,
                    anchor,
                    ground: a.ground,
                }
            }
            ScenarioConfig::Leg(_) => {
                return Err(SimError::InvalidConfig {
                    field: "leg".into(),
                    reason: "has two joints: build it as a `Sim` (or a `Leg`)".into(),
                })
            }
            ScenarioConfig::FallingBody(f) => {
                world.set_gravity([0.0; 3]);
                let body = world.create_body()?;
                world.body_set_mass(body, &Mass::cuboid(f.body_mass_kg, f.body_size_m)?)?;
                let leg = world.create_body()?;
                let cyl = f.leg_length_m - 2.0 * f.leg_radius_m;
                world.body_set_mass(
                    leg,
                    &Mass::capsule(f.leg_mass_kg, Axis::Z, f.leg_radius_m, cyl)?,
                )?;
                let d = f.leg_length_m / 2.0;
                world.body_set_position(leg, [0.0, 0.0, -d]);
                // Hinge leg-to-body at the body's centre of mass; angle = leg relative to body.
                let hip = world.create_hinge(leg, Some(body))?;
                world.hinge_set_anchor(hip, [0.0; 3]);
                world.hinge_set_axis(hip, AXIS_Y)?;
                world.joint_enable_feedback(hip);
                world.hinge_set_param(hip, JointParam::FMax, 0.0);
                let rot = rot_y(theta0);
                let r = mat_vec(rot, [0.0, 0.0, -d]);
                world.body_set_position(leg, r);
                world.body_set_rotation(leg, rot);
                let w = scale(AXIS_Y, omega0);
                world.body_set_angular_vel(leg, w);
                world.body_set_linear_vel(leg, cross(w, r));
                let i1 = world.body_mass(body).inertia()[1][1];
                let i2 = world.body_mass(leg).inertia()[1][1];
                let (m1, m2) = (f.body_mass_kg, f.leg_mass_kg);
                let mu = m1 * m2 / (m1 + m2);
                let b = 1.0 / i1 + 1.0 / (i2 + mu * d * d);
                Model::FallingBody { body, leg, hip, b }
            }
        };
        let max_contacts = common.contact.max_contacts as usize;
        let mut s = Scenario {
            cfg,
            world,
            model,
            h,
            stepper,
            surface,
            max_contacts,
            state: TickOutput::default(),
        };
        let (theta, omega) = s.measure(theta0);
        s.state = TickOutput {
            theta_rad: theta,
            omega_rad_s: omega,
            ..TickOutput::default()
        };
        Ok(s)
    }

    /// (θ unwrapped around `prev`, θ̇) from the world.
    fn measure(&self, prev: f64) -> (f64, f64) {
        match self.model {
            Model::Ankle { sphere, anchor, .. } => {
                let p = sub(self.world.body_position(sphere), anchor);
                let v = self.world.body_linear_vel(sphere);
                let (dx, dz) = (p[0], p[2]);
                let raw = dx.atan2(dz);
                let omega = (dz * v[0] - dx * v[2]) / (dx * dx + dz * dz);
                (unwrap(prev, raw), omega)
            }
            Model::FallingBody { hip, .. } => (
                unwrap(prev, self.world.hinge_angle(hip)),
                self.world.hinge_rate(hip),
            ),
        }
    }

    /// Advance one control period (`substeps` ODE steps). A refused input (NaN/∞/absurd)
    /// returns an error and leaves the world and the state untouched.
    pub fn tick(&mut self, input: &TickInput) -> Result<TickOutput, SimError> {
        check_input(input)?;
        let substeps = self.cfg.common().substeps;
        let (torque, motor) = match input.actuation {
            Actuation::Torque { torque_nm } => (torque_nm, None),
            Actuation::Motor {
                velocity_rad_s,
                max_torque_nm,
            } => (0.0, Some((velocity_rad_s, max_torque_nm))),
        };
        let (vel, fmax) = motor.unwrap_or((0.0, 0.0));
        // Motor parameters hold for the whole tick; FMax = 0 switches the motor off.
        match self.model {
            Model::Ankle {
                joint: AnkleJointIds::Hinge(j),
                ..
            }
            | Model::FallingBody { hip: j, .. } => {
                self.world.hinge_set_param(j, JointParam::Vel, vel);
                self.world.hinge_set_param(j, JointParam::FMax, fmax);
            }
            Model::Ankle {
                joint: AnkleJointIds::Ball(m),
                ..
            } => {
                self.world.amotor_set_param(m, JointParam::Vel, vel);
                self.world.amotor_set_param(m, JointParam::FMax, fmax);
            }
        }

        let mut theta = self.state.theta_rad;
        let mut omega = self.state.omega_rad_s;
        let mut applied_sum = 0.0;
        let mut contact = false;
        let mut depth: f64 = 0.0;
        for _ in 0..substeps {
            // (torque receiver, body the motor feedback refers to, joint anchor, feedback joint)
            let (fb_body, anchor, fb_joint): (BodyId, [f64; 3], ode::JointId) = match self.model {
                Model::Ankle {
                    sphere,
                    joint,
                    anchor,
                    ..
                } => {
                    if torque != 0.0 {
                        self.world.body_add_torque(sphere, scale(AXIS_Y, torque));
                    }
                    if input.impulse_torque_nm != [0.0; 3] {
                        self.world.body_add_torque(sphere, input.impulse_torque_nm);
                    }
                    let fj = match joint {
                        AnkleJointIds::Hinge(j) => j.into(),
                        AnkleJointIds::Ball(m) => m.into(),
                    };
                    (sphere, anchor, fj)
                }
                Model::FallingBody { leg, hip, .. } => {
                    if torque != 0.0 {
                        self.world.hinge_add_torque(hip, torque);
                    }
                    if input.impulse_torque_nm != [0.0; 3] {
                        self.world.body_add_torque(leg, input.impulse_torque_nm);
                    }
                    (leg, self.world.hinge_anchor(hip), hip.into())
                }
            };
            let axis = self.joint_axis_world();
            let com = self.world.body_position(fb_body);
            let ground = matches!(self.model, Model::Ankle { ground: true, .. })
                .then_some((self.surface, self.max_contacts));
            if let Some(d) = step_world(&mut self.world, self.h, self.stepper, ground)? {
                contact = true;
                depth = depth.max(d);
            }
            applied_sum += if motor.is_some() {
                // Torque of the motor on body 1 about the joint anchor, projected on the axis:
                // t1 is about body 1's centre of mass, so move it to the anchor with r × f.
                let fb = self.world.joint_feedback(fb_joint).unwrap_or_default();
                let about_anchor = add(fb.torque1, cross(sub(com, anchor), fb.force1));
                dot(about_anchor, axis)
            } else {
                torque
            };
            (theta, omega) = self.measure(theta);
        }
        let tick = self.state.tick + 1;
        self.state = TickOutput {
            tick,
            sim_time_s: tick as f64 * self.cfg.common().control_period_s,
            theta_rad: theta,
            omega_rad_s: omega,
            applied_torque_nm: applied_sum / f64::from(substeps),
            contact,
            penetration_m: depth,
        };
        Ok(self.state)
    }

    /// The current state (tick 0 right after [`Self::new`] / [`Self::reset`]).
    pub fn state(&self) -> TickOutput {
        self.state
    }

    /// Back to the initial state at sim time 0, bit-identical to a freshly built scenario (the
    /// world is rebuilt from the configuration).
    ///
    /// # Panics
    /// Only if ODE cannot allocate the new world (out of memory).
    pub fn reset(&mut self) {
        *self = Self::build(self.cfg).expect("rebuilding a validated scenario");
    }

    /// `"ankle"` or `"hip"`.
    pub fn joint_name(&self) -> &'static str {
        match self.model {
            Model::Ankle { .. } => "ankle",
            Model::FallingBody { .. } => "hip",
        }
    }

    /// The joint axis in the world frame (+y for the ankle; the hip axis as it is now).
    pub fn joint_axis_world(&self) -> [f64; 3] {
        match self.model {
            Model::Ankle { .. } => AXIS_Y,
            Model::FallingBody { hip, .. } => self.world.hinge_axis(hip),
        }
    }

    /// The ideal plant this scenario stands for.
    pub fn plant(&self) -> Plant {
        match (&self.cfg, self.model) {
            (ScenarioConfig::Ankle(a), _) => Plant::Ankle {
                mass_kg: a.mass_kg,
                length_m: a.length_m,
                gravity_m_s2: a.gravity_m_s2,
            },
            (_, Model::FallingBody { b, .. }) => Plant::FallingBody { b },
            (ScenarioConfig::FallingBody(_) | ScenarioConfig::Leg(_), Model::Ankle { .. }) => {
                unreachable!("model always matches config")
            }
        }
    }

    /// The configuration this scenario was built from.
    pub fn config(&self) -> &ScenarioConfig {
        &self.cfg
    }

    /// The ODE step `h` (s) = control period / substeps.
    pub fn ode_step_s(&self) -> f64 {
        self.h
    }

    /// Total angular momentum of all bodies about the world origin (kg·m²/s).
    pub fn angular_momentum_world(&self) -> [f64; 3] {
        let mut l = [0.0; 3];
        for b in self.world.bodies() {
            let m = self.world.body_mass(b);
            let r = self.world.body_rotation(b);
            let w = self.world.body_angular_vel(b);
            // I_world ω = R I Rᵀ ω
            let iw = mat_vec(r, mat_vec(m.inertia(), mat_vec(transpose(r), w)));
            let p = self.world.body_position(b);
            let v = self.world.body_linear_vel(b);
            l = add(l, add(iw, scale(cross(p, v), m.mass())));
        }
        l
    }

    /// Poses of the bodies: `sphere` (ankle) or `body` and `leg` (falling body).
    pub fn body_poses(&self) -> Vec<BodyPose> {
        let pose = |name, b| BodyPose {
            name,
            position: self.world.body_position(b),
            rotation: self.world.body_rotation(b),
        };
        match self.model {
            Model::Ankle { sphere, .. } => vec![pose("sphere", sphere)],
            Model::FallingBody { body, leg, .. } => vec![pose("body", body), pose("leg", leg)],
        }
    }
}

/// A scenario's empty world with the common config's ERP/CFM, and the contact surface and
/// stepper its ticks use.
pub(crate) fn new_world(common: &CommonConfig) -> Result<(World, Surface, ode::Stepper), SimError> {
    let mut world = World::new()?;
    let (erp, cfm) = common.world_erp_cfm();
    world.set_erp(erp)?;
    world.set_cfm(cfm)?;
    let (soft_erp, soft_cfm) = common.contact_erp_cfm();
    let c = &common.contact;
    let surface = Surface {
        mu: c.mu,
        bounce: (c.bounce > 0.0).then_some((c.bounce, c.bounce_vel)),
        soft_erp: Some(soft_erp),
        soft_cfm: Some(soft_cfm),
    };
    let stepper = match common.stepper {
        Stepper::Step => ode::Stepper::Step,
        Stepper::QuickStep { iterations } => ode::Stepper::QuickStep { iterations },
    };
    Ok((world, surface, stepper))
}

/// One ODE step of a scenario's world: ground contacts first (with `ground` = the surface and
/// the most contacts per pair), then the step; the contact joints are cleared whatever the
/// step's outcome. Returns the deepest contact's penetration in m, if there was a contact.
pub(crate) fn step_world(
    world: &mut World,
    h_s: f64,
    stepper: ode::Stepper,
    ground: Option<(Surface, usize)>,
) -> Result<Option<f64>, ode::OdeError> {
    let mut deepest = None;
    if let Some((surface, max_contacts)) = ground {
        let stats = world.collide(max_contacts, |_| Some(surface));
        if stats.contacts > 0 {
            deepest = Some(stats.max_depth);
        }
    }
    if let ode::Stepper::QuickStep { .. } = stepper {
        // Reproducibility of QuickStep: reset ODE's global RNG before every step.
        world.reset_rng(0);
    }
    let stepped = world.step(h_s, stepper);
    world.clear_contacts();
    stepped.map(|()| deepest)
}

#[cfg(test)]
mod tests;

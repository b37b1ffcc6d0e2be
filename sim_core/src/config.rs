//! Scenario configuration: serde-(de)serialisable structs whose `Default`s are the paper's
//! setup, and their validation (every error names the offending field by its path, e.g.
//! `ankle.common.control_period_s`).

use control::ScenarioKind;
use serde::{Deserialize, Serialize};

use crate::leg::LegConfig;
use crate::SimError;

/// Which ODE stepper advances the world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Stepper {
    /// `dWorldStep` (default): exact LCP solve, bit-reproducible.
    #[default]
    Step,
    /// `dWorldQuickStep` with `iterations` SOR iterations. ODE shuffles constraints with a
    /// process-global RNG; [`crate::Scenario`] reseeds it (seed 0) before every step, which makes
    /// a QuickStep scenario reproducible when it is the only QuickStep user in the process, but
    /// not when several QuickStep scenarios run concurrently on different threads.
    QuickStep {
        /// SOR iterations per step (ODE's default is 20), 1..=10000.
        iterations: u32,
    },
}

/// A spring–damper `(k, d)` standing for an ERP/CFM pair through the paper's relation
/// `ERP = h·k/(h·k+d)`, `CFM = 1/(h·k+d)`, with `h` the ODE step (period / substeps).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spring {
    /// Stiffness k (N/m, or N·m/rad for angular constraints), ≥ 0.
    pub k: f64,
    /// Damping d (N·s/m), ≥ 0; `h·k + d` must be > 0.
    pub d: f64,
}

impl Spring {
    /// `(ERP, CFM)` for ODE step `h`.
    pub fn erp_cfm(&self, h: f64) -> (f64, f64) {
        let denom = h * self.k + self.d;
        (h * self.k / denom, 1.0 / denom)
    }
}

/// Ground contact parameters (ankle scenario).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactConfig {
    /// Coulomb friction coefficient, ≥ 0 (default 1).
    pub mu: f64,
    /// Contact ERP in [0, 1] (default 0.2).
    pub soft_erp: f64,
    /// Contact CFM, ≥ 0 (default 1e-4; the "sponginess" of the paper's Fig 7).
    pub soft_cfm: f64,
    /// Contact points per geom pair, 1..=64 (default 4).
    pub max_contacts: u32,
    /// Restitution in [0, 1]; 0 (default) disables bouncing.
    pub bounce: f64,
    /// Minimum impact speed for a bounce (m/s), ≥ 0 (default 0.1).
    pub bounce_vel: f64,
    /// If set, overrides `soft_erp`/`soft_cfm` through the spring–damper relation.
    pub spring: Option<Spring>,
}

impl Default for ContactConfig {
    fn default() -> Self {
        ContactConfig {
            mu: 1.0,
            soft_erp: 0.2,
            soft_cfm: 1e-4,
            max_contacts: 4,
            bounce: 0.0,
            bounce_vel: 0.1,
            spring: None,
        }
    }
}

/// Parameters shared by both scenarios.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CommonConfig {
    /// Control period (s), > 0 and ≤ 10 (default 1/30, the paper's 30 frames per second).
    pub control_period_s: f64,
    /// ODE steps per control period, 1..=100000 (default 1, as in the paper).
    pub substeps: u32,
    /// World ERP in [0, 1] (ODE default 0.2).
    pub erp: f64,
    /// World CFM, ≥ 0 (ODE default 1e-10 in double precision).
    pub cfm: f64,
    /// If set, overrides `erp`/`cfm` through the spring–damper relation.
    pub spring: Option<Spring>,
    /// Ground contact parameters (used by the ankle when `ground` is on).
    pub contact: ContactConfig,
    /// ODE stepper.
    pub stepper: Stepper,
    /// Initial joint angle θ₀ (rad).
    pub initial_angle_rad: f64,
    /// Initial joint rate θ̇₀ (rad/s).
    pub initial_rate_rad_s: f64,
}

impl Default for CommonConfig {
    fn default() -> Self {
        CommonConfig {
            control_period_s: 1.0 / 30.0,
            substeps: 1,
            erp: 0.2,
            cfm: 1e-10,
            spring: None,
            contact: ContactConfig::default(),
            stepper: Stepper::Step,
            initial_angle_rad: 0.0,
            initial_rate_rad_s: 0.0,
        }
    }
}

impl CommonConfig {
    /// The ODE step `h = control_period_s / substeps`.
    pub fn ode_step_s(&self) -> f64 {
        self.control_period_s / f64::from(self.substeps)
    }

    /// The world `(ERP, CFM)` actually used (after applying `spring`).
    pub fn world_erp_cfm(&self) -> (f64, f64) {
        match self.spring {
            Some(s) => s.erp_cfm(self.ode_step_s()),
            None => (self.erp, self.cfm),
        }
    }

    /// The contact `(ERP, CFM)` actually used (after applying `contact.spring`).
    pub fn contact_erp_cfm(&self) -> (f64, f64) {
        match self.contact.spring {
            Some(s) => s.erp_cfm(self.ode_step_s()),
            None => (self.contact.soft_erp, self.contact.soft_cfm),
        }
    }
}

/// Joint between the ankle sphere and the static world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AnkleJoint {
    /// Planar hinge about +y (default). The motor is the hinge's own motor.
    #[default]
    Hinge,
    /// Ball-and-socket, as in the paper. The motor is a one-axis angular motor about +y.
    Ball,
}

/// The ankle: a sphere whose centre is `length_m` from a joint anchored to the static world at
/// height `anchor_height_m` above a ground plane (z = 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AnkleConfig {
    /// Shared parameters.
    pub common: CommonConfig,
    /// Sphere mass m (kg), > 0 (default 1).
    pub mass_kg: f64,
    /// Sphere radius (m), > 0 and < length (default 0.05).
    pub radius_m: f64,
    /// Distance l from the anchor to the sphere centre (m), > 0 (default 1).
    pub length_m: f64,
    /// Gravity g (m/s², acting along −z), ≥ 0 (default 9.81).
    pub gravity_m_s2: f64,
    /// Joint type (default hinge).
    pub joint: AnkleJoint,
    /// Ground plane with contacts (default on).
    pub ground: bool,
    /// Height of the anchor above the ground (m), ≥ 0 (default 0.1: the paper's sphere starts
    /// at z = 1.1 with l = 1).
    pub anchor_height_m: f64,
}

impl Default for AnkleConfig {
    fn default() -> Self {
        AnkleConfig {
            common: CommonConfig::default(),
            mass_kg: 1.0,
            radius_m: 0.05,
            length_m: 1.0,
            gravity_m_s2: 9.81,
            joint: AnkleJoint::Hinge,
            ground: true,
            anchor_height_m: 0.1,
        }
    }
}

/// The falling body: no gravity; a main body (box, the paper's "flywheel") and a leg (capsule)
/// joined by a hinge about +y at the main body's centre of mass; the leg's centre of mass is
/// `leg_length_m / 2` from the hinge. θ is the leg's angle relative to the main body.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FallingBodyConfig {
    /// Shared parameters (contact settings are unused: there is no ground).
    pub common: CommonConfig,
    /// Main body mass m₁ (kg), > 0 (default 5).
    pub body_mass_kg: f64,
    /// Main body box sides x, y, z (m), each > 0 (default 0.3, 0.3, 0.5).
    pub body_size_m: [f64; 3],
    /// Leg mass m₂ (kg), > 0 (default 1).
    pub leg_mass_kg: f64,
    /// Leg length including its rounded ends (m), > 2·radius (default 1).
    pub leg_length_m: f64,
    /// Leg radius (m), > 0 (default 0.05).
    pub leg_radius_m: f64,
}

impl Default for FallingBodyConfig {
    fn default() -> Self {
        FallingBodyConfig {
            common: CommonConfig::default(),
            body_mass_kg: 5.0,
            body_size_m: [0.3, 0.3, 0.5],
            leg_mass_kg: 1.0,
            leg_length_m: 1.0,
            leg_radius_m: 0.05,
        }
    }
}

/// One scenario: the paper's two one-joint experiments or the two-link leg. Serialised
/// externally tagged: `{"ankle": {...}}`, `{"falling_body": {...}}` or `{"leg": {...}}` (YAML
/// `ankle: {...}`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScenarioConfig {
    /// The inverted pendulum ("ankle").
    Ankle(AnkleConfig),
    /// Two bodies in free fall joined at the hip.
    FallingBody(FallingBodyConfig),
    /// The two-link leg ([`crate::leg`]).
    Leg(LegConfig),
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        ScenarioConfig::Ankle(AnkleConfig::default())
    }
}

impl ScenarioConfig {
    /// The paper's setup of `kind` (each scenario's defaults).
    pub fn default_for(kind: ScenarioKind) -> Self {
        match kind {
            ScenarioKind::Ankle => ScenarioConfig::Ankle(AnkleConfig::default()),
            ScenarioKind::FallingBody => ScenarioConfig::FallingBody(FallingBodyConfig::default()),
            ScenarioKind::Leg => ScenarioConfig::Leg(LegConfig::default()),
        }
    }

    /// Which scenario this configures.
    pub fn kind(&self) -> ScenarioKind {
        match self {
            ScenarioConfig::Ankle(_) => ScenarioKind::Ankle,
            ScenarioConfig::FallingBody(_) => ScenarioKind::FallingBody,
            ScenarioConfig::Leg(_) => ScenarioKind::Leg,
        }
    }

    /// The shared parameters.
    pub fn common(&self) -> &CommonConfig {
        match self {
            ScenarioConfig::Ankle(a) => &a.common,
            ScenarioConfig::FallingBody(f) => &f.common,
            ScenarioConfig::Leg(l) => &l.common,
        }
    }

    /// Mutable shared parameters.
    pub fn common_mut(&mut self) -> &mut CommonConfig {
        match self {
            ScenarioConfig::Ankle(a) => &mut a.common,
            ScenarioConfig::FallingBody(f) => &mut f.common,
            ScenarioConfig::Leg(l) => &mut l.common,
        }
    }

    /// Check every field; the error names the first offending field by its path.
    pub fn validate(&self) -> Result<(), SimError> {
        match self {
            ScenarioConfig::Ankle(a) => validate_ankle(a, &mut V::new("ankle")),
            ScenarioConfig::FallingBody(f) => validate_falling(f, &mut V::new("falling_body")),
            ScenarioConfig::Leg(l) => l.validate(),
        }
    }
}

/// Path-tracking validator.
pub(crate) struct V {
    path: Vec<&'static str>,
}

impl V {
    pub(crate) fn new(root: &'static str) -> V {
        V { path: vec![root] }
    }

    pub(crate) fn err(&self, field: &str, reason: impl Into<String>) -> SimError {
        let mut p = self.path.join(".");
        if !field.is_empty() {
            p.push('.');
            p.push_str(field);
        }
        SimError::InvalidConfig {
            field: p,
            reason: reason.into(),
        }
    }

    pub(crate) fn finite(&self, field: &str, v: f64) -> Result<(), SimError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(self.err(field, format!("must be finite, got {v}")))
        }
    }

    pub(crate) fn range(&self, field: &str, v: f64, lo: f64, hi: f64) -> Result<(), SimError> {
        self.finite(field, v)?;
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(self.err(field, format!("must be in [{lo}, {hi}], got {v}")))
        }
    }

    pub(crate) fn positive(&self, field: &str, v: f64, max: f64) -> Result<(), SimError> {
        self.finite(field, v)?;
        if v > 0.0 && v <= max {
            Ok(())
        } else {
            Err(self.err(field, format!("must be > 0 and <= {max}, got {v}")))
        }
    }

    fn nested<T>(
        &mut self,
        seg: &'static str,
        f: impl FnOnce(&mut V) -> Result<T, SimError>,
    ) -> Result<T, SimError> {
        self.path.push(seg);
        let r = f(self);
        self.path.pop();
        r
    }
}

const MAX_MASS_KG: f64 = 1e6;
pub(crate) const MAX_LENGTH_M: f64 = 1e3;
pub(crate) const MAX_ANGLE_RAD: f64 = 1e3;
pub(crate) const MAX_RATE_RAD_S: f64 = 1e4;

fn validate_spring(
    v: &mut V,
    field: &'static str,
    s: &Option<Spring>,
    h: f64,
) -> Result<(), SimError> {
    let Some(s) = s else { return Ok(()) };
    v.nested(field, |v| {
        v.range("k", s.k, 0.0, 1e12)?;
        v.range("d", s.d, 0.0, 1e12)?;
        if h * s.k + s.d <= 0.0 {
            return Err(v.err("", "h·k + d must be > 0"));
        }
        Ok(())
    })
}

pub(crate) fn validate_common(v: &mut V, c: &CommonConfig) -> Result<(), SimError> {
    v.nested("common", |v| {
        v.positive("control_period_s", c.control_period_s, 10.0)?;
        if c.substeps == 0 || c.substeps > 100_000 {
            return Err(v.err(
                "substeps",
                format!("must be in 1..=100000, got {}", c.substeps),
            ));
        }
        v.range("erp", c.erp, 0.0, 1.0)?;
        v.range("cfm", c.cfm, 0.0, 1e6)?;
        let h = c.ode_step_s();
        validate_spring(v, "spring", &c.spring, h)?;
        v.nested("contact", |v| {
            let k = &c.contact;
            v.range("mu", k.mu, 0.0, 1e6)?;
            v.range("soft_erp", k.soft_erp, 0.0, 1.0)?;
            v.range("soft_cfm", k.soft_cfm, 0.0, 1e6)?;
            if !(1..=64).contains(&k.max_contacts) {
                return Err(v.err(
                    "max_contacts",
                    format!("must be in 1..=64, got {}", k.max_contacts),
                ));
            }
            v.range("bounce", k.bounce, 0.0, 1.0)?;
            v.range("bounce_vel", k.bounce_vel, 0.0, 1e6)?;
            validate_spring(v, "spring", &k.spring, h)
        })?;
        if let Stepper::QuickStep { iterations } = c.stepper {
            if iterations == 0 || iterations > 10_000 {
                return Err(v.err(
                    "stepper.iterations",
                    format!("must be in 1..=10000, got {iterations}"),
                ));
            }
        }
        v.range(
            "initial_angle_rad",
            c.initial_angle_rad,
            -MAX_ANGLE_RAD,
            MAX_ANGLE_RAD,
        )?;
        v.range(
            "initial_rate_rad_s",
            c.initial_rate_rad_s,
            -MAX_RATE_RAD_S,
            MAX_RATE_RAD_S,
        )
    })
}

fn validate_ankle(a: &AnkleConfig, v: &mut V) -> Result<(), SimError> {
    validate_common(v, &a.common)?;
    v.positive("mass_kg", a.mass_kg, MAX_MASS_KG)?;
    v.positive("length_m", a.length_m, MAX_LENGTH_M)?;
    v.positive("radius_m", a.radius_m, MAX_LENGTH_M)?;
    if a.radius_m >= a.length_m {
        return Err(v.err("radius_m", "must be smaller than length_m"));
    }
    v.range("gravity_m_s2", a.gravity_m_s2, 0.0, 1e4)?;
    v.range("anchor_height_m", a.anchor_height_m, 0.0, MAX_LENGTH_M)?;
    if a.ground {
        let lowest = a.anchor_height_m + a.length_m * a.common.initial_angle_rad.cos() - a.radius_m;
        if lowest < 0.0 {
            return Err(v.err(
                "common.initial_angle_rad",
                format!(
                    "puts the sphere {:.3} m below the ground (set ground: false)",
                    -lowest
                ),
            ));
        }
    }
    Ok(())
}

fn validate_falling(f: &FallingBodyConfig, v: &mut V) -> Result<(), SimError> {
    validate_common(v, &f.common)?;
    v.positive("body_mass_kg", f.body_mass_kg, MAX_MASS_KG)?;
    for (i, s) in f.body_size_m.iter().enumerate() {
        let field = ["body_size_m[0]", "body_size_m[1]", "body_size_m[2]"][i];
        v.positive(field, *s, MAX_LENGTH_M)?;
    }
    v.positive("leg_mass_kg", f.leg_mass_kg, MAX_MASS_KG)?;
    v.positive("leg_length_m", f.leg_length_m, MAX_LENGTH_M)?;
    v.positive("leg_radius_m", f.leg_radius_m, MAX_LENGTH_M)?;
    if f.leg_length_m <= 2.0 * f.leg_radius_m {
        return Err(v.err("leg_length_m", "must exceed 2 × leg_radius_m"));
    }
    Ok(())
}

//! Safe wrapper around the Open Dynamics Engine (the `rusqlite` / `libsqlite3-sys` pattern over
//! [`ode_sys`]).
//!
//! # Ownership model
//! A [`World`] owns *everything* it creates: its bodies, its joints, one collision space with its
//! geoms, one contact joint group and its own threading implementation. It hands out small
//! `Copy` ids ([`BodyId`], [`GeomId`], [`HingeJoint`], [`BallJoint`], [`FixedJoint`],
//! [`AMotorJoint`]) that are only meaningful together with the world that made them (each id
//! carries its world's serial number; using an id with another world panics instead of touching
//! foreign memory). Nothing is destroyed individually, so an id can never dangle; everything is
//! released when the `World` is dropped, in the order that leaked nothing under valgrind:
//! contact group → space (and its geoms) → world (bodies and joints) → threading implementation →
//! joint-feedback buffers.
//!
//! # Initialisation and threads
//! `dInitODE2(0)` runs once per process (a [`std::sync::Once`]); `dAllocateODEDataForThread` runs
//! once per thread (a thread-local flag) — both are done automatically by [`World::new`] and by
//! every method that can reach ODE's per-thread data (step, collide, drop). ODE cleans the thread
//! data itself at thread exit because we do not pass `dInitFlagManualThreadCleanup`.
//!
//! Every `World` gets its own self-threaded threading implementation
//! (`dThreadingAllocateSelfThreadedImplementation` + `dWorldSetStepThreadingImplementation`):
//! with ODE's default, process-global implementation two worlds stepped from two threads at once
//! abort (measured). With it a `World` is [`Send`]; it is deliberately not `Sync`.
//!
//! # Steppers and determinism
//! [`Stepper::Step`] (`dWorldStep`, the default) is bit-reproducible run to run. [`Stepper::QuickStep`]
//! (`dWorldQuickStep`) shuffles its constraint order with ODE's *process-global* random number
//! generator, so two runs in one process differ unless the generator is reseeded with
//! [`set_random_seed`] / [`World::reset_rng`] before each step; because that generator is global,
//! concurrent QuickStep worlds on several threads are not reproducible at all.
#![warn(missing_docs)]

use std::any::Any;
use std::cell::Cell;
use std::ffi::c_void;
use std::fmt;
use std::marker::PhantomData;
use std::os::raw::c_int;
use std::panic::{self, AssertUnwindSafe};
use std::ptr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Once;

use ode_sys as sys;

/// Errors reported by the wrapper.
#[derive(Debug, Clone, PartialEq)]
pub enum OdeError {
    /// ODE returned a null handle while creating the named object.
    Allocation(&'static str),
    /// An argument was rejected before it reached ODE (ODE would assert or abort on it).
    InvalidArgument(String),
    /// `dWorldStep` / `dWorldQuickStep` reported failure (out of memory).
    StepFailed,
    /// `dAllocateODEDataForThread` failed on this thread.
    ThreadData,
}

impl fmt::Display for OdeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OdeError::Allocation(what) => write!(f, "ODE could not allocate {what}"),
            OdeError::InvalidArgument(msg) => write!(f, "invalid argument: {msg}"),
            OdeError::StepFailed => write!(f, "ODE step failed (out of memory)"),
            OdeError::ThreadData => write!(f, "dAllocateODEDataForThread failed"),
        }
    }
}

impl std::error::Error for OdeError {}

fn invalid(msg: impl Into<String>) -> OdeError {
    OdeError::InvalidArgument(msg.into())
}

// ---------------------------------------------------------------------------------------------
// Process / thread initialisation
// ---------------------------------------------------------------------------------------------

static INIT: Once = Once::new();

thread_local! {
    static THREAD_READY: Cell<bool> = const { Cell::new(false) };
}

/// Initialise ODE for the process (once) and for the calling thread (once per thread).
///
/// Called automatically by every entry point of this crate; public so that callers can do it
/// eagerly (e.g. at thread start).
///
/// # Panics
/// If the linked `libode` is not a double-precision build (this crate's `dReal` is `f64`).
pub fn ensure_initialized() -> Result<(), OdeError> {
    INIT.call_once(|| {
        // SAFETY: dInitODE2 has no preconditions beyond being called before other ODE calls;
        // the Once guarantees exactly one call per process, racing threads wait for it.
        let ok = unsafe { sys::dInitODE2(0) };
        assert!(ok != 0, "dInitODE2 failed");
        // SAFETY: the argument is a valid NUL-terminated string; ODE is initialised above.
        let double = unsafe { sys::dCheckConfiguration(c"ODE_double_precision".as_ptr()) };
        assert!(
            double == 1,
            "the linked libode is not built in double precision; ode-sys assumes dReal = f64"
        );
    });
    THREAD_READY.with(|ready| {
        if ready.get() {
            return Ok(());
        }
        // SAFETY: ODE is initialised (INIT above); allocating the calling thread's data is
        // idempotent and has no other precondition.
        let ok = unsafe { sys::dAllocateODEDataForThread(sys::dAllocateMaskAll) };
        if ok == 0 {
            return Err(OdeError::ThreadData);
        }
        ready.set(true);
        Ok(())
    })
}

/// Reseed ODE's **process-global** random number generator (used by `dWorldQuickStep` to
/// shuffle constraints). Reseeding before every QuickStep makes single-threaded QuickStep runs
/// reproducible; it has no effect on [`Stepper::Step`].
pub fn set_random_seed(seed: u64) {
    let _ = ensure_initialized();
    // SAFETY: dRandSetSeed only writes ODE's global seed variable. `c_ulong` is 64-bit on the
    // LP64 targets this crate supports; on 32-bit targets the seed is truncated, which is fine.
    unsafe { sys::dRandSetSeed(seed as std::os::raw::c_ulong) }
}

// ---------------------------------------------------------------------------------------------
// Small value types
// ---------------------------------------------------------------------------------------------

/// How a world is advanced by one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Stepper {
    /// `dWorldStep`: big-matrix (Dantzig LCP) solver, accurate, bit-reproducible. Default.
    #[default]
    Step,
    /// `dWorldQuickStep`: iterative SOR solver with `iterations` iterations. Uses ODE's
    /// process-global RNG; see the crate docs on determinism.
    QuickStep {
        /// Number of SOR iterations (ODE's default is 20).
        iterations: u32,
    },
}

/// Joint parameters settable on hinges and angular motors (first axis).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointParam {
    /// Low stop angle (rad).
    LoStop,
    /// High stop angle (rad).
    HiStop,
    /// Motor target velocity (rad/s).
    Vel,
    /// Maximum torque the motor may apply (N·m); 0 disables the motor.
    FMax,
    /// Fudge factor in [0, 1].
    FudgeFactor,
    /// Bounciness of the stops.
    Bounce,
    /// CFM used when not at a stop.
    Cfm,
    /// ERP used by the stops.
    StopErp,
    /// CFM used by the stops.
    StopCfm,
}

impl JointParam {
    fn raw(self) -> c_int {
        match self {
            JointParam::LoStop => sys::dParamLoStop,
            JointParam::HiStop => sys::dParamHiStop,
            JointParam::Vel => sys::dParamVel,
            JointParam::FMax => sys::dParamFMax,
            JointParam::FudgeFactor => sys::dParamFudgeFactor,
            JointParam::Bounce => sys::dParamBounce,
            JointParam::Cfm => sys::dParamCFM,
            JointParam::StopErp => sys::dParamStopERP,
            JointParam::StopCfm => sys::dParamStopCFM,
        }
    }
}

/// A coordinate axis (for capsule mass distributions).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// Body x.
    X,
    /// Body y.
    Y,
    /// Body z.
    Z,
}

/// Mass parameters of a body (`dMass`): total mass, centre of mass and inertia tensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mass(sys::dMass);

fn positive(v: f64, what: &str) -> Result<(), OdeError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(format!("{what} must be finite and > 0, got {v}")))
    }
}

impl Mass {
    fn zero() -> sys::dMass {
        sys::dMass {
            mass: 0.0,
            c: [0.0; 4],
            I: [0.0; 12],
        }
    }

    fn checked(m: sys::dMass) -> Result<Mass, OdeError> {
        let m = Mass(m);
        if m.is_valid() {
            Ok(m)
        } else {
            Err(invalid("mass parameters are not positive definite"))
        }
    }

    /// Solid sphere of total mass `mass` and radius `radius`.
    pub fn sphere(mass: f64, radius: f64) -> Result<Mass, OdeError> {
        positive(mass, "sphere mass")?;
        positive(radius, "sphere radius")?;
        ensure_initialized()?;
        let mut m = Self::zero();
        // SAFETY: `m` is a valid, exclusively borrowed dMass; arguments are finite and > 0.
        unsafe { sys::dMassSetSphereTotal(&mut m, mass, radius) };
        Self::checked(m)
    }

    /// Solid box of total mass `mass` with side lengths `sides`.
    pub fn cuboid(mass: f64, sides: [f64; 3]) -> Result<Mass, OdeError> {
        positive(mass, "box mass")?;
        for s in sides {
            positive(s, "box side")?;
        }
        ensure_initialized()?;
        let mut m = Self::zero();
        // SAFETY: `m` is a valid dMass; arguments are finite and > 0.
        unsafe { sys::dMassSetBoxTotal(&mut m, mass, sides[0], sides[1], sides[2]) };
        Self::checked(m)
    }

    /// Solid capsule (cylinder of `length` plus two hemispherical caps of `radius`) along `axis`.
    pub fn capsule(mass: f64, axis: Axis, radius: f64, length: f64) -> Result<Mass, OdeError> {
        positive(mass, "capsule mass")?;
        positive(radius, "capsule radius")?;
        positive(length, "capsule length")?;
        ensure_initialized()?;
        let dir = match axis {
            Axis::X => 1,
            Axis::Y => 2,
            Axis::Z => 3,
        };
        let mut m = Self::zero();
        // SAFETY: `m` is a valid dMass; direction is 1..=3; other arguments finite and > 0.
        unsafe { sys::dMassSetCapsuleTotal(&mut m, mass, dir, radius, length) };
        Self::checked(m)
    }

    /// Total mass `mass` with its centre of mass at the body origin and the principal moments of
    /// inertia `inertia` = `[I_xx, I_yy, I_zz]` about the body axes (`dMassSetParameters` with
    /// no products of inertia): for a body whose inertia is given rather than derived from a
    /// shape.
    pub fn principal(mass: f64, inertia: [f64; 3]) -> Result<Mass, OdeError> {
        positive(mass, "mass")?;
        for i in inertia {
            positive(i, "principal moment of inertia")?;
        }
        ensure_initialized()?;
        let mut m = Self::zero();
        // SAFETY: `m` is a valid dMass; arguments are finite, mass and moments > 0.
        unsafe {
            sys::dMassSetParameters(
                &mut m, mass, 0.0, 0.0, 0.0, inertia[0], inertia[1], inertia[2], 0.0, 0.0, 0.0,
            )
        };
        Self::checked(m)
    }

    /// Whether ODE accepts these parameters (`dMassCheck`: mass > 0, inertia positive definite).
    pub fn is_valid(&self) -> bool {
        if !(self.0.mass.is_finite() && self.0.mass > 0.0) {
            return false;
        }
        if self
            .0
            .I
            .iter()
            .chain(self.0.c.iter())
            .any(|v| !v.is_finite())
        {
            return false;
        }
        // SAFETY: `self.0` is a valid dMass for reading; dMassCheck only reads it.
        unsafe { sys::dMassCheck(&self.0) == 1 }
    }

    /// Total mass (kg).
    pub fn mass(&self) -> f64 {
        self.0.mass
    }

    /// Centre of mass in the body frame.
    pub fn center(&self) -> [f64; 3] {
        [self.0.c[0], self.0.c[1], self.0.c[2]]
    }

    /// Inertia tensor about the centre of mass, body frame.
    pub fn inertia(&self) -> [[f64; 3]; 3] {
        mat_from_raw(&self.0.I)
    }

    /// The raw `dMass`.
    pub fn raw(&self) -> &sys::dMass {
        &self.0
    }
}

fn mat_from_raw(r: &[f64]) -> [[f64; 3]; 3] {
    [[r[0], r[1], r[2]], [r[4], r[5], r[6]], [r[8], r[9], r[10]]]
}

fn finite3(v: [f64; 3], what: &str) {
    assert!(
        v.iter().all(|x| x.is_finite()),
        "{what} must be finite, got {v:?}"
    );
}

fn finite1(v: f64, what: &str) {
    assert!(v.is_finite(), "{what} must be finite, got {v}");
}

/// Contact surface parameters for one contact (`dSurfaceParameters`, friction pyramid
/// approximation always on: `dContactApprox1`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Surface {
    /// Coulomb friction coefficient (≥ 0; `f64::INFINITY` means no slip).
    pub mu: f64,
    /// Restitution `(bounce in [0,1], minimum incoming velocity)`, or none.
    pub bounce: Option<(f64, f64)>,
    /// Contact ERP override, or the world's ERP.
    pub soft_erp: Option<f64>,
    /// Contact CFM override, or the world's CFM.
    pub soft_cfm: Option<f64>,
}

impl Default for Surface {
    fn default() -> Self {
        Surface {
            mu: 1.0,
            bounce: None,
            soft_erp: None,
            soft_cfm: None,
        }
    }
}

impl Surface {
    fn raw(&self) -> sys::dSurfaceParameters {
        let mut s = sys::dSurfaceParameters {
            mode: sys::dContactApprox1,
            mu: self.mu,
            ..Default::default()
        };
        if let Some((b, v)) = self.bounce {
            s.mode |= sys::dContactBounce;
            s.bounce = b;
            s.bounce_vel = v;
        }
        if let Some(e) = self.soft_erp {
            s.mode |= sys::dContactSoftERP;
            s.soft_erp = e;
        }
        if let Some(c) = self.soft_cfm {
            s.mode |= sys::dContactSoftCFM;
            s.soft_cfm = c;
        }
        s
    }
}

/// One contact point found by [`World::collide`], handed to its callback.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactPoint {
    /// First geom.
    pub geom1: GeomId,
    /// Second geom.
    pub geom2: GeomId,
    /// Body of the first geom (`None`: static environment).
    pub body1: Option<BodyId>,
    /// Body of the second geom.
    pub body2: Option<BodyId>,
    /// Contact position (world frame).
    pub position: [f64; 3],
    /// Contact normal (world frame, pointing into geom 1).
    pub normal: [f64; 3],
    /// Penetration depth (m, ≥ 0).
    pub depth: f64,
}

/// Summary of one [`World::collide`] pass.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CollideStats {
    /// Contact joints created.
    pub contacts: usize,
    /// Largest penetration depth among the created contacts (0 if none).
    pub max_depth: f64,
}

/// Forces and torques a joint applied during the last step (`dJointFeedback`), world frame;
/// torques are about each body's centre of mass.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointFeedback {
    /// Force on body 1.
    pub force1: [f64; 3],
    /// Torque on body 1.
    pub torque1: [f64; 3],
    /// Force on body 2 (zero when attached to the static world).
    pub force2: [f64; 3],
    /// Torque on body 2.
    pub torque2: [f64; 3],
}

// ---------------------------------------------------------------------------------------------
// Ids
// ---------------------------------------------------------------------------------------------

/// A rigid body owned by a [`World`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BodyId {
    world: u64,
    index: u32,
}

/// A collision geom owned by a [`World`]'s space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct GeomId {
    world: u64,
    index: u32,
}

/// Any joint owned by a [`World`] (for feedback).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct JointId {
    world: u64,
    index: u32,
}

macro_rules! joint_kind {
    ($($(#[$m:meta])* $name:ident;)*) => {$(
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub struct $name(JointId);
        impl From<$name> for JointId {
            fn from(j: $name) -> JointId {
                j.0
            }
        }
    )*};
}

joint_kind! {
    /// A hinge joint (one rotational degree of freedom).
    HingeJoint;
    /// A ball-and-socket joint.
    BallJoint;
    /// A fixed joint.
    FixedJoint;
    /// A one-axis angular motor in user mode, axis fixed in the world frame.
    AMotorJoint;
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum GeomKind {
    Placeable,
    Plane,
}

struct JointSlot {
    raw: sys::dJointID,
    /// Heap buffer ODE writes into during steps (allocated by `Box::into_raw`, freed in Drop
    /// after the world is destroyed). Null until feedback is enabled.
    feedback: *mut sys::dJointFeedback,
}

static NEXT_SERIAL: AtomicU64 = AtomicU64::new(1);

// ---------------------------------------------------------------------------------------------
// World
// ---------------------------------------------------------------------------------------------

/// An ODE world with one simple collision space, one contact joint group and its own
/// threading implementation. Owns every body, geom and joint created through it.
///
/// `World` is `Send` but not `Sync`:
///
/// ```compile_fail
/// fn needs_sync<T: Sync>() {}
/// needs_sync::<ode::World>();
/// ```
///
/// ```
/// fn needs_send<T: Send>() {}
/// needs_send::<ode::World>();
/// ```
pub struct World {
    serial: u64,
    world: sys::dWorldID,
    space: sys::dSpaceID,
    contacts: sys::dJointGroupID,
    threading: sys::dThreadingImplementationID,
    bodies: Vec<sys::dBodyID>,
    geoms: Vec<(sys::dGeomID, GeomKind)>,
    joints: Vec<JointSlot>,
    contact_buf: Vec<sys::dContactGeom>,
    /// Raw pointers make the type `!Send + !Sync`; `Send` is restored below, `Sync` is not.
    _not_sync: PhantomData<*mut ()>,
}

// SAFETY: a World is the only owner of every ODE object it refers to (its world, space, geoms,
// bodies, joints, contact group, threading implementation and feedback buffers); none of those
// pointers is ever handed out, so moving the World moves sole access to them. ODE objects have
// no thread affinity: what a thread needs is ODE's per-thread data, which every entry point
// allocates on the current thread (`ensure_initialized`), and a threading implementation that
// is not shared with other worlds, which each World has (its own self-threaded one instead of
// ODE's process-global default — with the default, two worlds stepped on two threads abort).
// The only process-global state a step touches is QuickStep's RNG (documented; Step does not).
// World is NOT Sync: ODE does not document its getters as safe to call concurrently, so `&World`
// must not be shared between threads.
unsafe impl Send for World {}

const EMPTY_CONTACT_GEOM: sys::dContactGeom = sys::dContactGeom {
    pos: [0.0; 4],
    normal: [0.0; 4],
    depth: 0.0,
    g1: ptr::null_mut(),
    g2: ptr::null_mut(),
    side1: 0,
    side2: 0,
};

/// Encode a slot index as ODE user data (index + 1, so null means "not ours").
fn tag(index: usize) -> *mut c_void {
    ptr::without_provenance_mut(index + 1)
}

fn untag(p: *mut c_void) -> Option<u32> {
    p.addr().checked_sub(1).map(|i| i as u32)
}

impl World {
    /// Create an empty world (ODE defaults: gravity 0, ERP 0.2, CFM 1e-10) with its collision
    /// space, contact group and own threading implementation.
    pub fn new() -> Result<World, OdeError> {
        ensure_initialized()?;
        // SAFETY: ODE is initialised for this process and thread.
        let world = unsafe { sys::dWorldCreate() };
        if world.is_null() {
            return Err(OdeError::Allocation("world"));
        }
        // From here on `w` owns what exists so far; its Drop copes with null members.
        let mut w = World {
            serial: NEXT_SERIAL.fetch_add(1, Ordering::Relaxed),
            world,
            space: ptr::null_mut(),
            contacts: ptr::null_mut(),
            threading: ptr::null_mut(),
            bodies: Vec::new(),
            geoms: Vec::new(),
            joints: Vec::new(),
            contact_buf: Vec::new(),
            _not_sync: PhantomData,
        };
        // SAFETY: no preconditions.
        w.threading = unsafe { sys::dThreadingAllocateSelfThreadedImplementation() };
        if w.threading.is_null() {
            return Err(OdeError::Allocation("threading implementation"));
        }
        // SAFETY: `w.threading` is a live implementation; its function table lives as long as it
        // does, and Drop destroys the world before freeing the implementation.
        unsafe {
            let functions = sys::dThreadingImplementationGetFunctions(w.threading);
            sys::dWorldSetStepThreadingImplementation(w.world, functions, w.threading);
        }
        // SAFETY: a null parent space means a top-level space.
        w.space = unsafe { sys::dSimpleSpaceCreate(ptr::null_mut()) };
        if w.space.is_null() {
            return Err(OdeError::Allocation("space"));
        }
        // SAFETY: 0 = default group size (ODE grows it as needed).
        w.contacts = unsafe { sys::dJointGroupCreate(0) };
        if w.contacts.is_null() {
            return Err(OdeError::Allocation("contact joint group"));
        }
        Ok(w)
    }

    // -- id resolution --------------------------------------------------------------------

    fn body_raw(&self, b: BodyId) -> sys::dBodyID {
        assert_eq!(b.world, self.serial, "BodyId belongs to another World");
        self.bodies[b.index as usize]
    }

    fn geom_slot(&self, g: GeomId) -> (sys::dGeomID, GeomKind) {
        assert_eq!(g.world, self.serial, "GeomId belongs to another World");
        self.geoms[g.index as usize]
    }

    fn joint_slot(&self, j: JointId) -> &JointSlot {
        assert_eq!(j.world, self.serial, "joint id belongs to another World");
        &self.joints[j.index as usize]
    }

    fn joint_raw(&self, j: impl Into<JointId>) -> sys::dJointID {
        self.joint_slot(j.into()).raw
    }

    fn opt_body_raw(&self, b: Option<BodyId>) -> sys::dBodyID {
        b.map_or(ptr::null_mut(), |b| self.body_raw(b))
    }

    // -- world parameters -----------------------------------------------------------------

    /// Set the gravity vector (m/s²).
    ///
    /// # Panics
    /// On non-finite components (here and in every other setter taking floats).
    pub fn set_gravity(&mut self, g: [f64; 3]) {
        finite3(g, "gravity");
        // SAFETY: `self.world` is live for the lifetime of `self`.
        unsafe { sys::dWorldSetGravity(self.world, g[0], g[1], g[2]) }
    }

    /// Gravity vector (m/s²).
    pub fn gravity(&self) -> [f64; 3] {
        let mut v = [0.0; 4];
        // SAFETY: live world; `v` has room for the 4 dReals ODE writes.
        unsafe { sys::dWorldGetGravity(self.world, v.as_mut_ptr()) };
        [v[0], v[1], v[2]]
    }

    /// Set the global error reduction parameter, in [0, 1].
    pub fn set_erp(&mut self, erp: f64) -> Result<(), OdeError> {
        if !(0.0..=1.0).contains(&erp) {
            return Err(invalid(format!("ERP must be in [0, 1], got {erp}")));
        }
        // SAFETY: live world.
        unsafe { sys::dWorldSetERP(self.world, erp) };
        Ok(())
    }

    /// Global ERP.
    pub fn erp(&self) -> f64 {
        // SAFETY: live world.
        unsafe { sys::dWorldGetERP(self.world) }
    }

    /// Set the global constraint force mixing, ≥ 0.
    pub fn set_cfm(&mut self, cfm: f64) -> Result<(), OdeError> {
        if !(cfm.is_finite() && cfm >= 0.0) {
            return Err(invalid(format!("CFM must be finite and >= 0, got {cfm}")));
        }
        // SAFETY: live world.
        unsafe { sys::dWorldSetCFM(self.world, cfm) };
        Ok(())
    }

    /// Global CFM.
    pub fn cfm(&self) -> f64 {
        // SAFETY: live world.
        unsafe { sys::dWorldGetCFM(self.world) }
    }

    /// Reseed ODE's process-global RNG (see [`set_random_seed`]); call before each QuickStep for
    /// single-threaded reproducibility.
    pub fn reset_rng(&mut self, seed: u64) {
        set_random_seed(seed);
    }

    /// Advance the world by `dt` seconds. Forces and torques added since the last step are
    /// consumed (ODE clears them), so re-apply them before every step.
    pub fn step(&mut self, dt: f64, stepper: Stepper) -> Result<(), OdeError> {
        positive(dt, "step size")?;
        ensure_initialized()?;
        let ok = match stepper {
            // SAFETY: live world with its own threading implementation; thread data allocated.
            Stepper::Step => unsafe { sys::dWorldStep(self.world, dt) },
            Stepper::QuickStep { iterations } => {
                let it = c_int::try_from(iterations.max(1)).unwrap_or(c_int::MAX);
                // SAFETY: as above; `it` >= 1.
                unsafe {
                    sys::dWorldSetQuickStepNumIterations(self.world, it);
                    sys::dWorldQuickStep(self.world, dt)
                }
            }
        };
        if ok == 0 {
            Err(OdeError::StepFailed)
        } else {
            Ok(())
        }
    }

    // -- bodies -------------------------------------------------------------------------------

    /// Create a body at the origin (identity rotation, at rest, ODE's default unit-sphere mass).
    pub fn create_body(&mut self) -> Result<BodyId, OdeError> {
        ensure_initialized()?;
        // SAFETY: live world.
        let b = unsafe { sys::dBodyCreate(self.world) };
        if b.is_null() {
            return Err(OdeError::Allocation("body"));
        }
        let index = self.bodies.len();
        // SAFETY: `b` is a live body; the data pointer is an integer tag, never dereferenced.
        unsafe { sys::dBodySetData(b, tag(index)) };
        self.bodies.push(b);
        Ok(BodyId {
            world: self.serial,
            index: index as u32,
        })
    }

    /// Set a body's position (centre of mass, world frame).
    pub fn body_set_position(&mut self, b: BodyId, p: [f64; 3]) {
        finite3(p, "position");
        // SAFETY: `body_raw` returns a live body of this world.
        unsafe { sys::dBodySetPosition(self.body_raw(b), p[0], p[1], p[2]) }
    }

    /// Body position.
    pub fn body_position(&self, b: BodyId) -> [f64; 3] {
        // SAFETY: live body; ODE returns a pointer to its 4-dReal position, read immediately.
        unsafe { read3(sys::dBodyGetPosition(self.body_raw(b))) }
    }

    /// Set a body's rotation matrix (row-major, must be a rotation; ODE re-orthonormalises).
    pub fn body_set_rotation(&mut self, b: BodyId, r: [[f64; 3]; 3]) {
        for row in r {
            finite3(row, "rotation");
        }
        let raw: sys::dMatrix3 = [
            r[0][0], r[0][1], r[0][2], 0.0, r[1][0], r[1][1], r[1][2], 0.0, r[2][0], r[2][1],
            r[2][2], 0.0,
        ];
        // SAFETY: live body; `raw` is a full 12-dReal dMatrix3 that ODE only reads.
        unsafe { sys::dBodySetRotation(self.body_raw(b), raw.as_ptr()) }
    }

    /// Body rotation matrix (row-major).
    pub fn body_rotation(&self, b: BodyId) -> [[f64; 3]; 3] {
        // SAFETY: live body; ODE returns a pointer to its 12-dReal rotation, copied at once.
        let r = unsafe { std::slice::from_raw_parts(sys::dBodyGetRotation(self.body_raw(b)), 12) };
        mat_from_raw(r)
    }

    /// Set a body's linear velocity.
    pub fn body_set_linear_vel(&mut self, b: BodyId, v: [f64; 3]) {
        finite3(v, "linear velocity");
        // SAFETY: live body.
        unsafe { sys::dBodySetLinearVel(self.body_raw(b), v[0], v[1], v[2]) }
    }

    /// Body linear velocity.
    pub fn body_linear_vel(&self, b: BodyId) -> [f64; 3] {
        // SAFETY: live body; pointer to 4 dReals read immediately.
        unsafe { read3(sys::dBodyGetLinearVel(self.body_raw(b))) }
    }

    /// Set a body's angular velocity (world frame).
    pub fn body_set_angular_vel(&mut self, b: BodyId, w: [f64; 3]) {
        finite3(w, "angular velocity");
        // SAFETY: live body.
        unsafe { sys::dBodySetAngularVel(self.body_raw(b), w[0], w[1], w[2]) }
    }

    /// Body angular velocity (world frame).
    pub fn body_angular_vel(&self, b: BodyId) -> [f64; 3] {
        // SAFETY: live body; pointer to 4 dReals read immediately.
        unsafe { read3(sys::dBodyGetAngularVel(self.body_raw(b))) }
    }

    /// Add a force (world frame, at the centre of mass) for the next step only.
    pub fn body_add_force(&mut self, b: BodyId, f: [f64; 3]) {
        finite3(f, "force");
        // SAFETY: live body.
        unsafe { sys::dBodyAddForce(self.body_raw(b), f[0], f[1], f[2]) }
    }

    /// Add a torque (world frame) for the next step only.
    pub fn body_add_torque(&mut self, b: BodyId, t: [f64; 3]) {
        finite3(t, "torque");
        // SAFETY: live body.
        unsafe { sys::dBodyAddTorque(self.body_raw(b), t[0], t[1], t[2]) }
    }

    /// Set a body's mass parameters. The centre of mass must be at the body origin (ODE
    /// requirement); translate geometry instead of the mass.
    pub fn body_set_mass(&mut self, b: BodyId, m: &Mass) -> Result<(), OdeError> {
        if !m.is_valid() {
            return Err(invalid("mass parameters are not valid"));
        }
        if m.center().iter().any(|c| c.abs() > 1e-12) {
            return Err(invalid("the centre of mass must be at the body origin"));
        }
        // SAFETY: live body; `m` is valid (checked above, so ODE's assertion cannot fire).
        unsafe { sys::dBodySetMass(self.body_raw(b), m.raw()) };
        Ok(())
    }

    /// A body's mass parameters.
    pub fn body_mass(&self, b: BodyId) -> Mass {
        let mut m = Mass::zero();
        // SAFETY: live body; `m` is a writable dMass.
        unsafe { sys::dBodyGetMass(self.body_raw(b), &mut m) };
        Mass(m)
    }

    /// All bodies of this world, in creation order.
    pub fn bodies(&self) -> impl Iterator<Item = BodyId> + '_ {
        (0..self.bodies.len() as u32).map(|index| BodyId {
            world: self.serial,
            index,
        })
    }

    // -- geoms --------------------------------------------------------------------------------

    fn push_geom(&mut self, g: sys::dGeomID, kind: GeomKind) -> Result<GeomId, OdeError> {
        if g.is_null() {
            return Err(OdeError::Allocation("geom"));
        }
        let index = self.geoms.len();
        // SAFETY: live geom; the data pointer is an integer tag, never dereferenced.
        unsafe { sys::dGeomSetData(g, tag(index)) };
        self.geoms.push((g, kind));
        Ok(GeomId {
            world: self.serial,
            index: index as u32,
        })
    }

    /// Static plane `n·p = d` (`n` need not be normalised but must be non-zero).
    pub fn create_plane(&mut self, normal: [f64; 3], d: f64) -> Result<GeomId, OdeError> {
        finite3(normal, "plane normal");
        finite1(d, "plane offset");
        if normal.iter().all(|c| *c == 0.0) {
            return Err(invalid("plane normal must be non-zero"));
        }
        ensure_initialized()?;
        // SAFETY: live space; arguments finite with a non-zero normal.
        let g = unsafe { sys::dCreatePlane(self.space, normal[0], normal[1], normal[2], d) };
        self.push_geom(g, GeomKind::Plane)
    }

    /// Sphere geom of `radius`, initially not attached to a body.
    pub fn create_sphere(&mut self, radius: f64) -> Result<GeomId, OdeError> {
        positive(radius, "sphere radius")?;
        ensure_initialized()?;
        // SAFETY: live space; radius > 0.
        let g = unsafe { sys::dCreateSphere(self.space, radius) };
        self.push_geom(g, GeomKind::Placeable)
    }

    /// Box geom with side lengths `sides`.
    pub fn create_box(&mut self, sides: [f64; 3]) -> Result<GeomId, OdeError> {
        for s in sides {
            positive(s, "box side")?;
        }
        ensure_initialized()?;
        // SAFETY: live space; sides > 0.
        let g = unsafe { sys::dCreateBox(self.space, sides[0], sides[1], sides[2]) };
        self.push_geom(g, GeomKind::Placeable)
    }

    /// Capsule geom along its local z axis.
    pub fn create_capsule(&mut self, radius: f64, length: f64) -> Result<GeomId, OdeError> {
        positive(radius, "capsule radius")?;
        positive(length, "capsule length")?;
        ensure_initialized()?;
        // SAFETY: live space; radius, length > 0.
        let g = unsafe { sys::dCreateCapsule(self.space, radius, length) };
        self.push_geom(g, GeomKind::Placeable)
    }

    /// Attach a placeable geom to a body (it then follows the body), or detach it with `None`.
    pub fn geom_set_body(&mut self, g: GeomId, b: Option<BodyId>) -> Result<(), OdeError> {
        let (raw, kind) = self.geom_slot(g);
        if kind == GeomKind::Plane {
            return Err(invalid("a plane is not placeable and cannot follow a body"));
        }
        let body = self.opt_body_raw(b);
        // SAFETY: live placeable geom and live (or null) body of this world.
        unsafe { sys::dGeomSetBody(raw, body) };
        Ok(())
    }

    /// Place a geom attached to a body at `offset` from the body origin (body frame), e.g. a
    /// collision box centred on a link whose centre of mass is not its middle
    /// (`dGeomSetOffsetPosition`). Refused for a geom that follows no body.
    pub fn geom_set_offset_position(
        &mut self,
        g: GeomId,
        offset: [f64; 3],
    ) -> Result<(), OdeError> {
        finite3(offset, "geom offset");
        let (raw, _) = self.geom_slot(g);
        // SAFETY: live geom.
        if unsafe { sys::dGeomGetBody(raw) }.is_null() {
            return Err(invalid(
                "only a geom attached to a body can be offset from it",
            ));
        }
        // SAFETY: live geom attached to a body (ODE's precondition), finite offset.
        unsafe { sys::dGeomSetOffsetPosition(raw, offset[0], offset[1], offset[2]) };
        Ok(())
    }

    /// The body a geom follows (`None` for static geoms).
    pub fn geom_body(&self, g: GeomId) -> Option<BodyId> {
        // SAFETY: live geom.
        let b = unsafe { sys::dGeomGetBody(self.geom_slot(g).0) };
        self.body_id_of(b)
    }

    fn body_id_of(&self, b: sys::dBodyID) -> Option<BodyId> {
        if b.is_null() {
            return None;
        }
        // SAFETY: `b` is a body of this world (reached through one of our geoms/joints).
        let index = untag(unsafe { sys::dBodyGetData(b) })?;
        Some(BodyId {
            world: self.serial,
            index,
        })
    }

    // -- joints -------------------------------------------------------------------------------

    fn attach_new(
        &mut self,
        raw: sys::dJointID,
        b1: BodyId,
        b2: Option<BodyId>,
    ) -> Result<JointId, OdeError> {
        if raw.is_null() {
            return Err(OdeError::Allocation("joint"));
        }
        let r1 = self.body_raw(b1);
        let r2 = self.opt_body_raw(b2);
        let index = self.joints.len();
        self.joints.push(JointSlot {
            raw,
            feedback: ptr::null_mut(),
        });
        // SAFETY: live joint and distinct live bodies (checked by the callers) of this world.
        unsafe { sys::dJointAttach(raw, r1, r2) };
        Ok(JointId {
            world: self.serial,
            index: index as u32,
        })
    }

    fn check_pair(b1: BodyId, b2: Option<BodyId>) -> Result<(), OdeError> {
        if Some(b1) == b2 {
            return Err(invalid("a joint cannot attach a body to itself"));
        }
        Ok(())
    }

    /// Hinge between `b1` and `b2` (`None`: the static world). Set anchor and axis next.
    pub fn create_hinge(&mut self, b1: BodyId, b2: Option<BodyId>) -> Result<HingeJoint, OdeError> {
        Self::check_pair(b1, b2)?;
        ensure_initialized()?;
        // SAFETY: live world; null group = not in a group (owned by the world).
        let raw = unsafe { sys::dJointCreateHinge(self.world, ptr::null_mut()) };
        self.attach_new(raw, b1, b2).map(HingeJoint)
    }

    /// Set the hinge anchor (world frame) from the bodies' current poses.
    pub fn hinge_set_anchor(&mut self, j: HingeJoint, p: [f64; 3]) {
        finite3(p, "hinge anchor");
        // SAFETY: live, attached hinge joint.
        unsafe { sys::dJointSetHingeAnchor(self.joint_raw(j), p[0], p[1], p[2]) }
    }

    /// Set the hinge axis (world frame, normalised by ODE). The current relative pose becomes
    /// angle 0.
    pub fn hinge_set_axis(&mut self, j: HingeJoint, axis: [f64; 3]) -> Result<(), OdeError> {
        finite3(axis, "hinge axis");
        if axis.iter().all(|c| *c == 0.0) {
            return Err(invalid("hinge axis must be non-zero"));
        }
        // SAFETY: live, attached hinge; non-zero finite axis (ODE asserts on zero).
        unsafe { sys::dJointSetHingeAxis(self.joint_raw(j), axis[0], axis[1], axis[2]) };
        Ok(())
    }

    /// Hinge anchor on body 1 (world frame).
    pub fn hinge_anchor(&self, j: HingeJoint) -> [f64; 3] {
        let mut v = [0.0; 4];
        // SAFETY: live hinge; `v` has room for 4 dReals.
        unsafe { sys::dJointGetHingeAnchor(self.joint_raw(j), v.as_mut_ptr()) };
        [v[0], v[1], v[2]]
    }

    /// Hinge axis (world frame).
    pub fn hinge_axis(&self, j: HingeJoint) -> [f64; 3] {
        let mut v = [0.0; 4];
        // SAFETY: live hinge; `v` has room for 4 dReals.
        unsafe { sys::dJointGetHingeAxis(self.joint_raw(j), v.as_mut_ptr()) };
        [v[0], v[1], v[2]]
    }

    /// Hinge angle in (−π, π], body 1 relative to body 2 about the axis.
    pub fn hinge_angle(&self, j: HingeJoint) -> f64 {
        // SAFETY: live hinge.
        unsafe { sys::dJointGetHingeAngle(self.joint_raw(j)) }
    }

    /// Hinge angle rate (rad/s).
    pub fn hinge_rate(&self, j: HingeJoint) -> f64 {
        // SAFETY: live hinge.
        unsafe { sys::dJointGetHingeAngleRate(self.joint_raw(j)) }
    }

    /// Set a hinge parameter (motor: [`JointParam::Vel`] and [`JointParam::FMax`]).
    pub fn hinge_set_param(&mut self, j: HingeJoint, param: JointParam, value: f64) {
        finite1(value, "hinge parameter");
        // SAFETY: live hinge; valid parameter number.
        unsafe { sys::dJointSetHingeParam(self.joint_raw(j), param.raw(), value) }
    }

    /// Read a hinge parameter.
    pub fn hinge_param(&self, j: HingeJoint, param: JointParam) -> f64 {
        // SAFETY: live hinge; valid parameter number.
        unsafe { sys::dJointGetHingeParam(self.joint_raw(j), param.raw()) }
    }

    /// Apply `torque` about the hinge axis for the next step: +torque on body 1, −torque on
    /// body 2 (so a positive torque increases the hinge angle).
    pub fn hinge_add_torque(&mut self, j: HingeJoint, torque: f64) {
        finite1(torque, "hinge torque");
        // SAFETY: live hinge.
        unsafe { sys::dJointAddHingeTorque(self.joint_raw(j), torque) }
    }

    /// Ball-and-socket joint between `b1` and `b2` (`None`: the static world).
    pub fn create_ball(&mut self, b1: BodyId, b2: Option<BodyId>) -> Result<BallJoint, OdeError> {
        Self::check_pair(b1, b2)?;
        ensure_initialized()?;
        // SAFETY: live world; null group.
        let raw = unsafe { sys::dJointCreateBall(self.world, ptr::null_mut()) };
        self.attach_new(raw, b1, b2).map(BallJoint)
    }

    /// Set the ball anchor (world frame).
    pub fn ball_set_anchor(&mut self, j: BallJoint, p: [f64; 3]) {
        finite3(p, "ball anchor");
        // SAFETY: live, attached ball joint.
        unsafe { sys::dJointSetBallAnchor(self.joint_raw(j), p[0], p[1], p[2]) }
    }

    /// Ball anchor on body 1 (world frame).
    pub fn ball_anchor(&self, j: BallJoint) -> [f64; 3] {
        let mut v = [0.0; 4];
        // SAFETY: live ball joint; `v` has room for 4 dReals.
        unsafe { sys::dJointGetBallAnchor(self.joint_raw(j), v.as_mut_ptr()) };
        [v[0], v[1], v[2]]
    }

    /// Fixed joint freezing the current relative pose of `b1` and `b2` (or `b1` and the world).
    pub fn create_fixed(&mut self, b1: BodyId, b2: Option<BodyId>) -> Result<FixedJoint, OdeError> {
        Self::check_pair(b1, b2)?;
        ensure_initialized()?;
        // SAFETY: live world; null group.
        let raw = unsafe { sys::dJointCreateFixed(self.world, ptr::null_mut()) };
        let id = self.attach_new(raw, b1, b2)?;
        // SAFETY: the fixed joint is live and attached.
        unsafe { sys::dJointSetFixed(raw) };
        Ok(FixedJoint(id))
    }

    /// One-axis angular motor (user mode) about `axis` fixed in the world frame.
    pub fn create_amotor(
        &mut self,
        b1: BodyId,
        b2: Option<BodyId>,
        axis: [f64; 3],
    ) -> Result<AMotorJoint, OdeError> {
        Self::check_pair(b1, b2)?;
        finite3(axis, "amotor axis");
        if axis.iter().all(|c| *c == 0.0) {
            return Err(invalid("amotor axis must be non-zero"));
        }
        ensure_initialized()?;
        // SAFETY: live world; null group.
        let raw = unsafe { sys::dJointCreateAMotor(self.world, ptr::null_mut()) };
        let id = self.attach_new(raw, b1, b2)?;
        // SAFETY: live, attached AMotor; axis 0 exists once NumAxes is 1; non-zero axis.
        unsafe {
            sys::dJointSetAMotorMode(raw, sys::dAMotorUser);
            sys::dJointSetAMotorNumAxes(raw, 1);
            sys::dJointSetAMotorAxis(raw, 0, sys::dAMotorRelGlobal, axis[0], axis[1], axis[2]);
        }
        Ok(AMotorJoint(id))
    }

    /// Set a parameter of the motor's (only) axis.
    pub fn amotor_set_param(&mut self, j: AMotorJoint, param: JointParam, value: f64) {
        finite1(value, "amotor parameter");
        // SAFETY: live AMotor; valid parameter number for axis 0.
        unsafe { sys::dJointSetAMotorParam(self.joint_raw(j), param.raw(), value) }
    }

    /// Ask ODE to record the forces this joint applies at every step (see [`Self::joint_feedback`]).
    pub fn joint_enable_feedback(&mut self, j: impl Into<JointId>) {
        let j = j.into();
        let raw = self.joint_slot(j).raw;
        let slot = &mut self.joints[j.index as usize];
        if slot.feedback.is_null() {
            slot.feedback = Box::into_raw(Box::new(sys::dJointFeedback::default()));
            // SAFETY: live joint; the buffer is heap-allocated, owned by this World and freed
            // only after the world (and with it the joint) is destroyed in Drop.
            unsafe { sys::dJointSetFeedback(raw, slot.feedback) };
        }
    }

    /// Forces/torques the joint applied during the last step, if feedback is enabled.
    pub fn joint_feedback(&self, j: impl Into<JointId>) -> Option<JointFeedback> {
        let fb = self.joint_slot(j.into()).feedback;
        if fb.is_null() {
            return None;
        }
        // SAFETY: `fb` came from Box::into_raw and is alive until Drop; ODE writes it only
        // during `step`, which needs `&mut self`, so nothing writes while we read here.
        let fb = unsafe { ptr::read(fb) };
        let v = |a: [f64; 4]| [a[0], a[1], a[2]];
        Some(JointFeedback {
            force1: v(fb.f1),
            torque1: v(fb.t1),
            force2: v(fb.f2),
            torque2: v(fb.t2),
        })
    }

    // -- collision ----------------------------------------------------------------------------

    /// Run `dSpaceCollide` over the world's space. For every contact point (at most
    /// `max_contacts_per_pair` per geom pair; pairs of bodies already connected by a non-contact
    /// joint are skipped) `surface` is asked for the surface parameters; `Some` creates a
    /// contact joint in the world's contact group, `None` ignores the point.
    ///
    /// Contact joints live until [`Self::clear_contacts`]: the usual loop is collide → step →
    /// clear. A panic inside `surface` is caught in the C callback (unwinding through C would
    /// abort), ODE's collision pass is finished without further calls, and the panic is
    /// re-raised here.
    pub fn collide<F>(&mut self, max_contacts_per_pair: usize, mut surface: F) -> CollideStats
    where
        F: FnMut(&ContactPoint) -> Option<Surface>,
    {
        ensure_initialized().expect("ODE thread data");
        let max = max_contacts_per_pair.clamp(1, 256);
        if self.contact_buf.len() < max {
            self.contact_buf.resize(max, EMPTY_CONTACT_GEOM);
        }
        let mut ctx = NearCtx {
            world: self.world,
            group: self.contacts,
            serial: self.serial,
            buf: &mut self.contact_buf[..max],
            f: &mut surface,
            stats: CollideStats::default(),
            panic: None,
        };
        // SAFETY: live space; `ctx` outlives the call and is only accessed by `near_callback::<F>`
        // (the monomorphisation matching its type) while dSpaceCollide runs on this thread.
        unsafe {
            sys::dSpaceCollide(
                self.space,
                (&mut ctx as *mut NearCtx<'_, F>).cast::<c_void>(),
                Some(near_callback::<F>),
            )
        };
        if let Some(p) = ctx.panic.take() {
            panic::resume_unwind(p);
        }
        ctx.stats
    }

    /// Destroy all contact joints made by [`Self::collide`] (`dJointGroupEmpty`).
    pub fn clear_contacts(&mut self) {
        // SAFETY: live joint group.
        unsafe { sys::dJointGroupEmpty(self.contacts) }
    }
}

struct NearCtx<'a, F> {
    world: sys::dWorldID,
    group: sys::dJointGroupID,
    serial: u64,
    buf: &'a mut [sys::dContactGeom],
    f: &'a mut F,
    stats: CollideStats,
    panic: Option<Box<dyn Any + Send + 'static>>,
}

/// The `dNearCallback` given to `dSpaceCollide`. Never unwinds: the body runs under
/// `catch_unwind` and a panic is parked in the context for `World::collide` to re-raise.
unsafe extern "C" fn near_callback<F>(data: *mut c_void, o1: sys::dGeomID, o2: sys::dGeomID)
where
    F: FnMut(&ContactPoint) -> Option<Surface>,
{
    // SAFETY: `data` is the `&mut NearCtx<F>` that `World::collide` passed to dSpaceCollide,
    // alive and not otherwise borrowed for the duration of that call.
    let ctx = unsafe { &mut *data.cast::<NearCtx<'_, F>>() };
    if ctx.panic.is_some() {
        return;
    }
    let result = panic::catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: o1/o2 are live geoms of the space being collided (ODE guarantees it).
        unsafe { near_pair(ctx, o1, o2) }
    }));
    if let Err(p) = result {
        ctx.panic = Some(p);
    }
}

/// # Safety
/// `o1`, `o2` must be live geoms of `ctx`'s world's space, during `dSpaceCollide`.
unsafe fn near_pair<F>(ctx: &mut NearCtx<'_, F>, o1: sys::dGeomID, o2: sys::dGeomID)
where
    F: FnMut(&ContactPoint) -> Option<Surface>,
{
    // SAFETY (whole block): o1/o2 are live geoms (caller contract); bodies reached from them
    // are live bodies of the same world; `ctx.buf` has `ctx.buf.len()` writable dContactGeom
    // slots and we pass exactly that count with the element stride.
    unsafe {
        let b1 = sys::dGeomGetBody(o1);
        let b2 = sys::dGeomGetBody(o2);
        if !b1.is_null()
            && !b2.is_null()
            && sys::dAreConnectedExcluding(b1, b2, sys::dJointTypeContact) != 0
        {
            return;
        }
        let n = sys::dCollide(
            o1,
            o2,
            ctx.buf.len() as c_int,
            ctx.buf.as_mut_ptr(),
            std::mem::size_of::<sys::dContactGeom>() as c_int,
        );
        let n = usize::try_from(n).unwrap_or(0).min(ctx.buf.len());
        for i in 0..n {
            let cg = ctx.buf[i];
            let gid = |g: sys::dGeomID| GeomId {
                world: ctx.serial,
                index: untag(sys::dGeomGetData(g)).unwrap_or(u32::MAX),
            };
            let bid = |b: sys::dBodyID| {
                if b.is_null() {
                    None
                } else {
                    untag(sys::dBodyGetData(b)).map(|index| BodyId {
                        world: ctx.serial,
                        index,
                    })
                }
            };
            let gb1 = sys::dGeomGetBody(cg.g1);
            let gb2 = sys::dGeomGetBody(cg.g2);
            let point = ContactPoint {
                geom1: gid(cg.g1),
                geom2: gid(cg.g2),
                body1: bid(gb1),
                body2: bid(gb2),
                position: [cg.pos[0], cg.pos[1], cg.pos[2]],
                normal: [cg.normal[0], cg.normal[1], cg.normal[2]],
                depth: cg.depth,
            };
            let Some(surface) = (ctx.f)(&point) else {
                continue;
            };
            let contact = sys::dContact {
                surface: surface.raw(),
                geom: cg,
                fdir1: [0.0; 4],
            };
            let j = sys::dJointCreateContact(ctx.world, ctx.group, &contact);
            if j.is_null() {
                continue;
            }
            // A null body (the ground plane) attaches the contact to the static world.
            sys::dJointAttach(j, gb1, gb2);
            ctx.stats.contacts += 1;
            ctx.stats.max_depth = ctx.stats.max_depth.max(cg.depth);
        }
    }
}

/// # Safety
/// `p` must point to at least 3 readable dReals.
unsafe fn read3(p: *const f64) -> [f64; 3] {
    // SAFETY: caller contract.
    unsafe { [*p, *p.add(1), *p.add(2)] }
}

impl Drop for World {
    fn drop(&mut self) {
        let _ = ensure_initialized();
        // SAFETY: every handle below is owned solely by this World and destroyed exactly once,
        // in the order contact group → space (with its geoms; ODE's default cleanup mode) →
        // world (its bodies and non-group joints) → threading implementation (after the world
        // that uses it) → feedback buffers (after the joints that write them). Null members
        // come from a partially constructed World and are skipped.
        unsafe {
            if !self.contacts.is_null() {
                sys::dJointGroupEmpty(self.contacts);
                sys::dJointGroupDestroy(self.contacts);
            }
            if !self.space.is_null() {
                sys::dSpaceDestroy(self.space);
            }
            sys::dWorldDestroy(self.world);
            if !self.threading.is_null() {
                sys::dThreadingFreeImplementation(self.threading);
            }
            for slot in &mut self.joints {
                if !slot.feedback.is_null() {
                    drop(Box::from_raw(slot.feedback));
                    slot.feedback = ptr::null_mut();
                }
            }
        }
    }
}

impl fmt::Debug for World {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("World")
            .field("serial", &self.serial)
            .field("bodies", &self.bodies.len())
            .field("geoms", &self.geoms.len())
            .field("joints", &self.joints.len())
            .finish()
    }
}

#[cfg(test)]
mod tests;

//! Raw, hand-written FFI declarations for the Open Dynamics Engine (ODE) 0.16, double precision.
//!
//! This crate is the only place in the workspace that *declares* `unsafe` foreign functions. It
//! declares exactly the subset of ODE that the safe [`ode`](../ode/index.html) wrapper uses, with
//! `dReal = f64` (Debian's `libode-dev` is built with `dDOUBLE`; the safe crate checks
//! `dCheckConfiguration("ODE_double_precision")` at start-up).
//!
//! No bindgen/libclang at build time: the declarations below were written from
//! `/usr/include/ode/*.h` (0.16.2). The structs passed by value or by pointer
//! ([`dMass`], [`dContactGeom`], [`dSurfaceParameters`], [`dContact`], [`dJointFeedback`]) carry
//! compile-time layout assertions whose numbers were read off a C program compiled against the
//! headers; `tests/layout.rs` recompiles that C program (`tests/layout_c.c`) and compares every
//! size, offset and constant again, so a header change is caught by `cargo test`.
//!
//! ODE has no units of its own; the stack uses SI throughout (m, kg, s, rad, N, N·m), and the
//! function docs say so where an argument is a physical quantity.
//!
//! `build.rs` links `libode` through pkg-config (falls back to `-lode`, or `ODE_LIB_DIR`).
#![warn(missing_docs)]
#![allow(non_camel_case_types, non_snake_case, non_upper_case_globals)]

use std::mem::{offset_of, size_of};
use std::os::raw::{c_char, c_int, c_uint, c_ulong, c_void};

/// ODE's floating point type (double precision build).
pub type dReal = f64;
/// `dReal[4]`: three components plus one padding element.
pub type dVector3 = [dReal; 4];
/// `dReal[12]`: a 3×3 matrix stored row-major in rows of four (the fourth column is padding).
pub type dMatrix3 = [dReal; 12];

macro_rules! opaque {
    ($($(#[$m:meta])* $name:ident => $id:ident;)*) => {$(
        $(#[$m])*
        #[repr(C)]
        pub struct $name {
            _private: [u8; 0],
            _pin: core::marker::PhantomData<(*mut u8, core::marker::PhantomPinned)>,
        }
        #[doc = concat!("Pointer to [`", stringify!($name), "`].")]
        pub type $id = *mut $name;
    )*};
}

opaque! {
    /// Opaque ODE world.
    dxWorld => dWorldID;
    /// Opaque collision space.
    dxSpace => dSpaceID;
    /// Opaque rigid body.
    dxBody => dBodyID;
    /// Opaque collision geometry.
    dxGeom => dGeomID;
    /// Opaque joint.
    dxJoint => dJointID;
    /// Opaque joint group.
    dxJointGroup => dJointGroupID;
    /// Opaque threading implementation.
    dxThreadingImplementation => dThreadingImplementationID;
    /// Opaque table of threading functions (`dThreadingFunctionsInfo`).
    dxThreadingFunctionsInfo => dThreadingFunctionsInfoPtr;
}

/// `struct dMass` (mass.h).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct dMass {
    /// Total mass.
    pub mass: dReal,
    /// Centre of gravity in body frame.
    pub c: dVector3,
    /// Inertia tensor about the centre of gravity, body frame, row-major in rows of four.
    pub I: dMatrix3,
}

/// `struct dContactGeom` (contact.h).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct dContactGeom {
    /// Contact position.
    pub pos: dVector3,
    /// Normal, pointing into body 1.
    pub normal: dVector3,
    /// Penetration depth (≥ 0).
    pub depth: dReal,
    /// First colliding geom.
    pub g1: dGeomID,
    /// Second colliding geom.
    pub g2: dGeomID,
    /// Sub-geometry index on g1 (trimeshes).
    pub side1: c_int,
    /// Sub-geometry index on g2.
    pub side2: c_int,
}

/// `struct dSurfaceParameters` (contact.h).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct dSurfaceParameters {
    /// Bit set of `dContact*` flags.
    pub mode: c_int,
    /// Coulomb friction coefficient (`dInfinity` allowed).
    pub mu: dReal,
    /// Friction in direction 2 (with `dContactMu2`).
    pub mu2: dReal,
    /// Rolling friction.
    pub rho: dReal,
    /// Rolling friction, direction 2.
    pub rho2: dReal,
    /// Spinning friction.
    pub rhoN: dReal,
    /// Restitution in [0, 1] (with `dContactBounce`).
    pub bounce: dReal,
    /// Minimum incoming velocity for a bounce.
    pub bounce_vel: dReal,
    /// Contact normal ERP (with `dContactSoftERP`).
    pub soft_erp: dReal,
    /// Contact normal CFM (with `dContactSoftCFM`).
    pub soft_cfm: dReal,
    /// Surface velocity, direction 1.
    pub motion1: dReal,
    /// Surface velocity, direction 2.
    pub motion2: dReal,
    /// Surface velocity, normal.
    pub motionN: dReal,
    /// Force-dependent slip, direction 1.
    pub slip1: dReal,
    /// Force-dependent slip, direction 2.
    pub slip2: dReal,
}

/// `struct dContact` (contact.h), passed to [`dJointCreateContact`].
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct dContact {
    /// Surface parameters.
    pub surface: dSurfaceParameters,
    /// Geometry of the contact.
    pub geom: dContactGeom,
    /// First friction direction (with `dContactFDir1`).
    pub fdir1: dVector3,
}

/// `struct dJointFeedback` (common.h): forces/torques a joint applied in the last step.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct dJointFeedback {
    /// Force applied to body 1.
    pub f1: dVector3,
    /// Torque applied to body 1 (about its centre of mass).
    pub t1: dVector3,
    /// Force applied to body 2.
    pub f2: dVector3,
    /// Torque applied to body 2.
    pub t2: dVector3,
}

// Layout checks against the C headers (numbers printed by tests/layout_c.c, gcc 12, x86_64/LP64).
const _: () = assert!(size_of::<dReal>() == 8);
const _: () = assert!(size_of::<dMass>() == 136);
const _: () = assert!(offset_of!(dMass, mass) == 0);
const _: () = assert!(offset_of!(dMass, c) == 8);
const _: () = assert!(offset_of!(dMass, I) == 40);
const _: () = assert!(size_of::<dContactGeom>() == 96);
const _: () = assert!(offset_of!(dContactGeom, pos) == 0);
const _: () = assert!(offset_of!(dContactGeom, normal) == 32);
const _: () = assert!(offset_of!(dContactGeom, depth) == 64);
const _: () = assert!(offset_of!(dContactGeom, g1) == 72);
const _: () = assert!(offset_of!(dContactGeom, g2) == 80);
const _: () = assert!(offset_of!(dContactGeom, side1) == 88);
const _: () = assert!(offset_of!(dContactGeom, side2) == 92);
const _: () = assert!(size_of::<dSurfaceParameters>() == 120);
const _: () = assert!(offset_of!(dSurfaceParameters, mode) == 0);
const _: () = assert!(offset_of!(dSurfaceParameters, mu) == 8);
const _: () = assert!(offset_of!(dSurfaceParameters, mu2) == 16);
const _: () = assert!(offset_of!(dSurfaceParameters, bounce) == 48);
const _: () = assert!(offset_of!(dSurfaceParameters, bounce_vel) == 56);
const _: () = assert!(offset_of!(dSurfaceParameters, soft_erp) == 64);
const _: () = assert!(offset_of!(dSurfaceParameters, soft_cfm) == 72);
const _: () = assert!(offset_of!(dSurfaceParameters, slip2) == 112);
const _: () = assert!(size_of::<dContact>() == 248);
const _: () = assert!(offset_of!(dContact, surface) == 0);
const _: () = assert!(offset_of!(dContact, geom) == 120);
const _: () = assert!(offset_of!(dContact, fdir1) == 216);
const _: () = assert!(size_of::<dJointFeedback>() == 128);
const _: () = assert!(offset_of!(dJointFeedback, f1) == 0);
const _: () = assert!(offset_of!(dJointFeedback, t1) == 32);
const _: () = assert!(offset_of!(dJointFeedback, f2) == 64);
const _: () = assert!(offset_of!(dJointFeedback, t2) == 96);

// dContact* surface mode flags (contact.h).
/// Use `mu2` for friction direction 2.
pub const dContactMu2: c_int = 0x001;
/// Use `fdir1` as friction direction 1.
pub const dContactFDir1: c_int = 0x002;
/// Restitution (`bounce`, `bounce_vel`).
pub const dContactBounce: c_int = 0x004;
/// Use `soft_erp` for the contact normal.
pub const dContactSoftERP: c_int = 0x008;
/// Use `soft_cfm` for the contact normal.
pub const dContactSoftCFM: c_int = 0x010;
/// Friction pyramid approximation in both directions (`dContactApprox1_1 | _2 | _N`).
pub const dContactApprox1: c_int = 0x7000;

// Joint parameters (common.h, first axis).
/// Low stop angle.
pub const dParamLoStop: c_int = 0;
/// High stop angle.
pub const dParamHiStop: c_int = 1;
/// Motor target velocity.
pub const dParamVel: c_int = 2;
/// Maximum motor force/torque (0 disables the motor).
pub const dParamFMax: c_int = 5;
/// Fudge factor.
pub const dParamFudgeFactor: c_int = 6;
/// Stop bounciness.
pub const dParamBounce: c_int = 7;
/// Constraint force mixing when not at a stop.
pub const dParamCFM: c_int = 8;
/// ERP used by the stops.
pub const dParamStopERP: c_int = 9;
/// CFM used by the stops.
pub const dParamStopCFM: c_int = 10;

/// `dJointTypeContact` (for [`dAreConnectedExcluding`]).
pub const dJointTypeContact: c_int = 4;
/// AMotor mode in which the user sets axes and reads nothing back.
pub const dAMotorUser: c_int = 0;
/// `dAllocateMaskAll` for [`dAllocateODEDataForThread`].
pub const dAllocateMaskAll: c_uint = !0;
/// AMotor axis given in the global frame (`rel` argument of [`dJointSetAMotorAxis`]).
pub const dAMotorRelGlobal: c_int = 0;

/// `dNearCallback` (collision_space.h). ODE calls it with a null-able `data` pointer and two
/// geoms whose bounding boxes overlap.
pub type dNearCallback = unsafe extern "C" fn(data: *mut c_void, o1: dGeomID, o2: dGeomID);

unsafe extern "C" {
    // odeinit.h
    /// Initialise ODE (`uiInitFlags`: `dInitFlag*` bits, 0 for the defaults); non-zero on success.
    pub fn dInitODE2(uiInitFlags: c_uint) -> c_int;
    /// Release ODE's global data; the last call of a process that used [`dInitODE2`].
    pub fn dCloseODE();
    /// Allocate the calling thread's ODE data (`uiAllocateFlags`: e.g. [`dAllocateMaskAll`]); non-zero on success.
    pub fn dAllocateODEDataForThread(uiAllocateFlags: c_uint) -> c_int;
    /// Free the calling thread's ODE data.
    pub fn dCleanupODEAllDataForThread();
    /// Whether ODE was built with the configuration `token` (NUL-terminated, e.g. `ODE_double_precision`); 1 if so.
    pub fn dCheckConfiguration(token: *const c_char) -> c_int;

    // misc.h
    /// Seed ODE's internal random generator (used by `dWorldQuickStep`'s constraint order).
    pub fn dRandSetSeed(s: c_ulong);
    /// The current seed of ODE's internal random generator.
    pub fn dRandGetSeed() -> c_ulong;

    // objects.h: world
    /// Create an empty world (gravity zero, ODE's default ERP and CFM).
    pub fn dWorldCreate() -> dWorldID;
    /// Destroy a world and every body and joint in it (not those in joint groups).
    pub fn dWorldDestroy(world: dWorldID);
    /// Set the world's gravity vector, m/s².
    pub fn dWorldSetGravity(w: dWorldID, x: dReal, y: dReal, z: dReal);
    /// Write the world's gravity vector (m/s²) into `gravity` (a [`dVector3`]).
    pub fn dWorldGetGravity(w: dWorldID, gravity: *mut dReal);
    /// Set the world's global error reduction parameter (0..1, dimensionless).
    pub fn dWorldSetERP(w: dWorldID, erp: dReal);
    /// The world's global error reduction parameter.
    pub fn dWorldGetERP(w: dWorldID) -> dReal;
    /// Set the world's global constraint force mixing (≥ 0).
    pub fn dWorldSetCFM(w: dWorldID, cfm: dReal);
    /// The world's global constraint force mixing.
    pub fn dWorldGetCFM(w: dWorldID) -> dReal;
    /// Advance the world by `stepsize` s with the big-matrix (reproducible) stepper; non-zero on success.
    pub fn dWorldStep(w: dWorldID, stepsize: dReal) -> c_int;
    /// Advance the world by `stepsize` s with the iterative QuickStep stepper; non-zero on success.
    pub fn dWorldQuickStep(w: dWorldID, stepsize: dReal) -> c_int;
    /// Set the number of QuickStep iterations per step.
    pub fn dWorldSetQuickStepNumIterations(w: dWorldID, num: c_int);
    /// Give the world's stepper a threading implementation (`functions_info` from [`dThreadingImplementationGetFunctions`]).
    pub fn dWorldSetStepThreadingImplementation(
        w: dWorldID,
        functions_info: *const dxThreadingFunctionsInfo,
        threading_impl: dThreadingImplementationID,
    );

    // threading_impl.h
    /// Allocate a threading implementation that runs everything on the calling thread.
    pub fn dThreadingAllocateSelfThreadedImplementation() -> dThreadingImplementationID;
    /// The function table of a threading implementation, for [`dWorldSetStepThreadingImplementation`].
    pub fn dThreadingImplementationGetFunctions(
        impl_: dThreadingImplementationID,
    ) -> *const dxThreadingFunctionsInfo;
    /// Stop a threading implementation's processing (before freeing it).
    pub fn dThreadingImplementationShutdownProcessing(impl_: dThreadingImplementationID);
    /// Free a threading implementation no world uses any more.
    pub fn dThreadingFreeImplementation(impl_: dThreadingImplementationID);

    // objects.h: bodies
    /// Create a body in world `w` (at the origin, at rest, unit mass).
    pub fn dBodyCreate(w: dWorldID) -> dBodyID;
    /// Destroy a body; joints attached to it are detached, not destroyed.
    pub fn dBodyDestroy(b: dBodyID);
    /// Attach a user data pointer to a body.
    pub fn dBodySetData(b: dBodyID, data: *mut c_void);
    /// The user data pointer of a body.
    pub fn dBodyGetData(b: dBodyID) -> *mut c_void;
    /// Set the position of a body's centre of mass, world frame, m.
    pub fn dBodySetPosition(b: dBodyID, x: dReal, y: dReal, z: dReal);
    /// Set a body's orientation from a [`dMatrix3`] (`R`, row-major in rows of four).
    pub fn dBodySetRotation(b: dBodyID, R: *const dReal);
    /// Set a body's linear velocity, world frame, m/s.
    pub fn dBodySetLinearVel(b: dBodyID, x: dReal, y: dReal, z: dReal);
    /// Set a body's angular velocity, world frame, rad/s.
    pub fn dBodySetAngularVel(b: dBodyID, x: dReal, y: dReal, z: dReal);
    /// A body's position (a [`dVector3`], world frame, m), valid until the body changes.
    pub fn dBodyGetPosition(b: dBodyID) -> *const dReal;
    /// A body's orientation (a [`dMatrix3`]), valid until the body changes.
    pub fn dBodyGetRotation(b: dBodyID) -> *const dReal;
    /// A body's linear velocity (a [`dVector3`], world frame, m/s).
    pub fn dBodyGetLinearVel(b: dBodyID) -> *const dReal;
    /// A body's angular velocity (a [`dVector3`], world frame, rad/s).
    pub fn dBodyGetAngularVel(b: dBodyID) -> *const dReal;
    /// Set a body's mass parameters (copied from `mass`).
    pub fn dBodySetMass(b: dBodyID, mass: *const dMass);
    /// Copy a body's mass parameters into `mass`.
    pub fn dBodyGetMass(b: dBodyID, mass: *mut dMass);
    /// Add a force at the centre of mass for the next step, world frame, N.
    pub fn dBodyAddForce(b: dBodyID, fx: dReal, fy: dReal, fz: dReal);
    /// Add a torque for the next step, world frame, N·m.
    pub fn dBodyAddTorque(b: dBodyID, fx: dReal, fy: dReal, fz: dReal);
    /// 1 if bodies `b1` and `b2` are connected by a joint not of type `joint_type`.
    pub fn dAreConnectedExcluding(b1: dBodyID, b2: dBodyID, joint_type: c_int) -> c_int;

    // mass.h
    /// 1 if the mass parameters are physically valid (positive mass, positive-definite inertia).
    pub fn dMassCheck(m: *const dMass) -> c_int;
    /// Set all mass parameters to zero.
    pub fn dMassSetZero(m: *mut dMass);
    /// Mass parameters of a solid sphere of `total_mass` kg and `radius` m.
    pub fn dMassSetSphereTotal(m: *mut dMass, total_mass: dReal, radius: dReal);
    /// Mass parameters of a solid box of `total_mass` kg with side lengths `lx`, `ly`, `lz` m.
    pub fn dMassSetBoxTotal(m: *mut dMass, total_mass: dReal, lx: dReal, ly: dReal, lz: dReal);
    /// Mass parameters of a solid capsule of `total_mass` kg along axis `direction` (1 = x, 2 = y, 3 = z), `radius` and cylinder `length` m.
    pub fn dMassSetCapsuleTotal(
        m: *mut dMass,
        total_mass: dReal,
        direction: c_int,
        radius: dReal,
        length: dReal,
    );
    /// Set mass parameters directly: `the_mass` kg, centre of mass (`cgx`, `cgy`, `cgz`) m in the
    /// body frame, and the inertia tensor's entries `i11`…`i23` kg·m² about that centre.
    pub fn dMassSetParameters(
        m: *mut dMass,
        the_mass: dReal,
        cgx: dReal,
        cgy: dReal,
        cgz: dReal,
        i11: dReal,
        i22: dReal,
        i33: dReal,
        i12: dReal,
        i13: dReal,
        i23: dReal,
    );
    /// Move the mass's centre by (`x`, `y`, `z`) m, adjusting the inertia.
    pub fn dMassTranslate(m: *mut dMass, x: dReal, y: dReal, z: dReal);
    /// Add mass `b` to mass `a` (in place).
    pub fn dMassAdd(a: *mut dMass, b: *const dMass);

    // objects.h: joints
    /// Create a ball-and-socket joint in `w` (in `group`, or none if null).
    pub fn dJointCreateBall(w: dWorldID, group: dJointGroupID) -> dJointID;
    /// Create a hinge joint in `w` (in `group`, or none if null).
    pub fn dJointCreateHinge(w: dWorldID, group: dJointGroupID) -> dJointID;
    /// Create a fixed joint in `w` (in `group`, or none if null).
    pub fn dJointCreateFixed(w: dWorldID, group: dJointGroupID) -> dJointID;
    /// Create an angular motor joint in `w` (in `group`, or none if null).
    pub fn dJointCreateAMotor(w: dWorldID, group: dJointGroupID) -> dJointID;
    /// Create a contact joint from `c` (copied) in `w`, normally in a per-step `group`.
    pub fn dJointCreateContact(w: dWorldID, group: dJointGroupID, c: *const dContact) -> dJointID;
    /// Destroy a joint (detaching it first).
    pub fn dJointDestroy(j: dJointID);
    /// Attach a joint to two bodies (a null body means the static environment).
    pub fn dJointAttach(j: dJointID, body1: dBodyID, body2: dBodyID);
    /// Body `index` (0 or 1) of a joint; null for the environment.
    pub fn dJointGetBody(j: dJointID, index: c_int) -> dBodyID;
    /// Have the joint write its forces and torques into `fb` at each step (null to stop).
    pub fn dJointSetFeedback(j: dJointID, fb: *mut dJointFeedback);
    /// The feedback buffer set by [`dJointSetFeedback`], or null.
    pub fn dJointGetFeedback(j: dJointID) -> *mut dJointFeedback;
    /// Set a ball joint's anchor, world frame, m.
    pub fn dJointSetBallAnchor(j: dJointID, x: dReal, y: dReal, z: dReal);
    /// Write a ball joint's anchor (on body 1, world frame, m) into `result` (a [`dVector3`]).
    pub fn dJointGetBallAnchor(j: dJointID, result: *mut dReal);
    /// Set a hinge's anchor, world frame, m.
    pub fn dJointSetHingeAnchor(j: dJointID, x: dReal, y: dReal, z: dReal);
    /// Set a hinge's axis, world frame (normalised by ODE).
    pub fn dJointSetHingeAxis(j: dJointID, x: dReal, y: dReal, z: dReal);
    /// Write a hinge's anchor (on body 1, world frame, m) into `result` (a [`dVector3`]).
    pub fn dJointGetHingeAnchor(j: dJointID, result: *mut dReal);
    /// Write a hinge's axis (world frame) into `result` (a [`dVector3`]).
    pub fn dJointGetHingeAxis(j: dJointID, result: *mut dReal);
    /// A hinge's angle, rad (zero where it was attached).
    pub fn dJointGetHingeAngle(j: dJointID) -> dReal;
    /// A hinge's angle rate, rad/s.
    pub fn dJointGetHingeAngleRate(j: dJointID) -> dReal;
    /// Set hinge parameter `parameter` (a `dParam*` constant) to `value`.
    pub fn dJointSetHingeParam(j: dJointID, parameter: c_int, value: dReal);
    /// Hinge parameter `parameter` (a `dParam*` constant).
    pub fn dJointGetHingeParam(j: dJointID, parameter: c_int) -> dReal;
    /// Add a torque about a hinge's axis for the next step, N·m (equal and opposite on the bodies).
    pub fn dJointAddHingeTorque(j: dJointID, torque: dReal);
    /// Fix a fixed joint at the bodies' current relative position and orientation.
    pub fn dJointSetFixed(j: dJointID);
    /// Set an angular motor's mode (e.g. [`dAMotorUser`]).
    pub fn dJointSetAMotorMode(j: dJointID, mode: c_int);
    /// Set how many axes (0..=3) an angular motor controls.
    pub fn dJointSetAMotorNumAxes(j: dJointID, num: c_int);
    /// Set angular motor axis `anum` to (`x`, `y`, `z`), relative to frame `rel` (e.g. [`dAMotorRelGlobal`]).
    pub fn dJointSetAMotorAxis(j: dJointID, anum: c_int, rel: c_int, x: dReal, y: dReal, z: dReal);
    /// Set angular motor parameter `parameter` (a `dParam*` constant, offset per axis) to `value`.
    pub fn dJointSetAMotorParam(j: dJointID, parameter: c_int, value: dReal);
    /// Add torques about an angular motor's axes for the next step, N·m.
    pub fn dJointAddAMotorTorques(j: dJointID, torque1: dReal, torque2: dReal, torque3: dReal);

    // objects.h: joint groups
    /// Create a joint group (`max_size` is ignored by ODE ≥ 0.6; pass 0).
    pub fn dJointGroupCreate(max_size: c_int) -> dJointGroupID;
    /// Destroy a joint group and every joint in it.
    pub fn dJointGroupDestroy(g: dJointGroupID);
    /// Destroy every joint in a group, keeping the group (per-step contacts).
    pub fn dJointGroupEmpty(g: dJointGroupID);

    // collision_space.h / collision.h
    /// Create a simple (all-pairs) collision space inside `space` (or top-level if null).
    pub fn dSimpleSpaceCreate(space: dSpaceID) -> dSpaceID;
    /// Create a multi-resolution hash collision space inside `space` (or top-level if null).
    pub fn dHashSpaceCreate(space: dSpaceID) -> dSpaceID;
    /// Destroy a space (and, by default, the geoms in it).
    pub fn dSpaceDestroy(space: dSpaceID);
    /// Call `callback` with `data` for every pair of geoms in `space` whose bounding boxes overlap.
    pub fn dSpaceCollide(space: dSpaceID, data: *mut c_void, callback: Option<dNearCallback>);
    /// Collide two geoms: write at most `flags & 0xffff` contacts, `skip` bytes apart, into `contact`; the number written.
    pub fn dCollide(
        o1: dGeomID,
        o2: dGeomID,
        flags: c_int,
        contact: *mut dContactGeom,
        skip: c_int,
    ) -> c_int;
    /// Create a plane `a·x + b·y + c·z = d` (normal (a, b, c), m) in `space`.
    pub fn dCreatePlane(space: dSpaceID, a: dReal, b: dReal, c: dReal, d: dReal) -> dGeomID;
    /// Create a sphere of `radius` m in `space`.
    pub fn dCreateSphere(space: dSpaceID, radius: dReal) -> dGeomID;
    /// Create a box with side lengths `lx`, `ly`, `lz` m in `space`.
    pub fn dCreateBox(space: dSpaceID, lx: dReal, ly: dReal, lz: dReal) -> dGeomID;
    /// Create a capsule of `radius` and cylinder `length` m along its local z in `space`.
    pub fn dCreateCapsule(space: dSpaceID, radius: dReal, length: dReal) -> dGeomID;
    /// Destroy a geom (removing it from its space).
    pub fn dGeomDestroy(geom: dGeomID);
    /// Attach a geom to a body (null: a static geom).
    pub fn dGeomSetBody(geom: dGeomID, body: dBodyID);
    /// The body of a geom, or null.
    pub fn dGeomGetBody(geom: dGeomID) -> dBodyID;
    /// Place a geom at (`x`, `y`, `z`) m from its body's origin, in the body frame.
    pub fn dGeomSetOffsetPosition(geom: dGeomID, x: dReal, y: dReal, z: dReal);
    /// Attach a user data pointer to a geom.
    pub fn dGeomSetData(geom: dGeomID, data: *mut c_void);
    /// The user data pointer of a geom.
    pub fn dGeomGetData(geom: dGeomID) -> *mut c_void;
}

/// The Rust-side view of every size/offset/constant that `tests/layout_c.c` prints, in the same
/// line format, so the test can diff them. Kept here (not in the test) so it sits next to the
/// declarations it describes.
pub fn rust_layout_report() -> String {
    let mut s = String::new();
    let mut line = |l: String| {
        s.push_str(&l);
        s.push('\n');
    };
    macro_rules! sz {
        ($t:ident) => {
            line(format!("size {} {}", stringify!($t), size_of::<$t>()))
        };
    }
    macro_rules! of {
        ($t:ident, $f:ident) => {
            line(format!(
                "offset {}.{} {}",
                stringify!($t),
                stringify!($f),
                offset_of!($t, $f)
            ))
        };
    }
    macro_rules! cst {
        ($c:ident) => {
            line(format!("const {} {}", stringify!($c), $c))
        };
    }
    line(format!("dreal {}", size_of::<dReal>()));
    sz!(dMass);
    of!(dMass, mass);
    of!(dMass, c);
    of!(dMass, I);
    sz!(dContactGeom);
    of!(dContactGeom, pos);
    of!(dContactGeom, normal);
    of!(dContactGeom, depth);
    of!(dContactGeom, g1);
    of!(dContactGeom, g2);
    of!(dContactGeom, side1);
    of!(dContactGeom, side2);
    sz!(dSurfaceParameters);
    of!(dSurfaceParameters, mode);
    of!(dSurfaceParameters, mu);
    of!(dSurfaceParameters, mu2);
    of!(dSurfaceParameters, rho);
    of!(dSurfaceParameters, rho2);
    of!(dSurfaceParameters, rhoN);
    of!(dSurfaceParameters, bounce);
    of!(dSurfaceParameters, bounce_vel);
    of!(dSurfaceParameters, soft_erp);
    of!(dSurfaceParameters, soft_cfm);
    of!(dSurfaceParameters, motion1);
    of!(dSurfaceParameters, motion2);
    of!(dSurfaceParameters, motionN);
    of!(dSurfaceParameters, slip1);
    of!(dSurfaceParameters, slip2);
    sz!(dContact);
    of!(dContact, surface);
    of!(dContact, geom);
    of!(dContact, fdir1);
    sz!(dJointFeedback);
    of!(dJointFeedback, f1);
    of!(dJointFeedback, t1);
    of!(dJointFeedback, f2);
    of!(dJointFeedback, t2);
    cst!(dContactMu2);
    cst!(dContactBounce);
    cst!(dContactSoftERP);
    cst!(dContactSoftCFM);
    cst!(dContactApprox1);
    cst!(dParamLoStop);
    cst!(dParamHiStop);
    cst!(dParamVel);
    cst!(dParamFMax);
    cst!(dParamCFM);
    cst!(dJointTypeContact);
    cst!(dAMotorUser);
    s
}

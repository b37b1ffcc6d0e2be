//! The 3D scene of the bodies as a `foxglove.SceneUpdate`, built from the scenario's geometry
//! and the joint angle θ (pure: no DDS, no server).
//!
//! World frame `world`: z up, the joint axis is +y, θ is the right-hand rotation about +y, so a
//! body at angle θ from vertical sits along `(sin θ, 0, cos θ)` from its joint.
//!
//! * Ankle: a sphere of radius `radius_m` whose centre is `length_m` from the anchor, the anchor
//!   `anchor_height_m` above the ground, and a thin rod from the anchor to the sphere centre.
//! * Falling body: the main body (a box, drawn upright at the origin: its own attitude is not in
//!   the joint state) and the leg (a rod of `leg_radius_m`) hinged at the box centre, at θ from
//!   the box's vertical axis, pointing down (θ = 0: hanging straight below).

use foxglove::messages::{
    Color, CubePrimitive, CylinderPrimitive, Duration, Pose, Quaternion, SceneEntity, SceneUpdate,
    SpherePrimitive, Timestamp, Vector3,
};
use sim_core::{AnkleConfig, FallingBodyConfig};

/// The frame every entity is drawn in.
pub const FRAME_ID: &str = "world";
/// Diameter of the ankle's rod, as a fraction of the sphere's diameter (only for looks).
const ROD_DIAMETER_FRACTION: f64 = 0.25;

/// The geometry the scene is drawn from (lengths in metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Geometry {
    /// Inverted pendulum: a sphere on a massless rod above a ground plane.
    Ankle {
        /// Sphere radius (m).
        radius_m: f64,
        /// Anchor to sphere centre (m).
        length_m: f64,
        /// Anchor height above the ground (m).
        anchor_height_m: f64,
    },
    /// A box and a leg joined at the hip, no gravity.
    FallingBody {
        /// Box sides x, y, z (m).
        body_size_m: [f64; 3],
        /// Leg length including its rounded ends (m).
        leg_length_m: f64,
        /// Leg radius (m).
        leg_radius_m: f64,
    },
}

impl Geometry {
    /// The ankle with the sim's defaults, `length_m` overridden when given.
    pub fn ankle(length_m: Option<f64>) -> Geometry {
        let d = AnkleConfig::default();
        Geometry::Ankle {
            radius_m: d.radius_m,
            length_m: length_m
                .filter(|l| l.is_finite() && *l > 0.0)
                .unwrap_or(d.length_m),
            anchor_height_m: d.anchor_height_m,
        }
    }

    /// The falling body with the sim's defaults (its geometry is not a sim parameter).
    pub fn falling_body() -> Geometry {
        let d = FallingBodyConfig::default();
        Geometry::FallingBody {
            body_size_m: d.body_size_m,
            leg_length_m: d.leg_length_m,
            leg_radius_m: d.leg_radius_m,
        }
    }

    /// The geometry for a scenario name as the sim's `scenario` parameter spells it.
    pub fn for_scenario(scenario: &str, length_m: Option<f64>) -> Option<Geometry> {
        match scenario {
            "ankle" => Some(Geometry::ankle(length_m)),
            "falling_body" => Some(Geometry::falling_body()),
            _ => None,
        }
    }
}

/// A stamp from nanoseconds (negative and out-of-range clamp: the stamp only orders frames).
pub fn timestamp(ns: i64) -> Timestamp {
    let ns = ns.clamp(0, i64::from(u32::MAX) * 1_000_000_000);
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn v3(x: f64, y: f64, z: f64) -> Vector3 {
    Vector3 { x, y, z }
}

/// The rotation by `angle_rad` about +y.
fn about_y(angle_rad: f64) -> Quaternion {
    let h = 0.5 * angle_rad;
    Quaternion {
        x: 0.0,
        y: h.sin(),
        z: 0.0,
        w: h.cos(),
    }
}

fn pose(position: Vector3, orientation: Quaternion) -> Option<Pose> {
    Some(Pose {
        position: Some(position),
        orientation: Some(orientation),
    })
}

fn color(r: f64, g: f64, b: f64) -> Option<Color> {
    Some(Color { r, g, b, a: 1.0 })
}

/// A rod (cylinder, whose axis is its local z) from `from` along the direction at `angle_rad`
/// from +z about +y, `length_m` long.
fn rod(from: [f64; 3], angle_rad: f64, length_m: f64, diameter_m: f64) -> CylinderPrimitive {
    let (s, c) = angle_rad.sin_cos();
    let mid = v3(
        from[0] + 0.5 * length_m * s,
        from[1],
        from[2] + 0.5 * length_m * c,
    );
    CylinderPrimitive {
        pose: pose(mid, about_y(angle_rad)),
        size: Some(v3(diameter_m, diameter_m, length_m)),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: color(0.55, 0.57, 0.6),
    }
}

/// The scene at joint angle `theta_rad`, stamped `stamp_ns`. A non-finite angle draws nothing
/// (an empty update) rather than NaN poses.
pub fn scene_update(geometry: &Geometry, theta_rad: f64, stamp_ns: i64) -> SceneUpdate {
    if !theta_rad.is_finite() {
        return SceneUpdate::default();
    }
    let mut entity = SceneEntity {
        timestamp: Some(timestamp(stamp_ns)),
        frame_id: FRAME_ID.into(),
        // Zero: until replaced (JSON clients read the field, so it is never left out).
        lifetime: Some(Duration::new(0, 0)),
        ..SceneEntity::default()
    };
    match *geometry {
        Geometry::Ankle {
            radius_m,
            length_m,
            anchor_height_m,
        } => {
            entity.id = "ankle".into();
            let anchor = [0.0, 0.0, anchor_height_m];
            let (s, c) = theta_rad.sin_cos();
            let centre = v3(length_m * s, 0.0, anchor_height_m + length_m * c);
            let d = 2.0 * radius_m;
            entity.spheres.push(SpherePrimitive {
                pose: pose(centre, about_y(theta_rad)),
                size: Some(v3(d, d, d)),
                color: color(0.85, 0.33, 0.1),
            });
            entity
                .cylinders
                .push(rod(anchor, theta_rad, length_m, d * ROD_DIAMETER_FRACTION));
            // The anchor block on the ground, so the pivot is visible.
            entity.cubes.push(CubePrimitive {
                pose: pose(v3(0.0, 0.0, 0.5 * anchor_height_m), about_y(0.0)),
                size: Some(v3(d, d, anchor_height_m.max(0.01))),
                color: color(0.3, 0.3, 0.35),
            });
        }
        Geometry::FallingBody {
            body_size_m,
            leg_length_m,
            leg_radius_m,
        } => {
            entity.id = "falling_body".into();
            entity.cubes.push(CubePrimitive {
                pose: pose(v3(0.0, 0.0, 0.0), about_y(0.0)),
                size: Some(v3(body_size_m[0], body_size_m[1], body_size_m[2])),
                color: color(0.3, 0.45, 0.7),
            });
            // θ = 0 hangs straight down: the leg points along −z rotated by θ.
            let mut leg = rod(
                [0.0, 0.0, 0.0],
                theta_rad + std::f64::consts::PI,
                leg_length_m,
                2.0 * leg_radius_m,
            );
            leg.color = color(0.85, 0.33, 0.1);
            entity.cylinders.push(leg);
        }
    }
    SceneUpdate {
        deletions: vec![],
        entities: vec![entity],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn position(p: &Option<Pose>) -> Vector3 {
        p.as_ref().and_then(|p| p.position).expect("pose")
    }

    #[test]
    fn ankle_sphere_follows_theta_and_rod_spans_anchor_to_centre() {
        let g = Geometry::ankle(Some(2.0));
        let Geometry::Ankle {
            radius_m,
            anchor_height_m,
            ..
        } = g
        else {
            unreachable!()
        };
        for theta in [0.0, 0.3, -1.2, std::f64::consts::FRAC_PI_2] {
            let u = scene_update(&g, theta, 1_500_000_000);
            let e = &u.entities[0];
            assert_eq!(e.frame_id, FRAME_ID);
            assert_eq!(e.timestamp, Some(Timestamp::new(1, 500_000_000)));
            let c = position(&e.spheres[0].pose);
            assert!((c.x - 2.0 * theta.sin()).abs() < 1e-12);
            assert!((c.z - (anchor_height_m + 2.0 * theta.cos())).abs() < 1e-12);
            assert_eq!(e.spheres[0].size.unwrap().x, 2.0 * radius_m);
            // The rod's midpoint is halfway between anchor and centre, its length l, and its
            // orientation turns local +z onto the anchor→centre direction.
            let rod = &e.cylinders[0];
            let m = position(&rod.pose);
            assert!((m.x - 0.5 * c.x).abs() < 1e-12);
            assert!((m.z - 0.5 * (anchor_height_m + c.z)).abs() < 1e-12);
            assert_eq!(rod.size.unwrap().z, 2.0);
            let q = rod.pose.unwrap().orientation.unwrap();
            // R(q)·ẑ for a rotation about y: (2·(xz + wy), 2·(yz − wx), 1 − 2·(x² + y²)).
            let dir_x = 2.0 * (q.x * q.z + q.w * q.y);
            let dir_z = 1.0 - 2.0 * (q.x * q.x + q.y * q.y);
            assert!((dir_x - theta.sin()).abs() < 1e-12 && (dir_z - theta.cos()).abs() < 1e-12);
        }
    }

    #[test]
    fn falling_body_leg_hangs_down_at_zero_and_swings_with_theta() {
        let g = Geometry::falling_body();
        let u = scene_update(&g, 0.0, 0);
        let e = &u.entities[0];
        assert_eq!(e.cubes.len(), 1);
        let m = position(&e.cylinders[0].pose);
        assert!(m.x.abs() < 1e-12 && m.z < 0.0);
        let m = position(&scene_update(&g, 0.5, 0).entities[0].cylinders[0].pose);
        // Rotating the downward leg by +θ about +y moves its end towards −x.
        assert!(m.x < 0.0, "{m:?}");
    }

    #[test]
    fn bad_inputs_give_safe_scenes() {
        assert!(scene_update(&Geometry::ankle(None), f64::NAN, 0)
            .entities
            .is_empty());
        assert_eq!(Geometry::ankle(Some(-1.0)), Geometry::ankle(None));
        assert_eq!(Geometry::ankle(Some(f64::NAN)), Geometry::ankle(None));
        assert!(Geometry::for_scenario("nope", None).is_none());
        assert_eq!(timestamp(-5), Timestamp::new(0, 0));
    }
}

//! Energy and momentum of the multibody system, computed body by body from the link
//! kinematics — independently of the mass matrix — so that they can check it.

use nalgebra::Vector3;

use super::{ArmTransforms, GenVec, State, arm_transforms, rnea::body_velocities};
use crate::model::Model;
use crate::spatial::Inertia;

fn bodies(model: &Model, payload_kg: f64) -> [Inertia; 3] {
    [
        model.inertia_base,
        model.inertia_link1,
        model.link2_with_payload(payload_kg),
    ]
}

/// Kinetic energy `Σ ½ vᵢᵀ Iᵢ vᵢ` over the three bodies.
pub fn kinetic_energy_bodies(model: &Model, payload_kg: f64, theta: [f64; 2], nu: &GenVec) -> f64 {
    let v = body_velocities(model, theta, nu);
    bodies(model, payload_kg)
        .iter()
        .zip(v.iter())
        .map(|(i, v)| i.kinetic_energy(v))
        .sum()
}

/// World poses (rotation, origin) of the three body frames.
fn body_poses(model: &Model, x: &State) -> [(nalgebra::Matrix3<f64>, Vector3<f64>); 3] {
    let r0 = x.rot_world_body();
    let p0 = x.pos_world();
    let ArmTransforms { x1, x2 } = arm_transforms(model, x.theta());
    let r1 = r0 * x1.rot.transpose();
    let p1 = p0 + r0 * x1.pos;
    let r2 = r1 * x2.rot.transpose();
    let p2 = p1 + r1 * x2.pos;
    [(r0, p0), (r1, p1), (r2, p2)]
}

/// Kinetic plus gravitational potential energy (J), potential zero at Z = 0.
pub fn mechanical_energy(model: &Model, payload_kg: f64, x: &State, gravity: bool) -> f64 {
    let nu = x.nu();
    let ke = kinetic_energy_bodies(model, payload_kg, x.theta(), &nu);
    if !gravity {
        return ke;
    }
    let pe: f64 = bodies(model, payload_kg)
        .iter()
        .zip(body_poses(model, x).iter())
        .map(|(i, (r, p))| i.mass * model.config.gravity * (p + r * i.com()).z)
        .sum();
    ke + pe
}

/// Total linear momentum and angular momentum about the world origin, in {I}.
pub fn momentum_world(model: &Model, payload_kg: f64, x: &State) -> (Vector3<f64>, Vector3<f64>) {
    let v = body_velocities(model, x.theta(), &x.nu());
    let mut lin = Vector3::zeros();
    let mut ang = Vector3::zeros();
    for ((i, v), (r, p)) in bodies(model, payload_kg)
        .iter()
        .zip(v.iter())
        .zip(body_poses(model, x).iter())
    {
        let h = i.mul_motion(v); // about the body origin, body coordinates
        let f_w = r * h.lin;
        lin += f_w;
        ang += r * h.ang + p.cross(&f_w);
    }
    (lin, ang)
}

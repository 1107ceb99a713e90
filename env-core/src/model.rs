//! The plant as data: [`PlantConfig`] (serde, TOML) and the validated, immutable [`Model`]
//! that the dynamics, kinematics and controllers share.
//!
//! The `qms` preset ([`PlantConfig::qms`]) is SPEC §2: a 1 kg quadrotor in plus layout with a
//! 2-DOF arm of 200 g (servo 55 g, link 1 85 g, link 2 with gripper 60 g), reach 25 cm.
//!
//! Body frames used by the dynamics (one per rigid body, attached at its joint):
//! - body 0, the vehicle, frame {B} (FLU) at the vehicle centre;
//! - body 1, link 1, frame {J1}: DH frame {0} rotated by θ1 about z0 (joint 1 axis = body x);
//!   the link runs along x_J1 from joint 1 to joint 2 at distance L1;
//! - body 2, link 2, frame {J2}: DH frame {1} rotated by θ2 about z1; the link runs along
//!   x_J2, the end-effector (DH frame {2}) is at L2 on x_J2.
//!
//! The DH rows of SPEC §1 fix these: `A_0^B = Rz(−π/2)·Tz(−L0)·Rx(−π/2)`,
//! `A_1^0 = Rz(θ1)·Tx(L1)·Rx(π/2)`, `A_2^1 = Rz(θ2)·Tx(L2)`.

use std::f64::consts::{FRAC_PI_2, PI};
use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::spatial::{AxialInertia, Inertia, rot_x, rot_z};

/// Standard gravity used by the presets (m/s²).
pub const G0: f64 = 9.81;

/// The quadrotor's rigid body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyConfig {
    /// Mass (kg).
    pub mass: f64,
    /// Rotational inertia about the body origin, in {B} (kg·m²), row-major 3×3.
    pub inertia: [[f64; 3]; 3],
}

/// A point mass fixed to the vehicle (the arm's base servo).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointMassConfig {
    /// Mass (kg).
    pub mass: f64,
    /// Position in {B} (m).
    pub position: [f64; 3],
}

/// Rotors in plus layout: rotor i at `arm_length·(cos((i−1)π/2), sin((i−1)π/2), 0)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotorConfig {
    /// Distance d from the body centre to each rotor (m).
    pub arm_length: f64,
    /// Lower thrust limit per rotor (N).
    pub thrust_min: f64,
    /// Upper thrust limit per rotor (N).
    pub thrust_max: f64,
    /// γ in τ_z = γ·(−F1 + F2 − F3 + F4) (m).
    pub yaw_moment_coeff: f64,
    /// First-order motor lag time constant (s); used when `motor_lag` is on.
    pub motor_time_constant: f64,
    /// Whether rotor thrust follows its command through the first-order lag.
    pub motor_lag: bool,
}

/// Arm geometry (DH lengths of SPEC §1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmConfig {
    /// L0: from the body centre down to joint 1 (m).
    pub l0: f64,
    /// L1: joint 1 to joint 2 (m).
    pub l1: f64,
    /// L2: joint 2 to the end-effector (m).
    pub l2: f64,
}

/// A slender link whose centre of mass lies on its axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkConfig {
    /// Mass (kg).
    pub mass: f64,
    /// Distance of the centre of mass from the link's joint, along the link (m).
    pub com: f64,
    /// Moment of inertia about the CoM, about either transverse axis (kg·m²).
    pub inertia_transverse: f64,
    /// Moment of inertia about the CoM, about the link axis (kg·m²).
    pub inertia_axial: f64,
}

/// Joint actuation, range and end stops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointConfig {
    /// |τ_m| limit of each joint motor (N·m).
    pub torque_limit: f64,
    /// Range of θ1 (rad).
    pub theta1_range: [f64; 2],
    /// Range of θ2 (rad).
    pub theta2_range: [f64; 2],
    /// Stiffness of the end stops beyond the range (N·m/rad); 0 turns them off.
    pub stop_stiffness: f64,
    /// Damping of the end stops while beyond the range (N·m·s/rad).
    pub stop_damping: f64,
}

/// Gaussian measurement noise on every measured position and angle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseConfig {
    /// Mean (m or rad).
    pub mean: f64,
    /// Standard deviation (m or rad).
    pub std: f64,
}

/// The whole plant description; `PlantConfig::qms()` is the default preset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantConfig {
    /// Preset or user name.
    pub name: String,
    /// Gravity magnitude (m/s²), acting along −Z of {I}.
    pub gravity: f64,
    /// The quadrotor's rigid body.
    pub body: BodyConfig,
    /// The arm's base servo, fixed to the body.
    pub servo: PointMassConfig,
    /// Rotors.
    pub rotors: RotorConfig,
    /// Arm geometry.
    pub arm: ArmConfig,
    /// Link 1.
    pub link1: LinkConfig,
    /// Link 2 with the gripper.
    pub link2: LinkConfig,
    /// Joints.
    pub joints: JointConfig,
    /// Mass of the object carried at the end-effector when held (kg).
    pub payload_mass: f64,
    /// Measurement noise (paper §5).
    pub noise: NoiseConfig,
}

impl PlantConfig {
    /// The `qms` preset of SPEC §2.
    pub fn qms() -> Self {
        let l0 = 0.05;
        Self {
            name: "qms".into(),
            gravity: G0,
            body: BodyConfig {
                mass: 1.0,
                inertia: [[0.0111, 0.0, 0.0], [0.0, 0.0111, 0.0], [0.0, 0.0, 0.0219]],
            },
            servo: PointMassConfig {
                mass: 0.055,
                position: [0.0, 0.0, -l0 / 2.0],
            },
            rotors: RotorConfig {
                arm_length: 0.225,
                thrust_min: 0.0,
                thrust_max: 8.0,
                yaw_moment_coeff: 0.02,
                motor_time_constant: 0.02,
                motor_lag: false,
            },
            arm: ArmConfig {
                l0,
                l1: 0.10,
                l2: 0.15,
            },
            link1: LinkConfig {
                mass: 0.085,
                com: 0.082,
                inertia_transverse: 9.0e-5,
                inertia_axial: 1.4e-5,
            },
            link2: LinkConfig {
                mass: 0.060,
                com: 0.113,
                inertia_transverse: 1.16e-4,
                inertia_axial: 6.0e-6,
            },
            joints: JointConfig {
                torque_limit: 1.5,
                theta1_range: [0.0, PI],
                theta2_range: [-FRAC_PI_2, FRAC_PI_2],
                stop_stiffness: 20.0,
                stop_damping: 0.2,
            },
            payload_mass: 0.150,
            noise: NoiseConfig {
                mean: 1.0e-3,
                std: 5.0e-3,
            },
        }
    }

    /// A named preset: `qms`.
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "qms" => Ok(Self::qms()),
            other => Err(Error::config(
                "preset",
                format!("unknown preset `{other}` (known: qms)"),
            )),
        }
    }

    /// Parses and validates a TOML document.
    pub fn from_toml_str(s: &str) -> Result<Self> {
        let cfg: Self = toml::from_str(s).map_err(|e| Error::Parse(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Serialises to TOML.
    pub fn to_toml_string(&self) -> Result<String> {
        toml::to_string_pretty(self).map_err(|e| Error::Parse(e.to_string()))
    }

    /// Loads and validates a TOML file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let p = path.as_ref();
        let s = std::fs::read_to_string(p).map_err(|e| Error::io(p.display().to_string(), e))?;
        Self::from_toml_str(&s)
    }

    /// Writes a TOML file.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let p = path.as_ref();
        std::fs::write(p, self.to_toml_string()?).map_err(|e| Error::io(p.display().to_string(), e))
    }

    /// Total mass without payload (kg).
    pub fn total_mass(&self) -> f64 {
        self.body.mass + self.servo.mass + self.link1.mass + self.link2.mass
    }

    /// Checks every field; the error names the first offending one.
    pub fn validate(&self) -> Result<()> {
        fn finite(field: &str, v: f64) -> Result<()> {
            if v.is_finite() {
                Ok(())
            } else {
                Err(Error::config(field, format!("must be finite, got {v}")))
            }
        }
        fn positive(field: &str, v: f64) -> Result<()> {
            finite(field, v)?;
            if v > 0.0 {
                Ok(())
            } else {
                Err(Error::config(field, format!("must be > 0, got {v}")))
            }
        }
        fn non_negative(field: &str, v: f64) -> Result<()> {
            finite(field, v)?;
            if v >= 0.0 {
                Ok(())
            } else {
                Err(Error::config(field, format!("must be >= 0, got {v}")))
            }
        }
        fn range(field: &str, r: [f64; 2]) -> Result<()> {
            finite(field, r[0])?;
            finite(field, r[1])?;
            if r[0] < r[1] {
                Ok(())
            } else {
                Err(Error::config(
                    field,
                    format!("lower bound {} must be below upper bound {}", r[0], r[1]),
                ))
            }
        }
        fn link(prefix: &str, l: &LinkConfig, length: f64) -> Result<()> {
            positive(&format!("{prefix}.mass"), l.mass)?;
            non_negative(&format!("{prefix}.com"), l.com)?;
            if l.com > length {
                return Err(Error::config(
                    format!("{prefix}.com"),
                    format!(
                        "centre of mass {} lies beyond the link length {length}",
                        l.com
                    ),
                ));
            }
            positive(
                &format!("{prefix}.inertia_transverse"),
                l.inertia_transverse,
            )?;
            positive(&format!("{prefix}.inertia_axial"), l.inertia_axial)?;
            // Principal moments (a, t, t) of a real body satisfy a ≤ 2t.
            if l.inertia_axial > 2.0 * l.inertia_transverse {
                return Err(Error::config(
                    format!("{prefix}.inertia_axial"),
                    "violates the triangle inequality (axial must be <= 2 x transverse)",
                ));
            }
            Ok(())
        }

        if self.name.trim().is_empty() {
            return Err(Error::config("name", "must not be empty"));
        }
        positive("gravity", self.gravity)?;
        positive("body.mass", self.body.mass)?;
        let i = Matrix3::from_fn(|r, c| self.body.inertia[r][c]);
        for (k, v) in i.iter().enumerate() {
            finite(&format!("body.inertia[{}][{}]", k % 3, k / 3), *v)?;
        }
        if (i - i.transpose()).abs().max() > 1e-12 * i.abs().max().max(1e-30) {
            return Err(Error::config("body.inertia", "must be symmetric"));
        }
        let eig = i.symmetric_eigenvalues();
        if eig.min() <= 0.0 {
            return Err(Error::config(
                "body.inertia",
                format!("must be positive definite (eigenvalues {eig:?})"),
            ));
        }
        let (a, b, c) = (eig[0], eig[1], eig[2]);
        if a > b + c + 1e-12 || b > a + c + 1e-12 || c > a + b + 1e-12 {
            return Err(Error::config(
                "body.inertia",
                "principal moments violate the triangle inequality",
            ));
        }
        non_negative("servo.mass", self.servo.mass)?;
        for (k, v) in self.servo.position.iter().enumerate() {
            finite(&format!("servo.position[{k}]"), *v)?;
        }
        positive("rotors.arm_length", self.rotors.arm_length)?;
        non_negative("rotors.thrust_min", self.rotors.thrust_min)?;
        positive("rotors.thrust_max", self.rotors.thrust_max)?;
        if self.rotors.thrust_min >= self.rotors.thrust_max {
            return Err(Error::config(
                "rotors.thrust_min",
                "must be below rotors.thrust_max",
            ));
        }
        positive("rotors.yaw_moment_coeff", self.rotors.yaw_moment_coeff)?;
        positive(
            "rotors.motor_time_constant",
            self.rotors.motor_time_constant,
        )?;
        non_negative("arm.l0", self.arm.l0)?;
        positive("arm.l1", self.arm.l1)?;
        positive("arm.l2", self.arm.l2)?;
        link("link1", &self.link1, self.arm.l1)?;
        link("link2", &self.link2, self.arm.l2)?;
        positive("joints.torque_limit", self.joints.torque_limit)?;
        range("joints.theta1_range", self.joints.theta1_range)?;
        range("joints.theta2_range", self.joints.theta2_range)?;
        non_negative("joints.stop_stiffness", self.joints.stop_stiffness)?;
        non_negative("joints.stop_damping", self.joints.stop_damping)?;
        non_negative("payload_mass", self.payload_mass)?;
        finite("noise.mean", self.noise.mean)?;
        non_negative("noise.std", self.noise.std)?;
        // Hover with payload needs a margin for control: 4·F_max ≥ 1.2·m·g.
        let weight = (self.total_mass() + self.payload_mass) * self.gravity;
        if 4.0 * self.rotors.thrust_max < 1.2 * weight {
            return Err(Error::config(
                "rotors.thrust_max",
                format!(
                    "4 x {} N cannot lift {weight:.3} N (vehicle, arm and payload) with a 20% margin",
                    self.rotors.thrust_max
                ),
            ));
        }
        if 4.0 * self.rotors.thrust_min > weight {
            return Err(Error::config(
                "rotors.thrust_min",
                "the minimum total thrust exceeds the weight; the vehicle cannot descend",
            ));
        }
        Ok(())
    }
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self::qms()
    }
}

/// Validated, immutable plant shared by dynamics, kinematics and controllers.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// The configuration it was built from.
    pub config: PlantConfig,
    /// Vehicle (body + servo) inertia in {B}.
    pub inertia_base: Inertia,
    /// Link 1 inertia in {J1}.
    pub inertia_link1: Inertia,
    /// Link 2 inertia (without payload) in {J2}.
    pub inertia_link2: Inertia,
    /// Payload point-mass inertia in {J2} for a unit mass at the end-effector.
    pub payload_unit: Inertia,
    /// Rotation of {J1} at θ1 = 0 relative to {B} (columns = axes in {B}).
    pub r_b_j1: Matrix3<f64>,
    /// Origin of {J1} in {B}.
    pub p_b_j1: Vector3<f64>,
    /// Rotation of {J2} at θ2 = 0 relative to {J1}.
    pub r_j1_j2: Matrix3<f64>,
    /// Origin of {J2} in {J1}.
    pub p_j1_j2: Vector3<f64>,
    /// Rotor positions in {B}.
    pub rotor_pos: [Vector3<f64>; 4],
    /// `inertia_link1`, `inertia_link2` and `payload_unit` in [`AxialInertia`] form (DH links
    /// have their CoM on x and principal axes along the frame), for the RNEA's body forces.
    axial: [AxialInertia; 3],
    /// The mixer's `1/(2d)` and `1/(4γ)` (arm length `d`, yaw moment coefficient `γ`).
    mixer_inverse: [f64; 2],
}

impl Model {
    /// Validates `config` and precomputes inertias and fixed transforms.
    pub fn new(config: PlantConfig) -> Result<Self> {
        config.validate()?;
        let ib = Matrix3::from_fn(|r, c| config.body.inertia[r][c]);
        let base = Inertia::from_com(config.body.mass, Vector3::zeros(), ib)
            + Inertia::point(config.servo.mass, Vector3::from(config.servo.position));
        let link = |l: &LinkConfig| {
            Inertia::from_com(
                l.mass,
                Vector3::new(l.com, 0.0, 0.0),
                Matrix3::from_diagonal(&Vector3::new(
                    l.inertia_axial,
                    l.inertia_transverse,
                    l.inertia_transverse,
                )),
            )
        };
        let a = &config.arm;
        let d = config.rotors.arm_length;
        let (l1, l2) = (link(&config.link1), link(&config.link2));
        let payload_unit = Inertia::point(1.0, Vector3::new(a.l2, 0.0, 0.0));
        let axial = |name: &str, i: &Inertia| {
            AxialInertia::from_inertia(i).ok_or_else(|| {
                Error::config(
                    name,
                    "inertia is not diagonal with its CoM on the link x axis",
                )
            })
        };
        let axial = [
            axial("link1", &l1)?,
            axial("link2", &l2)?,
            axial("arm.l2", &payload_unit)?,
        ];
        Ok(Self {
            inertia_base: base,
            inertia_link1: l1,
            inertia_link2: l2,
            payload_unit,
            axial,
            mixer_inverse: [
                1.0 / (2.0 * config.rotors.arm_length),
                1.0 / (4.0 * config.rotors.yaw_moment_coeff),
            ],
            r_b_j1: rot_z(-FRAC_PI_2) * rot_x(-FRAC_PI_2),
            p_b_j1: Vector3::new(0.0, 0.0, -a.l0),
            r_j1_j2: rot_x(FRAC_PI_2),
            p_j1_j2: Vector3::new(a.l1, 0.0, 0.0),
            rotor_pos: [
                Vector3::new(d, 0.0, 0.0),
                Vector3::new(0.0, d, 0.0),
                Vector3::new(-d, 0.0, 0.0),
                Vector3::new(0.0, -d, 0.0),
            ],
            config,
        })
    }

    /// The `qms` preset.
    pub fn qms() -> Self {
        // The preset is validated by a unit test; constructing it cannot fail.
        Self::new(PlantConfig::qms()).unwrap_or_else(|e| unreachable!("qms preset invalid: {e}"))
    }

    /// The mixer's `[1/(2d), 1/(4γ)]` of the rotor geometry.
    pub(crate) fn mixer_inverse(&self) -> [f64; 2] {
        self.mixer_inverse
    }

    /// Total mass including `payload_kg` (kg).
    pub fn total_mass(&self, payload_kg: f64) -> f64 {
        self.config.total_mass() + payload_kg
    }

    /// A URDF of the plant (root link `base_link` for a free-flyer joint; revolute
    /// `joint1`, `joint2`; a fixed `ee` frame), with `payload_kg` merged into link 2.
    /// Frames follow the dynamics' body frames exactly, so Pinocchio's free-flyer
    /// quantities (M, nle, aba) are directly comparable with [`crate::dynamics`].
    pub fn urdf(&self, payload_kg: f64) -> String {
        use std::fmt::Write as _;
        let c = &self.config;
        let inertial = |s: &mut String, i: &Inertia| {
            let com = i.com();
            let cx = crate::spatial::skew(&com);
            // Inertia about the CoM: I_o + m [c]×[c]×.
            let ic = i.rot + i.mass * cx * cx;
            let _ = write!(
                s,
                "    <inertial>\n      <origin xyz=\"{:.17e} {:.17e} {:.17e}\" rpy=\"0 0 0\"/>\n      <mass value=\"{:.17e}\"/>\n      <inertia ixx=\"{:.17e}\" ixy=\"{:.17e}\" ixz=\"{:.17e}\" iyy=\"{:.17e}\" iyz=\"{:.17e}\" izz=\"{:.17e}\"/>\n    </inertial>\n",
                com.x,
                com.y,
                com.z,
                i.mass,
                ic[(0, 0)],
                ic[(0, 1)],
                ic[(0, 2)],
                ic[(1, 1)],
                ic[(1, 2)],
                ic[(2, 2)]
            );
        };
        let mut s = String::new();
        let _ = writeln!(s, "<?xml version=\"1.0\"?>");
        let _ = writeln!(
            s,
            "<!-- quadmanip plant `{}`, payload {payload_kg} kg; generated by quadmanip-core -->",
            c.name
        );
        let _ = writeln!(s, "<robot name=\"qms\">");
        let _ = writeln!(s, "  <link name=\"base_link\">");
        inertial(&mut s, &self.inertia_base);
        let _ = writeln!(s, "  </link>");
        let _ = writeln!(s, "  <link name=\"link1\">");
        inertial(&mut s, &self.inertia_link1);
        let _ = writeln!(s, "  </link>");
        let _ = writeln!(s, "  <link name=\"link2\">");
        inertial(&mut s, &self.link2_with_payload(payload_kg));
        let _ = writeln!(s, "  </link>");
        let _ = writeln!(s, "  <link name=\"ee\"/>");
        let t = c.joints.torque_limit;
        let r1 = c.joints.theta1_range;
        let r2 = c.joints.theta2_range;
        let _ = writeln!(
            s,
            "  <joint name=\"joint1\" type=\"revolute\">\n    <parent link=\"base_link\"/>\n    <child link=\"link1\"/>\n    <origin xyz=\"0 0 {:.17e}\" rpy=\"{:.17e} 0 {:.17e}\"/>\n    <axis xyz=\"0 0 1\"/>\n    <limit lower=\"{}\" upper=\"{}\" effort=\"{t}\" velocity=\"100\"/>\n  </joint>",
            -c.arm.l0, -FRAC_PI_2, -FRAC_PI_2, r1[0], r1[1]
        );
        let _ = writeln!(
            s,
            "  <joint name=\"joint2\" type=\"revolute\">\n    <parent link=\"link1\"/>\n    <child link=\"link2\"/>\n    <origin xyz=\"{:.17e} 0 0\" rpy=\"{:.17e} 0 0\"/>\n    <axis xyz=\"0 0 1\"/>\n    <limit lower=\"{}\" upper=\"{}\" effort=\"{t}\" velocity=\"100\"/>\n  </joint>",
            c.arm.l1, FRAC_PI_2, r2[0], r2[1]
        );
        let _ = writeln!(
            s,
            "  <joint name=\"ee_fixed\" type=\"fixed\">\n    <parent link=\"link2\"/>\n    <child link=\"ee\"/>\n    <origin xyz=\"{:.17e} 0 0\" rpy=\"0 0 0\"/>\n  </joint>",
            c.arm.l2
        );
        let _ = writeln!(s, "</robot>");
        s
    }

    /// Link 2 inertia in {J2} with `payload_kg` held at the end-effector, axial form.
    #[inline]
    pub fn link2_with_payload_axial(&self, payload_kg: f64) -> AxialInertia {
        self.axial[1].add_scaled(payload_kg, &self.axial[2])
    }

    /// Link 1's inertia in {J1}, axial form.
    #[inline]
    pub fn link1_axial(&self) -> &AxialInertia {
        &self.axial[0]
    }

    /// Link 2 inertia in {J2} with `payload_kg` held at the end-effector.
    #[inline]
    pub fn link2_with_payload(&self, payload_kg: f64) -> Inertia {
        let p = &self.payload_unit;
        Inertia {
            mass: self.inertia_link2.mass + payload_kg * p.mass,
            h: self.inertia_link2.h + payload_kg * p.h,
            rot: self.inertia_link2.rot + payload_kg * p.rot,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn qms_preset_is_valid_and_matches_spec() {
        let c = PlantConfig::qms();
        c.validate().unwrap();
        // Arm with actuators and gripper: 200 g (paper §2); reach L1 + L2 = 25 cm.
        let arm = c.servo.mass + c.link1.mass + c.link2.mass;
        assert!((arm - 0.200).abs() < 1e-12);
        assert!((c.arm.l1 + c.arm.l2 - 0.25).abs() < 1e-12);
    }

    #[test]
    fn toml_round_trip() {
        let c = PlantConfig::qms();
        let s = c.to_toml_string().unwrap();
        assert_eq!(PlantConfig::from_toml_str(&s).unwrap(), c);
    }

    fn rejects(mutate: impl Fn(&mut PlantConfig), field: &str) {
        let mut c = PlantConfig::qms();
        mutate(&mut c);
        match c.validate() {
            Err(Error::InvalidConfig { field: f, .. }) => assert_eq!(f, field),
            other => panic!("expected error on {field}, got {other:?}"),
        }
    }

    #[test]
    fn invalid_fields_are_named() {
        rejects(|c| c.body.mass = 0.0, "body.mass");
        rejects(|c| c.body.mass = f64::NAN, "body.mass");
        rejects(|c| c.link1.mass = -0.1, "link1.mass");
        rejects(|c| c.body.inertia[2][2] = -1.0, "body.inertia");
        rejects(|c| c.body.inertia[0][1] = 0.5, "body.inertia");
        rejects(|c| c.body.inertia[0][0] = 1.0, "body.inertia");
        rejects(|c| c.arm.l1 = -0.1, "arm.l1");
        rejects(|c| c.arm.l0 = -0.01, "arm.l0");
        rejects(|c| c.link2.com = 0.2, "link2.com");
        rejects(|c| c.link2.inertia_axial = 1.0, "link2.inertia_axial");
        rejects(|c| c.rotors.thrust_max = 3.0, "rotors.thrust_max");
        rejects(
            |c| c.joints.theta1_range = [1.0, 0.0],
            "joints.theta1_range",
        );
        rejects(|c| c.noise.std = -1.0, "noise.std");
    }

    #[test]
    fn unknown_fields_and_bad_toml_are_errors() {
        let mut s = PlantConfig::qms().to_toml_string().unwrap();
        s.push_str("\nbogus = 1\n");
        assert!(matches!(
            PlantConfig::from_toml_str(&s),
            Err(Error::Parse(_))
        ));
        assert!(matches!(
            PlantConfig::from_toml_str("gravity = "),
            Err(Error::Parse(_))
        ));
        assert!(PlantConfig::preset("nope").is_err());
    }
}

/// Serde for a shared model as its [`PlantConfig`]: the model is derived from the
/// configuration alone ([`Model::new`] is deterministic), so it is rebuilt bit for bit.
pub(crate) mod arc_by_config {
    use std::sync::Arc;

    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use super::{Model, PlantConfig};

    pub(crate) fn serialize<S: Serializer>(model: &Arc<Model>, s: S) -> Result<S::Ok, S::Error> {
        model.config.serialize(s)
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Arc<Model>, D::Error> {
        let config = PlantConfig::deserialize(d)?;
        Model::new(config)
            .map(Arc::new)
            .map_err(serde::de::Error::custom)
    }
}

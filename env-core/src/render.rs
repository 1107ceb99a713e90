//! CPU-only `rgb_array` frames (no OpenGL): a chase camera behind and above the vehicle, a
//! ground grid, the vehicle (arms, rotors), the 2-DOF arm, the object and the goal pose
//! (an axis triad: x red, y green, z blue).
//!
//! A small painter's-algorithm rasteriser: everything is projected with a pinhole camera and
//! drawn back to front as thick lines and discs. Frames are `height × width × 3` bytes,
//! row-major, and bitwise deterministic.

use nalgebra::{Matrix3, Vector3};

use crate::env::Env;
use crate::error::{Error, Result};
use crate::kinematics::{Pose, arm_frames};

/// An RGB image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `height × width × 3` bytes.
    pub data: Vec<u8>,
}

struct Camera {
    pos: Vector3<f64>,
    /// Rows: camera right, down, forward in world coordinates.
    rot: Matrix3<f64>,
    focal: f64,
    cx: f64,
    cy: f64,
}

impl Camera {
    fn looking_at(eye: Vector3<f64>, target: Vector3<f64>, width: usize, height: usize) -> Self {
        let fwd = (target - eye).normalize();
        let mut right = fwd.cross(&Vector3::z());
        if right.norm() < 1e-9 {
            right = Vector3::x();
        }
        let right = right.normalize();
        let down = fwd.cross(&right);
        Self {
            pos: eye,
            rot: Matrix3::from_rows(&[right.transpose(), down.transpose(), fwd.transpose()]),
            focal: 1.1 * height as f64,
            cx: 0.5 * width as f64,
            cy: 0.5 * height as f64,
        }
    }
    /// Pixel coordinates and depth, or None behind the camera.
    fn project(&self, p: &Vector3<f64>) -> Option<(f64, f64, f64)> {
        let c = self.rot * (p - self.pos);
        (c.z > 0.05).then(|| {
            (
                self.cx + self.focal * c.x / c.z,
                self.cy + self.focal * c.y / c.z,
                c.z,
            )
        })
    }
}

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<u8>,
}

impl Canvas {
    fn disc(&mut self, x: f64, y: f64, r: f64, c: [u8; 3]) {
        let r = r.max(0.5);
        let (x0, x1) = (
            (x - r).floor().max(0.0) as i64,
            (x + r).ceil().min(self.w as f64 - 1.0) as i64,
        );
        let (y0, y1) = (
            (y - r).floor().max(0.0) as i64,
            (y + r).ceil().min(self.h as f64 - 1.0) as i64,
        );
        for yy in y0..=y1 {
            for xx in x0..=x1 {
                let (dx, dy) = (xx as f64 + 0.5 - x, yy as f64 + 0.5 - y);
                if dx * dx + dy * dy <= r * r {
                    let i = 3 * (yy as usize * self.w + xx as usize);
                    self.px[i..i + 3].copy_from_slice(&c);
                }
            }
        }
    }
    fn line(&mut self, a: (f64, f64), b: (f64, f64), width: f64, c: [u8; 3]) {
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        // Clip absurdly long lines (points near the camera plane).
        if !len.is_finite() || len > 8.0 * (self.w + self.h) as f64 {
            return;
        }
        let n = (len / (0.5 * width.max(1.0))).ceil().max(1.0) as usize;
        for k in 0..=n {
            let s = k as f64 / n as f64;
            self.disc(a.0 + s * (b.0 - a.0), a.1 + s * (b.1 - a.1), 0.5 * width, c);
        }
    }
}

enum Prim {
    Line(Vector3<f64>, Vector3<f64>, f64, [u8; 3]),
    Ball(Vector3<f64>, f64, [u8; 3]),
}

/// Renders env `env` from the chase camera.
pub fn render(env: &Env, width: usize, height: usize) -> Result<Frame> {
    if !(16..=4096).contains(&width) || !(16..=4096).contains(&height) {
        return Err(Error::input(
            "size",
            format!("width and height must be in 16..=4096, got {width}x{height}"),
        ));
    }
    let sim = env.sim();
    let model = sim.model();
    let x = sim.state();
    let body = x.body_pose();
    let heading = {
        let f = body.rot * Vector3::x();
        let h = Vector3::new(f.x, f.y, 0.0);
        if h.norm() > 1e-6 {
            h.normalize()
        } else {
            Vector3::x()
        }
    };
    let eye = body.pos - 1.4 * heading + Vector3::new(0.0, 0.0, 0.35);
    let cam = Camera::looking_at(eye, body.pos - Vector3::new(0.0, 0.0, 0.15), width, height);

    let mut prims = Vec::with_capacity(64);
    // Ground grid around the vehicle.
    let (gx, gy) = ((body.pos.x).round(), (body.pos.y).round());
    for k in -4..=4 {
        let o = f64::from(k) * 0.5;
        prims.push(Prim::Line(
            Vector3::new(gx - 2.0, gy + o, 0.0),
            Vector3::new(gx + 2.0, gy + o, 0.0),
            1.0,
            [120, 140, 120],
        ));
        prims.push(Prim::Line(
            Vector3::new(gx + o, gy - 2.0, 0.0),
            Vector3::new(gx + o, gy + 2.0, 0.0),
            1.0,
            [120, 140, 120],
        ));
    }
    // Goal triad.
    let goal = env.goal();
    triad(&mut prims, &goal, 0.08);
    // Object and place marker (PickPlace).
    if let Some((object, place)) = env.object_and_place() {
        if let Some(o) = object {
            prims.push(Prim::Ball(o.pos, 0.025, [230, 160, 40]));
        }
        prims.push(Prim::Ball(place.pos, 0.012, [90, 90, 230]));
    }
    // Vehicle.
    let d = model.config.rotors.arm_length;
    let rotor: Vec<Vector3<f64>> = model
        .rotor_pos
        .iter()
        .map(|r| body.pos + body.rot * r)
        .collect();
    prims.push(Prim::Line(rotor[0], rotor[2], 3.0, [40, 40, 40]));
    prims.push(Prim::Line(rotor[1], rotor[3], 3.0, [40, 40, 40]));
    for (i, r) in rotor.iter().enumerate() {
        let c = if i == 0 { [220, 60, 60] } else { [60, 60, 60] };
        prims.push(Prim::Ball(*r, 0.12 * d, c));
    }
    prims.push(Prim::Ball(body.pos, 0.04, [30, 30, 30]));
    // Arm.
    let t = x.theta();
    let f = arm_frames(model, t[0], t[1]);
    let j1 = body.compose(&f.j1).pos;
    let j2 = body.compose(&f.j2).pos;
    let ee = body.compose(&f.ee);
    prims.push(Prim::Line(body.pos, j1, 4.0, [90, 90, 90]));
    prims.push(Prim::Line(j1, j2, 4.0, [200, 120, 30]));
    prims.push(Prim::Line(j2, ee.pos, 4.0, [30, 130, 200]));
    prims.push(Prim::Ball(j1, 0.015, [20, 20, 20]));
    prims.push(Prim::Ball(j2, 0.015, [20, 20, 20]));
    if env.payload_held() {
        prims.push(Prim::Ball(ee.pos, 0.025, [230, 160, 40]));
    }
    triad(&mut prims, &ee, 0.05);

    // Sky gradient background.
    let mut cv = Canvas {
        w: width,
        h: height,
        px: vec![0; width * height * 3],
    };
    for yy in 0..height {
        let s = yy as f64 / height as f64;
        let c = [
            (200.0 - 60.0 * s) as u8,
            (220.0 - 40.0 * s) as u8,
            (245.0 - 20.0 * s) as u8,
        ];
        for xx in 0..width {
            let i = 3 * (yy * width + xx);
            cv.px[i..i + 3].copy_from_slice(&c);
        }
    }
    // Painter's algorithm: far to near by mean depth.
    let mut drawn: Vec<(f64, usize)> = prims
        .iter()
        .enumerate()
        .filter_map(|(i, p)| {
            let z = match p {
                Prim::Line(a, b, ..) => 0.5 * (cam.project(a)?.2 + cam.project(b)?.2),
                Prim::Ball(c, ..) => cam.project(c)?.2,
            };
            Some((z, i))
        })
        .collect();
    drawn.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    for (_, i) in drawn {
        match &prims[i] {
            Prim::Line(a, b, w, c) => {
                if let (Some(pa), Some(pb)) = (cam.project(a), cam.project(b)) {
                    cv.line((pa.0, pa.1), (pb.0, pb.1), *w, *c);
                }
            }
            Prim::Ball(c, r, col) => {
                if let Some(p) = cam.project(c) {
                    cv.disc(p.0, p.1, cam.focal * r / p.2, *col);
                }
            }
        }
    }
    Ok(Frame {
        width,
        height,
        data: cv.px,
    })
}

fn triad(prims: &mut Vec<Prim>, pose: &Pose, len: f64) {
    let cols = [[220, 40, 40], [40, 180, 40], [40, 60, 220]];
    for (k, c) in cols.iter().enumerate() {
        let axis = pose.rot.column(k).into_owned();
        prims.push(Prim::Line(pose.pos, pose.pos + len * axis, 2.5, *c));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{ActionMode, EnvConfig, EnvShared};
    use crate::task::TaskKind;

    #[test]
    fn frames_have_the_right_size_content_and_determinism() {
        let sh = EnvShared::new(EnvConfig::new(TaskKind::PickPlace, ActionMode::Dob)).unwrap();
        let env = Env::new(sh, 0, 3).unwrap();
        let f = render(&env, 160, 120).unwrap();
        assert_eq!(f.data.len(), 160 * 120 * 3);
        // Something other than sky is drawn: dark vehicle pixels and the orange object.
        assert!(
            f.data
                .chunks(3)
                .any(|p| p[0] < 70 && p[1] < 70 && p[2] < 70)
        );
        assert!(f.data.chunks(3).any(|p| p == [230, 160, 40]));
        assert_eq!(render(&env, 160, 120).unwrap(), f);
        assert!(render(&env, 8, 120).is_err());
    }
}

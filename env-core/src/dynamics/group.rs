//! Several envs per instruction: the RK4 step of a group of `N` envs in structure-of-arrays
//! form, on [`Lanes<N>`] (see [`crate::lanes`]).
//!
//! The group runs the generic dynamics of [`super::forward::rk4_step_of`], the very source
//! the single-env [`super::rk4_step`] instantiates on `f64`, so every lane's result is bit
//! for bit what the env would have computed alone (tested over whole episodes in
//! `tests/group_dynamics.rs`). The entry point compiles the same generic code for AVX2 inside
//! a `#[target_feature]` function chosen at run time, else for the baseline's SSE2 pairs; the
//! lanes' IEEE operations are the same on each, so the choice changes speed only. Four lanes
//! fill an AVX2 register; on this machine's Xeon eight lanes compiled for AVX-512 ran over 2×
//! slower per env than four (register pressure), and four compiled for AVX-512 1.2× slower
//! than for AVX2 (criterion `physics/rk4_step_1khz_group4`), hence [`GROUP`] = 4 and AVX2.
//!
//! The envs of a group may differ in everything the dynamics read: [`PlantLanes`] gathers
//! each env's model and payload into lanes.

use nalgebra::{Matrix3, Vector3};

use super::{
    Actuation, ExtWrench, Inputs, JointStops, ModelAt, NX, Plant, State, StateVec, Wrench,
    forward::rk4_dispatch,
};
use crate::lanes::{LaneMask, Lanes};
use crate::spatial::{AxialInertia, Inertia};

/// Envs per group in the batch: four f64 lanes fill an AVX2 register.
pub const GROUP: usize = 4;

/// The [`Plant`] parameters of `N` envs, one per lane.
#[derive(Debug, Clone, Copy)]
pub struct PlantLanes<const N: usize> {
    gravity: Lanes<N>,
    inertia_base: Inertia<Lanes<N>>,
    inertia_link1: Inertia<Lanes<N>>,
    link1_axial: AxialInertia<Lanes<N>>,
    link2_axial: AxialInertia<Lanes<N>>,
    frames: [(Matrix3<Lanes<N>>, Vector3<Lanes<N>>); 2],
    rotor: (Lanes<N>, Lanes<N>),
    stops: JointStops<Lanes<N>>,
}

/// Lane `l` of the result is `f(l)`.
#[inline(always)]
pub fn gather<const N: usize>(f: impl Fn(usize) -> f64) -> Lanes<N> {
    Lanes(std::array::from_fn(f))
}

fn gather_v3<const N: usize>(f: impl Fn(usize) -> Vector3<f64>) -> Vector3<Lanes<N>> {
    Vector3::from_fn(|r, _| gather(|l| f(l)[r]))
}

fn gather_m3<const N: usize>(f: impl Fn(usize) -> Matrix3<f64>) -> Matrix3<Lanes<N>> {
    Matrix3::from_fn(|r, c| gather(|l| f(l)[(r, c)]))
}

fn gather_inertia<const N: usize>(f: impl Fn(usize) -> Inertia) -> Inertia<Lanes<N>> {
    Inertia {
        mass: gather(|l| f(l).mass),
        h: gather_v3(|l| f(l).h),
        rot: gather_m3(|l| f(l).rot),
    }
}

fn gather_axial<const N: usize>(f: impl Fn(usize) -> AxialInertia) -> AxialInertia<Lanes<N>> {
    AxialInertia {
        mass: gather(|l| f(l).mass),
        hx: gather(|l| f(l).hx),
        diag: gather_v3(|l| f(l).diag),
    }
}

impl<const N: usize> PlantLanes<N> {
    /// Lane `l` holds `plants[l]` (each env's model and payload).
    pub fn new(plants: &[ModelAt<'_>; N]) -> Self {
        let p = |l: usize| &plants[l];
        let frame = |j: usize| {
            (
                gather_m3(|l| *p(l).joint_frame(j).0),
                gather_v3(|l| *p(l).joint_frame(j).1),
            )
        };
        let stops = |l: usize| p(l).stops();
        Self {
            gravity: gather(|l| p(l).gravity()),
            inertia_base: gather_inertia(|l| *p(l).inertia_base()),
            inertia_link1: gather_inertia(|l| *p(l).inertia_link1()),
            link1_axial: gather_axial(|l| *p(l).link1_axial()),
            // The payload's sum formed per env as the single-env path forms it.
            link2_axial: gather_axial(|l| p(l).link2_axial()),
            frames: [frame(0), frame(1)],
            rotor: (
                gather(|l| p(l).rotor_coeffs().0),
                gather(|l| p(l).rotor_coeffs().1),
            ),
            stops: JointStops {
                stiffness: gather(|l| stops(l).stiffness),
                damping: gather(|l| stops(l).damping),
                ranges: [0, 1].map(|j| [0, 1].map(|e| gather(|l| stops(l).ranges[j][e]))),
            },
        }
    }
}

impl<const N: usize> Plant<Lanes<N>> for PlantLanes<N> {
    #[inline(always)]
    fn gravity(&self) -> Lanes<N> {
        self.gravity
    }
    #[inline(always)]
    fn inertia_base(&self) -> &Inertia<Lanes<N>> {
        &self.inertia_base
    }
    #[inline(always)]
    fn inertia_link1(&self) -> &Inertia<Lanes<N>> {
        &self.inertia_link1
    }
    #[inline(always)]
    fn link1_axial(&self) -> &AxialInertia<Lanes<N>> {
        &self.link1_axial
    }
    #[inline(always)]
    fn link2_axial(&self) -> AxialInertia<Lanes<N>> {
        self.link2_axial
    }
    #[inline(always)]
    fn joint_frame(&self, j: usize) -> (&Matrix3<Lanes<N>>, &Vector3<Lanes<N>>) {
        let (r, p) = &self.frames[j];
        (r, p)
    }
    #[inline(always)]
    fn rotor_coeffs(&self) -> (Lanes<N>, Lanes<N>) {
        self.rotor
    }
    #[inline(always)]
    fn stops(&self) -> JointStops<Lanes<N>> {
        self.stops
    }
}

/// The states of a group in lanes.
#[inline(always)]
pub fn to_lanes<const N: usize>(x: &[State; N]) -> StateVec<Lanes<N>> {
    StateVec::from_fn(|r, _| gather(|l| x[l].0[r]))
}

/// Lane `l` of `x` as a [`State`].
#[inline(always)]
pub fn lane_state<const N: usize>(x: &StateVec<Lanes<N>>, l: usize) -> State {
    State(nalgebra::SVector::<f64, NX>::from_fn(|r, _| x[r].0[l]))
}

/// Inputs of a group in lanes.
#[inline(always)]
pub fn actuation<const N: usize>(u: &[Inputs; N]) -> Actuation<Lanes<N>> {
    Actuation {
        rotor: std::array::from_fn(|k| gather(|l| u[l].rotor[k])),
        joint: std::array::from_fn(|k| gather(|l| u[l].joint[k])),
    }
}

/// External wrenches of a group in lanes.
pub fn ext_wrench<const N: usize>(w: &[Wrench; N]) -> ExtWrench<Lanes<N>> {
    ExtWrench {
        force_world: gather_v3(|l| w[l].force_world),
        torque_world: gather_v3(|l| w[l].torque_world),
        on: LaneMask(std::array::from_fn(|l| w[l] != Wrench::default())),
    }
}

/// [`super::rk4_step`] for a group: lane `l` steps `x[l]` under `inputs_at(s)[l]` and
/// `ext[l]`; `None` where that env's step would have returned `None`.
pub fn rk4_step_group<const N: usize>(
    plant: &PlantLanes<N>,
    x: &[State; N],
    inputs_at: impl Fn(f64) -> [Inputs; N],
    ext: &[Wrench; N],
    dt: f64,
    gravity: bool,
) -> [Option<State>; N] {
    let xl = to_lanes(x);
    let el = ext_wrench(ext);
    let u = [0.0, 0.5 * dt, dt].map(|s| actuation(&inputs_at(s)));
    let (next, ok) = rk4_lanes(plant, &xl, &u, &el, dt, gravity);
    std::array::from_fn(|l| ok.0[l].then(|| lane_state(&next, l)))
}

/// The group's RK4 step in lanes, compiled for AVX2 where the CPU has it
/// ([`rk4_dispatch`]).
#[inline]
pub fn rk4_lanes<const N: usize>(
    plant: &PlantLanes<N>,
    x: &StateVec<Lanes<N>>,
    inputs: &[Actuation<Lanes<N>>; 3],
    ext: &ExtWrench<Lanes<N>>,
    dt: f64,
    gravity: bool,
) -> (StateVec<Lanes<N>>, LaneMask<N>) {
    rk4_dispatch(plant, x, inputs, ext, dt, gravity)
}

/// [`super::rollout`] of `B` trajectories at once, stepped in groups of [`GROUP`]: `x0`
/// holds the `B` start states, `inputs` the `B × T × 6` inputs (each trajectory's rows in
/// turn), `out` receives `B × (T + 1) × 17` states. Every trajectory is
/// bit for bit its own [`super::rollout`]. A non-finite input is an error naming the
/// trajectory and step; so is a divergence (the first trajectory's, in order), after the
/// other trajectories have run to the end (a diverged one's rows after it stay as they were).
pub fn rollout_batch(
    model: &crate::model::Model,
    payload_kg: f64,
    x0: &[State],
    inputs: &[f64],
    dt: f64,
    out: &mut [f64],
) -> crate::error::Result<()> {
    use crate::error::Error;
    let b = x0.len();
    let t = if b == 0 { 0 } else { inputs.len() / (6 * b) };
    if inputs.len() != b * t * 6 || out.len() != b * (t + 1) * NX {
        return Err(Error::InvalidInput {
            name: "inputs".into(),
            reason: format!(
                "{} inputs and {} output values do not make B x T x 6 and B x (T + 1) x 17 \
                 for B = {b} start states",
                inputs.len(),
                out.len()
            ),
        });
    }
    if let Some(k) = inputs.iter().position(|v| !v.is_finite()) {
        return Err(Error::InvalidInput {
            name: "inputs".into(),
            reason: format!(
                "non-finite value in trajectory {}, step {}, input {}",
                k / (6 * t),
                k / 6 % t,
                k % 6
            ),
        });
    }
    let input = |traj: usize, k: usize| {
        let row = &inputs[(traj * t + k) * 6..][..6];
        Inputs {
            rotor: [row[0], row[1], row[2], row[3]],
            joint: [row[4], row[5]],
        }
        .saturated(model)
    };
    let at = ModelAt { model, payload_kg };
    let lanes = PlantLanes::<GROUP>::new(&[at; GROUP]);
    let ext = ext_wrench(&[Wrench::default(); GROUP]);
    let mut first_error: Option<(usize, usize)> = None;
    let traj_rows = (t + 1) * NX;
    for (g, chunk) in out.chunks_mut(GROUP * traj_rows).enumerate() {
        // A last, partial group repeats its last trajectory in the spare lanes (not written).
        let real = chunk.len() / traj_rows;
        let trajs: [usize; GROUP] = std::array::from_fn(|l| g * GROUP + l.min(real - 1));
        let mut x = to_lanes(&trajs.map(|j| x0[j]));
        let mut alive: [bool; GROUP] = std::array::from_fn(|l| l < real);
        let row = |l: usize, k: usize| l * traj_rows + k * NX;
        for l in 0..real {
            chunk[row(l, 0)..][..NX].copy_from_slice(x0[trajs[l]].0.as_slice());
        }
        for k in 0..t {
            let u = actuation(&trajs.map(|j| input(j, k)));
            let (next, ok) = rk4_lanes(&lanes, &x, &[u; 3], &ext, dt, true);
            for l in 0..real {
                if !alive[l] {
                    continue;
                }
                if ok.0[l] {
                    let dst = &mut chunk[row(l, k + 1)..][..NX];
                    for (d, v) in dst.iter_mut().zip(next.iter()) {
                        *d = v.0[l];
                    }
                } else {
                    alive[l] = false;
                    if first_error.is_none_or(|(j0, _)| trajs[l] < j0) {
                        first_error = Some((trajs[l], k));
                    }
                }
            }
            // A diverged lane keeps its last (finite) state; its rows stop where it failed.
            x = StateVec::from_fn(|r, _| {
                Lanes(std::array::from_fn(|l| {
                    if ok.0[l] && alive[l] {
                        next[r].0[l]
                    } else {
                        x[r].0[l]
                    }
                }))
            });
        }
    }
    match first_error {
        Some((traj, k)) => Err(Error::Diverged(format!(
            "trajectory {traj}: non-finite state at step {k}"
        ))),
        None => Ok(()),
    }
}

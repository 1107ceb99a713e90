//! Single-thread micro-benchmarks of the simulator issue: one RK4 physics step (four
//! evaluations of the exact floating-base dynamics) and one DOB or FMRLC controller call.

#![allow(clippy::unwrap_used)]

use std::hint::black_box;
use std::sync::Arc;
use std::time::Instant;

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::{UnitQuaternion, Vector2, Vector3};
use quadmanip_core::Model;
use quadmanip_core::control::{
    DobController, DobGains, DobOutput, FmrlcController, FmrlcGains, ZetaTrajectory,
};
use quadmanip_core::dynamics::group::{PlantLanes, rk4_step_group};
use quadmanip_core::dynamics::{
    GenVec, Inputs, ModelAt, State, Wrench, crba, rk4_step, rollout, state_derivative,
};
use quadmanip_core::kinematics::EulerTrig;
use quadmanip_core::math;
use quadmanip_core::sim::{Sim, SimConfig};

fn state() -> State {
    State::new(
        Vector3::new(0.1, -0.2, 1.0),
        UnitQuaternion::from_euler_angles(0.05, -0.03, 0.4),
        Vector2::new(1.3, 0.2),
        Vector3::new(0.2, 0.1, -0.05),
        Vector3::new(0.1, -0.2, 0.05),
        Vector2::new(0.3, -0.4),
    )
}

fn bench(c: &mut Criterion) {
    let model = Model::qms();
    let x = state();
    let u = Inputs {
        rotor: [3.0, 3.1, 2.9, 3.0],
        joint: [0.05, -0.02],
    };
    let ext = Wrench::default();
    let mut g = c.benchmark_group("physics");
    g.throughput(Throughput::Elements(1));
    g.bench_function("crba", |b| {
        b.iter(|| crba(black_box(&model), 0.0, black_box(x.theta())))
    });
    let nu = x.nu();
    let r = x.rot_world_body();
    g.bench_function("rnea_bias", |b| {
        b.iter(|| {
            quadmanip_core::dynamics::rnea(
                black_box(&model),
                0.0,
                &r,
                black_box(x.theta()),
                &nu,
                &GenVec::zeros(),
                true,
            )
        })
    });
    let mm = crba(&model, 0.0, x.theta());
    g.bench_function("cholesky_solve", |b| {
        b.iter(|| quadmanip_core::dynamics::linalg::cholesky_solve(black_box(&mm), &nu))
    });
    g.bench_function("structured_solve", |b| {
        b.iter(|| quadmanip_core::dynamics::linalg::solve_mass_matrix(black_box(&mm), &nu))
    });
    g.bench_function("state_derivative", |b| {
        b.iter(|| state_derivative(black_box(&model), 0.0, black_box(&x), &u, &ext, true))
    });
    g.bench_function("rk4_step_1khz", |b| {
        b.iter(|| {
            rk4_step(
                black_box(&model),
                0.0,
                black_box(&x),
                |_| u,
                &ext,
                1e-3,
                true,
            )
        })
    });
    // The same step for a group of envs in lanes (`dynamics::group`), per group: divide by
    // the width for the time per env-step (throughput counts envs).
    fn grouped<const N: usize>(g: &mut BenchmarkGroup<'_, WallTime>, model: &Model, x: State) {
        let plants = [ModelAt {
            model,
            payload_kg: 0.0,
        }; N];
        let lanes = PlantLanes::new(&plants);
        let us = [Inputs {
            rotor: [3.0, 3.1, 2.9, 3.0],
            joint: [0.05, -0.02],
        }; N];
        let xs = [x; N];
        let ext = [Wrench::default(); N];
        g.throughput(Throughput::Elements(N as u64));
        g.bench_function(format!("rk4_step_1khz_group{N}"), |b| {
            b.iter(|| rk4_step_group(&lanes, black_box(&xs), |_| us, &ext, 1e-3, true))
        });
        g.throughput(Throughput::Elements(1));
    }
    grouped::<4>(&mut g, &model, x);
    grouped::<8>(&mut g, &model, x);
    // `Model.rollout`'s path, per step: 1000 RK4 steps from rest through `dynamics::rollout`.
    let hover = [2.943, 2.943, 2.943, 2.943, 0.0, 0.0].repeat(1000);
    let mut traj = vec![0.0; 1001 * 17];
    let rest = State::at_rest(Vector3::new(0.0, 0.0, 1.5), 0.0, [0.5, 0.3]);
    g.bench_function("rollout_per_step", |b| {
        b.iter_custom(|iters| {
            let calls = iters.div_ceil(1000);
            let t0 = Instant::now();
            for _ in 0..calls {
                rollout(black_box(&model), 0.0, &rest, &hover, 1e-3, &mut traj).unwrap();
            }
            t0.elapsed().mul_f64(iters as f64 / (calls * 1000) as f64)
        })
    });
    let mut sim = Sim::new(Arc::new(Model::qms()), SimConfig::default(), x).unwrap();
    g.bench_function("sim_step_1khz", |b| {
        b.iter(|| {
            // Hover thrust keeps the state bounded over any number of iterations.
            let _ = sim.step(black_box(&Inputs::uniform_thrust(2.943)), &ext);
            if sim.state().pos_world().norm() > 100.0 {
                sim.reset(state(), 0.0).unwrap();
            }
        })
    });
    g.finish();

    let mut g = c.benchmark_group("control");
    g.throughput(Throughput::Elements(1));
    let q = x.q_paper();
    let mut ctrl = DobController::new(DobGains::tuned(), &model, &q, 0.0).unwrap();
    let traj = ZetaTrajectory::new(
        [0.0, 0.0, 1.0, 0.0, 1.5, 0.0],
        [0.5, 0.3, 1.2, 0.4, 1.2, 0.3],
        0.0,
        5.0,
    );
    // The calls of a real closed loop: the controller flying the plant along the quintic at
    // 1 kHz for 5 s, its measurements and references recorded; the benchmark replays them in
    // order from the controller's first state, which reproduces the loop's outputs bit for
    // bit (checked here), so that no per-call copy of the controller enters the timing.
    let q0 = x.q_paper();
    let dob = DobController::new(DobGains::tuned(), &model, &q0, 0.0).unwrap();
    let fmrlc = FmrlcController::new(FmrlcGains::qms(), &model, &q0).unwrap();
    let measured = bench_replay(&mut g, "dob_controller_call", &model, x, &traj, dob);
    bench_replay(&mut g, "fmrlc_controller_call", &model, x, &traj, fmrlc);
    bench_euler_trig(&mut g, &measured);
    // The same call on a controller whose plant never moves: its integrators wind up until
    // the mixer saturates on every call (the slow path; what this benchmark measured before).
    let reference = traj.eval(2.5);
    g.bench_function("dob_controller_call_saturated", |b| {
        b.iter(|| {
            ctrl.step(
                black_box(&model),
                black_box(&q),
                black_box(&reference),
                1e-3,
            )
        })
    });
    let _ = GenVec::zeros();
    g.finish();
}

/// A ζ controller as the env calls it at 1 kHz.
trait Call: Clone {
    fn call(&mut self, model: &Model, q: &[f64; 8], reference: &Reference) -> DobOutput;
}

type Reference = ([f64; 6], [f64; 6], [f64; 6]);

impl Call for DobController {
    #[inline]
    fn call(&mut self, model: &Model, q: &[f64; 8], reference: &Reference) -> DobOutput {
        self.step(model, q, reference, 1e-3)
    }
}

impl Call for FmrlcController {
    #[inline]
    fn call(&mut self, model: &Model, q: &[f64; 8], reference: &Reference) -> DobOutput {
        self.step(model, q, reference, 1e-3)
    }
}

/// The angles' trigonometry of a DOB call (`EulerTrig::of`: three [`math::sin_cos`]) on the
/// measurements `qs` of a closed loop, against the C library's `sincos` on the same angles
/// (what the crate called before it had its own, issue #15), and the four-lane form the
/// grouped physics uses, [`math::sin_cos_lanes`], on the three angles and a zero.
fn bench_euler_trig(g: &mut BenchmarkGroup<'_, WallTime>, qs: &[[f64; 8]]) {
    let n = qs.len();
    // The next recorded measurement, without a division per call.
    let next = |i: &mut usize| {
        *i += 1;
        if *i == n {
            *i = 0;
        }
        black_box(&qs[*i])
    };
    g.bench_function("euler_trig", |b| {
        let mut i = 0;
        b.iter(|| EulerTrig::of(next(&mut i)))
    });
    g.bench_function("euler_trig_c_library", |b| {
        let mut i = 0;
        #[allow(clippy::disallowed_methods)]
        b.iter(|| {
            let q = next(&mut i);
            [q[3].sin_cos(), q[4].sin_cos(), q[5].sin_cos()]
        })
    });
    g.bench_function("euler_trig_lanes", |b| {
        let mut i = 0;
        b.iter(|| {
            let q = next(&mut i);
            math::sin_cos_lanes([q[3], q[4], q[5], 0.0])
        })
    });
    g.bench_function("euler_trig_overhead", |b| {
        let mut i = 0;
        b.iter(|| {
            let q = next(&mut i);
            [q[3], q[4], q[5]]
        })
    });
}

/// Records `first` flying the plant from `x` along `traj` (5000 calls), checks that a replay
/// of the recorded measurements gives the same outputs bit for bit, and times the replay.
/// Returns the measurements.
fn bench_replay<C: Call>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    model: &Model,
    x: State,
    traj: &ZetaTrajectory,
    first: C,
) -> Vec<[f64; 8]> {
    let ext = Wrench::default();
    let mut sim = Sim::new(Arc::new(model.clone()), SimConfig::default(), x).unwrap();
    let mut live = first.clone();
    let mut calls = Vec::new();
    let mut outputs = Vec::new();
    for k in 0..5000 {
        let q = sim.state().q_paper();
        let reference = traj.eval(k as f64 * 1e-3);
        let out = live.call(model, &q, &reference);
        let _ = sim.step(&out.inputs, &ext);
        calls.push((q, reference));
        outputs.push(out);
    }
    let mut replay = first.clone();
    for ((q, r), want) in calls.iter().zip(&outputs) {
        assert_eq!(
            replay.call(model, q, r),
            *want,
            "{name}: the replay left the loop"
        );
    }
    let n = calls.len();
    g.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let mut ctrl = first.clone();
            let t0 = Instant::now();
            for i in 0..iters as usize {
                if i % n == 0 {
                    ctrl.clone_from(&first); // once per 5000 calls
                }
                let (q, r) = &calls[i % n];
                // By reference: a by-value `black_box` would add a copy of the output.
                let out = ctrl.call(black_box(model), black_box(q), r);
                black_box(&out);
            }
            t0.elapsed()
        })
    });
    calls.into_iter().map(|(q, _)| q).collect()
}

criterion_group!(benches, bench);
criterion_main!(benches);

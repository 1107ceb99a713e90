//! Single-thread micro-benchmarks of the simulator issue: one RK4 physics step (four
//! evaluations of the exact floating-base dynamics) and one DOB controller call.

#![allow(clippy::unwrap_used)]

use std::hint::black_box;
use std::sync::Arc;
use std::time::Instant;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::{UnitQuaternion, Vector2, Vector3};
use quadmanip_core::Model;
use quadmanip_core::control::{DobController, DobGains, ZetaTrajectory};
use quadmanip_core::dynamics::{GenVec, Inputs, State, Wrench, crba, rk4_step, state_derivative};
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
    // The call on the states of a real closed loop: the DOB flying the plant along the
    // quintic at 1 kHz, a case every 25 ms (controller, measurement, reference).
    let mut sim = Sim::new(Arc::new(Model::qms()), SimConfig::default(), x).unwrap();
    let q0 = x.q_paper();
    let mut live = DobController::new(DobGains::tuned(), &model, &q0, 0.0).unwrap();
    let mut cases = Vec::new();
    for k in 0..5000 {
        let q = sim.state().q_paper();
        let reference = traj.eval(k as f64 * 1e-3);
        if k % 25 == 0 {
            cases.push((live.clone(), q, reference));
        }
        let out = live.step(&model, &q, &reference, 1e-3);
        let _ = sim.step(&out.inputs, &ext);
    }
    // Each call starts from a recorded case: the copy back costs `dob_state_copy` (below).
    let n = cases.len();
    g.bench_function("dob_controller_call", |b| {
        b.iter_custom(|iters| {
            let mut ctrl = cases[0].0.clone();
            let t0 = Instant::now();
            for i in 0..iters {
                let (c, q, reference) = &cases[i as usize % n];
                ctrl.clone_from(c);
                black_box(ctrl.step(black_box(&model), black_box(q), reference, 1e-3));
            }
            t0.elapsed()
        })
    });
    g.bench_function("dob_state_copy", |b| {
        b.iter_custom(|iters| {
            let mut ctrl = cases[0].0.clone();
            let t0 = Instant::now();
            for i in 0..iters {
                ctrl.clone_from(&cases[i as usize % n].0);
                black_box(&mut ctrl);
            }
            t0.elapsed()
        })
    });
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

criterion_group!(benches, bench);
criterion_main!(benches);

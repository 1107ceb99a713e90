//! The grouped RK4 step (several envs per instruction) against the single-env step: every
//! lane bit for bit, over 10 s episodes of envs that differ in model, payload, inputs and
//! external wrench, through the joint end stops, and with a diverging lane beside healthy ones.

#![allow(clippy::unwrap_used)]

use nalgebra::Vector3;
use quadmanip_core::dynamics::group::{PlantLanes, rk4_step_group, rollout_batch};
use quadmanip_core::dynamics::{Inputs, ModelAt, State, Wrench, rk4_step, rollout};
use quadmanip_core::math;
use quadmanip_core::model::{Model, PlantConfig};

/// A deterministic stream in [-1, 1) (splitmix64).
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

fn models() -> Vec<Model> {
    let base = PlantConfig::qms();
    let mut heavy = base.clone();
    heavy.body.mass *= 1.3;
    heavy.link1.mass *= 0.8;
    heavy.link2.com *= 1.1;
    let mut soft = base.clone();
    soft.joints.stop_stiffness *= 0.5;
    soft.rotors.arm_length *= 0.9;
    soft.gravity = 9.79;
    [base, heavy, soft]
        .into_iter()
        .map(|c| Model::new(c).unwrap())
        .collect()
}

fn bits(x: &State) -> Vec<u64> {
    x.0.iter().map(|v| v.to_bits()).collect()
}

/// Runs `N` envs for `steps` 1 ms steps, grouped and alone, and compares every state.
fn episode<const N: usize>(seed: u64, steps: usize) -> usize {
    let ms = models();
    let payloads = [0.0, 0.12, 0.05, 0.2, 0.0, 0.08, 0.15, 0.01];
    let plants: [ModelAt<'_>; N] = std::array::from_fn(|l| ModelAt {
        model: &ms[l % ms.len()],
        payload_kg: payloads[l % payloads.len()],
    });
    let group = PlantLanes::new(&plants);
    let mut rng = Noise(seed);
    let start = |l: usize, rng: &mut Noise| {
        State::at_rest(
            Vector3::new(rng.next(), rng.next(), 1.0 + rng.next()),
            3.0 * rng.next(),
            [1.2 + 0.5 * rng.next(), 0.4 * rng.next() + 0.1 * l as f64],
        )
    };
    let mut x: [State; N] = std::array::from_fn(|l| start(l, &mut rng));
    let mut resets = 0;
    for k in 0..steps {
        // Rotor thrusts about hover and joint torques up to the limit, changing every 20 ms,
        // ramping within the step (as the motor lag makes them); a wind gust on odd lanes.
        let slow = (k / 20) as u64;
        let mut step_rng = Noise(seed ^ slow.wrapping_mul(0x1234_5678_9ABC));
        let base: [Inputs; N] = std::array::from_fn(|l| {
            let hover = plants[l].model.total_mass(plants[l].payload_kg) * 9.81 / 4.0;
            Inputs {
                rotor: std::array::from_fn(|_| hover * (1.0 + 0.15 * step_rng.next())),
                joint: [1.5 * step_rng.next(), 0.8 * step_rng.next()],
            }
            .saturated(plants[l].model)
        });
        let inputs_at = |s: f64| -> [Inputs; N] {
            std::array::from_fn(|l| {
                let mut u = base[l];
                for f in &mut u.rotor {
                    *f *= 1.0 + 10.0 * s;
                }
                u
            })
        };
        let ext: [Wrench; N] = std::array::from_fn(|l| {
            if l % 2 == 1 {
                Wrench {
                    force_world: Vector3::new(0.3 * math::sin(k as f64 * 1e-3), 0.1, -0.05),
                    torque_world: Vector3::new(0.0, 0.01, 0.002 * l as f64),
                }
            } else {
                Wrench::default()
            }
        });
        let grouped = rk4_step_group(&group, &x, inputs_at, &ext, 1e-3, true);
        for l in 0..N {
            let alone = rk4_step(
                plants[l].model,
                plants[l].payload_kg,
                &x[l],
                |s| inputs_at(s)[l],
                &ext[l],
                1e-3,
                true,
            );
            match (alone, grouped[l]) {
                (Some(a), Some(g)) => {
                    assert_eq!(bits(&a), bits(&g), "lane {l}, step {k}");
                    // Far from the start (a tumble under random inputs): start again.
                    if a.pos_world().norm() > 20.0 || a.vel_world().norm() > 50.0 {
                        x[l] = start(l, &mut rng);
                        resets += 1;
                    } else {
                        x[l] = a;
                    }
                }
                (None, None) => {
                    x[l] = start(l, &mut rng);
                    resets += 1;
                }
                (a, g) => panic!("lane {l}, step {k}: alone {a:?}, grouped {g:?}"),
            }
        }
    }
    resets
}

#[test]
fn four_lanes_are_four_single_envs_bit_for_bit_over_10_s() {
    episode::<4>(7, 10_000);
}

#[test]
fn eight_lanes_and_odd_widths_agree_too() {
    episode::<8>(11, 3_000);
    episode::<3>(13, 3_000);
    episode::<1>(17, 3_000);
}

#[test]
fn a_diverging_lane_leaves_the_others_untouched() {
    let model = Model::qms();
    let plants = [ModelAt {
        model: &model,
        payload_kg: 0.0,
    }; 4];
    let group = PlantLanes::new(&plants);
    let ok = State::at_rest(Vector3::new(0.0, 0.0, 1.0), 0.3, [1.0, 0.2]);
    let mut bad = ok;
    bad.0[9] = f64::NAN;
    let mut huge = ok;
    huge.0[12] = 1e300;
    let x = [ok, bad, ok, huge];
    let hover = Inputs::uniform_thrust(model.total_mass(0.0) * 9.81 / 4.0);
    let out = rk4_step_group(
        &group,
        &x,
        |_| [hover; 4],
        &[Wrench::default(); 4],
        1e-3,
        true,
    );
    let alone = rk4_step(&model, 0.0, &ok, |_| hover, &Wrench::default(), 1e-3, true).unwrap();
    assert!(out[1].is_none() && out[3].is_none(), "{out:?}");
    assert_eq!(bits(&out[0].unwrap()), bits(&alone));
    assert_eq!(bits(&out[2].unwrap()), bits(&alone));
}

#[test]
fn a_batch_rollout_is_each_trajectory_alone() {
    let model = Model::qms();
    let (b, t) = (6, 500);
    let mut rng = Noise(23);
    let x0: Vec<State> = (0..b)
        .map(|_| {
            State::at_rest(
                Vector3::new(rng.next(), rng.next(), 1.0),
                rng.next(),
                [1.3, 0.2],
            )
        })
        .collect();
    let hover = model.total_mass(0.1) * 9.81 / 4.0;
    let inputs: Vec<f64> = (0..b * t)
        .flat_map(|_| {
            let r = [0; 4].map(|_| hover * (1.0 + 0.1 * rng.next()));
            [r[0], r[1], r[2], r[3], 0.3 * rng.next(), 0.1 * rng.next()]
        })
        .collect();
    let mut out = vec![0.0; b * (t + 1) * 17];
    rollout_batch(&model, 0.1, &x0, &inputs, 1e-3, &mut out).unwrap();
    for j in 0..b {
        let mut alone = vec![0.0; (t + 1) * 17];
        rollout(
            &model,
            0.1,
            &x0[j],
            &inputs[j * t * 6..][..t * 6],
            1e-3,
            &mut alone,
        )
        .unwrap();
        let got = &out[j * (t + 1) * 17..][..(t + 1) * 17];
        assert!(
            got.iter()
                .zip(&alone)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "trajectory {j}"
        );
    }

    // Wrong shapes and non-finite inputs are errors naming them; a divergence names the
    // trajectory and the others still run to the end.
    let err = rollout_batch(&model, 0.1, &x0, &inputs[..6], 1e-3, &mut out).unwrap_err();
    assert!(err.to_string().contains("B = 6"), "{err}");
    let mut bad = inputs.clone();
    bad[(4 * t + 7) * 6 + 2] = f64::NAN;
    let err = rollout_batch(&model, 0.1, &x0, &bad, 1e-3, &mut out).unwrap_err();
    assert!(
        err.to_string().contains("trajectory 4, step 7, input 2"),
        "{err}"
    );
    let mut wild = x0.clone();
    wild[5].0[12] = 1e300;
    let mut out2 = vec![0.0; b * (t + 1) * 17];
    let err = rollout_batch(&model, 0.1, &wild, &inputs, 1e-3, &mut out2).unwrap_err();
    assert!(err.to_string().contains("trajectory 5"), "{err}");
    assert_eq!(out2[..5 * (t + 1) * 17], out[..5 * (t + 1) * 17]);
}

/// The RK4 step compiled for the build's baseline (`rk4_step_of` inlined here) equals the one
/// the dispatch runs (AVX2 on a CPU with it, the stages around an out-of-line derivative), bit
/// for bit, for one env and for a group: the dispatch changes speed only.
#[test]
fn the_baseline_build_is_the_dispatched_one_bit_for_bit() {
    use quadmanip_core::dynamics::group::{actuation, ext_wrench, lane_state, to_lanes};
    use quadmanip_core::dynamics::{Actuation, ExtWrench, rk4_step_of};
    let ms = models();
    let plants: [ModelAt<'_>; 4] = std::array::from_fn(|l| ModelAt {
        model: &ms[l % ms.len()],
        payload_kg: 0.05 * l as f64,
    });
    let group = PlantLanes::new(&plants);
    let mut rng = Noise(29);
    let mut x: [State; 4] = std::array::from_fn(|l| {
        State::at_rest(
            Vector3::new(0.0, 0.0, 1.0),
            rng.next(),
            [1.2, 0.1 * l as f64],
        )
    });
    for k in 0..3_000 {
        let u: [Inputs; 4] = std::array::from_fn(|l| {
            let hover = plants[l].model.total_mass(plants[l].payload_kg) * 9.81 / 4.0;
            Inputs {
                rotor: std::array::from_fn(|_| hover * (1.0 + 0.1 * rng.next())),
                joint: [rng.next(), 0.5 * rng.next()],
            }
            .saturated(plants[l].model)
        });
        let ext: [Wrench; 4] = std::array::from_fn(|l| Wrench {
            force_world: Vector3::new(0.2 * rng.next(), 0.0, 0.1 * l as f64),
            torque_world: Vector3::zeros(),
        });
        // One env: the baseline build of the generic step against `rk4_step`'s dispatch.
        for l in 0..4 {
            let a = [u[l]; 3].map(Actuation::from);
            let (base, ok) = rk4_step_of(
                &plants[l],
                &x[l].0,
                &a,
                &ExtWrench::from(&ext[l]),
                1e-3,
                true,
            );
            let dispatched = rk4_step(
                plants[l].model,
                plants[l].payload_kg,
                &x[l],
                |_| u[l],
                &ext[l],
                1e-3,
                true,
            )
            .unwrap();
            assert!(ok, "step {k}, env {l}");
            assert_eq!(bits(&State(base)), bits(&dispatched), "step {k}, env {l}");
        }
        // The group: the same for its lanes.
        let (base, _) = rk4_step_of(
            &group,
            &to_lanes(&x),
            &[actuation(&u); 3],
            &ext_wrench(&ext),
            1e-3,
            true,
        );
        let dispatched = rk4_step_group(&group, &x, |_| u, &ext, 1e-3, true);
        for l in 0..4 {
            let d = dispatched[l].unwrap();
            assert_eq!(bits(&lane_state(&base, l)), bits(&d), "step {k}, lane {l}");
            x[l] = d;
        }
    }
}

//! The options an env offers learners: the `residual` action mode (a correction on top of the
//! DOB), hover-centred `motor` actions and the bounded `precision` reward term.

#![allow(clippy::unwrap_used)]

use quadmanip_core::batch::{AutoReset, Batch};
use quadmanip_core::control::DobGains;
use quadmanip_core::env::{ActionMode, EnvConfig, MotorCenter};
use quadmanip_core::math;
use quadmanip_core::rng::Rng;
use quadmanip_core::task::TaskKind;

fn batch(cfg: EnvConfig, n: usize, seed: u64) -> Batch {
    Batch::new(cfg, n, seed, AutoReset::NextStep, None).unwrap()
}

/// A zero residual is the paper's controller: step for step, bit for bit, the `setpoint`
/// mode driven by its reference action (the `dob` policy of the benchmark), on every task,
/// with the measurement noise on, across auto-resets.
#[test]
fn a_zero_residual_is_the_dob_tracking_the_reference_bit_for_bit() {
    for task in TaskKind::ALL {
        let mut sp_cfg = EnvConfig::new(task, ActionMode::Setpoint);
        sp_cfg.noise.enabled = true;
        let mut res_cfg = EnvConfig::new(task, ActionMode::Residual);
        res_cfg.noise.enabled = true;
        // Short episodes so that the run crosses resets.
        for c in [&mut sp_cfg, &mut res_cfg] {
            c.episode_seconds = c.episode_seconds.min(8.0);
        }
        let n = 3;
        let mut sp = batch(sp_cfg, n, 11);
        let mut res = batch(res_cfg, n, 11);
        let zeros = vec![0.0f32; n * res.spec().act_dim];
        let (dsp, dres) = (sp.spec().obs_dim, res.spec().obs_dim);
        let steps = (8.0 / sp.spec().control_dt) as usize + 60;
        for k in 0..steps {
            let a = sp.reference_actions().to_vec();
            sp.step(&a).unwrap();
            res.step(&zeros).unwrap();
            for i in 0..n {
                // The observations agree but for the previous action (a set point there,
                // the zero residual here).
                let base = quadmanip_core::env::OBS_BASE;
                let o_sp = &sp.observations()[i * dsp..i * dsp + base];
                let o_res = &res.observations()[i * dres..i * dres + base];
                let same = o_sp
                    .iter()
                    .zip(o_res)
                    .all(|(x, y)| x.to_bits() == y.to_bits());
                assert!(same, "{task}, env {i}, step {k}: observations differ");
                let (a, b) = (sp.info(i).unwrap(), res.info(i).unwrap());
                assert_eq!(a.pos_err.to_bits(), b.pos_err.to_bits(), "{task} {i} {k}");
                assert_eq!(a.termination, b.termination, "{task} {i} {k}");
                assert_eq!(a.success, b.success, "{task} {i} {k}");
            }
        }
        assert!(res.reference_actions().iter().all(|v| *v == 0.0));
    }
}

/// A constant residual `r` on Z̈ is an acceleration bias the outer PD (eq. 20) must hold
/// against: at rest its error settles at `e = −r/K_P` (the DOB makes the plant follow
/// q̈_des = K_P·e + r). The residual reaches the plant with the right sign and size.
#[test]
fn a_constant_residual_shifts_the_steady_state_by_r_over_kp() {
    let mut cfg = EnvConfig::new(TaskKind::Reach, ActionMode::Residual);
    cfg.reach.terminate_on_success = false;
    let kp = DobGains::tuned().kp_zeta[2];
    let mut a = [0.0f32; 6];
    a[2] = 0.5; // r = 0.5 m/s² (residual_scale 1)
    let r = 0.5 * cfg.actions.residual_scale[2];
    let mut with = batch(cfg.clone(), 1, 5);
    let mut without = batch(cfg, 1, 5);
    for _ in 0..500 {
        with.step(&a).unwrap();
        without.step(&[0.0; 6]).unwrap();
    }
    let z = |b: &Batch| b.env(0).unwrap().sim().state().pos_world().z;
    let shift = z(&with) - z(&without);
    let expected = r / kp;
    assert!(
        (shift - expected).abs() < 0.1 * expected,
        "Z shift {shift} m, expected r/K_P = {expected} m"
    );
}

#[test]
fn residual_mode_refuses_fmrlc() {
    let ov = serde_json::json!({"controller": "fmrlc"});
    let e = EnvConfig::with_overrides(TaskKind::Reach, ActionMode::Residual, &ov)
        .and_then(|c| c.validate());
    assert!(e.unwrap_err().to_string().contains("controller"));
}

/// Hover-centred motor actions: a zero action holds the nominal plant's weight (the body
/// barely moves in the first 0.2 s, where mid-range thrust climbs at ~3.5 m/s²), and the
/// motor-mode reference, encoded for either centre, flies the same episode (up to the f32
/// rounding of its actions).
#[test]
fn hover_centred_motor_actions_hover_at_zero_and_keep_the_reference() {
    let mut hover = EnvConfig::new(TaskKind::Reach, ActionMode::Motor);
    hover.actions.motor_center = MotorCenter::Hover;
    let range = EnvConfig::new(TaskKind::Reach, ActionMode::Motor);
    let climb = |cfg: &EnvConfig| {
        let mut b = batch(cfg.clone(), 1, 2);
        let z0 = b.env(0).unwrap().sim().state().pos_world().z;
        for _ in 0..10 {
            b.step(&[0.0; 6]).unwrap();
        }
        b.env(0).unwrap().sim().state().pos_world().z - z0
    };
    let (dz_hover, dz_range) = (climb(&hover), climb(&range));
    // ½·a·t² at t = 0.2 s: 3.5 m/s² climbs 7 cm.
    assert!(dz_range > 0.05, "mid-range thrust climbed {dz_range} m");
    assert!(dz_hover.abs() < 0.01, "hover thrust moved {dz_hover} m");

    flies_the_reference_like_rotor_actions(hover);
}

/// The `motor` reference encoded in `cfg`'s action coordinates flies the episodes of the
/// default rotor coordinates (to the f32 rounding of its actions) and succeeds.
fn flies_the_reference_like_rotor_actions(mut cfg: EnvConfig) {
    let mut rotors = EnvConfig::new(TaskKind::Reach, ActionMode::Motor);
    rotors.reach.terminate_on_success = false;
    cfg.reach.terminate_on_success = false;
    let (mut a, mut b) = (batch(cfg, 4, 8), batch(rotors, 4, 8));
    for _ in 0..300 {
        let (ra, rb) = (
            a.reference_actions().to_vec(),
            b.reference_actions().to_vec(),
        );
        a.step(&ra).unwrap();
        b.step(&rb).unwrap();
    }
    for i in 0..4 {
        let (ea, eb) = (a.info(i).unwrap().pos_err, b.info(i).unwrap().pos_err);
        assert!((ea - eb).abs() < 1e-3, "env {i}: {ea} vs {eb}");
        assert!(a.info(i).unwrap().success, "env {i}: no success");
    }
}

/// Wrench-coordinate motor actions are the plus-layout rotor map's inverse: the rotor
/// thrusts a step commands give back the action's collective thrust (about hover) and body
/// torques exactly; a zero action hovers; the reference, encoded in wrench coordinates, flies
/// the same episode as in rotor coordinates.
#[test]
fn wrench_motor_actions_are_the_rotor_maps_inverse_and_keep_the_reference() {
    let s = [4.0, 0.5, 0.5, 0.1];
    let mut wrench = EnvConfig::new(TaskKind::Reach, ActionMode::Motor);
    wrench.actions.motor_wrench_scale = Some(s);
    let mut b = batch(wrench.clone(), 1, 2);
    let z0 = b.env(0).unwrap().sim().state().pos_world().z;
    for _ in 0..10 {
        b.step(&[0.0; 6]).unwrap();
    }
    let dz = b.env(0).unwrap().sim().state().pos_world().z - z0;
    assert!(dz.abs() < 0.01, "a zero wrench action moved {dz} m");

    let a: [f32; 6] = [0.125, 0.25, -0.375, 0.5, 0.0, 0.0];
    b.step(&a).unwrap();
    let sim = b.env(0).unwrap().sim();
    let m = sim.model();
    let (r, f) = (&m.config.rotors, sim.rotor_thrust());
    let hover = m.total_mass(0.0) * m.config.gravity / 4.0;
    let got = [
        f.iter().sum::<f64>() - 4.0 * hover,
        r.arm_length * (f[1] - f[3]),
        r.arm_length * (f[2] - f[0]),
        r.yaw_moment_coeff * (-f[0] + f[1] - f[2] + f[3]),
    ];
    for k in 0..4 {
        let want = f64::from(a[k]) * s[k];
        assert!((got[k] - want).abs() < 1e-12, "component {k}: {got:?}");
    }

    flies_the_reference_like_rotor_actions(wrench);
    let mut bad = EnvConfig::new(TaskKind::Reach, ActionMode::Motor);
    bad.actions.motor_wrench_scale = Some([4.0, 0.0, 0.5, 0.1]);
    let err = Batch::new(bad, 1, 0, AutoReset::NextStep, None).unwrap_err();
    assert!(
        err.to_string().contains("actions.motor_wrench_scale[1]"),
        "{err}"
    );
    let mut both = EnvConfig::new(TaskKind::Reach, ActionMode::Motor);
    both.actions.motor_wrench_scale = Some(s);
    both.actions.motor_center = MotorCenter::Hover;
    let err = Batch::new(both, 1, 0, AutoReset::NextStep, None).unwrap_err();
    assert!(err.to_string().contains("actions.motor_center"), "{err}");
}

/// `actions.motor_joint_scale`: a joint action is a torque of `a·s_j`, so that scaled actions
/// fly the default's episode bit for bit (powers of two keep every product exact), the
/// reference encodes its torques by the same scale and still flies its episode (also about
/// the gravity feed-forward of `motor_gravity_feedforward`), and a
/// non-positive scale is a config error naming the entry.
#[test]
fn the_joint_scale_is_torque_per_unit_action_and_keeps_the_reference() {
    let mut scaled = EnvConfig::new(TaskKind::Reach, ActionMode::Motor);
    scaled.actions.motor_joint_scale = Some([0.75, 0.375]);
    let default = EnvConfig::new(TaskKind::Reach, ActionMode::Motor);
    let (mut a, mut b) = (batch(default, 2, 5), batch(scaled, 2, 5));
    let mut rng = Rng::new(3, 0);
    for k in 0..200 {
        let mut act_a = vec![0.0f32; 12];
        let mut act_b = vec![0.0f32; 12];
        for i in 0..2 {
            for j in 0..4 {
                let r = rng.uniform_in(-0.1, 0.1) as f32;
                act_a[6 * i + j] = r;
                act_b[6 * i + j] = r;
            }
            // Default torque 1.5·a; scaled 0.75·(2a) and 0.375·(4a): the same torques.
            let t = [
                (k % 7) as f32 / 64.0 - 0.05,
                0.03125 - (k % 5) as f32 / 128.0,
            ];
            act_a[6 * i + 4] = t[0];
            act_a[6 * i + 5] = t[1];
            act_b[6 * i + 4] = 2.0 * t[0];
            act_b[6 * i + 5] = 4.0 * t[1];
        }
        a.step(&act_a).unwrap();
        b.step(&act_b).unwrap();
        assert_eq!(a.observations().len(), b.observations().len());
        for (x, y) in a.observations().iter().zip(b.observations()) {
            // prev_action differs by the scale; the state and errors agree bit for bit.
            if x.to_bits() != y.to_bits() {
                let d = a.spec().obs_dim;
                let names = &a.spec().obs_names;
                let i = a
                    .observations()
                    .iter()
                    .zip(b.observations())
                    .position(|(x, y)| x.to_bits() != y.to_bits())
                    .unwrap();
                assert!(
                    names[i % d].starts_with("prev_tau"),
                    "step {k}: {} differs",
                    names[i % d]
                );
            }
        }
    }
    let mut wide = EnvConfig::new(TaskKind::Reach, ActionMode::Motor);
    wide.actions.motor_joint_scale = Some([3.0, 3.0]);
    flies_the_reference_like_rotor_actions(wide.clone());
    // The gravity feed-forward moves the actions' origin, not what the reference does.
    wide.actions.motor_wrench_scale = Some([4.0, 0.5, 0.5, 0.1]);
    wide.actions.motor_gravity_feedforward = true;
    flies_the_reference_like_rotor_actions(wide);
    let mut bad = EnvConfig::new(TaskKind::Reach, ActionMode::Motor);
    bad.actions.motor_joint_scale = Some([0.5, -1.0]);
    let err = Batch::new(bad, 1, 0, AutoReset::NextStep, None).unwrap_err();
    assert!(
        err.to_string().contains("actions.motor_joint_scale[1]"),
        "{err}"
    );
}

/// `precision = w·mean_k (exp(−e_p/s_p,k) + exp(−e_o/s_o,k))/2` of the step's errors, in
/// [0, w], and the reward still the exact sum of its terms.
#[test]
fn the_precision_term_is_its_formula_and_bounded() {
    let ov = serde_json::json!({
        "reward": {"pos": 0.0, "ori": 0.0, "precision": 2.0,
                   "precision_scale": [[0.1, 0.3], [0.01, 0.05]]},
        "reach": {"terminate_on_success": false}
    });
    let cfg = EnvConfig::with_overrides(TaskKind::Reach, ActionMode::Dob, &ov).unwrap();
    let mut b = batch(cfg, 4, 1);
    let mut rng = Rng::new(3, 3);
    let mut near = 0.0f64;
    for k in 0..400 {
        let act: Vec<f32> = if k % 3 == 0 && k < 200 {
            (0..24).map(|_| rng.uniform_in(-1.0, 1.0) as f32).collect()
        } else {
            b.reference_actions().to_vec()
        };
        b.step(&act).unwrap();
        for i in 0..4 {
            let info = b.info(i).unwrap();
            let t = info.reward_terms;
            let (e, o) = (info.pos_err, info.ori_err);
            let coarse = 0.5 * (math::exp(-e / 0.1) + math::exp(-o / 0.3));
            let fine = 0.5 * (math::exp(-e / 0.01) + math::exp(-o / 0.05));
            let want = 2.0 * (coarse + fine) / 2.0;
            assert!((t.precision - want).abs() <= 1e-15 * want.max(1.0));
            assert!((0.0..=2.0).contains(&t.precision));
            assert_eq!(t.sum().to_bits(), info.reward.to_bits());
            assert_eq!(t.pos, 0.0);
            near = near.max(t.precision);
        }
    }
    // The reference reaches the goals: the term nears its bound.
    assert!(near > 1.6, "largest precision term {near}");
    for (bad, field) in [
        (
            serde_json::json!([[0.0, 0.3]]),
            "reward.precision_scale[0][0]",
        ),
        (serde_json::json!([]), "reward.precision_scale"),
        (serde_json::json!([0.1, 0.3]), "reward.precision_scale"),
    ] {
        let ov = serde_json::json!({"reward": {"precision_scale": bad}});
        let e = EnvConfig::with_overrides(TaskKind::Reach, ActionMode::Dob, &ov).unwrap_err();
        assert!(e.to_string().contains(field), "{e}");
    }
}

/// `body_rate = −w_b·‖ω_B‖²`, `joint_rate = −w_j·‖θ̇‖²` of the true state at the step
/// boundary; with them on, every other term, the observations and the dynamics are bit for bit
/// those of the env without them (the penalty changes only the reward), and the reward is
/// still the exact sum of its terms.
#[test]
fn the_rate_terms_are_their_formula_and_change_nothing_else() {
    let ov = serde_json::json!({"reward": {"body_rate": 0.01, "joint_rate": 0.002}});
    let on = EnvConfig::with_overrides(TaskKind::Reach, ActionMode::Motor, &ov).unwrap();
    let off = EnvConfig::new(TaskKind::Reach, ActionMode::Motor);
    let n = 3;
    let (mut a, mut b) = (batch(on, n, 5), batch(off, n, 5));
    let mut rng = Rng::new(7, 7);
    let (mut most_body, mut most_joint) = (0.0f64, 0.0f64);
    for k in 0..300 {
        let act: Vec<f32> = if k % 4 == 0 {
            (0..n * 6)
                .map(|_| rng.uniform_in(-1.0, 1.0) as f32)
                .collect()
        } else {
            b.reference_actions().to_vec()
        };
        a.step(&act).unwrap();
        b.step(&act).unwrap();
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(a.observations()), bits(b.observations()), "step {k}");
        for i in 0..n {
            let (ia, ib) = (a.info(i).unwrap(), b.info(i).unwrap());
            let (ta, tb) = (ia.reward_terms.to_array(), ib.reward_terms.to_array());
            for j in 0..9 {
                assert_eq!(ta[j].to_bits(), tb[j].to_bits(), "step {k}, term {j}");
            }
            assert_eq!((tb[9], tb[10]), (0.0, 0.0));
            assert_eq!(ia.reward_terms.sum().to_bits(), ia.reward.to_bits());
            if a.was_reset(i) {
                continue;
            }
            let x = a.env(i).unwrap().sim().state();
            let w = x.omega_body();
            let [d1, d2] = x.theta_dot();
            let body = -0.01 * (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
            let joint = -0.002 * (d1 * d1 + d2 * d2);
            assert!((ia.reward_terms.body_rate - body).abs() <= 1e-15 * body.abs().max(1e-300));
            assert!((ia.reward_terms.joint_rate - joint).abs() <= 1e-15 * joint.abs().max(1e-300));
            most_body = most_body.max(-body);
            most_joint = most_joint.max(-joint);
        }
    }
    // The random actions move the body and the arm: the terms are not idle.
    assert!(
        most_body > 1e-3 && most_joint > 1e-4,
        "{most_body} {most_joint}"
    );
    for (k, field) in ["reward.body_rate", "reward.joint_rate"].iter().enumerate() {
        let mut cfg = EnvConfig::new(TaskKind::Reach, ActionMode::Motor);
        *[&mut cfg.reward.body_rate, &mut cfg.reward.joint_rate][k] = f64::INFINITY;
        let e = cfg.validate().unwrap_err();
        assert!(e.to_string().contains(field), "{e}");
    }
}

/// `reach.start_at_goal = 1`: every episode starts at rest at the goal's IK, so the
/// end-effector is on the goal (FK of the IK) and the reference holds it there; at 0.5
/// about half do.
#[test]
fn episodes_can_start_at_the_goal() {
    let mut cfg = EnvConfig::new(TaskKind::Reach, ActionMode::Setpoint);
    cfg.reach.start_at_goal = 1.0;
    let b = batch(cfg.clone(), 16, 4);
    let names = &b.spec().obs_names;
    let dx = names.iter().position(|n| n == "dx_goal").unwrap();
    let d = b.spec().obs_dim;
    for i in 0..16 {
        let o = &b.observations()[i * d..(i + 1) * d];
        let e = (o[dx].powi(2) + o[dx + 1].powi(2) + o[dx + 2].powi(2)).sqrt();
        assert!(e < 1e-5, "env {i}: starts {e} m from the goal");
    }
    cfg.reach.start_at_goal = 0.5;
    let b = batch(cfg, 200, 4);
    let at_goal = (0..200)
        .filter(|i| {
            let o = &b.observations()[i * d..(i + 1) * d];
            o[dx].abs() + o[dx + 1].abs() + o[dx + 2].abs() < 1e-4
        })
        .count();
    assert!(
        (70..=130).contains(&at_goal),
        "{at_goal} of 200 at the goal"
    );
    let bad = serde_json::json!({"reach": {"start_at_goal": 1.5}});
    let e = EnvConfig::with_overrides(TaskKind::Reach, ActionMode::Dob, &bad).unwrap_err();
    assert!(e.to_string().contains("reach.start_at_goal"), "{e}");
}

/// `observation.fine_error_scale`: 12 more entries after the previous action, each
/// `tanh(e/s)` of its goal error, named and bounded; the rest of the observation unchanged.
#[test]
fn fine_error_entries_are_tanh_of_the_goal_errors() {
    use quadmanip_core::env::{FINE_ERROR_ENTRIES, OBS_BASE};
    let plain = EnvConfig::new(TaskKind::Reach, ActionMode::Dob);
    let mut fine = plain.clone();
    fine.observation.fine_error_scale = Some([0.02, 0.05]);
    let mut a = batch(plain, 2, 6);
    let mut b = batch(fine, 2, 6);
    let (da, db) = (a.spec().obs_dim, b.spec().obs_dim);
    assert_eq!(db, da + 12);
    assert_eq!(b.spec().obs_names[da], "fine_dx_goal");
    assert_eq!(b.spec().obs_names[db - 1], "fine_dtheta2_goal_q");
    assert_eq!(b.spec().obs_low[da..], [-1.0; 12]);
    for _ in 0..200 {
        let r = a.reference_actions().to_vec();
        a.step(&r).unwrap();
        b.step(&r).unwrap();
        for i in 0..2 {
            let oa = &a.observations()[i * da..(i + 1) * da];
            let ob = &b.observations()[i * db..(i + 1) * db];
            assert_eq!(oa, &ob[..da]);
            for (k, (name, length)) in FINE_ERROR_ENTRIES.iter().enumerate() {
                let j = a.spec().obs_names.iter().position(|n| n == name).unwrap();
                assert!(j < OBS_BASE);
                let s = if *length { 0.02 } else { 0.05 };
                let want = math::tanh(f64::from(oa[j]) / s) as f32;
                assert_eq!(ob[da + k].to_bits(), want.to_bits(), "{name}");
            }
        }
    }
    let bad = serde_json::json!({"observation": {"fine_error_scale": [0.0, 1.0]}});
    let e = EnvConfig::with_overrides(TaskKind::Reach, ActionMode::Dob, &bad).unwrap_err();
    assert!(
        e.to_string().contains("observation.fine_error_scale[0]"),
        "{e}"
    );
}

/// `observation.heading_frame`: the horizontal goal error and velocity rotated by −ψ — a
/// rotation, so turning them back by the observed `sin_psi, cos_psi` gives the world-frame
/// entries — then, with the fine scale, `tanh` of the error; everything before unchanged.
#[test]
fn heading_frame_entries_are_the_world_ones_turned_by_minus_psi() {
    use quadmanip_core::env::{FINE_HEADING_ENTRIES, HEADING_ENTRIES};
    let mut plain = EnvConfig::new(TaskKind::Reach, ActionMode::Dob);
    plain.observation.fine_error_scale = Some([0.02, 0.05]);
    let mut head = plain.clone();
    head.observation.heading_frame = true;
    let n = 4;
    let mut a = batch(plain, n, 8);
    let mut b = batch(head.clone(), n, 8);
    let (da, db) = (a.spec().obs_dim, b.spec().obs_dim);
    assert_eq!(db, da + 6);
    let names: Vec<&str> = HEADING_ENTRIES
        .iter()
        .chain(FINE_HEADING_ENTRIES.iter())
        .copied()
        .collect();
    assert_eq!(b.spec().obs_names[da..], names);
    assert_eq!(b.spec().obs_low[da + 4..], [-1.0; 2]);
    let at = |name: &str| a.spec().obs_names.iter().position(|n| n == name).unwrap();
    let (sp, cp, ex, ey, vx, vy) = (
        at("sin_psi"),
        at("cos_psi"),
        at("dX_goal_q"),
        at("dY_goal_q"),
        at("vX"),
        at("vY"),
    );
    let mut yaws = Vec::new();
    for _ in 0..150 {
        let r = a.reference_actions().to_vec();
        a.step(&r).unwrap();
        b.step(&r).unwrap();
        for i in 0..n {
            let oa = &a.observations()[i * da..(i + 1) * da];
            let ob = &b.observations()[i * db..(i + 1) * db];
            assert_eq!(oa, &ob[..da]);
            let f = |k: usize| f64::from(ob[k]);
            let (s, c) = (f(sp), f(cp));
            yaws.push(math::atan2(s, c));
            let h = &ob[da..];
            let g = |k: usize| f64::from(h[k]);
            for (hx, hy, wx, wy) in [(0, 1, ex, ey), (2, 3, vx, vy)] {
                let scale = 1.0 + f(wx).abs() + f(wy).abs();
                assert!((c * g(hx) - s * g(hy) - f(wx)).abs() < 1e-5 * scale);
                assert!((s * g(hx) + c * g(hy) - f(wy)).abs() < 1e-5 * scale);
            }
            for k in 0..2 {
                assert!((math::tanh(g(k) / 0.02) - g(4 + k)).abs() < 1e-5);
            }
        }
    }
    // The episodes start at any yaw: the test turns the entries through a real rotation.
    assert!(yaws.iter().any(|y| y.abs() > 1.0), "{yaws:?}");
    // Without the fine scale the two `fine_h_*` entries are not there.
    head.observation.fine_error_scale = None;
    let c = batch(head, 1, 8);
    let base = EnvConfig::new(TaskKind::Reach, ActionMode::Dob);
    assert_eq!(c.spec().obs_dim, batch(base, 1, 8).spec().obs_dim + 4);
}

/// `observation.error_integral`: each step adds the step's observed ζ goal error times the
/// agent step while the ζ position error is inside the band (nothing outside), held within
/// `±scale`, observed as `integral/scale`; zero after every reset; with `heading_frame` it
/// integrates the heading-frame pair; carried bit for bit by a saved state.
#[test]
fn the_error_integral_sums_the_observed_goal_error_inside_the_band() {
    for heading in [false, true] {
        error_integral_case(heading);
    }
}

fn error_integral_case(heading: bool) {
    use quadmanip_core::env::{ErrorIntegral, INTEGRAL_ENTRIES, INTEGRAL_HEADING_NAMES};
    let mut plain = EnvConfig::new(TaskKind::Reach, ActionMode::Dob);
    plain.observation.heading_frame = heading;
    plain.episode_seconds = 4.0; // so that the run crosses resets
    let mut cfg = plain.clone();
    let (sp, sa, band) = (0.004, 0.01, 0.05);
    cfg.observation.error_integral = Some(ErrorIntegral {
        scale: [sp, sa],
        band,
    });
    let n = 4;
    let mut a = batch(plain, n, 5);
    let mut b = batch(cfg.clone(), n, 5);
    let (da, db) = (a.spec().obs_dim, b.spec().obs_dim);
    assert_eq!(db, da + 6);
    let mut names: Vec<&str> = INTEGRAL_ENTRIES.iter().map(|(n, _)| *n).collect();
    if heading {
        names[..2].copy_from_slice(&INTEGRAL_HEADING_NAMES);
    }
    assert_eq!(b.spec().obs_names[da..], names);
    assert_eq!(b.spec().obs_low[da..], [-1.0; 6]);
    assert_eq!(b.spec().obs_high[da..], [1.0; 6]);
    let at = |name: &str| a.spec().obs_names.iter().position(|n| n == name).unwrap();
    let (ex, ey) = if heading {
        ("h_dX_goal_q", "h_dY_goal_q")
    } else {
        ("dX_goal_q", "dY_goal_q")
    };
    let errs: Vec<usize> = [
        ex,
        ey,
        "dZ_goal_q",
        "dpsi_goal_q",
        "dtheta1_goal_q",
        "dtheta2_goal_q",
    ]
    .iter()
    .map(|n| at(n))
    .collect();
    let dt = a.spec().control_dt;
    let scale = |k: usize| if INTEGRAL_ENTRIES[k].1 { sp } else { sa };
    let (mut inside, mut outside, mut held, mut resets) = (0, 0, 0, 0);
    let mut prev: Vec<f32> = b.observations().to_vec();
    assert!(prev.chunks(db).all(|o| o[da..].iter().all(|v| *v == 0.0)));
    let mut saved = None;
    for step in 0..400 {
        let r = a.reference_actions().to_vec();
        a.step(&r).unwrap();
        b.step(&r).unwrap();
        if step == 150 {
            saved = Some(b.state());
        }
        for i in 0..n {
            let oa = &a.observations()[i * da..(i + 1) * da];
            let ob = &b.observations()[i * db..(i + 1) * db];
            assert_eq!(oa, &ob[..da], "everything before the integral unchanged");
            if b.was_reset(i) {
                resets += 1;
                assert!(ob[da..].iter().all(|v| *v == 0.0), "zero after a reset");
                continue;
            }
            let e: Vec<f64> = errs.iter().map(|&j| f64::from(ob[j])).collect();
            let ep = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
            if (ep - band).abs() < 1e-5 {
                continue; // too close to the band's edge to tell from f32 entries
            }
            let before = &prev[i * db + da..(i + 1) * db];
            for k in 0..6 {
                let s = scale(k);
                let was = f64::from(before[k]) * s;
                let want = if ep < band {
                    (was + e[k] * dt).clamp(-s, s)
                } else {
                    was
                };
                let got = f64::from(ob[da + k]) * s;
                assert!(
                    (got - want).abs() < 1e-6 * s + 1e-5 * e[k].abs() * dt,
                    "env {i}, step {step}, {}: {got} vs {want}",
                    INTEGRAL_ENTRIES[k].0
                );
                if ep < band && want.abs() == s {
                    held += 1;
                }
            }
            if ep < band {
                inside += 1;
            } else {
                outside += 1;
            }
        }
        prev.copy_from_slice(b.observations());
    }
    // The run exercised every branch: the approach (nothing added), the hold, a bound, resets.
    assert!(
        inside > 100 && outside > 100 && held > 0 && resets > 0,
        "{inside} {outside} {held} {resets}"
    );
    // A saved state carries the integral: the same continuation, bit for bit.
    let saved = saved.unwrap();
    let mut c = Batch::from_state(&saved, None).unwrap();
    let mut d = Batch::from_state(&saved, None).unwrap();
    let zeros = vec![0.0f32; n * c.spec().act_dim];
    c.step(&zeros).unwrap();
    d.step(&zeros).unwrap();
    assert!(
        c.observations()
            .iter()
            .zip(d.observations())
            .all(|(x, y)| x.to_bits() == y.to_bits())
    );
    assert!(
        c.observations()
            .chunks(db)
            .any(|o| o[da..].iter().any(|v| *v != 0.0))
    );
    for (field, bad) in [
        (
            "observation.error_integral.scale[1]",
            serde_json::json!({"scale": [1.0, 0.0]}),
        ),
        (
            "observation.error_integral.band",
            serde_json::json!({"scale": [1.0, 1.0], "band": -1.0}),
        ),
    ] {
        let o = serde_json::json!({"observation": {"error_integral": bad}});
        let e = EnvConfig::with_overrides(TaskKind::Reach, ActionMode::Dob, &o).unwrap_err();
        assert!(e.to_string().contains(field), "{e}");
    }
}

/// `actions.residual_washout`: the correction reaching the DOB is the action's residual minus
/// its low-pass, whose state the policy sees as `lp_res_*` (exactly its recursion, zero after
/// a reset and carried by a saved state). A step passes at once and a held residual fades:
/// the plant's Z offset is the `r/K_P` of the plain mode at first, nearly none a few τ later.
/// A zero residual is the plain mode bit for bit; in another mode the option is refused.
#[test]
fn the_residual_washout_passes_steps_and_fades_constant_corrections() {
    let mut plain = EnvConfig::new(TaskKind::Reach, ActionMode::Residual);
    plain.reach.terminate_on_success = false;
    let tau = 0.5;
    let mut cfg = plain.clone();
    cfg.actions.residual_washout = Some(tau);
    let (mut a, mut b) = (batch(plain.clone(), 1, 5), batch(cfg.clone(), 1, 5));
    let (da, db) = (a.spec().obs_dim, b.spec().obs_dim);
    assert_eq!(db, da + 6);
    let names: Vec<String> = ["ddX", "ddY", "ddZ", "ddpsi", "ddtheta1", "ddtheta2"]
        .iter()
        .map(|n| format!("lp_res_{n}"))
        .collect();
    assert_eq!(b.spec().obs_names[da..], names);
    assert_eq!(b.spec().obs_low[da..], [-1.0; 6]);
    // A zero residual: the plain mode, bit for bit, and a low-pass that stays zero.
    for _ in 0..50 {
        a.step(&[0.0; 6]).unwrap();
        b.step(&[0.0; 6]).unwrap();
        assert_eq!(a.observations(), &b.observations()[..da]);
        assert!(b.observations()[da..].iter().all(|v| *v == 0.0));
    }
    // A held residual on Z̈ from rest at the goal: the plain mode's Z offset settles at r/K_P.
    let kp = DobGains::tuned().kp_zeta[2];
    let mut act = [0.0f32; 6];
    act[2] = 0.5;
    let r = 0.5 * cfg.actions.residual_scale[2];
    let z = |b: &Batch| b.env(0).unwrap().sim().state().pos_world().z;
    let (mut with, mut without, mut held) = (
        batch(cfg.clone(), 1, 5),
        batch(cfg.clone(), 1, 5),
        batch(plain, 1, 5),
    );
    let dt = with.spec().control_dt;
    let alpha = 1.0 - math::exp(-dt / tau);
    let (mut early, mut saved) = (0.0f64, None);
    for k in 1..=500 {
        with.step(&act).unwrap();
        without.step(&[0.0; 6]).unwrap();
        held.step(&act).unwrap();
        // The observed low-pass is the recursion's: a·(1 − (1 − α)^k).
        let lp = f64::from(with.observations()[db - 4]);
        let want = 0.5 * (1.0 - (1.0 - alpha).powi(k));
        assert!((lp - want).abs() < 1e-6, "step {k}: lp {lp} vs {want}");
        early = early.max((z(&with) - z(&without)).abs());
        if k == 100 {
            saved = Some(with.state());
        }
    }
    let plain_shift = z(&held) - z(&without);
    assert!((plain_shift - r / kp).abs() < 0.1 * r / kp, "{plain_shift}");
    // The step reached the plant (an early offset of the same sign, a good part of r/K_P)...
    assert!(
        early > 0.2 * r / kp,
        "early offset {early} vs r/K_P {}",
        r / kp
    );
    // ... and 10 s = 20 τ later the DOB alone holds the goal.
    let late = (z(&with) - z(&without)).abs();
    assert!(
        late < 0.01 * r / kp,
        "late offset {late} vs r/K_P {}",
        r / kp
    );
    // A saved state carries the filter: the same continuation, bit for bit; a reset clears it.
    let saved = saved.unwrap();
    let (mut c, mut d) = (
        Batch::from_state(&saved, None).unwrap(),
        Batch::from_state(&saved, None).unwrap(),
    );
    for _ in 0..20 {
        c.step(&act).unwrap();
        d.step(&act).unwrap();
    }
    assert_eq!(c.observations(), d.observations());
    assert!(c.observations()[db - 6..].iter().any(|v| *v != 0.0));
    c.reset(Some(9)).unwrap();
    assert!(c.observations()[db - 6..].iter().all(|v| *v == 0.0));
    // Refused outside `residual` mode, and for a τ that is not positive.
    for (mode, tau) in [(ActionMode::Dob, 0.5), (ActionMode::Residual, 0.0)] {
        let ov = serde_json::json!({"actions": {"residual_washout": tau}});
        let e = EnvConfig::with_overrides(TaskKind::Reach, mode, &ov).and_then(|c| c.validate());
        assert!(
            e.unwrap_err()
                .to_string()
                .contains("actions.residual_washout"),
            "{mode} {tau}"
        );
    }
}

/// `actions.residual_heading_frame`: a held Ẍ correction moves the hovering body along its
/// heading (turned by the yaw), by the same r/K_P as the world-frame correction moves it along
/// X; a zero correction is the plain mode bit for bit; refused outside `residual` mode.
#[test]
fn a_heading_frame_residual_acts_along_the_heading() {
    let mut plain = EnvConfig::new(TaskKind::Reach, ActionMode::Residual);
    plain.reach.terminate_on_success = false;
    plain.reach.start_at_goal = 1.0;
    let mut cfg = plain.clone();
    cfg.actions.residual_heading_frame = true;
    let n = 6;
    let (mut a, mut b) = (batch(plain.clone(), n, 7), batch(cfg.clone(), n, 7));
    for _ in 0..20 {
        a.step(&vec![0.0; 6 * n]).unwrap();
        b.step(&vec![0.0; 6 * n]).unwrap();
        assert_eq!(a.observations(), b.observations());
    }
    let kp = DobGains::tuned().kp_zeta[0];
    let r = 0.5 * cfg.actions.residual_scale[0];
    let mut act = vec![0.0f32; 6 * n];
    for i in 0..n {
        act[6 * i] = 0.5;
    }
    let shift = |cfg: &EnvConfig| {
        let (mut with, mut without) = (batch(cfg.clone(), n, 7), batch(cfg.clone(), n, 7));
        for _ in 0..500 {
            with.step(&act).unwrap();
            without.step(&vec![0.0; 6 * n]).unwrap();
        }
        (0..n)
            .map(|i| {
                let (p, q) = (
                    with.env(i).unwrap().sim().state(),
                    without.env(i).unwrap().sim().state(),
                );
                let d = p.pos_world() - q.pos_world();
                (d.x, d.y, q.q_paper()[5])
            })
            .collect::<Vec<_>>()
    };
    let mut turned = 0;
    for ((hx, hy, psi), (wx, wy, _)) in shift(&cfg).into_iter().zip(shift(&plain)) {
        let (s, c) = math::sin_cos(psi);
        let e = ((hx - r / kp * c).powi(2) + (hy - r / kp * s).powi(2)).sqrt();
        assert!(
            e < 0.1 * r / kp,
            "heading frame, ψ {psi}: shift ({hx}, {hy}), r/K_P {}",
            r / kp
        );
        let e = ((wx - r / kp).powi(2) + wy.powi(2)).sqrt();
        assert!(
            e < 0.1 * r / kp,
            "world frame: shift ({wx}, {wy}), r/K_P {}",
            r / kp
        );
        turned += usize::from(s.abs() > 0.3);
    }
    assert!(
        turned >= 2,
        "only {turned} of {n} goals with a yaw that shows the turn"
    );
    let ov = serde_json::json!({"actions": {"residual_heading_frame": true}});
    let e = EnvConfig::with_overrides(TaskKind::Reach, ActionMode::Dob, &ov).unwrap_err();
    assert!(
        e.to_string().contains("actions.residual_heading_frame"),
        "{e}"
    );
}

/// `observation.dob_disturbance`: each entry is its formula over the DOB's own estimate (bit
/// for bit, at every step), about zero for the nominal plant at rest, and a held unknown
/// payload shows on Z and the joints. Refused where no DOB runs under the agent.
#[test]
fn the_dob_disturbance_entries_show_an_unseen_payload() {
    use quadmanip_core::control::Controller;
    use quadmanip_core::control::dob::gravity_load_paper;
    use quadmanip_core::env::DISTURBANCE_ENTRIES;
    use quadmanip_core::kinematics::ZETA_INDEX;
    let mut plain = EnvConfig::new(TaskKind::Reach, ActionMode::Residual);
    plain.reach.terminate_on_success = false;
    let scale = [2.0, 100.0];
    let mut cfg = plain.clone();
    cfg.observation.dob_disturbance = Some(scale);
    let mut heavy = cfg.clone();
    heavy.randomization.payload_kg = [0.2, 0.2];
    let (mut a, mut b, mut c) = (batch(plain, 1, 3), batch(cfg, 1, 3), batch(heavy, 1, 3));
    let (da, db) = (a.spec().obs_dim, b.spec().obs_dim);
    assert_eq!(db, da + 6);
    assert_eq!(b.spec().obs_names[da..], DISTURBANCE_ENTRIES);
    assert_eq!(b.spec().obs_high[da..], [1.0; 6]);
    let formula = |batch: &Batch| -> Vec<f32> {
        let env = batch.env(0).unwrap();
        let Controller::Dob(dob) = env.controller() else {
            panic!("the DOB runs in residual mode");
        };
        let q = env.measured_q();
        let g = gravity_load_paper(&env.shared().model, 0.0, &q);
        let tau = dob.zeta_disturbance();
        (0..6)
            .map(|k| {
                let s = if k < 3 { scale[0] } else { scale[1] };
                math::tanh((tau[k] - g[ZETA_INDEX[k]]) / (dob.gains.mn_zeta[k] * s)) as f32
            })
            .collect()
    };
    for _ in 0..400 {
        for x in [&mut a, &mut b, &mut c] {
            x.step(&[0.0; 6]).unwrap();
        }
        assert_eq!(a.observations(), &b.observations()[..da]);
        for x in [&b, &c] {
            assert_eq!(&x.observations()[da..], formula(x).as_slice());
        }
    }
    // 8 s in, at rest at the goal: the nominal plant's estimate is its gravity load...
    let (light, loaded) = (&b.observations()[da..], &c.observations()[da..]);
    assert!(light.iter().all(|v| v.abs() < 0.02), "{light:?}");
    // ... and 200 g held at the gripper shows as weight on Z and as load on the wrist joint
    // (the shoulder's share depends on the arm's pose: small at this episode's goal).
    for k in [2, 5] {
        assert!(
            loaded[k].abs() > 0.05,
            "{}: {loaded:?}",
            DISTURBANCE_ENTRIES[k]
        );
    }
    for (mode, controller) in [("motor", "dob"), ("setpoint", "fmrlc")] {
        let ov = serde_json::json!({"controller": controller, "observation": {"dob_disturbance": [2.0, 100.0]}});
        let m: ActionMode = mode.parse().unwrap();
        let e = EnvConfig::with_overrides(TaskKind::Reach, m, &ov).and_then(|c| c.validate());
        assert!(
            e.unwrap_err()
                .to_string()
                .contains("observation.dob_disturbance"),
            "{mode} {controller}"
        );
    }
}

/// `observation.privileged`: 31 entries appended after everything else, which change nothing
/// before them (bit for bit); each is its formula over the simulator's truth — the rotors'
/// actual thrusts, the held mass, the episode's plant, delays, force and air. On a randomised
/// plant and on the nominal one, whose reference grasps its object within the 12 s.
#[test]
fn privileged_entries_are_the_simulators_truth() {
    use quadmanip_core::env::PRIVILEGED_ENTRIES;
    let sq = |x: f64, s: f64| math::tanh(x / s) as f32;
    let nominal = EnvConfig::new(TaskKind::PickPlace, ActionMode::Setpoint);
    let mut random = nominal.clone();
    random.randomization.mass_scale = [1.1, 1.1];
    random.randomization.motor_lag_probability = 1.0;
    random.randomization.motor_time_constant = [0.01, 0.01];
    random.randomization.latency_steps = [1, 1];
    random.randomization.input_delay_s = [0.01, 0.01];
    random.randomization.wind_force = [0.2, 0.2];
    random.randomization.wind_speed = [1.0, 1.0];
    for (plain, randomised) in [(nominal, false), (random, true)] {
        let mut cfg = plain.clone();
        cfg.observation.privileged = true;
        let (mut a, mut b) = (batch(plain, 2, 5), batch(cfg, 2, 5));
        let (da, db) = (a.spec().obs_dim, b.spec().obs_dim);
        assert_eq!(db, da + 31);
        assert_eq!(b.spec().obs_names[da..], PRIVILEGED_ENTRIES);
        assert!(b.spec().obs_low[da..].iter().all(|v| *v == -1.0));
        assert!(b.spec().obs_high[da..].iter().all(|v| *v == 1.0));
        let mut held = 0;
        for _ in 0..600 {
            let act = a.reference_actions().to_vec();
            a.step(&act).unwrap();
            b.step(&act).unwrap();
            for i in 0..2 {
                let (oa, ob) = (
                    &a.observations()[i * da..(i + 1) * da],
                    &b.observations()[i * db..(i + 1) * db],
                );
                assert_eq!(oa, &ob[..da]);
                let p = &ob[da..];
                let env = b.env(i).unwrap();
                held += usize::from(env.payload_held());
                let sim = env.sim();
                let fmax = sim.model().config.rotors.thrust_max;
                for (k, f) in sim.rotor_thrust().iter().enumerate() {
                    assert_eq!(p[16 + k], (2.0 * f / fmax - 1.0) as f32);
                }
                assert_eq!(p[20], sq(sim.payload(), 0.2));
                assert_eq!(p[22], 0.0);
                if !randomised {
                    assert_eq!(p[21..], [0.0; 10]);
                    continue;
                }
                assert!((p[21] - sq(0.1, 0.2)).abs() < 1e-6, "{}", p[21]);
                assert_eq!(p[23], sq(0.01, 0.02));
                assert!((p[24] - sq(0.02 + 0.01, 0.05)).abs() < 1e-6, "{}", p[24]);
                let back = |v: f32, s: f64| f64::from(v).atanh() * s;
                let force = math::hypot(back(p[25], 1.0), back(p[26], 1.0));
                let air = math::hypot(back(p[28], 5.0), back(p[29], 5.0));
                assert!((force - 0.2).abs() < 1e-5 && p[27] == 0.0, "{force}");
                assert!((air - 1.0).abs() < 1e-4 && p[30] == 0.0, "{air}");
            }
        }
        assert!(randomised || held > 0, "no env grasped its object in 12 s");
    }
}

/// The state offsets: without noise at rest at the goal they are about zero; with 3× the
/// paper's noise they show it (the least-squares fit of 20 samples leaves ~0.4 of its std).
#[test]
fn privileged_state_offsets_show_the_measurement_error() {
    let rms_of = |noise: bool| -> f64 {
        let mut cfg = EnvConfig::new(TaskKind::Reach, ActionMode::Setpoint);
        cfg.reach.terminate_on_success = false;
        cfg.observation.privileged = true;
        cfg.noise.enabled = noise;
        cfg.noise.std = 0.015;
        cfg.noise.mean = 0.0;
        let mut b = batch(cfg, 1, 2);
        let d = b.spec().obs_dim - 31;
        let mut sum = 0.0;
        for k in 0..500 {
            let act = b.reference_actions().to_vec();
            b.step(&act).unwrap();
            if k >= 400 {
                let p = &b.observations()[d..];
                sum += p[..3].iter().map(|v| f64::from(*v).powi(2)).sum::<f64>() / 3.0;
            }
        }
        (sum / 100.0).sqrt()
    };
    let (quiet, noisy) = (rms_of(false), rms_of(true));
    assert!(quiet < 0.01, "{quiet}");
    // tanh(0.4 · 15 mm / 20 mm) ≈ 0.29.
    assert!((0.1..0.6).contains(&noisy), "{noisy}");
}

/// `randomization.noise_scale` scales the sensor noise as a whole, its bias (`noise.mean`) as
/// well as its spread, as the benchmark's `noise_scale` sweep does: at 0 every observation is
/// the noise-free env's, bit for bit; a pure bias shows in the state offsets times the scale.
#[test]
fn the_noise_scale_scales_the_bias_and_the_spread() {
    let run = |enabled: bool, std: f64, scale: f64| -> Vec<f32> {
        let mut cfg = EnvConfig::new(TaskKind::Reach, ActionMode::Setpoint);
        cfg.observation.privileged = true;
        cfg.noise.enabled = enabled;
        cfg.noise.mean = 0.004;
        cfg.noise.std = std;
        cfg.randomization.noise_scale = [scale, scale];
        let mut b = batch(cfg, 1, 2);
        let mut out = Vec::new();
        for _ in 0..100 {
            let act = b.reference_actions().to_vec();
            b.step(&act).unwrap();
            out.extend_from_slice(b.observations());
        }
        out
    };
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let quiet = run(false, 0.005, 1.0);
    assert_eq!(bits(&run(true, 0.005, 0.0)), bits(&quiet));
    assert_ne!(bits(&run(true, 0.005, 1.0)), bits(&quiet));
    // The position offsets (privileged entries 0-2, tanh(offset / 2 cm), the truth minus the
    // measurement) of the last step.
    let d = quiet.len() / 100;
    let first = d - quadmanip_core::env::PRIVILEGED_ENTRIES.len();
    let offsets = |o: &[f32]| -> Vec<f64> {
        let last = &o[o.len() - d..];
        last[first..first + 3]
            .iter()
            .map(|v| f64::from(*v).atanh() * 0.02)
            .collect()
    };
    let base = offsets(&quiet);
    for scale in [1.0, 2.5] {
        let biased = offsets(&run(true, 0.0, scale));
        for (b, q) in biased.iter().zip(&base) {
            assert!(
                (b - q + 0.004 * scale).abs() < 1e-4,
                "scale {scale}: offset {b} against {q} - {}",
                0.004 * scale
            );
        }
    }
}

/// `observation.continuous_angles`: while the body turns through the goal's antipode in yaw,
/// `dpsi_goal_q` follows the turn past ±π where the principal value jumps by 2π, and the
/// rotation-vector error never flips; both name the plain env's errors (the same turn modulo
/// 2π, the same rotation), stay inside the spec's bounds, and every other entry is the plain
/// env's, bit for bit.
#[test]
fn continuous_angle_errors_follow_a_turn_through_pi() {
    use std::f64::consts::{PI, TAU};
    let mut plain = EnvConfig::new(TaskKind::Reach, ActionMode::Setpoint);
    plain.reach.terminate_on_success = false;
    plain.observation.fine_error_scale = Some([0.02, 0.05]);
    let mut cont = plain.clone();
    cont.observation.continuous_angles = true;
    let n = 8;
    let mut a = batch(plain, n, 3);
    let mut b = batch(cont, n, 3);
    let d = a.spec().obs_dim;
    assert_eq!(b.spec().obs_dim, d);
    let names = a.spec().obs_names.clone();
    let at = |name: &str| names.iter().position(|x| x == name).unwrap();
    let (ipsi, irot) = (at("dpsi_goal_q"), at("rx_err"));
    let followed = [
        ipsi,
        irot,
        irot + 1,
        irot + 2,
        at("fine_dpsi_goal_q"),
        at("fine_rx_err"),
        at("fine_ry_err"),
        at("fine_rz_err"),
    ];
    let high = b.spec().obs_high.clone();
    for &k in &followed[..4] {
        assert!((a.spec().obs_high[k] - (PI + 0.01) as f32).abs() < 1e-6);
        assert!((b.spec().obs_high[k] - (TAU + 0.01) as f32).abs() < 1e-6);
    }
    // Each env holds its position and joints and turns to 0.8 rad beyond the goal's yaw
    // antipode, the short way from its start (so through the antipode) where that is under π.
    let o0 = a.observations().to_vec();
    let mut act = vec![0.0f32; n * 6];
    let mut turning = vec![false; n];
    for i in 0..n {
        let o = &o0[i * d..(i + 1) * d];
        let e0 = f64::from(o[ipsi]);
        let psi0 = math::atan2(f64::from(o[at("sin_psi")]), f64::from(o[at("cos_psi")]));
        let target = psi0 + e0 - e0.signum() * (PI + 0.8);
        turning[i] = e0.abs() > 0.9;
        let half = [3.0, 3.0, 1.5];
        for k in 0..3 {
            act[i * 6 + k] = (f64::from(o[k]) / half[k]) as f32;
        }
        act[i * 6 + 3] = (quadmanip_core::kinematics::wrap_angle(target) / PI) as f32;
        act[i * 6 + 4] = ((f64::from(o[at("theta1")]) - PI / 2.0) / (PI / 2.0)) as f32;
        act[i * 6 + 5] = (f64::from(o[at("theta2")]) / (PI / 2.0)) as f32;
    }
    assert!(turning.iter().filter(|t| **t).count() >= 3, "{turning:?}");
    let (mut prev_a, mut prev_b) = (o0, b.observations().to_vec());
    let mut jump_plain = vec![0.0f64; n];
    let mut past_pi = vec![false; n];
    for step in 0..250 {
        a.step(&act).unwrap();
        b.step(&act).unwrap();
        let (oa, ob) = (a.observations().to_vec(), b.observations().to_vec());
        for i in 0..n {
            let (x, y) = (&oa[i * d..(i + 1) * d], &ob[i * d..(i + 1) * d]);
            for k in (0..d).filter(|k| !followed.contains(k)) {
                assert_eq!(
                    x[k].to_bits(),
                    y[k].to_bits(),
                    "env {i}, step {step}, {}",
                    names[k]
                );
            }
            for &k in &followed[..4] {
                assert!(y[k].abs() <= high[k], "{}: {}", names[k], y[k]);
            }
            let (ea, eb) = (f64::from(x[ipsi]), f64::from(y[ipsi]));
            assert!(
                quadmanip_core::kinematics::wrap_angle(eb - ea).abs() < 1e-5,
                "{ea} {eb}"
            );
            let va = [0, 1, 2].map(|j| f64::from(x[irot + j]));
            let vb = [0, 1, 2].map(|j| f64::from(y[irot + j]));
            let ra = nalgebra::Rotation3::new(nalgebra::Vector3::from(va));
            let rb = nalgebra::Rotation3::new(nalgebra::Vector3::from(vb));
            assert!(
                (ra.matrix() - rb.matrix()).norm() < 1e-4,
                "env {i}, step {step}"
            );
            let pa = &prev_a[i * d..(i + 1) * d];
            let pb = &prev_b[i * d..(i + 1) * d];
            jump_plain[i] = jump_plain[i].max(f64::from((x[ipsi] - pa[ipsi]).abs()));
            assert!((y[ipsi] - pb[ipsi]).abs() < 0.3, "env {i}, step {step}");
            let dv = (0..3)
                .map(|j| (y[irot + j] - pb[irot + j]).powi(2))
                .sum::<f32>();
            assert!(dv.sqrt() < 0.3, "env {i}, step {step}: {vb:?}");
            past_pi[i] |= eb.abs() > PI + 0.5;
        }
        (prev_a, prev_b) = (oa, ob);
    }
    for i in (0..n).filter(|i| turning[*i]) {
        assert!(past_pi[i], "env {i} did not turn past the antipode");
        assert!(jump_plain[i] > 5.0, "env {i}: the plain entry did not jump");
    }
}

/// `actions.residual_sigma_scale`: two more actions, added to the σ loop's roll and pitch
/// accelerations. With them at zero the episode is the plain `residual` mode's bit for bit
/// (the same states and rewards through a PickPlace grasp, the washout on); held for one agent
/// step from a hover, a correction turns the body about its own axis at the rate it asks
/// within a factor of two (the DOB's inner loop makes the attitude follow its q̈_des; 1.5–1.6×
/// here: the tuned nominal inertia M_n,σ = 0.02 kg·m² is about 1.5× the body's with the arm,
/// and the observer takes longer than one step to close the gap) and hardly about the other axis
/// (< 20 % of it); names, the washout's state and validation follow.
#[test]
fn the_sigma_residual_turns_the_attitude_and_at_zero_changes_nothing() {
    let mut plain = EnvConfig::new(TaskKind::PickPlace, ActionMode::Residual);
    plain.actions.residual_washout = Some(1.0);
    let mut cfg = plain.clone();
    let scale = [4.0, 6.0];
    cfg.actions.residual_sigma_scale = Some(scale);
    let n = 3;
    let (mut a, mut b) = (batch(plain.clone(), n, 5), batch(cfg.clone(), n, 5));
    assert_eq!(a.spec().act_dim, 6);
    assert_eq!(b.spec().act_dim, 8);
    assert_eq!(&b.spec().action_names[6..], ["res_ddphi", "res_ddtheta"]);
    let lp: Vec<&String> = b
        .spec()
        .obs_names
        .iter()
        .filter(|s| s.starts_with("lp_"))
        .collect();
    assert_eq!(lp.len(), 8);
    assert_eq!(lp[6..], ["lp_res_ddphi", "lp_res_ddtheta"]);
    let mut grasped = 0;
    for _ in 0..400 {
        a.step(&vec![0.0; 6 * n]).unwrap();
        b.step(&vec![0.0; 8 * n]).unwrap();
        for i in 0..n {
            let (p, q) = (a.env(i).unwrap(), b.env(i).unwrap());
            assert_eq!(p.sim().state(), q.sim().state());
            assert_eq!(a.rewards()[i].to_bits(), b.rewards()[i].to_bits());
            grasped += usize::from(a.info(i).unwrap().reward_terms.grasp > 0.0);
        }
    }
    assert!(grasped > 0, "no env grasped its object in 8 s");

    let mut hover = EnvConfig::new(TaskKind::Reach, ActionMode::Residual);
    hover.reach.terminate_on_success = false;
    hover.reach.start_at_goal = 1.0;
    hover.actions.residual_sigma_scale = Some(scale);
    for ch in 0..2 {
        let (mut with, mut without) = (batch(hover.clone(), n, 9), batch(hover.clone(), n, 9));
        for _ in 0..50 {
            with.step(&vec![0.0; 8 * n]).unwrap();
            without.step(&vec![0.0; 8 * n]).unwrap();
        }
        let mut act = vec![0.0f32; 8 * n];
        for i in 0..n {
            act[8 * i + 6 + ch] = 0.5;
        }
        with.step(&act).unwrap();
        without.step(&vec![0.0; 8 * n]).unwrap();
        let dt = with.spec().control_dt;
        for i in 0..n {
            let rate = |b: &Batch| b.env(i).unwrap().sim().state().qdot_paper();
            let (p, q) = (rate(&with), rate(&without));
            let want = 0.5 * scale[ch] * dt;
            let (own, other) = (p[3 + ch] - q[3 + ch], p[4 - ch] - q[4 - ch]);
            assert!(
                own > 0.5 * want && own < 2.0 * want,
                "channel {ch}: Euler rate {own} rad/s after one step, asked {want}"
            );
            assert!(
                other.abs() < 0.2 * want,
                "channel {ch}: the other axis {other}"
            );
        }
    }

    for (mode, s) in [
        (ActionMode::Dob, [1.0, 1.0]),
        (ActionMode::Residual, [0.0, 1.0]),
        (ActionMode::Residual, [1.0, f64::NAN]),
    ] {
        let mut c = EnvConfig::new(TaskKind::Reach, mode);
        c.actions.residual_sigma_scale = Some(s);
        let e = c.validate().unwrap_err().to_string();
        assert!(
            e.contains("actions.residual_sigma_scale"),
            "{mode} {s:?}: {e}"
        );
    }
}

/// `actions.residual_gate = [open, fade]`: the correction reaches the DOB only around the
/// task's payload events. The gate the policy sees (`res_gate`, last) is 0 until the pick,
/// 1 from it for `open` s, then a half cosine down to 0 over `fade` s, and again so from the
/// release. With `fade = 0` the gated env under a held correction is, bit for bit, the plain
/// env given that correction while the gate is open and none elsewhere. A saved state
/// carries the event; other modes and tasks without events refuse the option.
#[test]
fn the_residual_gate_opens_at_the_payload_events_and_closes_after() {
    let mut plain = EnvConfig::new(TaskKind::Track, ActionMode::Residual);
    plain.track.scenario.pick_time = 1.0;
    plain.track.scenario.release_time = 3.0;
    let (open, fade) = (0.5, 0.4);
    let gated = |fade: f64| {
        let mut c = plain.clone();
        c.actions.residual_gate = Some([open, fade]);
        c
    };
    let (mut a, mut b) = (batch(plain.clone(), 1, 3), batch(gated(0.0), 1, 3));
    let mut zero = batch(plain.clone(), 1, 3);
    let (da, db) = (a.spec().obs_dim, b.spec().obs_dim);
    assert_eq!(db, da + 1);
    assert_eq!(b.spec().obs_names[da], "res_gate");
    assert_eq!((b.spec().obs_low[da], b.spec().obs_high[da]), (0.0, 1.0));
    let dt = b.spec().control_dt;
    let steps = (4.0 / dt).round() as usize;
    let held = [0.3f32, -0.2, 0.4, 0.1, -0.5, 0.2];
    let mut open_steps = 0;
    for k in 0..steps {
        let g = b.observations()[da];
        assert!(g == 0.0 || g == 1.0, "step {k}: gate {g} without a fade");
        open_steps += usize::from(g == 1.0);
        b.step(&held).unwrap();
        a.step(&if g == 1.0 { held } else { [0.0; 6] }).unwrap();
        zero.step(&[0.0; 6]).unwrap();
        let (p, q) = (a.env(0).unwrap(), b.env(0).unwrap());
        assert_eq!(p.sim().state(), q.sim().state(), "step {k}");
    }
    // Open for `open` after each of the two events (to a step).
    let per_event = open / dt;
    assert!(
        (open_steps as f64 - 2.0 * per_event).abs() <= 2.0,
        "{open_steps} open steps"
    );
    // The held correction moved the plant: the gate does pass it.
    let (p, z) = (a.env(0).unwrap(), zero.env(0).unwrap());
    assert_eq!(p.time(), z.time());
    assert_ne!(p.sim().state(), z.sim().state());

    // With a fade: the observed gate against time since the first open step.
    let mut c = batch(gated(fade), 1, 3);
    let (mut first, mut saved, mut trace) = (None, None, Vec::new());
    for _ in 0..steps {
        let t = c.env(0).unwrap().time();
        let g = f64::from(c.observations()[da]);
        if g > 0.0 && first.is_none() {
            first = Some(t);
        }
        match first {
            None => assert_eq!(g, 0.0, "t {t}: open before the pick"),
            Some(t0) if t < 2.5 => {
                let s = t - t0;
                let want = if s <= open + 1e-9 {
                    1.0
                } else if s >= open + fade - 1e-9 {
                    0.0
                } else {
                    0.5 * (1.0 + math::cos(std::f64::consts::PI * (s - open) / fade))
                };
                assert!((g - want).abs() < 1e-6, "t {t}: gate {g} vs {want}");
            }
            Some(_) => {}
        }
        if (t - 1.7).abs() < 1e-9 {
            saved = Some(c.state());
        }
        trace.push((t, g));
        c.step(&held).unwrap();
    }
    let t0 = first.unwrap();
    assert!((t0 - 1.0).abs() <= dt + 1e-9, "opened at {t0}");
    // Reopened at the release, 2 s later, to the step.
    let reopen = trace
        .iter()
        .find(|(t, g)| *t > 2.5 && *g == 1.0)
        .map(|(t, _)| *t)
        .unwrap();
    assert!((reopen - t0 - 2.0).abs() < 1e-9, "reopened at {reopen}");
    // A saved state (1.7 s: after the pick's window, before the release) carries the event.
    let mut d = Batch::from_state(&saved.unwrap(), None).unwrap();
    let mut e = batch(gated(fade), 1, 3);
    while e.env(0).unwrap().time() < 1.7 - 1e-9 {
        e.step(&held).unwrap();
    }
    for _ in 0..80 {
        assert_eq!(d.observations(), e.observations());
        d.step(&held).unwrap();
        e.step(&held).unwrap();
    }
    assert!(d.observations()[da] > 0.0);

    // Refused outside `residual` mode, on tasks without events, and for bad times.
    let cases = [
        (TaskKind::Track, ActionMode::Dob, [0.5, 0.5]),
        (TaskKind::Reach, ActionMode::Residual, [0.5, 0.5]),
        (TaskKind::Track, ActionMode::Residual, [-0.1, 0.5]),
        (TaskKind::Track, ActionMode::Residual, [0.0, 0.0]),
        (TaskKind::PickPlace, ActionMode::Residual, [f64::NAN, 0.5]),
    ];
    for (task, mode, g) in cases {
        let mut c = EnvConfig::new(task, mode);
        c.actions.residual_gate = Some(g);
        let e = c.validate().unwrap_err().to_string();
        assert!(
            e.contains("actions.residual_gate"),
            "{task} {mode} {g:?}: {e}"
        );
    }
}

/// `actions.residual_gate_at_reset`: the reset is an event too. The gate is open from the
/// first step for `open` s, faded over `fade`, closed until the pick and open again from it,
/// as the plain gate is. Without the gate the option is refused.
#[test]
fn the_residual_gate_at_reset_opens_from_the_first_step() {
    let mut plain = EnvConfig::new(TaskKind::Track, ActionMode::Residual);
    plain.track.scenario.pick_time = 2.0;
    plain.track.scenario.release_time = 3.0;
    plain.actions.residual_gate = Some([0.5, 0.2]);
    let mut at_reset = plain.clone();
    at_reset.actions.residual_gate_at_reset = true;
    let (mut a, mut b) = (batch(plain, 1, 3), batch(at_reset, 1, 3));
    let da = a.spec().obs_dim - 1;
    assert_eq!(b.spec().obs_names[da], "res_gate");
    let dt = b.spec().control_dt;
    let mut trace = Vec::new();
    for _ in 0..(2.4 / dt).round() as usize {
        let t = b.env(0).unwrap().time();
        let (ga, gb) = (a.observations()[da], b.observations()[da]);
        trace.push((t, ga, gb));
        a.step(&[0.0; 6]).unwrap();
        b.step(&[0.0; 6]).unwrap();
    }
    for &(t, ga, gb) in &trace {
        if t < 2.0 - 1e-9 {
            assert_eq!(ga, 0.0, "t {t}: the plain gate is closed before the pick");
        }
        if t <= 0.5 + 1e-9 {
            assert_eq!(gb, 1.0, "t {t}: open from the reset");
        } else if (0.7 + 1e-9..2.0 - 1e-9).contains(&t) {
            assert_eq!(gb, 0.0, "t {t}: closed after open + fade");
        } else if t > 0.5 + 1e-9 && t < 0.7 - 1e-9 {
            assert!(gb > 0.0 && gb < 1.0, "t {t}: fading, {gb}");
        }
        if t >= 2.0 + dt {
            assert_eq!((ga, gb), (1.0, 1.0), "t {t}: both open from the pick");
        }
    }
    let mut c = EnvConfig::new(TaskKind::PickPlace, ActionMode::Residual);
    c.actions.residual_gate_at_reset = true;
    let e = c.validate().unwrap_err().to_string();
    assert!(e.contains("actions.residual_gate_at_reset"), "{e}");
}

/// `observation.event_clock = τ`: `exp(−t/τ)` of the time since the latest payload event, 0
/// before the first; it restarts at the release; the rest of the observation and the plant's
/// course are the plain env's, bit for bit. Tasks without events refuse it.
#[test]
fn the_event_clock_counts_from_each_payload_event() {
    let mut plain = EnvConfig::new(TaskKind::Track, ActionMode::Setpoint);
    plain.track.scenario.pick_time = 1.0;
    plain.track.scenario.release_time = 2.0;
    let tau = 0.25;
    let mut clocked = plain.clone();
    clocked.observation.event_clock = Some(tau);
    let (mut a, mut b) = (batch(plain, 1, 3), batch(clocked, 1, 3));
    let da = a.spec().obs_dim;
    assert_eq!(b.spec().obs_dim, da + 1);
    assert_eq!(b.spec().obs_names[da], "event_clock");
    assert_eq!((b.spec().obs_low[da], b.spec().obs_high[da]), (0.0, 1.0));
    let dt = b.spec().control_dt;
    for k in 0..(2.6 / dt).round() as usize {
        let t = b.env(0).unwrap().time();
        let (oa, ob) = (a.observations().to_vec(), b.observations().to_vec());
        assert_eq!(oa[..], ob[..da], "step {k}: the other entries");
        let c = f64::from(ob[da]);
        let last = if t >= 2.0 - 1e-9 {
            Some(2.0)
        } else if t >= 1.0 - 1e-9 {
            Some(1.0)
        } else {
            None
        };
        // The events fall on the physics step after the schedule's time (to a step).
        match last {
            None => assert_eq!(c, 0.0, "t {t}: before the pick"),
            Some(e) => {
                // Within two physics steps (1 ms each) of the event, in f32.
                let want = math::exp(-(t - e) / tau);
                let slack = want * math::exp_m1(2e-3 / tau) + 1e-6;
                assert!((c - want).abs() <= slack, "t {t}: clock {c} vs {want}");
            }
        }
        let act = a.reference_actions().to_vec();
        a.step(&act).unwrap();
        b.step(&act).unwrap();
        assert_eq!(
            a.env(0).unwrap().sim().state(),
            b.env(0).unwrap().sim().state()
        );
    }
    let mut c = EnvConfig::new(TaskKind::Reach, ActionMode::Dob);
    c.observation.event_clock = Some(tau);
    let e = c.validate().unwrap_err().to_string();
    assert!(e.contains("observation.event_clock"), "{e}");
    let mut c = EnvConfig::new(TaskKind::PickPlace, ActionMode::Residual);
    c.observation.event_clock = Some(0.0);
    let e = c.validate().unwrap_err().to_string();
    assert!(e.contains("observation.event_clock"), "{e}");
}

/// `actions.residual_reference_load = kg`: the residual mode's reference action is zero until
/// the pick, then the load of `kg` at the observed pose that the DOB's estimates still lack,
/// `ΔG_k/M_n,k·e^(−g_k·t)` per unit of the scales (the σ channels from the load's roll and
/// pitch torques), decaying by `e^(−g_k·Δt)` per agent step, and its negative after the
/// release. Followed, it cuts the pick's peak deviation against the DOB alone on the same
/// episode; the observation is unchanged; other modes refuse it.
#[test]
fn the_load_reference_feeds_the_payload_forward_as_the_dob_lacks_it() {
    use quadmanip_core::control::dob::gravity_load_paper;
    use quadmanip_core::model::Model;
    let kg = 0.15;
    let mut c = EnvConfig::new(TaskKind::Track, ActionMode::Residual);
    c.track.scenario.pick_time = 6.0;
    c.track.scenario.release_time = 9.0;
    c.track.scenario.payload_kg = kg;
    c.noise.enabled = false;
    c.actions.residual_scale = [0.5, 0.5, 4.0, 0.5, 100.0, 200.0];
    c.actions.residual_sigma_scale = Some([50.0, 50.0]);
    let mut ff = c.clone();
    ff.actions.residual_reference_load = Some(kg);
    let (mut plain, mut fed) = (batch(c.clone(), 1, 3), batch(ff, 1, 3));
    assert_eq!(plain.spec().obs_names, fed.spec().obs_names);
    let names = fed.spec().obs_names.clone();
    let at = |n: &str| names.iter().position(|m| m == n).unwrap();
    let dt = fed.spec().control_dt;
    let model = Model::qms();
    let gains = DobGains::tuned();
    let (mut peak_plain, mut peak_fed, mut prev): (f64, f64, Option<Vec<f32>>) = (0.0, 0.0, None);
    for k in 0..(9.6 / dt).round() as usize {
        let t = fed.env(0).unwrap().time();
        let r = fed.reference_actions().to_vec();
        let o = fed.observations().to_vec();
        if t < 6.0 - 1e-9 {
            assert!(r.iter().all(|v| *v == 0.0), "t {t}: {r:?} before the pick");
        }
        // Just after either event: the load at the observed pose, through the gains.
        let first = [6.0, 9.0].iter().find(|e| t > **e && t < **e + dt + 1e-9);
        if let Some(&e) = first {
            let psi = math::atan2(f64::from(o[at("sin_psi")]), f64::from(o[at("cos_psi")]));
            let q = [
                o[at("X")],
                o[at("Y")],
                o[at("Z")],
                o[at("phi")],
                o[at("theta")],
            ]
            .map(f64::from);
            let q = [
                q[0],
                q[1],
                q[2],
                q[3],
                q[4],
                psi,
                f64::from(o[at("theta1")]),
                f64::from(o[at("theta2")]),
            ];
            let (full, empty) = (
                gravity_load_paper(&model, kg, &q),
                gravity_load_paper(&model, 0.0, &q),
            );
            let sign = if e == 6.0 { 1.0 } else { -1.0 };
            // Physics steps since the event, to the middle of the coming agent step.
            let since = fed.env(0).unwrap().time() - e;
            for (ch, (i, mn, g, s)) in [
                (2, gains.mn_zeta[2], gains.g_zeta[2], 4.0),
                (6, gains.mn_zeta[4], gains.g_zeta[4], 100.0),
                (7, gains.mn_zeta[5], gains.g_zeta[5], 200.0),
            ]
            .into_iter()
            .enumerate()
            {
                let want =
                    sign * (full[i] - empty[i]) / mn * math::exp(-g * (since + dt / 2.0)) / s;
                let got = f64::from(r[[2, 4, 5][ch]]);
                assert!(
                    (got - want).abs() <= 0.02 * want.abs() + 1e-4,
                    "t {t} entry {i}: {got} vs {want}"
                );
            }
            assert!(
                f64::from(r[2]) * sign > 0.0,
                "t {t}: Z's load up at the pick, down after"
            );
            assert!(
                r[6] != 0.0 || r[7] != 0.0,
                "t {t}: no body torque fed forward"
            );
        }
        // While held and past the first step, each ζ entry decays by e^(−g·Δt) per step.
        if let (Some(p), true) = (&prev, t > 6.0 + 2.0 * dt && t < 9.0 - 1e-9) {
            let want = f64::from(p[2]) * math::exp(-gains.g_zeta[2] * dt);
            assert!(
                (f64::from(r[2]) - want).abs() <= 0.02 * want.abs() + 1e-5,
                "t {t}: {} vs {want}",
                r[2]
            );
        }
        prev = Some(r.clone());
        if (6.0..7.5).contains(&t) {
            peak_plain = peak_plain.max(plain.info(0).unwrap().pos_err);
            peak_fed = peak_fed.max(fed.info(0).unwrap().pos_err);
        }
        plain.step(&[0.0; 8]).unwrap();
        fed.step(&r).unwrap();
        let _ = k;
    }
    assert!(
        peak_fed < 0.8 * peak_plain,
        "the fed-forward pick peaks at {peak_fed} against the DOB's {peak_plain}"
    );
    for (mode, task) in [
        (ActionMode::Setpoint, TaskKind::Track),
        (ActionMode::Residual, TaskKind::Reach),
    ] {
        let mut c = EnvConfig::new(task, mode);
        c.actions.residual_reference_load = Some(kg);
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("actions.residual_reference_load"), "{e}");
    }
}

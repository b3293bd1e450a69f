//! The cost: the model's objective against the generic problem's, its floor, and hand-computed
//! values of balance, tracking and the regularisers.

use super::*;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

// ----- cost --------------------------------------------------------------------------------

#[test]
fn objective_matches_the_problem_objective() {
    let mut model = default_model();
    let (_, walking) = very_different_params();
    model.update(&walking);
    let problem = model.problem();
    let mut rng = SmallRng::seed_from_u64(11);
    for _ in 0..10 {
        let x: Vec<f64> = (0..model.layout().n)
            .map(|_| rng.gen_range(-1.0..1.0))
            .collect();
        let (a, b) = (model.objective(&x), problem.objective(&x));
        assert!(
            (a - b).abs() <= 1e-12 * a.abs().max(1.0),
            "model {a}, problem {b}"
        );
    }
}

/// The objective floor holds for every `x` (random, far from feasible) and is tight: with the
/// squares zero it is reached (the standing tick's optimum is 0 with no step).
#[test]
fn objective_floor_is_below_the_objective_everywhere() {
    let mut model = default_model();
    let (standing, walking) = very_different_params();
    let mut rng = SmallRng::seed_from_u64(12);
    for params in [standing, walking] {
        model.update(&params);
        let c0 = model.objective_floor();
        assert!(c0.is_finite(), "the walking cost has the floor's shape");
        let problem = model.problem();
        for _ in 0..200 {
            // Anywhere inside the variable bounds (the slacks are ≥ 0), else anywhere.
            let (lo, hi) = model.var_bounds();
            let x: Vec<f64> = (0..model.layout().n)
                .map(|i| rng.gen_range(-3.0..3.0f64).clamp(lo[i], hi[i]))
                .collect();
            let floor: f64 = c0
                + model
                    .layout()
                    .binaries()
                    .map(|j| problem.q[j] * x[j])
                    .sum::<f64>();
            let f = problem.objective(&x);
            assert!(
                f >= floor - 1e-12 * f.abs().max(1.0),
                "f {f} < floor {floor}"
            );
        }
    }
}

/// A negative weight (a config that was never validated) leaves the cost without a floor.
#[test]
fn no_objective_floor_with_a_negative_weight() {
    let (robot, mut cfg) = configs();
    cfg.weights.tracking = -1.0;
    let model = WalkingModel::new(&robot, &cfg);
    assert_eq!(model.objective_floor(), f64::NEG_INFINITY);
}

#[test]
fn objective_hand_computed_simple_cases() {
    // Weights stated here, not taken from the shipped file (which may be retuned).
    let (robot, mut cfg) = configs();
    cfg.weights.balance = 1.0;
    cfg.weights.tracking = 1.0;
    cfg.weights.track_position = [0.0; 2];
    cfg.weights.track_velocity = [1.0; 2];
    cfg.weights.track_acceleration = [0.0; 2];
    cfg.weights.track_mean_velocity = [0.0; 2];
    cfg.weights.single_support = 1e-3;
    cfg.weights.step = 1e-3;
    let model_for = |case: &Case| {
        let mut m = WalkingModel::new(&robot, &cfg);
        m.update(&case.params);
        m
    };

    // Standing, CoM at rest on the centre, zero jerk, tracking 0.2 m/s forward: only the velocity
    // error of 0.2 m/s at each of the 10 steps costs.
    let mut case = stand();
    case.params.vel_ref = [0.2, 0.0];
    let model = model_for(&case);
    let v = model.objective(&case.x);
    assert!((v - 0.4).abs() < 1e-12, "standing, tracking 0.2 m/s: {v}");

    // The full step with zero jerk and no velocity reference: the CoP stays at the origin, so J_b
    // is the squared distance of the origin to each box centre: (0, 0) in slots 0–1, the left foot
    // (0.02, 0.08) in slots 2–4, (0.06, 0.005) in slots 5–9; plus 3 steps of single support and 2
    // contact changes.
    let case = full_step();
    let model = model_for(&case);
    let j_b =
        3.0 * (0.02f64.powi(2) + 0.08f64.powi(2)) + 5.0 * (0.06f64.powi(2) + 0.005f64.powi(2));
    let want = j_b + 3.0 * 1e-3 + 2.0 * 1e-3;
    assert!((j_b - 0.038525).abs() < 1e-15);
    let v = model.objective(&case.x);
    assert!(
        (v - want).abs() < 1e-12,
        "full step: {v}, hand-computed {want}"
    );
}

#[test]
fn objective_equals_balance_tracking_and_regularisers() {
    let (robot, mut cfg) = configs();
    cfg.horizon.input = crate::config::PreviewInput::Jerk;
    let w = cfg.weights;
    let mut case = full_step();
    let model0 = jerk_model();
    let lay = *model0.layout();
    let t = model0.k.period;
    let omega2 = robot.gravity_mps2 / robot.com_height_m;
    case.params.com = [[0.01, 0.1, -0.3], [-0.02, 0.05, 0.4]];
    case.params.vel_ref = [0.2, -0.05];
    case.params.pos_ref = [0.03, -0.01];
    let mut rng = SmallRng::seed_from_u64(3);
    let slack = [0.02, 0.005];
    for (axis, s) in slack.iter().enumerate() {
        case.x[lay.slack(axis)] = *s;
    }
    for j in 1..=lay.steps {
        for axis in 0..2 {
            case.x[lay.u(j, axis)] = rng.gen_range(-2.0..2.0);
        }
    }
    let mut model = jerk_model();
    model.update(&case.params);
    let x = &case.x;

    let (mut j_b, mut j_w, mut q) = (0.0, 0.0, 0.0);
    let s_w = [w.track_position, w.track_velocity, w.track_acceleration];
    for axis in 0..2 {
        let jerks: Vec<f64> = (1..=lay.steps).map(|j| x[lay.u(j, axis)]).collect();
        let sim = simulate(case.params.com[axis], &jerks, t);
        for j in 1..=lay.steps {
            let s = lay.slot_of(j);
            let cop = sim[j][0] - sim[j][2] / omega2;
            let centre = (x[lay.a(s, axis)] + x[lay.b(s, axis)]) / 2.0;
            j_b += (cop - centre).powi(2);
            let time = j as f64 * t;
            let refs = [
                case.params.pos_ref[axis] + case.params.vel_ref[axis] * time,
                case.params.vel_ref[axis],
                0.0,
            ];
            for c in 0..3 {
                j_w += s_w[c][axis] * (sim[j][c] - refs[c]).powi(2);
            }
            q += w.jerk * jerks[j - 1].powi(2);
        }
        // The mean velocity over the preview, and the terminal slack's penalty.
        let horizon = lay.steps as f64 * t;
        let mean = (sim[lay.steps][0] - case.params.com[axis][0]) / horizon;
        j_w += w.track_mean_velocity[axis]
            * lay.steps as f64
            * (mean - case.params.vel_ref[axis]).powi(2);
        q += w.terminal_dcm_slack * (slack[axis] + slack[axis].powi(2));
    }
    for j in 1..=lay.steps {
        q += w.single_support * (1.0 - x[lay.bin(lay.slot_of(j), Bin::Gamma)]);
    }
    for s in 0..lay.slots {
        q += w.step * (x[lay.bin(s, Bin::AlphaX)] + x[lay.bin(s, Bin::BetaX)]);
    }
    let want = w.balance * j_b + w.tracking * j_w + q;
    let v = model.objective(x);
    assert!(
        (v - want).abs() <= 1e-12 * want.abs().max(1.0),
        "objective {v}, J_b + J_w + q = {want}"
    );
    assert!(j_b > 0.0 && j_w > 0.0);
}

/// With the CoP input: the balance term of each period against the support over it, the
/// capture point at the end against the last support, tracking on the pendulum's states, the
/// CoP-rate regulariser from the measured CoP, and the rest as with the jerk input.
#[test]
fn objective_with_the_cop_input_equals_its_terms() {
    let (robot, cfg) = configs();
    let w = cfg.weights;
    let mut case = full_step();
    let mut model = default_model();
    assert!(model.k.cop_input);
    let lay = *model.layout();
    let (t, omega) = (model.k.period, robot.omega());
    case.params.com = [[0.01, 0.1, -0.3], [-0.02, 0.05, 0.4]];
    case.params.vel_ref = [0.2, -0.05];
    case.params.pos_ref = [0.03, -0.01];
    let mut rng = SmallRng::seed_from_u64(4);
    for j in 1..=lay.steps {
        for axis in 0..2 {
            case.x[lay.u(j, axis)] = rng.gen_range(-0.1..0.1);
        }
    }
    let slack = [0.0, 0.01];
    for (axis, s) in slack.iter().enumerate() {
        case.x[lay.slack(axis)] = *s;
    }
    model.update(&case.params);
    let x = &case.x;
    let centre = |s: Option<usize>, axis: usize| match s {
        Some(s) => (x[lay.a(s, axis)] + x[lay.b(s, axis)]) / 2.0,
        None => (case.params.a0[axis] + case.params.b0[axis]) / 2.0,
    };
    let (mut j_b, mut j_w, mut q) = (0.0, 0.0, 0.0);
    let s_w = [w.track_position, w.track_velocity, w.track_acceleration];
    for axis in 0..2 {
        let cops: Vec<f64> = (1..=lay.steps).map(|j| x[lay.u(j, axis)]).collect();
        let sim = simulate_pendulum(case.params.com[axis], &cops, t, omega);
        let measured = case.params.com[axis][0] - case.params.com[axis][2] / (omega * omega);
        for j in 1..=lay.steps {
            let support = (j >= 2).then(|| lay.slot_of(j - 1));
            j_b += (cops[j - 1] - centre(support, axis)).powi(2);
            let time = j as f64 * t;
            let refs = [
                case.params.pos_ref[axis] + case.params.vel_ref[axis] * time,
                case.params.vel_ref[axis],
                0.0,
            ];
            for c in 0..3 {
                j_w += s_w[c][axis] * (sim[j][c] - refs[c]).powi(2);
            }
            let before = if j == 1 { measured } else { cops[j - 2] };
            q += w.cop_rate * (cops[j - 1] - before).powi(2);
        }
        let end = sim[lay.steps];
        j_b += (end[0] + end[1] / omega - centre(Some(lay.slots - 1), axis)).powi(2);
        let horizon = lay.steps as f64 * t;
        let mean = (end[0] - case.params.com[axis][0]) / horizon;
        j_w += w.track_mean_velocity[axis]
            * lay.steps as f64
            * (mean - case.params.vel_ref[axis]).powi(2);
        q += w.terminal_dcm_slack * (slack[axis] + slack[axis].powi(2));
    }
    for j in 1..=lay.steps {
        q += w.single_support * (1.0 - x[lay.bin(lay.slot_of(j), Bin::Gamma)]);
    }
    for s in 0..lay.slots {
        q += w.step * (x[lay.bin(s, Bin::AlphaX)] + x[lay.bin(s, Bin::BetaX)]);
    }
    let want = w.balance * j_b + w.tracking * j_w + q;
    let v = model.objective(x);
    assert!(
        (v - want).abs() <= 1e-12 * want.abs().max(1.0),
        "objective {v}, terms {want}"
    );
}

//! The problem's structure does not depend on the robot state, the CoM preview matches a triple
//! integrator, and every horizon the configuration allows builds.

use super::*;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use std::path::Path;

// ----- the structure does not depend on the state ---------------------------------------------

fn assert_same_structure(a: &Structure, b: &Structure) {
    assert_eq!(a.a, b.a, "A triplets");
    assert_eq!(a.p, b.p, "P triplets");
    assert_eq!(a.family, b.family, "row families");
    assert_eq!(a.lower, b.lower, "set-up row lower bounds");
    assert_eq!(a.upper, b.upper, "set-up row upper bounds");
    assert_eq!(a.q, b.q, "set-up q");
    assert_eq!(a.r, b.r, "set-up r");
}

#[test]
fn structure_does_not_depend_on_the_state() {
    let mut model = default_model();
    let setup = model.structure().clone();
    let rows = model.rows();
    let (p1, p2) = very_different_params();

    model.update(&p1);
    assert_same_structure(&setup, model.structure());
    assert_eq!(model.rows(), rows);
    let prob1 = model.problem();

    model.update(&p2);
    assert_same_structure(&setup, model.structure());
    assert_eq!(model.rows(), rows);
    let prob2 = model.problem();

    // The problem after the update carries the new numbers...
    let (lo, hi) = model.row_bounds();
    assert_eq!(prob2.lower, lo);
    assert_eq!(prob2.upper, hi);
    let (vlo, vhi) = model.var_bounds();
    assert_eq!(prob2.var_lower, vlo);
    assert_eq!(prob2.var_upper, vhi);
    let (q, r) = model.cost();
    assert_eq!(prob2.q, q);
    assert_eq!(prob2.r, r);
    assert_eq!(prob2.a.nrows, rows);
    // ...which differ from the first ones (the test would not see a stale problem otherwise)...
    assert_ne!(prob1.lower, prob2.lower);
    assert_ne!(prob1.upper, prob2.upper);
    assert_ne!(prob1.var_upper, prob2.var_upper);
    assert_ne!(prob1.q, prob2.q);
    assert_ne!(prob1.r, prob2.r);
    // ...with the same matrices.
    assert_eq!(prob1.a, prob2.a);
    assert_eq!(prob1.p, prob2.p);
    assert_eq!(prob1.binary, prob2.binary);
    // The history bounds of p2: γ₀ and γ₁ held at 0 (single support started now), the bits of
    // the last event barred at slot 0, the memory before the preview fixed to the left foot.
    let lay = *model.layout();
    assert_eq!(prob2.var_upper[lay.bin(0, Bin::Gamma)], 0.0);
    assert_eq!(prob2.var_upper[lay.bin(1, Bin::Gamma)], 0.0);
    assert_eq!(prob2.var_upper[lay.bin(2, Bin::Gamma)], 1.0);
    assert_eq!(prob2.var_upper[lay.bin(0, Bin::AlphaX)], 0.0);
    assert_eq!(prob2.var_upper[lay.bin(0, Bin::BetaY)], 0.0);
    assert_eq!(prob2.var_upper[lay.bin(0, Bin::AlphaY)], 1.0);
    assert_eq!(
        (prob2.var_lower[lay.m_init()], prob2.var_upper[lay.m_init()]),
        (1.0, 1.0)
    );

    // Which bounds are finite and which rows are equalities never changes (the solver's update
    // path relies on it): a solver set up with the first tick takes the second tick's numbers.
    let finite = |v: &[f64]| v.iter().map(|b| b.is_finite()).collect::<Vec<_>>();
    let equal = |l: &[f64], u: &[f64]| l.iter().zip(u).map(|(a, b)| a == b).collect::<Vec<_>>();
    assert_eq!(finite(&prob1.lower), finite(&prob2.lower));
    assert_eq!(finite(&prob1.upper), finite(&prob2.upper));
    assert_eq!(finite(&prob1.var_lower), finite(&prob2.var_lower));
    assert_eq!(finite(&prob1.var_upper), finite(&prob2.var_upper));
    assert_eq!(
        equal(&prob1.lower, &prob1.upper),
        equal(&prob2.lower, &prob2.upper)
    );
    let mut bnb = BranchAndBound::new(&prob1, Settings::default()).expect("solver set-up");
    bnb.update_row_bounds(&prob2.lower, &prob2.upper).unwrap();
    bnb.update_var_bounds(&prob2.var_lower, &prob2.var_upper)
        .unwrap();
    bnb.update_q(&prob2.q).unwrap();
    bnb.update_r(prob2.r).unwrap();

    // Updating back gives exactly the numbers of a fresh model updated once.
    model.update(&p1);
    let mut fresh = default_model();
    fresh.update(&p1);
    assert_eq!(model.row_bounds(), fresh.row_bounds());
    assert_eq!(model.var_bounds(), fresh.var_bounds());
    assert_eq!(model.cost(), fresh.cost());
}

// ----- CoM preview --------------------------------------------------------------------------

#[test]
fn com_preview_matches_a_triple_integrator() {
    let (robot, _) = configs();
    let model = jerk_model();
    let lay = *model.layout();
    let t = model.k.period;
    let omega2 = robot.gravity_mps2 / robot.com_height_m;
    let mut rng = SmallRng::seed_from_u64(7);
    for _ in 0..5 {
        let mut params = TickParams::default();
        for axis in 0..2 {
            params.com[axis] = [
                rng.gen_range(-0.1..0.1),
                rng.gen_range(-0.5..0.5),
                rng.gen_range(-2.0..2.0),
            ];
        }
        let mut x = vec![0.0; lay.n];
        // Non-jerk variables are filled too: the expressions must not read them.
        for v in x.iter_mut() {
            *v = rng.gen_range(-1.0..1.0);
        }
        for j in 1..=lay.steps {
            for axis in 0..2 {
                x[lay.u(j, axis)] = rng.gen_range(-5.0..5.0);
            }
        }
        for axis in 0..2 {
            let jerks: Vec<f64> = (1..=lay.steps).map(|j| x[lay.u(j, axis)]).collect();
            let sim = simulate(params.com[axis], &jerks, t);
            for (j, st) in sim.iter().enumerate() {
                for (c, &want) in st.iter().enumerate() {
                    let e = model.com_expr::<Kept>(&params, j, axis, c).eval(&x);
                    assert!(
                        (e - want).abs() <= 1e-12,
                        "axis {axis} step {j} component {c}: expr {e}, simulation {want}"
                    );
                }
                let cop = model.cop_expr::<Kept>(&params, j, axis).eval(&x);
                let want = st[0] - st[2] / omega2;
                assert!(
                    (cop - want).abs() <= 1e-12,
                    "axis {axis} step {j}: CoP expr {cop}, simulation {want}"
                );
            }
        }
    }
}

/// With the CoP input, the CoM expressions follow the pendulum with the CoP held over each
/// period, and the CoP expression of step `j` is the input of period `j` itself.
#[test]
fn com_preview_matches_the_pendulum_driven_by_its_cop() {
    let (robot, _) = configs();
    let model = default_model();
    assert!(model.k.cop_input, "the shipped preview's input is the CoP");
    let lay = *model.layout();
    let mut rng = SmallRng::seed_from_u64(8);
    for _ in 0..5 {
        let mut params = TickParams::default();
        for axis in 0..2 {
            params.com[axis] = [
                rng.gen_range(-0.1..0.1),
                rng.gen_range(-0.5..0.5),
                rng.gen_range(-2.0..2.0),
            ];
        }
        let mut x: Vec<f64> = (0..lay.n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        for j in 1..=lay.steps {
            for axis in 0..2 {
                x[lay.u(j, axis)] = rng.gen_range(-0.1..0.1);
            }
        }
        for axis in 0..2 {
            let cops: Vec<f64> = (1..=lay.steps).map(|j| x[lay.u(j, axis)]).collect();
            let sim = simulate_pendulum(params.com[axis], &cops, model.k.period, robot.omega());
            for (j, st) in sim.iter().enumerate() {
                for (c, &want) in st.iter().enumerate() {
                    let e = model.com_expr::<Kept>(&params, j, axis, c).eval(&x);
                    assert!(
                        (e - want).abs() <= 1e-12,
                        "axis {axis} step {j} component {c}: expr {e}, pendulum {want}"
                    );
                }
                if j >= 1 {
                    let cop = model.cop_expr::<Kept>(&params, j, axis).eval(&x);
                    assert!((cop - cops[j - 1]).abs() <= 1e-12, "step {j}: CoP {cop}");
                }
            }
        }
    }
}

#[test]
fn the_longest_horizon_the_config_allows_builds() {
    let (robot, mut cfg) = configs();
    for steps in [15, 20, 30, shared_types::MAX_PREVIEW] {
        cfg.horizon.steps = steps;
        cfg.validate(Path::new("test")).unwrap();
        let model = WalkingModel::new(&robot, &cfg);
        assert_eq!(model.layout().steps, steps);
    }
}

/// The problem each tick solves at the shipped configuration (1.0 s horizon, binaries every
/// 0.1 s, collision avoidance on), as docs/formulation.md states it: a change of the model or of
/// the defaults that changes the size shows here first.
#[test]
fn problem_size_at_the_default_configuration() {
    let model = default_model();
    let prob = model.problem();
    assert_eq!(prob.n, 133, "variables");
    assert_eq!(prob.binary.len(), 60, "binaries");
    // 4 CoP rows and 4 support cuts per period (the CoP input is boxed once, in the support over
    // its period), 4 CoM-reach rows per period, 2 + 10 rows for the longest single support.
    assert_eq!(model.rows(), 714, "rows");
    assert_eq!(
        prob.lower.len(),
        714,
        "rows of the problem handed to the solver"
    );
    // The jerk input boxes and cuts the CoP at a slot start in both supports: 8 more rows per
    // slot.
    assert_eq!(jerk_model().rows(), 794, "rows with the jerk input");
}

/// The terminal DCM rows, read directly: with the last slot's box given and the inputs zero, the
/// capture point at the end is fixed by the present state; moving the box puts it just inside or
/// just outside the region (the centre rectangle, or the whole box with `"box"`), `margin`
/// inside the edges, and a slack of the excess makes the rows hold again.
#[test]
fn terminal_rows_bound_the_capture_point_to_their_region() {
    use crate::config::TerminalRegion;
    let (robot, mut cfg) = configs();
    for region in [TerminalRegion::Centre, TerminalRegion::Box] {
        cfg.constraints.terminal_dcm_region = region;
        let mut model = WalkingModel::new(&robot, &cfg);
        let lay = *model.layout();
        let params = TickParams {
            com: [[0.01, 0.02, 0.0], [-0.005, -0.01, 0.0]],
            ..TickParams::default()
        };
        model.update(&params);
        let mut x = vec![0.0; lay.n];
        let xi = [0, 1].map(|i| model.terminal_dcm_expr::<Kept>(&params, i).eval(&x));
        let last = lay.slots - 1;
        let (f, margin) = (robot.foot_half(), cfg.constraints.terminal_dcm_margin_m);
        // A double-support box 0.2 m long and 0.16 m wide, placed so that the upper edge of
        // the region along x (box: `a_x + f − margin`; centre: `(a_x + b_x)/2 + f − margin`)
        // lies `d` beyond ξ_x.
        let reach = |d: f64| -> [f64; 2] {
            let edge_to_a = match region {
                TerminalRegion::Centre => 0.1,
                TerminalRegion::Box => 0.0,
            };
            let upper_x = xi[0] + d - (f[0] - margin) + edge_to_a;
            [upper_x, upper_x - 0.2]
        };
        let terminal = |x: &[f64]| {
            model
                .violations(x, 1e-9)
                .into_iter()
                .filter(|v| v.1 == Family::TerminalDcm)
                .count()
        };
        for (d, inside) in [(1e-4, true), (-1e-3, false)] {
            let [a_x, b_x] = reach(d);
            x[lay.a(last, 0)] = a_x;
            x[lay.b(last, 0)] = b_x;
            x[lay.a(last, 1)] = xi[1] + 0.08;
            x[lay.b(last, 1)] = xi[1] - 0.08;
            x[lay.slack(0)] = 0.0;
            assert_eq!(
                terminal(&x) == 0,
                inside,
                "{region:?}, ξ_x {d} m inside the edge"
            );
            if !inside {
                x[lay.slack(0)] = -d + 1e-9;
                assert_eq!(terminal(&x), 0, "{region:?}: the slack absorbs the excess");
            }
        }
    }
}

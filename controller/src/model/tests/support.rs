//! The support cuts (`model/cuts.rs`), the CoM reach (`model/reach.rs`) and the longest single
//! support (`model/timing.rs`): valid for every stance and gait the limits admit, and cutting
//! what they are there to cut.

use super::*;

/// Half the shipped robot's sole.
const FH: [f64; 2] = [0.06, 0.03];

/// A small deterministic generator (xorshift), uniform in [0, 1).
struct Unit(u64);

impl Unit {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The violated rows of `family` that read the CoP of period `j` (CoP input: `u_j`).
fn rows_at(model: &WalkingModel, x: &[f64], j: usize, family: Family) -> usize {
    let lay = model.layout();
    model
        .violations(x, TOL)
        .into_iter()
        .filter(|v| {
            v.1 == family
                && model
                    .structure()
                    .a
                    .iter()
                    .any(|&(r, c, _)| r == v.0 && (c == lay.u(j, 0) || c == lay.u(j, 1)))
        })
        .count()
}

/// The feet of a stance of bounds `a`, `b` and configuration δ.
fn feet(a: [f64; 2], b: [f64; 2], delta: bool) -> ([f64; 2], [f64; 2]) {
    if delta {
        (a, b)
    } else {
        ([a[0], b[1]], [b[0], a[1]])
    }
}

/// A point of the hull of the two soles: a point of the sole centred at `c2 + λ(c1 − c2)`.
fn hull_point(c1: [f64; 2], c2: [f64; 2], r: &mut Unit) -> [f64; 2] {
    let l = r.next();
    let mut p = [0.0; 2];
    for i in 0..2 {
        p[i] = c2[i] + l * (c1[i] - c2[i]) + (2.0 * r.next() - 1.0) * FH[i] * (1.0 - 1e-9);
    }
    p
}

/// The CoP of period 2, bounded by the support of slot 0 (CoP input, one slot per period), at
/// `cop`, with that support's bounds and δ in `x`.
fn future_stance(
    model: &WalkingModel,
    a: [f64; 2],
    b: [f64; 2],
    delta: bool,
    cop: [f64; 2],
) -> Vec<f64> {
    let lay = model.layout();
    let mut x = vec![0.0; lay.n];
    for i in 0..2 {
        x[lay.a(0, i)] = a[i];
        x[lay.b(0, i)] = b[i];
        x[lay.u(2, i)] = cop[i];
    }
    x[lay.bin(0, Bin::Delta)] = f64::from(u8::from(delta));
    x[lay.bin(0, Bin::Gamma)] = 1.0;
    x
}

/// A double support now with the bounds `a`, `b` and `delta`.
fn present(a: [f64; 2], b: [f64; 2], delta: bool) -> TickParams {
    TickParams {
        a0: a,
        b0: b,
        double_support: true,
        delta,
        ..TickParams::default()
    }
}

#[test]
fn support_cuts_keep_every_point_of_every_stance_the_limits_admit() {
    let mut model = default_model();
    model.update(&TickParams::default());
    let (robot, _) = configs();
    let l = robot.limits;
    let mut r = Unit(0x9e37_79b9_7f4a_7c15);
    for _ in 0..2000 {
        let dy = l.min_lateral_separation_m
            + r.next() * (l.max_step_width_m - l.min_lateral_separation_m);
        let dx = r.next() * l.max_step_length_m.min(l.max_leg_span_m - dy).max(0.0);
        let b = [r.next() - 0.5, r.next() - 0.5];
        let a = [b[0] + dx, b[1] + dy];
        for delta in [true, false] {
            let (c1, c2) = feet(a, b, delta);
            let p = hull_point(c1, c2, &mut r);
            let x = future_stance(&model, a, b, delta, p);
            assert_eq!(
                rows_at(&model, &x, 2, Family::SupportCut),
                0,
                "{a:?} {b:?} {delta} {p:?}"
            );
        }
    }
    // On the present support the rows take the feet as they are, even outside the limits.
    for _ in 0..2000 {
        let (dx, dy) = (r.next() * 0.4, r.next() * 0.4);
        let b = [r.next() - 0.5, r.next() - 0.5];
        let a = [b[0] + dx, b[1] + dy];
        for delta in [true, false] {
            let mut m = model.clone();
            m.update(&present(a, b, delta));
            let (c1, c2) = feet(a, b, delta);
            let p = hull_point(c1, c2, &mut r);
            let mut x = vec![0.0; m.layout().n];
            for i in 0..2 {
                x[m.layout().u(1, i)] = p[i];
            }
            assert_eq!(
                rows_at(&m, &x, 1, Family::SupportCut),
                0,
                "{a:?} {b:?} {delta} {p:?}"
            );
        }
    }
}

#[test]
fn support_cuts_remove_the_empty_corners_of_a_staggered_stance_and_nothing_side_by_side() {
    let mut model = default_model();
    model.update(&TickParams::default());
    // The left foot 0.10 m ahead: δ = 1, the feet at b (right, behind) and a (left, ahead).
    let (a, b) = ([0.10, 0.15], [0.0, 0.0]);
    let empty = [[a[0] + FH[0], b[1] - FH[1]], [b[0] - FH[0], a[1] + FH[1]]];
    for corner in empty {
        let x = future_stance(&model, a, b, true, corner);
        assert_eq!(rows_at(&model, &x, 2, Family::SupportCut), 1, "{corner:?}");
        // Not with the other configuration, whose feet are there.
        let x = future_stance(&model, a, b, false, corner);
        assert_eq!(rows_at(&model, &x, 2, Family::SupportCut), 0, "{corner:?}");
    }
    // The box's corners under a foot are vertices of the hull.
    for corner in [[a[0] + FH[0], a[1] + FH[1]], [b[0] - FH[0], b[1] - FH[1]]] {
        let x = future_stance(&model, a, b, true, corner);
        assert_eq!(rows_at(&model, &x, 2, Family::SupportCut), 0, "{corner:?}");
    }
    // Side by side, the box is the hull: its four corners stay.
    let a = [0.0, 0.16];
    for delta in [true, false] {
        for corner in [
            [-FH[0], -FH[1]],
            [FH[0], -FH[1]],
            [-FH[0], a[1] + FH[1]],
            [FH[0], a[1] + FH[1]],
        ] {
            let x = future_stance(&model, a, b, delta, corner);
            assert_eq!(
                rows_at(&model, &x, 2, Family::SupportCut),
                0,
                "{delta} {corner:?}"
            );
        }
    }
}

#[test]
fn support_cuts_are_off_without_collision_avoidance_and_when_switched_off() {
    let (robot, mut cfg) = configs();
    let base = WalkingModel::new(&robot, &cfg)
        .structure()
        .family
        .iter()
        .filter(|f| **f == Family::SupportCut)
        .count();
    assert_eq!(base, 4 * 10, "four cuts per CoP sample");
    cfg.constraints.support_cuts = false;
    let off = WalkingModel::new(&robot, &cfg);
    assert!(!off.structure().family.contains(&Family::SupportCut));
    cfg.constraints.support_cuts = true;
    cfg.constraints.collision_avoidance = false;
    cfg.constraints.alternate_feet = false;
    let free = WalkingModel::new(&robot, &cfg);
    assert!(!free.structure().family.contains(&Family::SupportCut));
}

#[test]
fn support_cuts_are_left_out_for_feet_allowed_almost_side_by_side() {
    let (mut robot, cfg) = configs();
    // The fuzz test's case: a separation that passes the file check (≥ 0) but makes the slope
    // overflow.
    for sep in [1e-320, 1e-4] {
        robot.limits.min_lateral_separation_m = sep;
        let m = WalkingModel::new(&robot, &cfg);
        assert!(!m.structure().family.contains(&Family::SupportCut), "{sep}");
        assert!(m.structure().a.iter().all(|e| e.2.is_finite()), "{sep}");
    }
}

/// The γ of every slot; zero elsewhere.
fn with_gammas(model: &WalkingModel, gammas: &[bool]) -> Vec<f64> {
    let lay = model.layout();
    let mut x = vec![0.0; lay.n];
    for (s, &g) in gammas.iter().enumerate() {
        x[lay.bin(s, Bin::Gamma)] = f64::from(u8::from(g));
    }
    x
}

fn max_ss_violations(model: &WalkingModel, x: &[f64]) -> usize {
    model
        .violations(x, TOL)
        .into_iter()
        .filter(|v| v.1 == Family::MaxSingleSupport)
        .count()
}

#[test]
fn a_single_support_ends_within_the_longest_one() {
    let mut model = default_model();
    // 0.8 s at 0.1 s: at most 8 steps of single support.
    assert_eq!(model.k.max_ss, Some(8));
    let slots = model.layout().slots;
    // The present single support began 5 steps ago: the foot lands by slot 2 (5 + 3 ≤ 8).
    let p = TickParams {
        double_support: false,
        phase_steps: 5,
        ..TickParams::default()
    };
    model.update(&p);
    let touchdown_at = |s: usize| {
        let mut g = vec![false; slots];
        g[s..].iter_mut().for_each(|g| *g = true);
        g
    };
    assert_eq!(
        max_ss_violations(&model, &with_gammas(&model, &touchdown_at(2))),
        0
    );
    assert!(max_ss_violations(&model, &with_gammas(&model, &touchdown_at(3))) > 0);
    assert!(max_ss_violations(&model, &with_gammas(&model, &vec![false; slots])) > 0);
    // Already 9 steps old: it ends at once.
    model.update(&TickParams {
        phase_steps: 9,
        ..p
    });
    assert_eq!(
        max_ss_violations(&model, &with_gammas(&model, &touchdown_at(0))),
        0
    );
    assert!(max_ss_violations(&model, &with_gammas(&model, &touchdown_at(1))) > 0);
    // An unknown history, or a double support now: only the windows of the preview bind (nine
    // slots of single support in a row are one too many), not the present.
    for p in [
        TickParams {
            double_support: false,
            ..TickParams::default()
        },
        TickParams::default(),
    ] {
        model.update(&p);
        assert_eq!(
            max_ss_violations(&model, &with_gammas(&model, &touchdown_at(8))),
            0
        );
        let mut nine = vec![true; slots];
        nine[..9].iter_mut().for_each(|g| *g = false);
        assert!(max_ss_violations(&model, &with_gammas(&model, &nine)) > 0);
    }
}

#[test]
fn the_com_reach_holds_the_com_near_its_support_softened_by_the_terminal_slack() {
    let mut model = default_model();
    model.update(&TickParams::default());
    let lay = *model.layout();
    let fam = |m: &WalkingModel, x: &[f64]| {
        m.violations(x, TOL)
            .into_iter()
            .filter(|v| v.1 == Family::ComReach)
            .count()
    };
    // Standing still on the present support (the default state, CoM at the origin).
    let x = vec![0.0; lay.n];
    assert_eq!(fam(&model, &x), 0);
    // The CoM 0.2 m to the side at rest, on the same support: out of reach at every step...
    let far = TickParams {
        com: [[0.0; 3], [0.2 + FH[1] + 0.05, 0.0, 0.0]],
        ..TickParams::default()
    };
    model.update(&far);
    let mut x = vec![0.0; lay.n];
    for j in 1..=lay.steps {
        x[lay.u(j, 1)] = far.com[1][0];
    }
    assert!(fam(&model, &x) > 0);
    // ...unless the slack covers it (an unavoidable fall within the model).
    x[lay.slack(1)] = 0.2;
    assert_eq!(fam(&model, &x), 0);
}

//! Feasible contact sequences: hand-built steps and every gait that keeps the minimum durations
//! break no contact row, and the solver finds jerks that keep the CoP on the feet.

use super::*;

// ----- the defaults the cases rely on ----------------------------------------------------------

#[test]
fn defaults_are_the_ones_the_cases_assume() {
    let (robot, cfg) = configs();
    let model = WalkingModel::new(&robot, &cfg);
    let lay = model.layout();
    assert_eq!(
        (lay.steps, lay.ratio, lay.slots, lay.memory),
        (10, 1, 10, true)
    );
    let k = &model.k;
    assert_eq!((k.min_ss, k.min_ds), (3, 1));
    assert!(k.collision && k.alternate);
    assert_eq!(k.foot_half, [0.06, 0.03]);
    assert_eq!(k.span, [0.23, 0.30]);
    assert_eq!((k.leg_span, k.separation, k.swing_vel), (0.40, 0.14, 0.8));
    assert_eq!(k.period, 0.1);
    assert!(lay.terminal);
    assert_eq!(lay.n, 2 * 10 + 5 * 10 + 1 + 2 + 6 * 10);
    assert_eq!(lay.binaries().len(), 60);
}

// ----- feasible sequences ---------------------------------------------------------------------

#[test]
fn feasible_standing() {
    assert_feasible("standing", &stand());
}

#[test]
fn feasible_full_step() {
    let case = full_step();
    let lay = *default_model().layout();
    // The bits the builder derived are the textbook ones.
    let bins = |s: usize| -> [f64; 6] { Bin::ALL.map(|b| case.x[lay.bin(s, b)]) };
    // Lift-off of the right foot (it held b in both directions, δ = 1).
    assert_eq!(bins(2), [0.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
    // Touchdown ahead: a_x rises, b_y falls, δ = 0 (the right foot holds a_x, the left a_y).
    assert_eq!(bins(5), [1.0, 1.0, 0.0, 0.0, 1.0, 0.0]);
    assert_eq!(case.x[lay.m(2)], 0.0, "the right foot lifted");
    assert_feasible("full step", &case);
}

#[test]
fn feasible_backward_step() {
    // The right foot lands behind: b moves in both directions (β₀ = β₁ = 1, δ = 1).
    assert_feasible("backward step", &step_right_to([-0.10, -0.09]));
}

#[test]
fn feasible_two_alternating_steps() {
    let lay = *default_model().layout();
    // Right foot ahead now; the left foot lifts at 1, lands at 4 (0.12, 0.07), the right foot
    // lifts at 5 after a one-slot double support and lands at 8 at (0.22, −0.08).
    let (l0, r0) = ([-0.02, 0.08], [0.02, -0.08]);
    let l1 = [0.12, 0.07];
    let r1 = [0.22, -0.08];
    let start = Double {
        left: l0,
        right: r0,
    };
    let seq = phases(&[
        (start, 1),
        (OnRight(r0), 3),
        (
            Double {
                left: l1,
                right: r0,
            },
            1,
        ),
        (OnLeft(l1), 3),
        (
            Double {
                left: l1,
                right: r1,
            },
            2,
        ),
    ]);
    // The last foot to lift before the preview was the right one.
    let case = build(&lay, start, &seq, 0.0);
    assert_eq!(case.x[lay.m(1)], 1.0);
    assert_eq!(case.x[lay.m(5)], 0.0);
    assert_feasible("two alternating steps", &case);
}

#[test]
fn feasible_step_right_after_a_touchdown() {
    let lay = *default_model().layout();
    // The left foot landed ahead at this very instant (a changed in both directions); the right
    // foot lifts at slot 0, after a double support of one control period (the minimum), and lands
    // at slot 3. In double support the swing origin is meaningless: a stale one must be ignored.
    let seq = phases(&[
        (OnLeft(L0), 3),
        (
            Double {
                left: L0,
                right: [0.10, -0.07],
            },
            7,
        ),
    ]);
    let mut case = build(&lay, DS0, &seq, 1.0);
    case.params.phase_steps = 0;
    case.params.last_event = [true, true, false, false];
    case.params.swing_origin_sum = [-0.5, 0.3];
    assert_feasible("step right after a touchdown", &case);
}

#[test]
fn feasible_long_step_with_long_single_support() {
    // The 0.4 m swing of `swing_velocity` is allowed after 6 slots of single support
    // (0.8 m/s × 0.6 s = 0.48 m).
    assert_feasible("long swing, slow", &swing_case(6));
}

/// Every double/single support pattern of the preview that keeps the minimum durations (single
/// support ≥ `min_ss` steps, double support ≥ `min_ds`, a phase cut by the end of the preview
/// excepted) and the longest single support (`max_ss` steps), as `true` = double support per
/// slot, starting from double support.
fn support_patterns(lay: &Layout, min_ss: usize, min_ds: usize, max_ss: usize) -> Vec<Vec<bool>> {
    fn grow(
        p: &mut Vec<bool>,
        slots: usize,
        ratio: usize,
        min: [usize; 2],
        max_ss: usize,
        out: &mut Vec<Vec<bool>>,
    ) {
        if p.len() == slots {
            out.push(p.clone());
            return;
        }
        // The phase now running (the present is double support) and its length so far.
        let double = p.last().copied().unwrap_or(true);
        let run = p.iter().rev().take_while(|&&g| g == double).count();
        let min_run = min[usize::from(double)];
        // A phase inside the preview may end once it is long enough (the present's own double
        // support has no history: it may end at once).
        if run == p.len() && double || run * ratio >= min_run {
            p.push(!double);
            grow(p, slots, ratio, min, max_ss, out);
            p.pop();
        }
        if double || (run + 1) * ratio <= max_ss {
            p.push(double);
            grow(p, slots, ratio, min, max_ss, out);
            p.pop();
        }
    }
    let mut out = Vec::new();
    grow(
        &mut Vec::new(),
        lay.slots,
        lay.ratio,
        [min_ss, min_ds],
        max_ss,
        &mut out,
    );
    out
}

/// The contact sequence of a support pattern: alternating steps forward, the left foot first
/// (the right one lifted last before the preview), each landing at its own side ahead of the
/// stance foot: by 0.10 m, or with `long` as far as the swing velocity allows after that single
/// support (`swing_per_slot` metres per slot; the swing moves `a_x + b_x` by the previous step
/// plus this one) within the step length (0.23 m), so the swing-velocity rows are met at their
/// limit wherever the step length does not cap the step.
fn walk(pattern: &[bool], long: bool, swing_per_slot: f64) -> (Contact, Vec<Contact>) {
    let (mut left, mut right) = ([-0.02, 0.08], [0.02, -0.08]);
    let start = Double { left, right };
    let (mut left_swings, mut prev, mut last_step) = (true, true, 0.04);
    let mut seq = Vec::with_capacity(pattern.len());
    for (s, &double) in pattern.iter().enumerate() {
        if !prev && double {
            // Touchdown of the swing foot ahead of the stance foot.
            let ss = pattern[..s].iter().rev().take_while(|&&g| !g).count();
            let step = if long {
                (swing_per_slot * ss as f64 * (1.0 - 1e-9) - last_step).min(0.23)
            } else {
                0.10
            };
            if left_swings {
                left = [right[0] + step, 0.07];
            } else {
                right = [left[0] + step, -0.08];
            }
            (left_swings, last_step) = (!left_swings, step);
        }
        seq.push(if double {
            Double { left, right }
        } else if left_swings {
            OnRight(right)
        } else {
            OnLeft(left)
        });
        prev = double;
    }
    (start, seq)
}

/// The rows are valid inequalities for every gait: no walking pattern that keeps the minimum
/// durations (and the longest single support) breaks a contact row or a variable bound (the aggregated minimum-duration rows cut
/// off only fractional points; the long steps meet the swing-velocity rows at their limit), on
/// the control grid, on a 0.2 s binary grid, and with a double support of at least 0.2 s (so
/// that the touchdown rows exist); on the control grid the solver also finds CoP-feasible jerks
/// for the gaits with two lift-offs or more inside the preview.
#[test]
fn every_gait_that_keeps_the_minimum_durations_is_feasible() {
    let (robot, cfg) = configs();
    let mut coarse = cfg;
    coarse.horizon.binary_period_s = 0.2;
    let mut long_ds = robot.clone();
    long_ds.limits.min_double_support_s = 0.2;
    for (robot, cfg, solve) in [
        (&robot, cfg, true),
        (&robot, coarse, false),
        (&long_ds, cfg, true),
    ] {
        let model = WalkingModel::new(robot, &cfg);
        let lay = *model.layout();
        let k = model.k;
        let (min_ss, min_ds) = (k.min_ss, k.min_ds);
        let patterns = support_patterns(&lay, min_ss, min_ds, k.max_ss.unwrap_or(usize::MAX));
        // Lift-offs inside the preview.
        let steps = |p: &[bool]| p.windows(2).filter(|w| w[0] && !w[1]).count();
        let swing_per_slot = k.swing_vel * k.period * lay.ratio as f64;
        assert!(
            patterns.len() > 10 && patterns.iter().any(|p| steps(p) >= 2),
            "{} patterns at ratio {}",
            patterns.len(),
            lay.ratio
        );
        for pattern in &patterns {
            for long in [false, true] {
                let (start, seq) = walk(pattern, long, swing_per_slot);
                let case = build(&lay, start, &seq, 0.0);
                let mut m = model.clone();
                m.update(&case.params);
                let v = contact_violations(&m, &case.x);
                let name = format!(
                    "ratio {}, min_ds {min_ds}, long {long}: {pattern:?}",
                    lay.ratio
                );
                assert!(v.is_empty(), "{name} violates {v:?}");
                if solve && steps(pattern) >= 2 {
                    assert_feasible(&name, &case);
                }
            }
        }
    }
}

/// The aggregated minimum-duration rows cut off a half-step that every pairwise row
/// `L_s + γ_s2 ≤ 1` allows: from double support, half a lift-off at slot 0 and a full event at
/// slot 1 with γ = ½ throughout give `L_0 = L_1 = ½`, so `L_0 + L_1 + L_2 + γ_2 = 1.5 > 1`, while
/// each pair sums to 1. (The alternation rows (21)–(22) hold at that point.)
#[test]
fn aggregated_minimum_durations_cut_a_half_step_the_pairwise_rows_allow() {
    let case = stand();
    let model = model_for(&case);
    let lay = *model.layout();
    assert_eq!((lay.ratio, model.k.min_ss), (1, 3));
    let mut x = case.x.clone();
    let events = [0.5, 1.0];
    for s in 0..lay.slots {
        let e = events.get(s).copied().unwrap_or(0.0);
        x[lay.bin(s, Bin::Gamma)] = 0.5;
        for b in [Bin::AlphaX, Bin::AlphaY] {
            x[lay.bin(s, b)] = e;
        }
        for b in [Bin::BetaX, Bin::BetaY] {
            x[lay.bin(s, b)] = 0.0;
        }
        x[lay.bin(s, Bin::Delta)] = 1.0;
    }
    // The indicators and every pairwise row, by hand.
    let gamma = |s: Option<usize>| s.map_or(1.0, |s| x[lay.bin(s, Bin::Gamma)]);
    let lift = |s: usize| {
        let e = x[lay.bin(s, Bin::AlphaX)] + x[lay.bin(s, Bin::BetaX)];
        (e + gamma(s.checked_sub(1)) - gamma(Some(s))) / 2.0
    };
    for s in 0..lay.slots {
        for s2 in s + 1..(s + model.k.min_ss).min(lay.slots) {
            assert!(
                lift(s) + gamma(Some(s2)) <= 1.0 + TOL,
                "pairwise row ({s}, {s2})"
            );
        }
    }
    assert_eq!((lift(0), lift(1), lift(2)), (0.5, 0.5, 0.0));
    let v = contact_violations(&model, &x);
    let f = families(&v);
    assert!(f.contains(&Family::MinDuration), "violated: {f:?}");
    assert!(!f.contains(&Family::Alternation), "violated: {f:?}");
    let worst = v
        .iter()
        .filter(|r| r.1 == Family::MinDuration)
        .fold(0.0f64, |a, r| a.max(r.2));
    assert!((worst - 0.5).abs() < 1e-9, "largest violation {worst}");
}

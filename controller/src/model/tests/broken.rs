//! Broken contact sequences: each breaks the family it is built to break, and the solver proves
//! it infeasible.

use super::*;

// ----- broken sequences ---------------------------------------------------------------------

#[test]
fn broken_single_support_with_a_ne_b() {
    let mut case = full_step();
    let lay = *default_model().layout();
    // From the lift-off on, b_x stays 2 cm behind the stance foot: a ≠ b in single support. The
    // bound changes only at events (b_x at the lift-off, with β₀), so only (20) is broken.
    for s in 2..lay.slots {
        case.x[lay.b(s, 0)] = 0.0;
    }
    // The leg-span row `Σ (a_i − b_i) ≤ span·γ` also reads a = b in single support.
    let found = assert_broken("SS with a ≠ b", &case, &[Family::SingleSupport], true);
    assert_eq!(found, vec![Family::SingleSupport, Family::LegSpan]);
}

#[test]
fn broken_alternation() {
    let mut case = full_step();
    let lay = *default_model().layout();
    // The touchdown event at slot 5 without γ toggling.
    case.x[lay.bin(5, Bin::Gamma)] = 0.0;
    assert_broken("event, γ held", &case, &[Family::Alternation], false);
}

#[test]
fn broken_zero_length_double_support() {
    // A double support shorter than the minimum (1 slot) cannot be written with events only at slot
    // starts: the shortest one is a single slot, which is the minimum. A zero-length double support
    // (the swing foot lands and the other foot lifts at the same instant) is an event at which γ
    // stays 0, which the alternation rows (21)–(22) forbid (here with e = 2: in single support
    // a = b, so switching the stance foot moves both bounds, which (18) forbids as well).
    let lay = *default_model().layout();
    let seq = phases(&[(DS0, 1), (OnLeft(L0), 4), (OnRight([0.10, -0.07]), 5)]);
    let case = build(&lay, DS0, &seq, 1.0);
    // The CoP rows forbid it too: at the switch the CoP would have to lie on both feet at once.
    assert_broken_with(
        "zero-length DS",
        &case,
        &[Family::Alternation],
        true,
        &[Family::Cop],
    );
}

#[test]
fn broken_delta_coupling() {
    let mut case = full_step();
    let lay = *default_model().layout();
    // δ = 1 at the touchdown (held through the following double support), where α₀ = 1, α₁ = 0.
    for s in 5..lay.slots {
        case.x[lay.bin(s, Bin::Delta)] = 1.0;
    }
    let found = assert_broken("δ = 1, α₀ ≠ α₁", &case, &[Family::DeltaCoupling], false);
    assert_eq!(found, vec![Family::DeltaCoupling]);
}

#[test]
fn broken_delta_hold() {
    let mut case = stand();
    let lay = *default_model().layout();
    for s in 5..lay.slots {
        case.x[lay.bin(s, Bin::Delta)] = 0.0;
    }
    let found = assert_broken("δ changes in DS", &case, &[Family::DeltaHold], false);
    assert_eq!(found, vec![Family::DeltaHold]);
}

#[test]
fn broken_shape_event_without_bit() {
    let mut case = stand();
    let lay = *default_model().layout();
    // The left foot slides 3 cm forward at slot 5 with no event bit.
    for s in 5..lay.slots {
        case.x[lay.a(s, 0)] = 0.05;
    }
    let found = assert_broken("a_x moves, α₀ = 0", &case, &[Family::ShapeEvent], true);
    assert_eq!(found, vec![Family::ShapeEvent]);
}

#[test]
fn broken_shape_event_not_isolated() {
    let lay = *default_model().layout();
    // The right foot lands at 4 and lifts again at 5: a_x changes at two adjacent instants.
    let r1 = [0.10, -0.07];
    let seq = phases(&[
        (DS0, 1),
        (OnLeft(L0), 3),
        (
            Double {
                left: L0,
                right: r1,
            },
            1,
        ),
        (OnLeft(L0), 5),
    ]);
    let case = build(&lay, DS0, &seq, 1.0);
    assert_eq!(case.x[lay.bin(4, Bin::AlphaX)], 1.0);
    assert_eq!(case.x[lay.bin(5, Bin::AlphaX)], 1.0);
    assert_broken("adjacent events", &case, &[Family::ShapeEvent], false);
}

#[test]
fn broken_shape_exclusive() {
    let mut case = full_step();
    let lay = *default_model().layout();
    // At the touchdown both a_x (0.02 → 0.10) and b_x (0.02 → 0.00) change.
    for s in 5..lay.slots {
        case.x[lay.b(s, 0)] = 0.0;
    }
    case.x[lay.bin(5, Bin::BetaX)] = 1.0;
    assert_broken(
        "a_x and b_x change",
        &case,
        &[Family::ShapeExclusive],
        false,
    );
}

#[test]
fn broken_shape_both_directions() {
    let mut case = stand();
    let lay = *default_model().layout();
    // An x event (the left foot slides forward, α₀ = 1) without a y event. With one x bit and no y
    // bit, (24) is broken whatever δ is, and γ does not toggle: (19) is never the only one broken.
    for s in 5..lay.slots {
        case.x[lay.a(s, 0)] = 0.05;
    }
    case.x[lay.bin(5, Bin::AlphaX)] = 1.0;
    assert_broken("x event only", &case, &[Family::ShapeBothDirections], false);
}

#[test]
fn broken_shape_order() {
    let mut case = stand();
    let lay = *default_model().layout();
    // b_x > a_x now and in every slot (no bound changes); the box in x, [b − 0.06, a + 0.06] =
    // [−0.04, 0.04], is not empty, so only (17) forbids it.
    case.params.a0 = [-0.02, 0.08];
    case.params.b0 = [0.02, -0.08];
    for s in 0..lay.slots {
        case.x[lay.a(s, 0)] = -0.02;
        case.x[lay.b(s, 0)] = 0.02;
    }
    let found = assert_broken("b > a", &case, &[Family::ShapeOrder], true);
    assert_eq!(found, vec![Family::ShapeOrder]);
}

#[test]
fn broken_step_too_long() {
    // The right foot lands 0.30 ahead of the left one (max step length 0.23).
    let case = step_right_to([0.32, -0.07]);
    assert_broken(
        "step 0.30",
        &case,
        &[Family::SingleSupport, Family::ShapeEvent, Family::LegSpan],
        true,
    );
}

#[test]
fn broken_step_length_only() {
    // 0.24 ahead (max 0.23) with the leg span (0.39) and the swing (0.28 m in 0.4 s) within their
    // limits: the step-length limit of double support (20) and the bound on a change at one event
    // (15) are the ones broken.
    let case = step_right_after(4, [0.26, -0.07]);
    let found = assert_broken(
        "step 0.24",
        &case,
        &[Family::SingleSupport, Family::ShapeEvent],
        true,
    );
    assert_eq!(found, vec![Family::ShapeEvent, Family::SingleSupport]);
}

#[test]
fn broken_leg_span() {
    // dx = 0.22 ≤ 0.23, dy = 0.20 ≤ 0.30, |dx| + |dy| = 0.42 > 0.40. Four slots of single support
    // keep the 0.26 m swing within 0.8 m/s.
    let case = step_right_after(4, [0.24, -0.12]);
    let found = assert_broken("leg span 0.42", &case, &[Family::LegSpan], true);
    assert_eq!(
        found,
        vec![Family::LegSpan],
        "each axis is within its limit"
    );
    // Control: the same step 3 cm shorter is feasible.
    assert_feasible("leg span 0.39", &step_right_after(4, [0.21, -0.12]));
}

#[test]
fn broken_min_single_support() {
    let lay = *default_model().layout();
    // Single support of 2 slots (minimum 3): lift-off at 2, touchdown at 4.
    let seq = phases(&[
        (DS0, 2),
        (OnLeft(L0), 2),
        (
            Double {
                left: L0,
                right: [0.10, -0.07],
            },
            6,
        ),
    ]);
    let case = build(&lay, DS0, &seq, 1.0);
    let found = assert_broken("SS of 2 slots", &case, &[Family::MinDuration], false);
    assert_eq!(found, vec![Family::MinDuration]);
}

#[test]
fn broken_separation() {
    // The right foot lands 0.12 to the right of the left one (minimum 0.14).
    let case = step_right_to([0.10, -0.04]);
    let found = assert_broken("separation 0.12", &case, &[Family::Separation], true);
    assert_eq!(found, vec![Family::Separation]);
}

#[test]
fn broken_no_crossing() {
    // The right foot lands 0.15 to the left of the left foot (a_y rises at the touchdown of the
    // right foot). Four slots of single support keep the 0.31 m lateral swing within 0.8 m/s.
    let case = step_right_after(4, [0.10, 0.23]);
    let found = assert_broken("crossing", &case, &[Family::NoCrossing], true);
    assert_eq!(found, vec![Family::NoCrossing]);
}

/// The right foot steps twice: lifts at 1, lands at 4, lifts again at 6, lands at 9.
fn right_twice() -> Case {
    let lay = *default_model().layout();
    let r1 = [0.10, -0.07];
    let r2 = [0.18, -0.08];
    let seq = phases(&[
        (DS0, 1),
        (OnLeft(L0), 3),
        (
            Double {
                left: L0,
                right: r1,
            },
            2,
        ),
        (OnLeft(L0), 3),
        (
            Double {
                left: L0,
                right: r2,
            },
            1,
        ),
    ]);
    build(&lay, DS0, &seq, 1.0)
}

#[test]
fn broken_alternate_feet() {
    let case = right_twice();
    let found = assert_broken("right foot twice", &case, &[Family::AlternateFeet], false);
    assert_eq!(found, vec![Family::AlternateFeet]);
    // Control: without the alternation option the same sequence is feasible.
    let (robot, mut cfg) = configs();
    cfg.constraints.alternate_feet = false;
    let mut model = WalkingModel::new(&robot, &cfg);
    model.update(&case.params);
    let v = contact_violations(&model, &case.x);
    assert!(v.is_empty(), "without alternation: {v:?}");
    let (status, _) = solve_fixed(&model, &case.x, true);
    assert_eq!(status, Status::Optimal);
}

#[test]
fn broken_swing_velocity() {
    // 0.4 m in 0.3 s of single support: above 0.8 m/s × 0.3 s = 0.24 m.
    let case = swing_case(3);
    let found = assert_broken(
        "swing 0.4 m in 0.3 s",
        &case,
        &[Family::SwingVelocity],
        true,
    );
    assert_eq!(found, vec![Family::SwingVelocity]);
}

/// In single support on the left foot (at the origin) for `phase_steps` control periods after the
/// right foot lifted from (−0.05, −0.15); the plan lands it at (0.05, −0.15) at slot 0.
fn history_case(phase_steps: u32) -> Case {
    let lay = *default_model().layout();
    let stance = [0.0, 0.0];
    let seq = phases(&[(
        Double {
            left: stance,
            right: [0.05, -0.15],
        },
        10,
    )]);
    let mut case = build(&lay, OnLeft(stance), &seq, 0.0);
    case.params.phase_steps = phase_steps;
    case.params.swing_origin_sum = [-0.05, -0.15];
    // The lift-off of the right foot changed b in both directions.
    case.params.last_event = [false, false, true, true];
    case
}

#[test]
fn broken_history_min_single_support() {
    let lay = *default_model().layout();
    let gamma0 = usize::MAX - lay.bin(0, Bin::Gamma);
    for phase_steps in [0, 1] {
        let case = history_case(phase_steps);
        let name = format!("touchdown at slot 0 after {phase_steps} periods of SS");
        let model = model_for(&case);
        let v = contact_violations(&model, &case.x);
        assert!(
            v.iter()
                .any(|&(i, f, _)| i == gamma0 && f == Family::MinDuration),
            "{name}: γ₀'s history bound is not reported: {v:?}"
        );
        assert_broken(&name, &case, &[Family::MinDuration], true);
    }
    // Control: after 2 periods the touchdown at slot 0 ends a 0.3 s single support, and the 0.1 m
    // swing takes 0.3 s (0.8 m/s allows 0.24 m).
    assert_feasible(
        "touchdown at slot 0 after 2 periods of SS",
        &history_case(2),
    );
}

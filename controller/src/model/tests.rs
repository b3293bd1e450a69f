//! Unit tests of the walking model.
//!
//! Every contact constraint family is exercised on hand-built contact sequences: a sequence of
//! contact states per slot is turned into a full variable vector (bounds `a`, `b`, the binaries,
//! the swing-foot memory, zero jerks). `violations` must report nothing but CoP rows for the
//! feasible sequences and the family each broken sequence breaks; then the real branch-and-bound
//! solver, with every binary (and, where the breakage is in `a` or `b`, the footholds too) fixed
//! through the variable bounds, must find jerks that keep the CoP on the feet (Optimal) for the
//! feasible sequences and prove the broken ones Infeasible.
//!
//! Positions are in the model's local frame (origin at the centre of the current support box);
//! the feet never share an x or a y coordinate in double support, so every event changes one
//! bound in each direction and the event bits follow from the changes unambiguously.

use super::*;
use crate::config::{ControllerConfig, RobotConfig};
use miqp::{BranchAndBound, Settings, Status};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};

/// Tolerance of the violation checks on hand-built sequences.
const TOL: f64 = 1e-7;

/// A change of a bound larger than this is an event.
const MOVED: f64 = 1e-12;

fn configs() -> (RobotConfig, ControllerConfig) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config");
    let robot = RobotConfig::load(&dir.join("robots/icub.toml")).expect("robot config loads");
    let cfg =
        ControllerConfig::load(&dir.join("controller.toml")).expect("controller config loads");
    (robot, cfg)
}

fn default_model() -> WalkingModel {
    let (robot, cfg) = configs();
    WalkingModel::new(&robot, &cfg)
}

// ----- contact sequences --------------------------------------------------------------------

/// The contact state of one slot (or of the present).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Contact {
    /// Double support with the centres of both feet.
    Double { left: [f64; 2], right: [f64; 2] },
    /// Single support on the left foot (the right one swings).
    OnLeft([f64; 2]),
    /// Single support on the right foot (the left one swings).
    OnRight([f64; 2]),
}

use Contact::{Double, OnLeft, OnRight};

impl Contact {
    /// `(a, b)`: upper and lower bounds of the feet in contact.
    fn bounds(self) -> ([f64; 2], [f64; 2]) {
        match self {
            Double { left, right } => (
                [left[0].max(right[0]), left[1].max(right[1])],
                [left[0].min(right[0]), left[1].min(right[1])],
            ),
            OnLeft(p) | OnRight(p) => (p, p),
        }
    }

    fn double(self) -> bool {
        matches!(self, Double { .. })
    }

    /// δ in double support: 1 when one foot holds the upper bound in both directions.
    fn delta(self) -> Option<bool> {
        match self {
            Double { left, right } => Some((left[0] - right[0]) * (left[1] - right[1]) > 0.0),
            _ => None,
        }
    }
}

/// Expands `(state, slots)` phases into one contact state per slot.
fn phases(list: &[(Contact, usize)]) -> Vec<Contact> {
    list.iter()
        .flat_map(|&(c, n)| std::iter::repeat_n(c, n))
        .collect()
}

/// A hand-built case: the tick parameters and the full variable vector.
#[derive(Clone, Debug)]
struct Case {
    params: TickParams,
    x: Vec<f64>,
}

/// Builds the variable vector of a contact sequence starting from `start` (the present), with the
/// memory before the preview `m_init` (1: the last foot to lift off was the left one).
///
/// Per slot: `a`, `b` from the feet in contact; γ = double support; α/β = which bound changed
/// since the previous slot, per axis; δ from the feet in double support, held in single support;
/// `m` set to the lifted foot at each lift-off and held otherwise; jerks 0. The parameters
/// describe the present: bounds, γ, δ of `start`, CoM at rest at the origin, no history, the last
/// swing foot as `m_init` says.
fn build(lay: &Layout, start: Contact, slots: &[Contact], m_init: f64) -> Case {
    assert_eq!(slots.len(), lay.slots, "one contact state per slot");
    let (a0, b0) = start.bounds();
    let delta0 = start.delta().unwrap_or(true);
    let params = TickParams {
        a0,
        b0,
        double_support: start.double(),
        delta: delta0,
        last_swing_left: Some(m_init > 0.5),
        ..TickParams::default()
    };
    let mut x = vec![0.0; lay.n];
    x[lay.m_init()] = m_init;
    let (mut prev, mut prev_delta, mut prev_m) = (start, delta0, m_init);
    for (s, &c) in slots.iter().enumerate() {
        let (a, b) = c.bounds();
        let (pa, pb) = prev.bounds();
        let bit = |v: bool| f64::from(u8::from(v));
        for axis in 0..2 {
            x[lay.a(s, axis)] = a[axis];
            x[lay.b(s, axis)] = b[axis];
        }
        x[lay.bin(s, Bin::Gamma)] = bit(c.double());
        x[lay.bin(s, Bin::AlphaX)] = bit((a[0] - pa[0]).abs() > MOVED);
        x[lay.bin(s, Bin::AlphaY)] = bit((a[1] - pa[1]).abs() > MOVED);
        x[lay.bin(s, Bin::BetaX)] = bit((b[0] - pb[0]).abs() > MOVED);
        x[lay.bin(s, Bin::BetaY)] = bit((b[1] - pb[1]).abs() > MOVED);
        let delta = c.delta().unwrap_or(prev_delta);
        x[lay.bin(s, Bin::Delta)] = bit(delta);
        let m = match (prev.double(), c) {
            (true, OnRight(_)) => 1.0,
            (true, OnLeft(_)) => 0.0,
            _ => prev_m,
        };
        x[lay.m(s)] = m;
        (prev, prev_delta, prev_m) = (c, delta, m);
    }
    Case { params, x }
}

/// The model after `update` with the case's parameters.
fn model_for(case: &Case) -> WalkingModel {
    let mut model = default_model();
    model.update(&case.params);
    model
}

/// Violations of every family but the CoP (zero jerks do not put the CoP on the feet).
fn contact_violations(model: &WalkingModel, x: &[f64]) -> Vec<(usize, Family, f64)> {
    model
        .violations(x, TOL)
        .into_iter()
        .filter(|v| v.1 != Family::Cop)
        .collect()
}

fn families(v: &[(usize, Family, f64)]) -> Vec<Family> {
    let mut out: Vec<Family> = Vec::new();
    for &(_, f, _) in v {
        if !out.contains(&f) {
            out.push(f);
        }
    }
    out
}

/// Solves the model with every binary fixed to its value in `x` (and `a`, `b` too with `fix_ab`)
/// through the variable bounds. A binary whose history bound excludes its value in `x` keeps that
/// bound (fixing it would invert the bounds): the solve then tests the plan against the history.
fn solve_fixed(model: &WalkingModel, x: &[f64], fix_ab: bool) -> (Status, Vec<f64>) {
    solve_relaxed(model, x, fix_ab, &[])
}

/// [`solve_fixed`] with the rows of the families in `relax` dropped (made free).
fn solve_relaxed(
    model: &WalkingModel,
    x: &[f64],
    fix_ab: bool,
    relax: &[Family],
) -> (Status, Vec<f64>) {
    let mut model = model.clone();
    let lay = *model.layout();
    {
        let (lo, hi) = model.var_bounds_mut();
        for i in lay.binaries() {
            if lo[i] <= x[i] && x[i] <= hi[i] {
                lo[i] = x[i];
                hi[i] = x[i];
            }
        }
        if fix_ab {
            for s in 0..lay.slots {
                for axis in 0..2 {
                    for i in [lay.a(s, axis), lay.b(s, axis)] {
                        lo[i] = x[i];
                        hi[i] = x[i];
                    }
                }
            }
        }
    }
    let mut problem = model.problem();
    for (r, f) in model.structure().family.iter().enumerate() {
        if relax.contains(f) {
            problem.lower[r] = f64::NEG_INFINITY;
            problem.upper[r] = f64::INFINITY;
        }
    }
    let mut bnb = BranchAndBound::new(&problem, Settings::default()).expect("solver set-up");
    let report = bnb.solve(&[], None);
    (report.status, bnb.solution().to_vec())
}

/// A feasible sequence: no contact violation, and the solver finds CoP-feasible jerks with the
/// binaries fixed, and with the footholds fixed as well.
fn assert_feasible(name: &str, case: &Case) {
    let model = model_for(case);
    let lay = *model.layout();
    let v = contact_violations(&model, &case.x);
    assert!(v.is_empty(), "{name}: feasible sequence violates {v:?}");
    let (status, sol) = solve_fixed(&model, &case.x, false);
    assert_eq!(status, Status::Optimal, "{name}: binaries fixed");
    for i in lay.binaries() {
        assert_eq!(sol[i], case.x[i], "{name}: solver changed binary {i}");
    }
    let all = model.violations(&sol, 1e-5);
    assert!(all.is_empty(), "{name}: solver's plan violates {all:?}");
    let (status, sol) = solve_fixed(&model, &case.x, true);
    assert_eq!(
        status,
        Status::Optimal,
        "{name}: binaries and footholds fixed"
    );
    let all = model.violations(&sol, 1e-5);
    assert!(
        all.is_empty(),
        "{name}: solver's plan (footholds fixed) violates {all:?}"
    );
}

/// A broken sequence: `violations` reports at least one of `expected` (all of them are printed on
/// failure), and the solver proves it infeasible. Dropping the rows of the violated families
/// makes it feasible again (when only rows are violated): the infeasibility comes from them.
fn assert_broken(name: &str, case: &Case, expected: &[Family], fix_ab: bool) -> Vec<Family> {
    assert_broken_with(name, case, expected, fix_ab, &[])
}

/// [`assert_broken`], also dropping the rows of `also_relax` for the feasibility check.
fn assert_broken_with(
    name: &str,
    case: &Case,
    expected: &[Family],
    fix_ab: bool,
    also_relax: &[Family],
) -> Vec<Family> {
    let model = model_for(case);
    let v = contact_violations(&model, &case.x);
    let found = families(&v);
    assert!(
        expected.iter().any(|f| found.contains(f)),
        "{name}: expected one of {expected:?} among the violated families, got {found:?} ({v:?})"
    );
    let (status, _) = solve_fixed(&model, &case.x, fix_ab);
    assert_eq!(status, Status::Infeasible, "{name}: violates {found:?}");
    if v.iter().all(|&(r, _, _)| r < model.rows()) {
        let relax: Vec<Family> = found.iter().chain(also_relax).copied().collect();
        let (status, _) = solve_relaxed(&model, &case.x, fix_ab, &relax);
        assert_eq!(
            status,
            Status::Optimal,
            "{name}: without the rows of {found:?}"
        );
    }
    eprintln!("{name}: violates {found:?}");
    found
}

// ----- the sequences used by several tests -------------------------------------------------------

/// Standing start: left foot ahead of the right one by 4 cm, centre of the box at the origin.
const L0: [f64; 2] = [0.02, 0.08];
const R0: [f64; 2] = [-0.02, -0.08];
const DS0: Contact = Double {
    left: L0,
    right: R0,
};

fn stand() -> Case {
    let lay = *default_model().layout();
    build(&lay, DS0, &phases(&[(DS0, 10)]), 1.0)
}

/// The right foot lifts at slot 2, single support on the left foot for 3 slots, the right foot
/// lands at slot 5 at `land`, double support to the end.
fn step_right_to(land: [f64; 2]) -> Case {
    let lay = *default_model().layout();
    let seq = phases(&[
        (DS0, 2),
        (OnLeft(L0), 3),
        (
            Double {
                left: L0,
                right: land,
            },
            5,
        ),
    ]);
    build(&lay, DS0, &seq, 1.0)
}

fn full_step() -> Case {
    step_right_to([0.10, -0.07])
}

/// The right foot lifts at slot 1, single support on the left for `ss` slots, lands at `land`.
fn step_right_after(ss: usize, land: [f64; 2]) -> Case {
    let lay = *default_model().layout();
    let seq = phases(&[
        (DS0, 1),
        (OnLeft(L0), ss),
        (
            Double {
                left: L0,
                right: land,
            },
            lay.slots - 1 - ss,
        ),
    ]);
    build(&lay, DS0, &seq, 1.0)
}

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
    assert_eq!(lay.n, 2 * 10 + 5 * 10 + 1 + 6 * 10);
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
    let bins = |s: usize| -> [f64; 6] {
        [
            Bin::Gamma,
            Bin::AlphaX,
            Bin::AlphaY,
            Bin::BetaX,
            Bin::BetaY,
            Bin::Delta,
        ]
        .map(|b| case.x[lay.bin(s, b)])
    };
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
/// excepted), as `true` = double support per slot, starting from double support.
fn support_patterns(lay: &Layout, min_ss: usize, min_ds: usize) -> Vec<Vec<bool>> {
    fn grow(
        p: &mut Vec<bool>,
        slots: usize,
        ratio: usize,
        min: [usize; 2],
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
            grow(p, slots, ratio, min, out);
            p.pop();
        }
        p.push(double);
        grow(p, slots, ratio, min, out);
        p.pop();
    }
    let mut out = Vec::new();
    grow(
        &mut Vec::new(),
        lay.slots,
        lay.ratio,
        [min_ss, min_ds],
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
/// durations breaks a contact row or a variable bound (the aggregated minimum-duration rows cut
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
        let patterns = support_patterns(&lay, min_ss, min_ds);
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

/// Right foot 0.2 behind the left one, lifts at 1 and lands 0.2 ahead of it after `ss` slots of
/// single support: a 0.4 m swing.
fn swing_case(ss: usize) -> Case {
    let lay = *default_model().layout();
    let (l, r) = ([0.10, 0.08], [-0.10, -0.08]);
    let start = Double { left: l, right: r };
    let seq = phases(&[
        (start, 1),
        (OnLeft(l), ss),
        (
            Double {
                left: l,
                right: [0.30, -0.07],
            },
            lay.slots - 1 - ss,
        ),
    ]);
    build(&lay, start, &seq, 1.0)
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

// ----- the structure does not depend on the state ---------------------------------------------

fn very_different_params() -> (TickParams, TickParams) {
    let standing = TickParams {
        com: [[0.01, 0.0, 0.0], [0.0, 0.0, 0.0]],
        ..TickParams::default()
    };
    let walking = TickParams {
        com: [[0.03, 0.4, -1.5], [-0.02, 0.2, 2.0]],
        a0: [0.0, 0.0],
        b0: [0.0, 0.0],
        double_support: false,
        delta: false,
        vel_ref: [0.2, -0.1],
        phase_steps: 0,
        last_event: [true, false, false, true],
        swing_origin_sum: [-0.12, 0.05],
        last_swing_left: Some(true),
    };
    (standing, walking)
}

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

/// Triple integrator with piecewise constant jerk: `(h, ḣ, ḧ)` at steps 0..=N.
fn simulate(state: [f64; 3], jerks: &[f64], t: f64) -> Vec<[f64; 3]> {
    let mut out = vec![state];
    let [mut h, mut v, mut acc] = state;
    for &u in jerks {
        h += v * t + acc * t * t / 2.0 + u * t * t * t / 6.0;
        v += acc * t + u * t * t / 2.0;
        acc += u * t;
        out.push([h, v, acc]);
    }
    out
}

#[test]
fn com_preview_matches_a_triple_integrator() {
    let (robot, _) = configs();
    let model = default_model();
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
                    let e = model.com_expr(&params, j, axis, c).eval(&x);
                    assert!(
                        (e - want).abs() <= 1e-12,
                        "axis {axis} step {j} component {c}: expr {e}, simulation {want}"
                    );
                }
                let cop = model.cop_expr(&params, j, axis).eval(&x);
                let want = st[0] - st[2] / omega2;
                assert!(
                    (cop - want).abs() <= 1e-12,
                    "axis {axis} step {j}: CoP expr {cop}, simulation {want}"
                );
            }
        }
    }
}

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
            let x: Vec<f64> = (0..model.layout().n)
                .map(|_| rng.gen_range(-3.0..3.0))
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
    let (robot, cfg) = configs();
    let w = cfg.weights;
    let mut case = full_step();
    let model0 = default_model();
    let lay = *model0.layout();
    let t = model0.k.period;
    let omega2 = robot.gravity_mps2 / robot.com_height_m;
    case.params.com = [[0.01, 0.1, -0.3], [-0.02, 0.05, 0.4]];
    case.params.vel_ref = [0.2, -0.05];
    let mut rng = SmallRng::seed_from_u64(3);
    for j in 1..=lay.steps {
        for axis in 0..2 {
            case.x[lay.u(j, axis)] = rng.gen_range(-2.0..2.0);
        }
    }
    let model = model_for(&case);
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
                case.params.com[axis][0] + case.params.vel_ref[axis] * time,
                case.params.vel_ref[axis],
                0.0,
            ];
            for c in 0..3 {
                j_w += s_w[c][axis] * (sim[j][c] - refs[c]).powi(2);
            }
            q += w.jerk * jerks[j - 1].powi(2);
        }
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

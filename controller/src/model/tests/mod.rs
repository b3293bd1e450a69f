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
use std::path::PathBuf;

mod broken;
mod feasible;
mod objective;
mod structure;
mod support;
mod tick_path;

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

/// The shipped configuration with the paper's jerk input (for the tests that integrate jerks).
fn jerk_model() -> WalkingModel {
    let (robot, mut cfg) = configs();
    cfg.horizon.input = crate::config::PreviewInput::Jerk;
    WalkingModel::new(&robot, &cfg)
}

/// The CoM under the pendulum with the CoP `cops[j − 1]` held over period `j`: `(h, ḣ, ḧ)` at
/// steps 0..=N, the acceleration at the end of each period (`state[2]` at step 0).
fn simulate_pendulum(state: [f64; 3], cops: &[f64], t: f64, omega: f64) -> Vec<[f64; 3]> {
    let mut out = vec![state];
    let [mut h, mut v, _] = state;
    for &p in cops {
        let (c, s) = ((omega * t).cosh(), (omega * t).sinh());
        let h1 = p + (h - p) * c + v / omega * s;
        v = (h - p) * omega * s + v * c;
        h = h1;
        out.push([h, v, omega * omega * (h - p)]);
    }
    out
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

/// Violations of every family but those of the CoP and the CoM (box, cuts; terminal DCM,
/// reach): zero jerks do not put the CoP on the feet, nor the capture point in the last support.
fn contact_violations(model: &WalkingModel, x: &[f64]) -> Vec<(usize, Family, f64)> {
    model
        .violations(x, TOL)
        .into_iter()
        .filter(|v| {
            !matches!(
                v.1,
                Family::Cop | Family::SupportCut | Family::TerminalDcm | Family::ComReach
            )
        })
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
        pos_ref: [0.05, -0.04],
        phase_steps: 0,
        last_event: [true, false, false, true],
        swing_origin_sum: [-0.12, 0.05],
        last_swing_left: Some(true),
    };
    (standing, walking)
}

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

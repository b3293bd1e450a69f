//! Property test of the MPC's state handling (docs/testing.md): sequences of robot states, good
//! ones (a robot standing, its clock advancing one period) mixed with bad ones — NaN, infinite,
//! huge or negative values in any field, contact flags of any byte or with no foot down, feet
//! far apart or crossed, the time going backwards, repeating or jumping far ahead — into
//! [`Mpc::tick`], through its public API only (what it rejects is not what is tested: another
//! module decides that). Never a panic; a plan it returns `Ok` for is finite and well-formed
//! (lengths in range, starting no later than the state); after a rejected state, the next good
//! state is answered with such a plan.
//!
//! Every case builds a controller and solves a few ticks (tens of ms each), so CI runs
//! [`CASES`] of them (about 20 s, outside the quick tier); `PROPTEST_CASES` sets more.

use controller::mpc::Mpc;
use proptest::prelude::*;
use proptest::sample::select;
use shared_types::{Plan, RobotState, MAX_FOOTSTEPS, MAX_PREVIEW};
use test_support::{configs, standing};

/// Cases per run unless `PROPTEST_CASES` says otherwise.
const CASES: u32 = 300;

/// `PROPTEST_CASES` if set (the long local runs), else [`CASES`].
fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(CASES)
}

/// A field of the state to overwrite.
#[derive(Clone, Copy, Debug)]
enum Field {
    ComPos(usize),
    ComVel(usize),
    Cop(usize),
    ComHeight,
    Foot(usize, usize),
    VelRef(usize),
    Contact(usize),
    Time,
    Seq,
}

/// One state of the sequence: good, or good with some fields overwritten.
#[derive(Clone, Debug)]
enum Sample {
    Good,
    Bad(Vec<(Field, f64)>),
}

fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => select(vec![
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e308,
            -1e308,
            1e12,
            -1e6,
            1e3,
            -5.0,
            0.0,
            -0.0,
            5e-324,
            0.3,
        ]),
        2 => -1.0..1.0f64,
        1 => any::<f64>(),
    ]
}

fn field() -> impl Strategy<Value = Field> {
    prop_oneof![
        1 => (0..2usize).prop_map(Field::ComPos),
        1 => (0..2usize).prop_map(Field::ComVel),
        1 => (0..2usize).prop_map(Field::Cop),
        1 => Just(Field::ComHeight),
        1 => (0..2usize, 0..2usize).prop_map(|(f, a)| Field::Foot(f, a)),
        1 => (0..2usize).prop_map(Field::VelRef),
        1 => (0..2usize).prop_map(Field::Contact),
        2 => Just(Field::Time),
        1 => Just(Field::Seq),
    ]
}

fn sample() -> impl Strategy<Value = Sample> {
    prop_oneof![
        1 => Just(Sample::Good),
        2 => prop::collection::vec((field(), value()), 1..4).prop_map(Sample::Bad),
    ]
}

/// The good state after time `t` (a robot standing, one period later).
fn good(seq: u64, t: f64) -> RobotState {
    RobotState {
        seq,
        t: t + 0.1,
        ..standing(seq)
    }
}

/// `s` with the edits: a value goes into its field; for the time and the contact flags it picks
/// a variant (backwards, repeated, far ahead; any byte).
fn edit(mut s: RobotState, edits: &[(Field, f64)], last_t: f64) -> RobotState {
    for &(f, v) in edits {
        match f {
            Field::ComPos(a) => s.com_pos[a] = v,
            Field::ComVel(a) => s.com_vel[a] = v,
            Field::Cop(a) => s.cop[a] = v,
            Field::ComHeight => s.com_height = v,
            Field::Foot(i, a) => s.feet[i].pos[a] = v,
            Field::VelRef(a) => s.vel_ref[a] = v,
            Field::Contact(i) => s.feet[i].in_contact = (v.abs() * 7.0) as u8,
            Field::Time => {
                s.t = match (v.abs() * 10.0) as u32 % 5 {
                    0 => last_t - 0.1,
                    1 => last_t,
                    2 => last_t + 1e6,
                    3 => last_t + v,
                    _ => v,
                }
            }
            Field::Seq => s.seq = v.to_bits(),
        }
    }
    s
}

/// A plan the bridge can execute from `state` (the checks of `sim-bridge`'s `check_plan` that
/// do not depend on the robot's sanity): lengths in range, finite numbers, a start no later
/// than the state.
fn well_formed(plan: &Plan, state: &RobotState) -> Result<(), TestCaseError> {
    prop_assert!(
        (1..=MAX_PREVIEW as u32 + 1).contains(&plan.len),
        "len {}",
        plan.len
    );
    prop_assert!(plan.footstep_count as usize <= MAX_FOOTSTEPS);
    prop_assert!(plan.period.is_finite() && plan.period > 0.0);
    prop_assert!(
        plan.t_start.is_finite() && plan.t_start <= state.t + 1e-9,
        "{} vs {}",
        plan.t_start,
        state.t
    );
    for (j, s) in plan.samples().iter().enumerate() {
        let values = [
            s.com_pos, s.com_vel, s.com_acc, s.jerk, s.cop, s.upper, s.lower,
        ];
        let feet = [s.feet[0].pos, s.feet[1].pos];
        prop_assert!(
            values
                .iter()
                .chain(&feet)
                .all(|v| v[0].is_finite() && v[1].is_finite()),
            "sample {j} of {plan:?}"
        );
    }
    for f in plan.footsteps() {
        prop_assert!(
            f.t.is_finite() && f.pos.iter().all(|v| v.is_finite()),
            "{f:?}"
        );
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    #[test]
    fn bad_states_never_break_the_controller(samples in prop::collection::vec(sample(), 1..5)) {
        let (robot, mut cfg) = configs();
        cfg.solver.threads = 1;
        // A budget per solve keeps a case short whatever the state.
        cfg.solver.deadline_ms = 50.0;
        let mut mpc = Mpc::new(&robot, &cfg).unwrap();
        let mut plan = Plan::default();
        let mut last_t = 0.0;
        let mut seq = 0;
        for s in &samples {
            seq += 1;
            let state = match s {
                Sample::Good => good(seq, last_t),
                Sample::Bad(edits) => edit(good(seq, last_t), edits, last_t),
            };
            if mpc.tick(&state, &mut plan).is_ok() {
                well_formed(&plan, &state)?;
                last_t = state.t;
                continue;
            }
            // Rejected (or not solved): the next good state gets a plan. It comes after the
            // bad state's time when that is finite: a state the check lets through and the
            // solver then refuses (a CoM at 1e308 m: `MpcError::Update`) has moved the
            // controller's clock.
            if state.t.is_finite() {
                last_t = last_t.max(state.t);
            }
            seq += 1;
            let next = good(seq, last_t);
            let answered = mpc.tick(&next, &mut plan);
            prop_assert!(answered.is_ok(), "after {state:?}: {answered:?}");
            well_formed(&plan, &next)?;
            last_t = next.t;
        }
    }
}

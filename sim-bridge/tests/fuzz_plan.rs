//! Property test of the bridge's plan checks and executor (docs/testing.md): arbitrary plans —
//! any length and footstep count, NaN, infinite, huge and tiny values in any field, any period,
//! start times before, at and after the state they answer, wrong CoM heights, any contact flag
//! byte — answer the states of a short lockstep run of the push-recovery scenario. Never a
//! panic; a run whose plans are all valid (by the rules [`valid`] states, the ones the bridge
//! documents) completes with a finite simulation and finite CoP commands; a run with an invalid
//! plan stops at that plan's tick with `RunError::InvalidPlan`; and `check_plan` accepts
//! exactly the valid plans.
//!
//! The number of cases is `PROPTEST_CASES` (default [`CASES`], the CI budget).

use std::path::Path;

use proptest::prelude::*;
use proptest::sample::{select, Index};
use shared_types::{
    Foot, FootState, Footstep, Plan, PlanInput, PlanSample, PlanStatus, RobotState, MAX_FOOTSTEPS,
    MAX_PREVIEW,
};
use sim_bridge::runner::{
    check_plan, run_lockstep, PlanSource, PlanSourceError, RunError, MAX_PLAN_PERIOD_S,
    MAX_PLAN_VALUE,
};
use sim_bridge::Scenario;
use test_support::scenario_file;

/// Cases per run unless `PROPTEST_CASES` says otherwise (a few seconds in CI).
const CASES: u32 = 3000;

/// `PROPTEST_CASES` if set (the long local runs), else [`CASES`].
fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(CASES)
}

/// Largest magnitude of a plan value the bridge executes, and the longest plan period (s).
const MAX_ABS: f64 = MAX_PLAN_VALUE;
const MAX_PERIOD_S: f64 = MAX_PLAN_PERIOD_S;

/// Values that break a check, sit on its edge, or are merely unusual.
fn special() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => select(vec![
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e308,
            -1e308,
            MAX_ABS,
            -MAX_ABS,
            MAX_ABS * (1.0 + 1e-12),
            1e300,
            0.0,
            -0.0,
            5e-324,
            -1.0,
        ]),
        1 => any::<f64>(),
        2 => -2.0..2.0f64,
    ]
}

/// A field of the plan to overwrite.
#[derive(Clone, Copy, Debug)]
enum Field {
    ComPos,
    ComVel,
    ComAcc,
    Jerk,
    Cop,
    Upper,
    Lower,
    FootPos(usize),
    StepPos,
    StepT,
}

/// One plan, relative to the state it answers.
#[derive(Clone, Debug)]
struct Spec {
    t_offset: f64,
    period: f64,
    len: u32,
    footstep_count: u32,
    cop_input: bool,
    height_offset: f64,
    jerk: [f64; 2],
    contact: [u8; 2],
    edits: Vec<(Field, Index, usize, f64)>,
}

fn field() -> impl Strategy<Value = Field> {
    select(vec![
        Field::ComPos,
        Field::ComVel,
        Field::ComAcc,
        Field::Jerk,
        Field::Cop,
        Field::Upper,
        Field::Lower,
        Field::FootPos(0),
        Field::FootPos(1),
        Field::StepPos,
        Field::StepT,
    ])
}

fn spec() -> impl Strategy<Value = Spec> {
    let t_offset = prop_oneof![
        4 => Just(0.0),
        1 => select(vec![-0.05, -0.1, -1e-10, 1e-10, 1e-8, 0.5, -1e9, f64::NAN, f64::INFINITY]),
    ];
    let period = prop_oneof![
        4 => Just(0.1),
        1 => select(vec![0.001, 0.0009, 0.05, MAX_PERIOD_S, 10.5, 1e300, 0.0, -0.1, f64::NAN]),
    ];
    let len = prop_oneof![
        3 => 1..=(MAX_PREVIEW as u32 + 1),
        1 => select(vec![0, MAX_PREVIEW as u32 + 2, 1000, u32::MAX]),
    ];
    let steps = prop_oneof![
        4 => 0..=(MAX_FOOTSTEPS as u32),
        1 => select(vec![MAX_FOOTSTEPS as u32 + 1, u32::MAX]),
    ];
    let height = prop_oneof![
        4 => Just(0.0),
        1 => select(vec![1e-7, -1e-7, 1e-5, f64::NAN, f64::INFINITY]),
    ];
    let edit = (field(), any::<Index>(), 0..2usize, special());
    (
        (t_offset, period, len, steps, any::<bool>(), height),
        (
            [-3.0..3.0f64, -3.0..3.0f64],
            [0..3u8, 0..3u8],
            prop::collection::vec(edit, 0..4),
        ),
    )
        .prop_map(
            |((t_offset, period, len, fc, cop, h), (jerk, contact, edits))| Spec {
                t_offset,
                period,
                len,
                footstep_count: fc,
                cop_input: cop,
                height_offset: h,
                jerk,
                contact,
                edits,
            },
        )
}

/// The plan `spec` makes for `state`: samples that follow the state with a constant jerk,
/// then the edits.
fn build(spec: &Spec, state: &RobotState, seq: u64) -> Plan {
    let mut plan = Plan {
        seq,
        state_seq: state.seq,
        t_start: state.t + spec.t_offset,
        period: spec.period,
        com_height: state.com_height + spec.height_offset,
        input: if spec.cop_input {
            PlanInput::Cop
        } else {
            PlanInput::Jerk
        },
        len: spec.len,
        footstep_count: spec.footstep_count,
        status: PlanStatus::Optimal,
        ..Plan::default()
    };
    for (j, s) in plan.samples.iter_mut().enumerate() {
        let feet = [0, 1].map(|i| FootState {
            pos: state.feet[i].pos,
            in_contact: if j == 0 { 1 } else { spec.contact[i] },
        });
        *s = PlanSample {
            com_pos: state.com_pos,
            com_vel: state.com_vel,
            jerk: if j == 0 { [0.0; 2] } else { spec.jerk },
            cop: state.cop,
            upper: [0.0, 0.08],
            lower: [0.0, -0.08],
            double_support: 1,
            feet,
            ..PlanSample::default()
        };
    }
    for (k, f) in plan.footsteps.iter_mut().enumerate() {
        let foot = if k % 2 == 0 { Foot::Left } else { Foot::Right };
        *f = Footstep {
            t: state.t + 0.1 * k as f64,
            foot,
            pos: state.feet[foot as usize].pos,
        };
    }
    for &(field, at, axis, v) in &spec.edits {
        let s = &mut plan.samples[at.index(MAX_PREVIEW + 1)];
        let step = &mut plan.footsteps[at.index(MAX_FOOTSTEPS)];
        match field {
            Field::ComPos => s.com_pos[axis] = v,
            Field::ComVel => s.com_vel[axis] = v,
            Field::ComAcc => s.com_acc[axis] = v,
            Field::Jerk => s.jerk[axis] = v,
            Field::Cop => s.cop[axis] = v,
            Field::Upper => s.upper[axis] = v,
            Field::Lower => s.lower[axis] = v,
            Field::FootPos(i) => s.feet[i].pos[axis] = v,
            Field::StepPos => step.pos[axis] = v,
            Field::StepT => step.t = v,
        }
    }
    plan
}

fn usable(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite() && x.abs() <= MAX_ABS)
}

/// The bridge's rules for a plan answering `state` (docs/design.md, the plan executor): a
/// length of 1 to MAX_PREVIEW + 1 samples, at most MAX_FOOTSTEPS footsteps, a period of 1 ms
/// to MAX_PERIOD_S, a start no later than the state, the robot's CoM height, and every value
/// of the valid samples and footsteps finite and at most MAX_ABS in magnitude.
fn valid(plan: &Plan, state: &RobotState) -> bool {
    let len = plan.len as usize;
    (1..=MAX_PREVIEW + 1).contains(&len)
        && plan.footstep_count as usize <= MAX_FOOTSTEPS
        && plan.period >= 1e-3
        && plan.period <= MAX_PERIOD_S
        && plan.t_start.is_finite()
        && plan.t_start <= state.t + 1e-9
        && (plan.com_height - state.com_height).abs() <= 1e-6
        && plan.samples[..len].iter().all(|s| {
            [
                s.com_pos, s.com_vel, s.com_acc, s.jerk, s.cop, s.upper, s.lower,
            ]
            .iter()
            .chain([&s.feet[0].pos, &s.feet[1].pos])
            .all(|v| usable(v))
        })
        && plan.footsteps[..plan.footstep_count as usize]
            .iter()
            .all(|f| usable(&f.pos) && usable(&[f.t]))
}

/// Answers tick k with the plan of `specs[k]` (the last one repeated), and records which tick
/// got the first invalid plan.
struct Fuzzed {
    specs: Vec<Spec>,
    tick: usize,
    first_invalid: Option<u64>,
}

impl PlanSource for Fuzzed {
    fn plan(&mut self, state: &RobotState, plan: &mut Plan) -> Result<(), PlanSourceError> {
        let spec = &self.specs[self.tick.min(self.specs.len() - 1)];
        *plan = build(spec, state, self.tick as u64);
        if self.first_invalid.is_none() && !valid(plan, state) {
            self.first_invalid = Some(state.seq);
        }
        self.tick += 1;
        Ok(())
    }
}

fn scenario() -> Scenario {
    let push = scenario_file("push_recovery.toml");
    // Six ticks, without the push (1 s in): the plans alone move the robot.
    let sets = ["scenario.duration_s=0.6", "scenario.push=[]"].map(|s| s.parse().unwrap());
    Scenario::load_with(Path::new(&push), &sets).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    #[test]
    fn arbitrary_plans_are_rejected_or_executed_finitely(
        specs in prop::collection::vec(spec(), 1..7),
        dcm_gain in select(vec![0.0, 2.0]),
    ) {
        let mut sc = scenario();
        sc.dcm_gain = dcm_gain;
        let mut source = Fuzzed { specs, tick: 0, first_invalid: None };
        match (run_lockstep(&sc, &mut source), source.first_invalid) {
            (Ok(log), None) => {
                prop_assert!(!log.rows.is_empty());
                for r in &log.rows {
                    let all = [r.com_pos, r.com_vel, r.cop, r.cop_cmd, r.feet[0], r.feet[1]];
                    prop_assert!(all.iter().all(|v| v[0].is_finite() && v[1].is_finite()), "{r:?}");
                }
            }
            (Err(RunError::InvalidPlan { tick, reason, .. }), Some(first)) => {
                prop_assert_eq!(tick, first, "{}", reason);
                prop_assert!(!reason.is_empty());
            }
            (Ok(log), Some(first)) => {
                // A fall ends the run before the invalid plan's tick.
                let fell = log.fall_time_s.is_some();
                prop_assert!(fell && (log.ticks.len() as u64) <= first, "tick {first} not refused");
            }
            (Err(e), first) => prop_assert!(false, "{e} (first invalid plan: {first:?})"),
        }
    }

    /// The check alone, on many more plans than the runs above can afford.
    #[test]
    fn the_check_accepts_exactly_the_valid_plans(spec in spec(), t in 0.0..100.0f64) {
        let state = RobotState {
            seq: 3,
            t,
            com_height: 0.53,
            feet: [FootState::planted([0.0, 0.08]), FootState::planted([0.0, -0.08])],
            ..RobotState::default()
        };
        let plan = build(&spec, &state, 1);
        let checked = check_plan(&plan, &state);
        prop_assert_eq!(checked.is_ok(), valid(&plan, &state), "{:?}", checked);
    }
}

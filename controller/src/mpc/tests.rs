//! The controller's own bookkeeping around the solver: the warm start and its shift, the
//! count of failed ticks that drops it, and the contact history the tick parameters come from.

use super::*;
use crate::model::BINS_PER_SLOT;
use miqp::instance;

const PERIOD: f64 = 0.1;

fn configs() -> (RobotConfig, ControllerConfig) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config");
    let robot = RobotConfig::load(&dir.join("robots/icub.toml")).unwrap();
    let mut cfg = ControllerConfig::load(&dir.join("controller.toml")).unwrap();
    cfg.solver.threads = 1;
    assert_eq!(cfg.horizon.period_s, PERIOD);
    (robot, cfg)
}

fn mpc() -> Mpc {
    let (robot, cfg) = configs();
    Mpc::new(&robot, &cfg).unwrap()
}

/// A state at control period `k` with the feet at `left`, `right` (`None`: in the air).
fn state(k: u64, left: ([f64; 2], bool), right: ([f64; 2], bool)) -> RobotState {
    let foot = |(pos, contact): ([f64; 2], bool)| FootState {
        pos,
        in_contact: u8::from(contact),
    };
    RobotState {
        seq: k,
        t: k as f64 * PERIOD,
        com_height: 0.53,
        feet: [foot(left), foot(right)],
        ..RobotState::default()
    }
}

const L: [f64; 2] = [0.0, 0.08];
const R: [f64; 2] = [0.0, -0.08];

fn standing(k: u64) -> RobotState {
    state(k, (L, true), (R, true))
}

/// The binaries of `x`, slot by slot, in `Bin` order.
fn bins(mpc: &Mpc, x: &[f64]) -> Vec<[f64; BINS_PER_SLOT]> {
    let lay = *mpc.model.layout();
    (0..lay.slots)
        .map(|s| Bin::ALL.map(|b| x[lay.bin(s, b)]))
        .collect()
}

#[test]
fn the_shifted_warm_start_moves_the_binaries_and_holds_the_last_contact() {
    let mut mpc = mpc();
    let lay = *mpc.model.layout();
    // Every binary of slot s, position b holds 10·s + b + 1: each one tells where it came from.
    for s in 0..lay.slots {
        for (b, which) in Bin::ALL.into_iter().enumerate() {
            mpc.solution[lay.bin(s, which)] = (10 * s + b + 1) as f64;
        }
    }
    let last = lay.slots - 1;
    for by in [0, 1, 3, lay.slots] {
        mpc.fill_shifted(by);
        let got = bins(&mpc, &mpc.shifted);
        for (s, slot) in got.iter().enumerate() {
            for (b, which) in Bin::ALL.into_iter().enumerate() {
                let want = if s + by < lay.slots {
                    (10 * (s + by) + b + 1) as f64
                } else if matches!(which, Bin::Gamma | Bin::Delta) {
                    // Past the old preview: the last planned contact is kept...
                    (10 * last + b + 1) as f64
                } else {
                    // ...without events.
                    0.0
                };
                assert_eq!(slot[b], want, "shift by {by}: slot {s}, {which:?}");
            }
        }
    }
}

/// The candidates the solve of tick `tick` was given, from its `--dump-miqp` file.
fn candidates(dir: &Path, tick: u64) -> Vec<Vec<f64>> {
    instance::read(dir.join(format!("tick_{tick:05}.json")))
        .unwrap()
        .warm_start
}

/// Failed ticks (here: the deadline has expired before the solve) answer with the fallback;
/// the last solution, shifted by the ticks since it was found, stays the first candidate for
/// `reset_warm_start_after − 1` failed ticks in a row and is dropped at the next one; a solved
/// tick starts the count again.
#[test]
fn failed_ticks_keep_the_shifted_warm_start_until_the_kth_in_a_row() {
    let (robot, mut cfg) = configs();
    cfg.runtime.reset_warm_start_after = 3;
    let mut mpc = Mpc::new(&robot, &cfg).unwrap();
    let dir = std::env::temp_dir().join(format!("mpc-warm-start-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    mpc.set_dump_dir(Some(&dir)).unwrap();
    let mut plan = Plan::default();
    let mut tick = |mpc: &mut Mpc, k: u64, fail: bool| {
        let deadline = fail.then(Instant::now);
        let r = mpc.tick_until(&standing(k), &mut plan, deadline).unwrap();
        assert_eq!(plan.status, r.status, "tick {k}");
        assert_eq!(r.deadline_missed, fail, "tick {k}");
        if fail {
            assert_eq!(r.status, PlanStatus::Fallback, "tick {k}");
            assert_eq!(r.solver_status, Status::TimeLimit, "tick {k}");
        } else {
            assert_ne!(r.status, PlanStatus::Fallback, "tick {k}");
        }
        r.warm_start_dropped
    };
    // Tick 0 solves: its solution is the warm start of the next ticks.
    assert!(!tick(&mut mpc, 0, false));
    let found = mpc.solution.clone();
    assert_eq!(candidates(&dir, 0).len(), 1, "no solution yet: only `stay`");
    // Two failures: kept, and offered shifted by the ticks since it was found.
    assert!(!tick(&mut mpc, 1, true));
    assert!(!tick(&mut mpc, 2, true));
    // The third failure in a row is offered it once more (shifted by 3), then drops it.
    assert!(tick(&mut mpc, 3, true));
    let offered = candidates(&dir, 3);
    assert_eq!(offered.len(), 2, "the shifted solution, then `stay`");
    mpc.solution.copy_from_slice(&found);
    mpc.fill_shifted(3);
    assert_eq!(bins(&mpc, &offered[0]), bins(&mpc, &mpc.shifted));
    // Dropped: the next ticks have `stay` only, and nothing more to drop.
    assert!(!tick(&mut mpc, 4, true));
    assert_eq!(candidates(&dir, 4).len(), 1);
    assert!(!tick(&mut mpc, 5, false));
    assert_eq!(candidates(&dir, 5).len(), 1);
    // A solved tick resets the count: two failures keep the new solution, a solve between
    // them and the third starts over.
    assert!(!tick(&mut mpc, 6, true));
    assert!(!tick(&mut mpc, 7, true));
    assert!(!tick(&mut mpc, 8, false));
    assert_eq!(candidates(&dir, 8).len(), 2, "kept through two failures");
    assert!(!tick(&mut mpc, 9, true));
    assert!(!tick(&mut mpc, 10, true));
    assert!(tick(&mut mpc, 11, true), "the third failure after tick 8");
    assert_eq!(mpc.ticks(), 12);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A state the controller rejects is not a tick: nothing is counted, remembered or solved.
#[test]
fn rejected_states_change_nothing() {
    let mut mpc = mpc();
    let mut plan = Plan::default();
    mpc.tick(&standing(0), &mut plan).unwrap();
    let mut bad = standing(1);
    bad.com_vel[0] = f64::NAN;
    let before = (mpc.ticks(), mpc.history.len, mpc.failed_in_a_row);
    assert!(matches!(
        mpc.tick(&bad, &mut plan),
        Err(MpcError::BadState(_))
    ));
    let mut early = standing(0);
    early.t = -PERIOD;
    assert!(matches!(
        mpc.tick(&early, &mut plan),
        Err(MpcError::BadState(_))
    ));
    let both_up = state(1, (L, false), (R, false));
    assert!(matches!(
        mpc.tick(&both_up, &mut plan),
        Err(MpcError::BadState(_))
    ));
    assert_eq!((mpc.ticks(), mpc.history.len, mpc.failed_in_a_row), before);
}

/// The tick parameters the contact history gives through a step: the phase counted in
/// periods of the robot clock (also across skipped samples), which bounds the last event
/// changed, where the swing started, which foot swings; a single support that did not begin
/// with a lift-off seen is of unknown age, and so is a phase older than the history.
#[test]
fn the_contact_history_dates_each_phase_and_its_event() {
    let mut mpc = mpc();
    let mut observe = |s: RobotState| mpc.observe(&s);
    for k in 0..3 {
        let p = observe(standing(k));
        assert_eq!(p.phase_steps, u32::MAX, "no contact change seen yet");
        assert!(p.double_support && p.last_swing_left.is_none());
    }
    // Tick 3: the right foot lifts. The box shrinks onto the left foot: only b_y moved.
    let p = observe(state(3, (L, true), (R, false)));
    assert!(!p.double_support);
    assert_eq!(p.phase_steps, 0);
    assert_eq!(p.last_event, [false, false, false, true]);
    assert_eq!(p.swing_origin_sum, [L[0] + R[0], L[1] + R[1]]);
    assert_eq!(p.last_swing_left, Some(false));
    assert_eq!((p.a0, p.b0), (L, L));
    assert_eq!(
        observe(state(4, (L, true), ([0.1, -0.08], false))).phase_steps,
        1
    );
    // Samples 5 and 6 never arrive: the phase is counted on the robot clock.
    let p = observe(state(7, (L, true), ([0.1, -0.08], false)));
    assert_eq!(p.phase_steps, 4);
    // Tick 8: the right foot lands ahead. a_x and b_y moved; the left foot holds the upper
    // bound in y only, so δ = 0.
    let land = [0.2, -0.08];
    let p = observe(state(8, (L, true), (land, true)));
    assert!(p.double_support);
    assert_eq!(p.phase_steps, 0);
    assert_eq!(p.last_event, [true, false, false, true]);
    assert_eq!((p.a0, p.b0), ([0.2, 0.08], [0.0, -0.08]));
    assert!(!p.delta);
    assert_eq!(p.last_swing_left, Some(false), "kept in double support");
    // The touchdown is dated while the sample before it (tick 7) is in the history (the
    // last HISTORY_LEN samples), then its age is unknown.
    let last_seen = 7 + HISTORY_LEN as u64 - 1;
    for k in 9..last_seen {
        observe(state(k, (L, true), (land, true)));
    }
    let p = observe(state(last_seen, (L, true), (land, true)));
    assert_eq!(p.phase_steps, (last_seen - 8) as u32);
    let p = observe(state(last_seen + 1, (L, true), (land, true)));
    assert_eq!(p.phase_steps, u32::MAX, "the touchdown left the history");
    // From single support on the left straight to single support on the right (the
    // double support in between was not sampled): no lift-off seen, age unknown.
    let k = last_seen + 2;
    observe(state(k, (L, true), (land, false)));
    let p = observe(state(k + 1, (L, false), (land, true)));
    assert_eq!(p.phase_steps, u32::MAX);
    assert_eq!(p.last_swing_left, Some(true));
}

/// The local frame: positions relative to the centre of the current box; the swing origin
/// `a + b` moves by twice the origin in single support and is zero (unused) in double
/// support.
#[test]
fn the_local_frame_is_centred_on_the_support() {
    let p = TickParams {
        com: [[0.3, 0.1, 0.2], [-0.1, 0.0, 0.0]],
        a0: [0.25, 0.1],
        b0: [0.25, 0.1],
        double_support: false,
        swing_origin_sum: [0.4, 0.0],
        ..TickParams::default()
    };
    let o = [0.25, 0.1];
    let l = to_local(&p, o);
    assert_eq!(l.com[0], [0.3 - 0.25, 0.1, 0.2]);
    assert_eq!(l.com[1][0], -0.1 - 0.1);
    assert_eq!((l.a0, l.b0), ([0.0; 2], [0.0; 2]));
    assert_eq!(l.swing_origin_sum, [0.4 - 0.5, -0.2]);
    let ds = TickParams {
        double_support: true,
        ..p
    };
    assert_eq!(to_local(&ds, o).swing_origin_sum, [0.0; 2]);
}

/// A terminal margin as wide as half the sole leaves the capture point nowhere to end: the
/// controller refuses it and names the field.
#[test]
fn a_terminal_margin_as_wide_as_half_the_sole_is_refused() {
    let (robot, mut cfg) = configs();
    cfg.constraints.terminal_dcm_margin_m = 0.03;
    match Mpc::new(&robot, &cfg) {
        Err(MpcError::Config(m)) => assert!(m.contains("terminal_dcm_margin_m"), "{m}"),
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("a 0.03 m margin on a 0.06 m wide sole was accepted"),
    }
    cfg.constraints.terminal_dcm_margin_m = 0.029;
    assert!(Mpc::new(&robot, &cfg).is_ok());
}

/// States of a robot standing on `L`, `R` whose CoM is pushed harder tick by tick (the states
/// need not be consistent with one another: each is a fresh MIQP with the history of the last).
fn pushed(k: u64) -> RobotState {
    RobotState {
        com_vel: [0.05 * k as f64, -0.02 * k as f64],
        vel_ref: [0.1, 0.0],
        ..standing(k)
    }
}

#[test]
fn a_solve_cut_short_is_reproduced_by_its_node_count() {
    // The recorded run: a node limit low enough that some solves stop uncertified, as a
    // deadline stops them.
    let (robot, mut cfg) = configs();
    cfg.solver.max_nodes = 3;
    let mut recorded = Mpc::new(&robot, &cfg).unwrap();
    // The replay: the shipped limit, the recorded node count where the recording stopped short.
    let mut replay = mpc();
    let (mut a, mut b) = (Box::new(Plan::default()), Box::new(Plan::default()));
    let mut cut_short = 0;
    for k in 1..=12 {
        let s = pushed(k);
        recorded.tick_until(&s, &mut a, None).unwrap();
        if a.status == PlanStatus::Feasible {
            cut_short += 1;
            replay.tick_node_limited(&s, &mut b, a.nodes).unwrap();
        } else {
            replay.tick_until(&s, &mut b, None).unwrap();
        }
        assert_eq!((a.status, a.nodes), (b.status, b.nodes), "tick {k}");
        assert_eq!(a.samples(), b.samples(), "tick {k}");
        assert_eq!(a.footsteps(), b.footsteps(), "tick {k}");
    }
    assert!(
        cut_short >= 3,
        "only {cut_short} solves stopped at the node limit"
    );
}

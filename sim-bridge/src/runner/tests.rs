//! The loops against stand-in plan sources and realtime links.

use super::*;
use crate::test_support::{scenario, StandSource};
use shared_types::Footstep;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Stands, but lifts the left foot at the first tick's sample 1; records the states it gets.
struct LiftLeft {
    inner: StandSource,
    states: Vec<RobotState>,
}

impl PlanSource for LiftLeft {
    fn plan(&mut self, state: &RobotState, plan: &mut Plan) -> Result<(), PlanSourceError> {
        self.states.push(*state);
        self.inner.plan(state, plan)?;
        if state.seq == 0 {
            plan.samples[1].feet[0].in_contact = 0;
        }
        Ok(())
    }
}

#[test]
fn contact_event_applies_at_end_of_period_before_next_state() {
    let mut sc = scenario(0.3);
    sc.pushes.clear();
    let mut src = LiftLeft {
        inner: StandSource::new(0.1),
        states: Vec::new(),
    };
    let log = run_lockstep(&sc, &mut src).unwrap();
    assert_eq!(log.rows.len(), 300);
    assert!(log.rows[99].contact[0], "lifted before t = 0.1");
    assert!(!log.rows[100].contact[0], "not lifted at t = 0.1");
    assert!((log.rows[100].t - 0.1).abs() < 1e-12);
    assert_eq!(src.states.len(), 3);
    assert_eq!(src.states[1].seq, 1);
    assert!((src.states[1].t - 0.1).abs() < 1e-12);
    assert_eq!(src.states[1].feet[0].in_contact, 0);
    // The next plan (a stand copying the state) puts the foot down at its sample 1.
    assert!(!log.rows[199].contact[0]);
    assert!(log.rows[200].contact[0]);
    assert_eq!(log.touchdowns.len(), 1);
    assert!((log.touchdowns[0].t - 0.2).abs() < 1e-12);
    assert_eq!(log.ticks.len(), 3);
}

#[test]
fn period_must_be_a_multiple_of_the_step() {
    let mut sc = scenario(0.3);
    sc.controller.horizon.period_s = 0.0995;
    match run_lockstep(&sc, &mut StandSource::new(0.0995)) {
        Err(RunError::Config(e)) => assert_eq!(e.field, "horizon.period_s"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn unsupported_modes_are_rejected() {
    let mut sc = scenario(0.3);
    sc.clock = Clock::Realtime;
    let e = run_lockstep(&sc, &mut StandSource::new(0.1)).unwrap_err();
    assert!(e.to_string().contains("co-process"), "{e}");
    #[cfg(not(feature = "mujoco"))]
    {
        let mut sc = scenario(0.3);
        sc.simulator = Backend::Mujoco;
        let e = run_lockstep(&sc, &mut StandSource::new(0.1)).unwrap_err();
        assert!(e.to_string().contains("not built in"), "{e}");
    }
}

#[test]
fn malformed_plans_and_source_errors_stop_the_run() {
    struct Bad(u32);
    impl PlanSource for Bad {
        fn plan(&mut self, s: &RobotState, p: &mut Plan) -> Result<(), PlanSourceError> {
            StandSource::new(0.1).plan(s, p)?;
            match self.0 {
                0 => p.len = 0,
                1 => p.t_start = s.t + 0.1,
                2 => p.samples[3].jerk[1] = f64::NAN,
                // Found by tests/fuzz_plan.rs: a CoP plan's CoP was not checked (a NaN one
                // was executed as a corner of the support), nor a NaN CoM height, nor values
                // so large that the integration over a period overflows.
                3 => {
                    p.input = shared_types::PlanInput::Cop;
                    p.samples[1].cop[0] = f64::NAN;
                }
                4 => p.com_height = f64::NAN,
                5 => p.samples[2].com_vel[0] = 1e300,
                6 => p.period = 1e300,
                7 => p.footsteps[0].t = f64::INFINITY,
                _ => return Err(PlanSourceError::NoPlan("solver crashed".into())),
            }
            if self.0 == 7 {
                p.footstep_count = 1;
            }
            Ok(())
        }
    }
    let sc = scenario(0.3);
    for (k, needle) in [
        (0, "len"),
        (1, "t_start"),
        (2, "sample 3"),
        (3, "sample 1"),
        (4, "com_height = NaN"),
        (5, "sample 2"),
        (6, "period = 1e300, must be between 1 ms and 10 s"),
        (7, "footstep 0"),
        (8, "crashed"),
    ] {
        let e = run_lockstep(&sc, &mut Bad(k)).unwrap_err();
        assert!(e.to_string().contains(needle), "{e}");
    }
}

#[test]
fn a_single_sample_plan_means_stand() {
    // The controller's answer when it has no valid plan yet: one sample, the current state.
    struct Hold;
    impl PlanSource for Hold {
        fn plan(&mut self, s: &RobotState, p: &mut Plan) -> Result<(), PlanSourceError> {
            StandSource::new(0.1).plan(s, p)?;
            p.len = 1;
            Ok(())
        }
    }
    let mut sc = scenario(1.0);
    sc.pushes.clear();
    let log = run_lockstep(&sc, &mut Hold).unwrap();
    assert_eq!(log.fall_time_s, None);
    assert_eq!(log.ticks.len(), 10);
}

#[test]
fn standing_run_stays_still_and_logs_every_step() {
    let mut sc = scenario(2.0);
    sc.pushes.clear();
    let log = run_lockstep(&sc, &mut StandSource::new(0.1)).unwrap();
    assert_eq!(log.rows.len(), 2000);
    assert_eq!(log.ticks.len(), 20);
    assert_eq!(log.fall_time_s, None);
    for (k, r) in log.rows.iter().enumerate() {
        assert_eq!(r.t, k as f64 / 1000.0);
        assert!(r.com_pos[0].abs() < 1e-12 && r.com_pos[1].abs() < 1e-12);
    }
}

/// A link answering every state with a stand plan `delay` after it was sent, except the
/// states in `drop`; counts its calls.
struct DelayedLink {
    stand: StandSource,
    delay: Duration,
    drop: Vec<u64>,
    pending: std::collections::VecDeque<(Instant, Plan)>,
    sent: u64,
    finished: bool,
}

impl DelayedLink {
    fn new(delay_ms: u64) -> Self {
        DelayedLink {
            stand: StandSource::new(0.1),
            delay: Duration::from_millis(delay_ms),
            drop: Vec::new(),
            pending: Default::default(),
            sent: 0,
            finished: false,
        }
    }
}

impl RealtimeLink for DelayedLink {
    fn send_state(&mut self, state: &RobotState) -> Result<(), PlanSourceError> {
        self.sent += 1;
        let mut p = Plan::default();
        self.stand.plan(state, &mut p)?;
        p.solve_time_us = 1000;
        if !self.drop.contains(&state.seq) {
            self.pending.push_back((Instant::now() + self.delay, p));
        }
        Ok(())
    }

    fn try_receive(&mut self, plan: &mut Plan) -> Result<bool, PlanSourceError> {
        match self.pending.front() {
            Some((at, _)) if *at <= Instant::now() => {
                *plan = self.pending.pop_front().unwrap().1;
                Ok(true)
            }
            _ => Ok(false),
        }
    }

    fn wait(&mut self, timeout: Duration) -> Result<(), PlanSourceError> {
        let until = Instant::now() + timeout;
        let until = match self.pending.front() {
            Some((at, _)) => until.min(*at),
            None => until,
        };
        std::thread::sleep(until.saturating_duration_since(Instant::now()));
        Ok(())
    }

    fn finish(&mut self, _log: &mut RunLog) {
        self.finished = true;
    }
}

#[test]
fn realtime_follows_the_wall_clock_and_takes_plans_as_they_come() {
    let mut sc = scenario(0.5);
    sc.pushes.clear();
    let mut link = DelayedLink::new(5);
    link.drop = vec![2];
    let start = Instant::now();
    let log = run_realtime(&sc, &mut link, &AtomicBool::new(false)).unwrap();
    let wall = start.elapsed().as_secs_f64();
    assert!((0.49..0.8).contains(&wall), "0.5 s simulated in {wall} s");
    assert!(link.finished);
    assert_eq!(log.rows.len(), 500);
    assert_eq!(log.clock, Clock::Realtime);
    let rt = log.realtime.as_ref().unwrap();
    assert_eq!(rt.states_published, 5);
    assert_eq!(rt.step_late_us.len(), 500);
    // State 2 was never answered: 4 plans, each received about 5 ms after its state.
    let seqs: Vec<u64> = log.ticks.iter().map(|t| t.state_seq).collect();
    assert_eq!(seqs, [0, 1, 3, 4]);
    for t in &log.ticks {
        let rtt = t.round_trip_us.unwrap();
        assert!((5000.0..50000.0).contains(&rtt), "round trip {rtt} us");
        assert!(t.received_t > t.t && t.received_t < t.t + 0.1, "{t:?}");
    }
    // Before the first plan the robot stands (no planned state), then plans are executed;
    // the plan of state 1 runs on while state 2 gets no answer.
    assert!(
        log.stand_steps >= 5 && log.stand_steps < 60,
        "{}",
        log.stand_steps
    );
    assert_eq!(log.rows[0].plan_status, PlanStatus::Fallback);
    assert_eq!(log.rows[250].plan_seq, 1);
    assert_eq!(log.fall_time_s, None);
    assert!(!log.interrupted);
}

#[test]
fn realtime_stops_on_the_flag_and_keeps_what_was_simulated() {
    let mut sc = scenario(5.0);
    sc.pushes.clear();
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let s2 = stop.clone();
    let t = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(300));
        s2.store(true, Ordering::Relaxed);
    });
    let mut link = DelayedLink::new(1);
    let log = run_realtime(&sc, &mut link, &stop).unwrap();
    t.join().unwrap();
    assert!(log.interrupted);
    assert!(
        (250..450).contains(&log.rows.len()),
        "{} steps simulated in 0.3 s",
        log.rows.len()
    );
    assert!(link.finished);
    // The lockstep loop stops on the same flag before its first tick.
    let log = run_lockstep_until(&sc, &mut StandSource::new(0.1), &stop).unwrap();
    assert!(log.interrupted && log.rows.is_empty());
}

#[test]
fn realtime_rejects_plans_for_states_never_sent() {
    struct Liar;
    impl RealtimeLink for Liar {
        fn send_state(&mut self, _: &RobotState) -> Result<(), PlanSourceError> {
            Ok(())
        }
        fn try_receive(&mut self, plan: &mut Plan) -> Result<bool, PlanSourceError> {
            let s = RobotState {
                seq: 7,
                ..RobotState::default()
            };
            StandSource::new(0.1).plan(&s, plan)?;
            Ok(true)
        }
        fn wait(&mut self, _: Duration) -> Result<(), PlanSourceError> {
            Ok(())
        }
    }
    let e = run_realtime(&scenario(0.3), &mut Liar, &AtomicBool::new(false)).unwrap_err();
    assert!(e.to_string().contains("never sent"), "{e}");
}

/// The first plan moves the CoM with a constant jerk over its first interval, the later ones are
/// single samples (stand); every plan lists a footstep inside the run and one after its end.
struct JerkThenStand(StandSource);

impl PlanSource for JerkThenStand {
    fn plan(&mut self, state: &RobotState, plan: &mut Plan) -> Result<(), PlanSourceError> {
        self.0.plan(state, plan)?;
        if state.seq == 0 {
            plan.samples[1].jerk = [0.5, -0.3];
        } else {
            plan.len = 1;
        }
        plan.footsteps[0] = Footstep {
            t: 0.15,
            foot: Foot::Left,
            pos: [0.1, 0.08],
        };
        plan.footsteps[1] = Footstep {
            t: 0.5,
            foot: Foot::Right,
            pos: [0.3, -0.08],
        };
        plan.footstep_count = 2;
        Ok(())
    }
}

#[test]
fn the_planned_cop_of_each_step_and_the_footsteps_left_unexecuted() {
    let mut sc = scenario(0.3);
    sc.pushes.clear();
    let log = run_lockstep(&sc, &mut JerkThenStand(StandSource::new(0.1))).unwrap();
    assert_eq!(log.rows.len(), 300);
    let (zg, h0) = (
        sc.robot.com_height_m / sc.robot.gravity_mps2,
        log.rows[0].com_pos,
    );
    // Over the first interval, from rest: h = h0 + u τ³/6, ḧ = u τ, p = h − (z_c/g) ḧ.
    for r in &log.rows[..100] {
        let p = r.cop_plan.expect("a planned state");
        for (i, u) in [0.5, -0.3].into_iter().enumerate() {
            let want = h0[i] + u * r.t.powi(3) / 6.0 - zg * u * r.t;
            assert!((p[i] - want).abs() < 1e-12, "t = {}: {p:?}", r.t);
        }
    }
    // Single-sample plans: no planned state, a stand at the support centre.
    assert!(log.rows[100..].iter().all(|r| r.cop_plan.is_none()));
    assert_eq!(log.stand_steps, 200);
    // Of the last plan's footsteps, the one after the end of the run is left.
    assert_eq!(
        log.planned_footsteps,
        [Footstep {
            t: 0.5,
            foot: Foot::Right,
            pos: [0.3, -0.08],
        }]
    );
}

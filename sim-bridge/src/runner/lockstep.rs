//! The lockstep loop: simulated time advances only when the plan has arrived.

use std::sync::atomic::{AtomicBool, Ordering};

use shared_types::Plan;

use super::{check_plan, Closed, PlanSource, PlanSourceError, RunError, RunLog};
use crate::scenario::{Clock, Scenario};

/// A stop flag that is never raised.
static NEVER: AtomicBool = AtomicBool::new(false);

/// Runs `scenario` in lockstep against `source` and returns the recording.
pub fn run_lockstep(scenario: &Scenario, source: &mut dyn PlanSource) -> Result<RunLog, RunError> {
    run_lockstep_until(scenario, source, &NEVER)
}

/// Runs `scenario` in lockstep against `source` until its end, a fall, or `stop` is raised
/// (checked before every tick; a source waiting for a plan should watch it too and return
/// [`PlanSourceError::Interrupted`]).
pub fn run_lockstep_until(
    scenario: &Scenario,
    source: &mut dyn PlanSource,
    stop: &AtomicBool,
) -> Result<RunLog, RunError> {
    if scenario.clock == Clock::Realtime {
        return Err(RunError::Unsupported(format!(
            "{}: clock = \"realtime\" needs the co-process mode (the realtime loop); \
             the lockstep loop cannot run it",
            scenario.path.display()
        )));
    }
    let mut cl = Closed::new(scenario, Clock::Lockstep)?;
    let mut plan = Plan::default();
    let mut seq = 0u64;
    while cl.running() {
        if stop.load(Ordering::Relaxed) {
            cl.log.interrupted = true;
            break;
        }
        let t = cl.sim.t();
        let state = cl.sim.robot_state(seq, scenario.vel_ref_at(t));
        match source.plan(&state, &mut plan) {
            Ok(()) => {}
            Err(PlanSourceError::Interrupted) => {
                cl.log.interrupted = true;
                break;
            }
            Err(error) => {
                return Err(RunError::Source {
                    tick: seq,
                    t,
                    error,
                })
            }
        }
        check_plan(&plan, &state).map_err(|reason| RunError::InvalidPlan {
            tick: seq,
            t,
            reason,
        })?;
        cl.record(&plan, t, source.round_trip(), source.received_ns());
        cl.adopt(&plan);
        for _ in 0..cl.steps_per_tick {
            if cl.sim.step_count() >= cl.total_steps {
                break;
            }
            cl.step(&plan, state.vel_ref);
            if cl.sim.fall_time().is_some() {
                break;
            }
        }
        seq += 1;
    }
    source.finish(&mut cl.log);
    Ok(cl.into_log())
}

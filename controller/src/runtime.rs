//! `controller run`: the control process.
//!
//! This module owns the order of start-up and the control loop, as the phases of one
//! `Runtime`: `start` (set-up), `step` (wait, then `tick` or `idle`) and `shutdown`. Start-up does every allocation:
//! configuration, the allocation pool, the MPC (model, clarabel set-up, buffers), the iceoryx2
//! node, services and ports (`update_connections`), the watchdog thread with its own node and
//! plan publisher, the MCAP file and its writer thread (`--mcap`, [`crate::mcap_log`]); then the real-time settings (`[runtime]`: mlockall, SCHED_FIFO, affinity),
//! [`crate::alloc::enter_steady_state`], and one `Telemetry` sample with `ticks = 0` ("ready").
//!
//! The loop, per state sample (the data flow per tick and the co-process protocol are in
//! `docs/design.md`):
//! 1. right after a tick, poll the state subscriber for up to `runtime.spin_wait_us` (in lockstep
//!    the next state comes within tens of µs, and the poll saves the wake-up); then wait on
//!    `STATE_EVENT` with a timeout (`runtime.wait_timeout_ms`, so that the stop flag set by
//!    SIGINT/SIGTERM is seen within that time). An idle controller does not poll;
//! 2. drain the velocity command subscriber (module `live`, rules in [`crate::command`]); drain
//!    the state subscriber, keep the newest sample (the skipped ones count as received), note
//!    when it was received, give it the velocity reference in force (the robot side's or a live
//!    command's) and open it in the [`AnswerSlot`] (the watchdog now guards it);
//! 3. loan the plan sample and tick the MPC into it in place, with the solve deadline
//!    `solver.deadline_ms` counted from reception; a rejected state (NaN, no foot in contact,
//!    time going backwards) is answered with the fallback plan;
//! 4. claim the state: if the watchdog has not answered it, number the plan, send it and notify
//!    `PLAN_EVENT`; if it has, the late plan is dropped unsent (the MPC keeps its solution for
//!    the warm start);
//! 5. with `--mcap`, copy the tick's record (state, plan, counters, report) into the recorder's
//!    ring (dropped and counted when full);
//! 6. publish `Telemetry`.
//!
//! While idle (a wait times out without a state) the loop connects new peers and republishes
//! the telemetry as a heartbeat, so a peer that subscribes late still sees "ready".
//!
//! The first SIGINT/SIGTERM, or a stop command, starts the controlled stop (module `live`): the
//! loop goes on with a zero reference until the robot is at rest, the session is over or
//! `runtime.stop_timeout_s` has passed; a second signal or a stop-now command ends it at once.
//!
//! The tick (steps 2–6) only bumps counters and copies: it does not log, format or allocate
//! anything of ours; the calling thread's allocations from step 2 to the telemetry loan are its
//! `allocations_last_tick`. Between ticks the loop may log a debug summary of the counters
//! (`runtime.log_every_ticks`) and IPC errors.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use shared_types::{
    monotonic_ns, Plan, PlanStatus, RobotState, Telemetry, VelocityCommand, VelocitySource,
};
use tracing::{debug, info, warn};

use crate::alloc;
use crate::command::Commands;
use crate::config::{ControllerConfig, CpuList, RobotConfig, RuntimeConfig};
use crate::ipc::{remove_domain_if_empty, ControllerPorts, Endpoint, IpcError, WatchdogPorts};
use crate::mcap_log::{ControllerLog, Outcome};
use crate::mpc::{Mpc, MpcError, TickReport};
use crate::rt::{self, RtOutcome};
use crate::session::{Admission, Sessions};
use crate::watchdog::{AnswerSlot, Watchdog};

mod live;

/// States at the start of a run whose ticks are not counted as steady state in the allocation
/// maximum and total (the first one connects to the peer's memory, on iceoryx2's first receive).
pub const WARM_UP_TICKS: u64 = 1;

/// What `controller run` was asked to do.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The controller file (`--config`).
    pub controller: PathBuf,
    /// The robot file (`--robot`).
    pub robot: PathBuf,
    /// iceoryx2 prefix and service root.
    pub endpoint: Endpoint,
    /// Write every tick's MIQP there (`--dump-miqp`; allocates on every tick).
    pub dump_miqp: Option<PathBuf>,
    /// `--set controller.…` and `robot.…` overrides, applied to the two files.
    pub overrides: Vec<crate::config::Override>,
    /// Record the run into this MCAP file (`--mcap`, [`crate::mcap_log`]).
    pub mcap: Option<PathBuf>,
}

/// Why `controller run` stopped with an error (start-up only: the loop keeps running through
/// per-tick failures).
#[derive(Debug)]
pub struct RunError(pub String);

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for RunError {}

fn err(e: impl std::fmt::Display) -> RunError {
    RunError(e.to_string())
}

/// The counters of a finished run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSummary {
    /// The last telemetry published.
    pub telemetry: Telemetry,
    /// Plans the control thread computed but did not publish because the watchdog had answered.
    pub late_plans: u64,
    /// Port errors during the loop.
    pub ipc_errors: u64,
    /// The allocator's counters at the end of the loop.
    pub allocations: alloc::Counts,
}

fn log_outcome(what: &str, o: &RtOutcome) {
    match o {
        RtOutcome::Applied(m) => info!("{what}: {m}"),
        RtOutcome::Off => debug!("{what}: off"),
        RtOutcome::Warning(m) => warn!("{what}: {m}"),
    }
}

fn watchdog_thread_setup(priority: i32, cpus: CpuList) -> Box<dyn FnOnce() + Send> {
    Box::new(move || {
        let prio = if priority > 0 { priority + 1 } else { 0 };
        log_outcome("watchdog thread", &rt::set_fifo_priority(prio));
        log_outcome("watchdog thread", &rt::set_affinity(&cpus));
    })
}

/// The solver's helper threads search the control thread's tree: its priority, its CPUs.
fn solver_thread_setup(rtc: &RuntimeConfig) -> miqp::ThreadSetup {
    let (priority, cpus) = (rtc.sched_fifo_priority, rtc.cpu_affinity);
    Arc::new(move || {
        log_outcome("solver helper thread", &rt::set_fifo_priority(priority));
        log_outcome("solver helper thread", &rt::set_affinity(&cpus));
    })
}

/// Counters kept by the control thread.
#[derive(Default)]
struct Counters {
    telemetry: Telemetry,
    own_fallbacks: u64,
    late_plans: u64,
    ipc_errors: u64,
    last_ipc_error: Option<IpcError>,
    mpc_errors: u64,
    warm_start_resets: u64,
    /// States taken so far (accepted or rejected).
    taken: u64,
    /// Session events not logged yet (logged between ticks).
    events: SessionEvents,
}

/// What happened to sessions since the last log (the tick only records; the loop logs).
#[derive(Clone, Copy, Default)]
struct SessionEvents {
    /// A session started: (it, the one it replaced).
    started: Option<(u64, Option<u64>)>,
    /// The session that ended, with why.
    ended: Option<(u64, &'static str)>,
    /// The last refused state: (its session, the live one).
    refused: Option<(u64, u64)>,
}

/// What one tick's closure found out.
#[derive(Clone, Copy, Default)]
struct TickOutcome {
    report: Option<TickReport>,
    /// Why the state was rejected (before or by the MPC).
    rejected: Option<Rejection>,
    failed: bool,
    published_status: Option<PlanStatus>,
    late: bool,
    /// Touchdowns the published plan plans.
    footsteps: u32,
}

/// Why a state was rejected.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Rejection {
    /// By the MPC's check.
    State(crate::mpc::StateFault),
    /// Its sequence number is not above the session's last one.
    SeqNotIncreasing,
    /// Session 0.
    NoSession,
}

impl Rejection {
    fn count(self, r: &mut shared_types::StateRejections) {
        match self {
            Rejection::State(f) => f.count(r),
            Rejection::SeqNotIncreasing => r.seq_not_increasing += 1,
            Rejection::NoSession => r.no_session += 1,
        }
    }

    fn describe(self) -> &'static str {
        match self {
            Rejection::State(f) => f.describe(),
            Rejection::SeqNotIncreasing => "sequence number not above the session's last one",
            Rejection::NoSession => "no session number (0)",
        }
    }
}

impl Counters {
    fn ipc_error(&mut self, e: IpcError) {
        self.ipc_errors += 1;
        self.last_ipc_error = Some(e);
    }
}

/// Runs the controller until it stops: `signals` counts the SIGINT/SIGTERM received (by the
/// handler, which on the second one also cancels `cancel`, the token that stops a solve in
/// progress); the first one, or a `stop` command, starts the controlled stop (module `live`).
/// Returns the final counters, or the start-up error.
pub fn run(
    opts: &RunOptions,
    signals: &AtomicU32,
    cancel: &miqp::CancelToken,
) -> Result<RunSummary, RunError> {
    let mut runtime = Runtime::start(opts, cancel)?;
    alloc::enter_steady_state();
    runtime.publish_idle();
    while runtime.keep_running(signals.load(Ordering::Relaxed)) {
        runtime.step();
    }
    Ok(runtime.shutdown())
}

/// The control process after start-up: what the loop works with.
struct Runtime {
    rtc: RuntimeConfig,
    endpoint: Endpoint,
    mpc: Mpc,
    ports: ControllerPorts,
    slot: Arc<AnswerSlot>,
    watchdog: Option<Watchdog>,
    /// Where a tick writes its plan when no sample could be loaned.
    scratch: Box<Plan>,
    /// Bound on one wait for a state.
    wait: Duration,
    /// How long to poll for the next state after a tick (`runtime.spin_wait_us`).
    spin: Duration,
    /// A tick ran since the last wait: the next state may come at once (lockstep).
    state_expected: bool,
    c: Counters,
    /// IPC errors already logged.
    logged_errors: u64,
    /// Which robot side is served.
    sessions: Sessions,
    /// Rejections already logged, when they were last logged, and the last one's kind.
    logged_rejections: u64,
    rejections_logged_at: Option<Instant>,
    last_rejection: Option<Rejection>,
    /// Live velocity commands, and the controlled stop.
    cmd: Commands,
    stop: live::StopState,
    /// `--mcap`: the tick copies its record into the recorder's ring.
    mcap: Option<ControllerLog>,
    /// The newest command drained since the last tick (for `--mcap`'s `/velocity_command`).
    command_taken: Option<VelocityCommand>,
}

impl Runtime {
    /// Start-up: loads the files, reserves the allocation pool, builds the MPC, opens the ports,
    /// starts the watchdog, applies the real-time settings and logs "ready". Everything that
    /// allocates happens here.
    fn start(opts: &RunOptions, cancel: &miqp::CancelToken) -> Result<Runtime, RunError> {
        let robot = RobotConfig::load_with(&opts.robot, &opts.overrides).map_err(err)?;
        let cfg = ControllerConfig::load_for_robot(
            &opts.controller,
            &opts.overrides,
            &robot,
            &opts.robot,
        )
        .map_err(err)?;
        let rtc = cfg.runtime;

        let pool = alloc::reserve_pool(rtc.alloc_pool_kib * 1024).map_err(err)?;
        debug!(
            "allocation pool: {} KiB, {} KiB per size class",
            pool.bytes / 1024,
            pool.region_bytes / 1024
        );
        let mut mpc =
            Mpc::with_thread_setup(&robot, &cfg, Some(solver_thread_setup(&rtc))).map_err(err)?;
        mpc.set_cancel_token(cancel.clone());
        mpc.set_dump_dir(opts.dump_miqp.as_deref()).map_err(err)?;
        if let Some(d) = &opts.dump_miqp {
            warn!(
                "--dump-miqp {}: every tick writes a file (allocates and blocks)",
                d.display()
            );
        }
        let ports = ControllerPorts::open(&opts.endpoint).map_err(err)?;
        let cleaned = ports.cleanup_state();
        if cleaned.cleanups > 0 || cleaned.failed_cleanups > 0 {
            info!(
                "stale iceoryx2 nodes: {} cleaned up, {} could not be",
                cleaned.cleanups, cleaned.failed_cleanups
            );
        }
        let slot = Arc::new(AnswerSlot::new());
        let watchdog = if rtc.hard_deadline_ms > 0.0 {
            let endpoint = opts.endpoint.clone();
            let wd = Watchdog::spawn(
                Arc::clone(&slot),
                Arc::clone(mpc.last_valid_plan()),
                Duration::from_secs_f64(rtc.hard_deadline_ms * 1e-3),
                move || WatchdogPorts::open(&endpoint),
                watchdog_thread_setup(rtc.sched_fifo_priority, rtc.cpu_affinity),
            )
            .map_err(err)?;
            Some(wd)
        } else {
            None
        };
        ports.update_connections().map_err(err)?;
        let mcap = match &opts.mcap {
            Some(path) => Some(
                ControllerLog::open(path, &robot, &opts.robot, &opts.controller, &opts.overrides)
                    .map_err(err)?,
            ),
            None => None,
        };
        let runtime = Runtime {
            rtc,
            endpoint: opts.endpoint.clone(),
            mpc,
            ports,
            slot,
            watchdog,
            scratch: Box::new(Plan::default()),
            wait: Duration::from_secs_f64(rtc.wait_timeout_ms * 1e-3),
            spin: Duration::from_secs_f64(rtc.spin_wait_us * 1e-6),
            state_expected: false,
            c: Counters::default(),
            logged_errors: 0,
            sessions: Sessions::new(Duration::from_secs_f64(rtc.session_timeout_ms * 1e-3)),
            logged_rejections: 0,
            rejections_logged_at: None,
            last_rejection: None,
            cmd: Commands::new(
                Duration::from_secs_f64(rtc.command_timeout_ms * 1e-3),
                robot.limits.max_velocity(),
            ),
            stop: live::StopState::default(),
            mcap,
            command_taken: None,
        };
        runtime.apply_realtime_settings();
        Ok(runtime)
    }

    /// The `[runtime]` settings of the control thread (mlockall, SCHED_FIFO, affinity), then
    /// the "ready" log line.
    fn apply_realtime_settings(&self) {
        let rtc = &self.rtc;
        log_outcome("memory", &rt::lock_memory(rtc.mlockall));
        log_outcome(
            "control thread",
            &rt::set_fifo_priority(rtc.sched_fifo_priority),
        );
        log_outcome("control thread", &rt::set_affinity(&rtc.cpu_affinity));
        info!(
            "controller ready: services under `{}`{}, solve deadline {}, watchdog {}",
            self.endpoint.service_root,
            self.endpoint
                .prefix
                .as_deref()
                .map(|p| format!(" (iceoryx2 prefix `{p}`)"))
                .unwrap_or_default(),
            self.mpc
                .deadline()
                .map(|d| format!("{} ms", d.as_secs_f64() * 1e3))
                .unwrap_or_else(|| "off".to_string()),
            if self.watchdog.is_some() {
                format!("{} ms", rtc.hard_deadline_ms)
            } else {
                "off".to_string()
            }
        );
    }

    /// One pass of the loop: waits for a state (at most until the live session would time
    /// out), connects a robot side that appeared, then runs a tick on the newest state of the
    /// served session and refuses another session's, or idles when the wait timed out.
    fn step(&mut self) {
        let wait = self.sessions.wait_bound(self.wait, Instant::now());
        // A signal interrupting the wait is a wake-up like any other.
        // Poll first only right after a tick: an idle controller does not spin.
        let spin = if self.state_expected {
            self.spin
        } else {
            Duration::ZERO
        };
        let notified = self.ports.wait_for_state(spin, wait).unwrap_or(true);
        // Outside the tick: a new peer's memory is mapped here, not in its first state's tick.
        let _ = self.ports.connect_new_peers();
        let before = alloc::thread_counts().allocations;
        // Counted with the tick: draining the commands allocates nothing either.
        self.take_commands();
        let live = self.sessions.is_live().then(|| self.sessions.current());
        match self.ports.take_states(live) {
            Ok(d) => {
                self.state_expected = d.main.is_some() || d.other.is_some();
                if let Some((state, publisher)) = d.main {
                    self.tick(&state, publisher, d.skipped, before);
                }
                if let Some((other, publisher)) = d.other {
                    self.other_session(&other, publisher);
                }
                if d.main.is_none() && d.other.is_none() && !notified {
                    self.idle();
                }
                self.watch_session();
                self.log_between_ticks();
            }
            Err(e) => self.c.ipc_error(e),
        }
    }

    /// A state of a session other than the one the drain served: refused while the served one
    /// is live, else the start of a new session (the tick's admission decides). While one is
    /// live, the dead-node check runs first (rate-limited): a robot side restarted right after
    /// its predecessor crashed is served at once.
    fn other_session(&mut self, state: &RobotState, publisher: u128) {
        if state.session != self.sessions.current()
            && self
                .sessions
                .probe_for_other_due(state.session, Instant::now())
        {
            if let Some(live) = self.sessions.live_publisher() {
                let gone = self.ports.publisher_gone(live);
                if let Some(id) = self.sessions.peer_gone(gone) {
                    self.end_session(id);
                }
            }
        }
        let before = alloc::thread_counts().allocations;
        self.tick(state, publisher, 0, before);
    }

    /// Answers a state of another robot side with a refusal, counted and logged between ticks.
    fn refuse(&mut self, state: &RobotState, live: u64) {
        self.c.telemetry.states_received += 1;
        self.c.telemetry.sessions_refused += 1;
        self.c.events.refused = Some((state.session, live));
        if let Err(e) = self.ports.refuse(state, live, self.slot.next_plan_seq()) {
            self.c.ipc_error(e);
        }
    }

    /// Ends the served session when its states stopped for longer than the timeout, or when its
    /// robot side is gone (the dead-node check, run once per gap in its states).
    fn watch_session(&mut self) {
        let now = Instant::now();
        if self.sessions.probe_due(now) {
            let gone = self
                .sessions
                .live_publisher()
                .is_some_and(|p| self.ports.publisher_gone(p));
            if let Some(id) = self.sessions.peer_gone(gone) {
                self.end_session(id);
            }
        }
        if let Some(id) = self.sessions.poll(now) {
            self.end_session(id);
        }
    }

    fn end_session(&mut self, id: u64) {
        self.c.telemetry.sessions_ended += 1;
        let why = self.sessions.end_reason().map_or("", |r| r.describe());
        self.c.events.ended = Some((id, why));
    }

    /// While no state comes: connect peers that appeared, and repeat the telemetry.
    fn idle(&mut self) {
        let _ = self.ports.update_connections();
        self.publish_idle();
    }

    /// Publishes the current telemetry unchanged ("ready", and the idle heartbeat).
    fn publish_idle(&mut self) {
        if let Err(e) = self.ports.publish_telemetry_with(|| self.c.telemetry) {
            self.c.ipc_error(e);
        }
    }

    /// Steps 2–5 of the loop for `state` (sent by the state publisher `publisher`, received with
    /// `skipped` older ones dropped); `before` is the thread's allocation count before the state
    /// was taken.
    fn tick(&mut self, state: &RobotState, publisher: u128, skipped: u64, before: u64) {
        let received = Instant::now();
        let received_ns = monotonic_ns();
        let mut session_start = false;
        let rejected = match self.sessions.admit(state, publisher, skipped, received) {
            Admission::Continue { seq_gap } => {
                self.c.telemetry.rejections.seq_gaps += seq_gap;
                None
            }
            Admission::Start {
                previous,
                ends_previous,
            } => {
                // A new robot side: nothing learnt from the previous one holds.
                self.mpc.reset();
                self.cmd.new_session();
                session_start = true;
                let t = &mut self.c.telemetry;
                t.sessions_started += 1;
                if ends_previous {
                    t.sessions_ended += 1;
                }
                t.session = state.session;
                self.c.events.started = Some((state.session, previous));
                None
            }
            // Only a drain's second sample can be refused (`other_session`).
            Admission::Refuse { live } => {
                self.refuse(state, live);
                return;
            }
            Admission::SeqNotIncreasing => Some(Rejection::SeqNotIncreasing),
            Admission::NoSession => Some(Rejection::NoSession),
        };
        let steady = self.c.taken >= WARM_UP_TICKS;
        self.c.taken += 1;
        let (state, source) = self.commanded(state, received);
        let out = self.answer(&state, received, received_ns, rejected);
        self.note_velocity(&state, &out, source);
        self.count(&out, skipped);
        self.record(&state, received_ns, &out, session_start, source);
        self.publish_telemetry(before, steady);
    }

    /// `--mcap`: completes the tick's record (its plan was copied by `answer`) and hands it to
    /// the writer, or counts it as dropped. Copies only.
    fn record(
        &mut self,
        state: &RobotState,
        received_ns: u64,
        out: &TickOutcome,
        start: bool,
        source: VelocitySource,
    ) {
        let command = self.command_taken.take();
        let Some(log) = &mut self.mcap else {
            return;
        };
        let telemetry = self.c.telemetry;
        log.commit(|r| {
            r.log_ns = received_ns;
            r.state = *state;
            r.has_state = true;
            r.telemetry = Some(telemetry);
            r.outcome = Some(match out.rejected {
                Some(Rejection::State(_)) => Outcome::Rejected,
                Some(_) => Outcome::NotAdmitted,
                None if out.failed => Outcome::Failed,
                None => Outcome::Ticked,
            });
            r.session_start = start;
            r.rejection = out.rejected.map(Rejection::describe);
            r.published = out.published_status;
            r.late = out.late;
            r.report = out.report;
            r.velocity_command = command;
            r.vel_source = source;
        });
    }

    /// Ticks the MPC into a loaned plan sample (or answers a state `rejected` before the MPC
    /// with the fallback plan) and publishes it unless the watchdog answered the state first.
    fn answer(
        &mut self,
        state: &RobotState,
        received: Instant,
        received_ns: u64,
        rejected: Option<Rejection>,
    ) -> TickOutcome {
        let live = self.sessions.current();
        let Runtime {
            mpc,
            ports,
            slot,
            scratch,
            c,
            mcap,
            ..
        } = self;
        let ticket = slot.open(state, received);
        let deadline = mpc.deadline().map(|d| received + d);
        let mut out = TickOutcome {
            rejected,
            ..TickOutcome::default()
        };
        let mut solve = |plan: &mut Plan, out: &mut TickOutcome| {
            if out.rejected.is_some() {
                mpc.fallback(state, plan);
            } else {
                match mpc.tick_until(state, plan, deadline) {
                    Ok(r) => out.report = Some(r),
                    Err(MpcError::BadState(f)) => {
                        out.rejected = Some(Rejection::State(f));
                        mpc.fallback(state, plan);
                    }
                    Err(_) => {
                        out.failed = true;
                        mpc.fallback(state, plan);
                    }
                }
            }
            if let Some(log) = mcap.as_mut() {
                log.plan(plan);
            }
        };
        let mut ran = false;
        let sent = ports.plans().publish_with(|plan| {
            solve(plan, &mut out);
            ran = true;
            if slot.claim(ticket) {
                plan.seq = slot.next_plan_seq();
                plan.live_session = live;
                plan.timing.received_ns = received_ns;
                plan.timing.published_ns = monotonic_ns();
                out.published_status = Some(plan.status);
                out.footsteps = plan.footstep_count;
                true
            } else {
                out.late = true;
                false
            }
        });
        if let Err(e) = sent {
            c.ipc_error(e);
            if !ran {
                // No sample to write into: tick anyway (history, warm start) and leave the
                // answer to the watchdog, if there is one.
                solve(scratch, &mut out);
            }
        }
        out
    }

    /// Updates the counters with what the tick found out.
    fn count(&mut self, out: &TickOutcome, skipped: u64) {
        let c = &mut self.c;
        let t = &mut c.telemetry;
        t.states_received += 1 + skipped;
        t.ticks = self.mpc.ticks();
        if let Some(r) = out.rejected {
            r.count(&mut t.rejections);
            t.states_rejected = t.rejections.rejected();
            self.last_rejection = Some(r);
        }
        if out.failed {
            c.mpc_errors += 1;
        }
        if let Some(r) = &out.report {
            if r.warm_start_dropped {
                c.warm_start_resets += 1;
            }
            if r.deadline_missed {
                t.deadline_misses += 1;
            }
            if r.time_jump {
                t.rejections.time_jumps += 1;
            }
            // Counted only when published: the watchdog may have answered this state first.
            if out.published_status == Some(PlanStatus::Optimal) {
                t.optimal_ticks += 1;
            }
            t.last_solve_us = r.solve_time.as_micros() as u64;
        }
        if out.late {
            c.late_plans += 1;
        }
        if out.published_status == Some(PlanStatus::Fallback) {
            c.own_fallbacks += 1;
        }
        let wd_fallbacks = self
            .watchdog
            .as_ref()
            .map_or(0, |w| w.counters().fallbacks.load(Ordering::Relaxed));
        t.watchdog_fallbacks = wd_fallbacks;
        t.fallbacks = c.own_fallbacks + wd_fallbacks;
    }

    /// Publishes the tick's telemetry; its allocation count runs from `before` to the loan.
    fn publish_telemetry(&mut self, before: u64, steady: bool) {
        let Runtime { ports, slot, c, .. } = self;
        let r = ports.publish_telemetry_with(|| {
            let t = &mut c.telemetry;
            t.plan_seq = slot.last_plan_seq();
            let n = alloc::thread_counts().allocations - before;
            t.allocations_last_tick = n;
            if steady {
                t.allocations_max_tick = t.allocations_max_tick.max(n);
                t.allocations_total += n;
            }
            *t
        });
        if let Err(e) = r {
            c.ipc_error(e);
        }
    }

    /// Between ticks: new IPC errors, and the periodic debug summary of the counters.
    fn log_between_ticks(&mut self) {
        self.log_sessions();
        self.log_commands();
        let c = &self.c;
        if c.ipc_errors > self.logged_errors {
            if let Some(e) = c.last_ipc_error {
                warn!("{} IPC error(s) so far, last: {e}", c.ipc_errors);
            }
            self.logged_errors = c.ipc_errors;
        }
        let every = self.rtc.log_every_ticks;
        let t = &c.telemetry;
        if every > 0 && t.ticks > 0 && t.ticks.is_multiple_of(every) {
            debug!(
                "ticks {} states {} rejected {} misses {} fallbacks {} (watchdog {}) late {} \
                 optimal {} allocations last/max {}/{}",
                t.ticks,
                t.states_received,
                t.states_rejected,
                t.deadline_misses,
                t.fallbacks,
                t.watchdog_fallbacks,
                c.late_plans,
                t.optimal_ticks,
                t.allocations_last_tick,
                t.allocations_max_tick
            );
        }
    }

    /// Session events, and rejected states at most once per second (with the count per kind in
    /// the telemetry).
    fn log_sessions(&mut self) {
        let ev = std::mem::take(&mut self.c.events);
        if let Some((id, why)) = ev.ended {
            info!("session {id:#x} ended: {why}");
        }
        if let Some((id, previous)) = ev.started {
            match previous {
                Some(p) => info!("session {id:#x} started (after session {p:#x}): state reset"),
                None => info!("session {id:#x} started"),
            }
        }
        if let Some((id, live)) = ev.refused {
            warn!(
                "refused the states of session {id:#x} (another robot side): session {live:#x} \
                 is live; {} refused so far",
                self.c.telemetry.sessions_refused
            );
        }
        let t = &self.c.telemetry;
        let n = t.states_rejected + t.rejections.seq_gaps + t.rejections.time_jumps;
        let due = self
            .rejections_logged_at
            .is_none_or(|at| at.elapsed() >= Duration::from_secs(1));
        if n > self.logged_rejections && due {
            let r = &t.rejections;
            warn!(
                "state samples: {} rejected (last: {}): non-finite {}, out of range {}, time \
                 backwards {}, sequence not increasing {}, contact inconsistent {}, no contact \
                 {}, no session {}; repaired: sequence gaps {}, time jumps {}",
                t.states_rejected,
                self.last_rejection.map_or("none", |r| r.describe()),
                r.non_finite,
                r.out_of_range,
                r.time_backwards,
                r.seq_not_increasing,
                r.contact_inconsistent,
                r.no_contact,
                r.no_session,
                r.seq_gaps,
                r.time_jumps
            );
            self.logged_rejections = n;
            self.rejections_logged_at = Some(Instant::now());
        }
    }

    /// Leaves the steady state, stops the watchdog, closes the ports, removes the iceoryx2
    /// domain if this was its last node, and logs and returns the final counters.
    fn shutdown(self) -> RunSummary {
        let allocations = alloc::counts();
        alloc::leave_steady_state();
        let Runtime {
            endpoint,
            ports,
            watchdog,
            c,
            mcap,
            ..
        } = self;
        if let Some(w) = watchdog {
            w.stop();
        }
        if let Some(log) = mcap {
            let r = log.finish();
            match &r.error {
                None => info!(
                    "MCAP file {}: {} records written, {} dropped (ring full)",
                    r.path.display(),
                    r.records,
                    r.dropped
                ),
                Some(e) => warn!(
                    "MCAP file {}: {} records, {} dropped; writing failed: {e}",
                    r.path.display(),
                    r.records,
                    r.dropped
                ),
            }
        }
        drop(ports);
        match remove_domain_if_empty(&endpoint) {
            Ok(true) => debug!("last node of the iceoryx2 domain: management segment removed"),
            Ok(false) => {}
            Err(e) => warn!("{e}"),
        }
        let t = c.telemetry;
        info!(
            "controller stopped: {} ticks, {} states ({} rejected), {} deadline misses, {} \
             fallbacks ({} by the watchdog, {} late plans dropped), allocations per steady tick \
             max {} total {}, pool {} / system {} in steady state, {} warm-start resets, {} MPC \
             errors, {} IPC errors",
            t.ticks,
            t.states_received,
            t.states_rejected,
            t.deadline_misses,
            t.fallbacks,
            t.watchdog_fallbacks,
            c.late_plans,
            t.allocations_max_tick,
            t.allocations_total,
            allocations.pool_allocations,
            allocations.steady_system_allocations,
            c.warm_start_resets,
            c.mpc_errors,
            c.ipc_errors
        );
        RunSummary {
            telemetry: t,
            late_plans: c.late_plans,
            ipc_errors: c.ipc_errors,
            allocations,
        }
    }
}

//! One control tick of the walking MPC: robot state in, warm-started MIQP solve, plan out.
//!
//! [`Mpc`] owns the walking model, the branch-and-bound solver, the contact history, the warm
//! start and a handle on the [`LastValidPlan`] (shared with the watchdog thread of `controller
//! run`). Everything is allocated in [`Mpc::new`]; [`Mpc::tick`] allocates nothing of its own
//! (clarabel allocates once per QP solve, docs/design.md), except when MIQP dumping is switched on.
//! It does not log, and it knows nothing of processes or threads.
//!
//! When a solve fails (no incumbent within the node limit or the deadline, or a numerical error),
//! the tick answers with the last valid plan, shifted to the current time and flagged
//! [`PlanStatus::Fallback`] ([`LastValidPlan::fallback_into`], the same rule the watchdog uses).
//!
//! Warm start: the last solution, shifted by the ticks since it was found, is the first
//! candidate incumbent. A *failed* tick is one whose solve gave no solution (time limit, node
//! limit, infeasible, numerical error); the solution survives up to
//! `runtime.reset_warm_start_after − 1` consecutive failed ticks and is dropped at the K-th, so a
//! stale warm start cannot poison later ticks. Rejected states do not reach the solver and do not
//! count. `--dump-miqp` files carry the candidates of their tick as `warm_start`.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use shared_types::{
    Foot, FootState, Footstep, Plan, PlanInput, PlanSample, PlanStatus, RobotState, MAX_FOOTSTEPS,
};

use crate::config::{ControllerConfig, RobotConfig};
use crate::model::{Bin, TickParams, WalkingModel};
use crate::watchdog::LastValidPlan;
use miqp::{BranchAndBound, Status};

mod check;
pub use check::{StateFault, StateLimits};

/// Control periods of contact history kept (must exceed every window that reaches into it).
pub const HISTORY_LEN: usize = 64;

/// Two positions closer than this are the same foothold (m).
const SAME_POS: f64 = 1e-6;

/// Why the controller could not be built or could not answer.
#[derive(Debug)]
pub enum MpcError {
    /// The configuration does not fit the model (e.g. a window longer than the history).
    Config(String),
    /// The solver could not be set up.
    Setup(miqp::SetupError),
    /// The solver rejected a tick's data.
    Update(miqp::UpdateError),
    /// The state sample is unusable (non-finite values, no foot in contact, …).
    BadState(StateFault),
    /// Writing a `--dump-miqp` file failed.
    Dump(String),
}

impl std::fmt::Display for MpcError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MpcError::Config(m) => write!(f, "configuration: {m}"),
            MpcError::Setup(e) => write!(f, "solver set-up: {e}"),
            MpcError::Update(e) => write!(f, "solver update: {e}"),
            MpcError::BadState(m) => write!(f, "bad state sample: {}", m.describe()),
            MpcError::Dump(m) => write!(f, "MIQP dump: {m}"),
        }
    }
}

impl std::error::Error for MpcError {}

/// What one tick did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickReport {
    /// How the published plan was obtained.
    pub status: PlanStatus,
    /// The solver's outcome.
    pub solver_status: Status,
    /// Time spent in the solver.
    pub solve_time: Duration,
    /// Branch-and-bound nodes.
    pub nodes: u32,
    /// QP relaxations solved.
    pub qp_solves: u32,
    /// Of those, solved by clarabel (each allocates once: its `Timers` map).
    pub clarabel_solves: u32,
    /// Certified relative gap.
    pub gap: f64,
    /// The deadline expired before the solve was certified (the solve hit the deadline).
    pub deadline_missed: bool,
    /// This tick was the K-th failed one in a row: the warm start was dropped.
    pub warm_start_dropped: bool,
    /// [`Plan::terminal_slack`] of the published plan.
    pub terminal_slack: f64,
    /// The state's velocity reference exceeded the robot's `limits.max_velocity_mps` and was
    /// clamped to it.
    pub velocity_clamped: bool,
    /// The state's time lay more than `runtime.max_time_jump_s` after the last accepted one:
    /// the tick started afresh ([`Mpc::reset`]) before solving.
    pub time_jump: bool,
}

/// Contact state measured at one tick (world frame).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
struct ContactSample {
    /// Time of the state sample (s).
    t: f64,
    a: [f64; 2],
    b: [f64; 2],
    double_support: bool,
}

/// The contact states of the last [`HISTORY_LEN`] ticks (a fixed-size ring).
#[derive(Clone, Copy, Debug)]
struct ContactHistory {
    ring: [ContactSample; HISTORY_LEN],
    next: usize,
    len: usize,
}

impl Default for ContactHistory {
    fn default() -> Self {
        ContactHistory {
            ring: [ContactSample::default(); HISTORY_LEN],
            next: 0,
            len: 0,
        }
    }
}

impl ContactHistory {
    fn push(&mut self, s: ContactSample) {
        self.ring[self.next] = s;
        self.next = (self.next + 1) % HISTORY_LEN;
        self.len = (self.len + 1).min(HISTORY_LEN);
    }

    /// The samples, newest first.
    fn newest_first(&self) -> impl Iterator<Item = ContactSample> + '_ {
        (1..=self.len).map(move |k| self.ring[(self.next + HISTORY_LEN - k) % HISTORY_LEN])
    }
}

/// The walking MPC: the model and its branch-and-bound solver, kept across ticks so that each
/// tick's solve is warm-started from the previous one.
pub struct Mpc {
    model: WalkingModel,
    solver: BranchAndBound,
    period: f64,
    com_height: f64,
    omega2: f64,
    /// The preview's input is the CoP (`horizon.input = "cop"`), else the jerk.
    cop_input: bool,
    warm_start: bool,
    deadline: Option<Duration>,
    history: ContactHistory,
    last_swing_left: Option<bool>,
    have_solution: bool,
    /// Tick number (`ticks` before the increment) at which `solution` was found.
    solution_tick: u64,
    failed_in_a_row: u32,
    reset_warm_start_after: u32,
    /// Start each search from the previous tick's tree (`solver.reuse_tree`, binaries on the
    /// control grid), and the shift it uses (written into `--dump-miqp` files).
    reuse_tree: bool,
    tick_shift: Option<miqp::Shift>,
    solution: Vec<f64>,
    shifted: Vec<f64>,
    stay: Vec<f64>,
    last_valid: Arc<LastValidPlan>,
    /// The last accepted state (held by a fallback when a rejected state is not finite).
    last_accepted: Option<RobotState>,
    /// Bounds of the state check.
    limits: StateLimits,
    /// A larger forward step of the robot clock starts afresh (s).
    max_time_jump: f64,
    /// The CoM position reference (world frame) at the last accepted state: the velocity
    /// reference integrated since the first state, held within `lead` of the CoM.
    pos_ref: Option<[f64; 2]>,
    lead: [f64; 2],
    /// The robot's largest commanded velocity per axis (`limits.max_velocity()`, computed once):
    /// velocity references are clamped to it.
    max_velocity: [f64; 2],
    /// The clamped velocity reference of the last accepted state (it moves the position
    /// reference until the next state).
    last_vel_ref: [f64; 2],
    debug_delay_every: u64,
    debug_delay_burst: u64,
    debug_delay: Duration,
    dump_dir: Option<PathBuf>,
    ticks: u64,
    /// The model's parameters of the last tick that reached the model (local frame).
    last_params: Option<TickParams>,
}

impl Mpc {
    /// Builds the controller: the model, the solver (with its `solver.threads − 1` helper
    /// threads) and every buffer.
    pub fn new(robot: &RobotConfig, cfg: &ControllerConfig) -> Result<Self, MpcError> {
        Self::with_thread_setup(robot, cfg, None)
    }

    /// [`Self::new`], with `setup` run first on each of the solver's helper threads (the
    /// controller process gives them the control thread's priority and CPUs).
    pub fn with_thread_setup(
        robot: &RobotConfig,
        cfg: &ControllerConfig,
        setup: Option<miqp::ThreadSetup>,
    ) -> Result<Self, MpcError> {
        let t = cfg.horizon.period_s;
        let window = crate::config::history_window(robot, t);
        if window >= HISTORY_LEN {
            return Err(MpcError::Config(format!(
                "the longest history window is {window} control periods, more than the {HISTORY_LEN} kept"
            )));
        }
        let half_width = 0.5 * robot.foot.length_m.min(robot.foot.width_m);
        let margin = cfg.constraints.terminal_dcm_margin_m;
        if cfg.constraints.terminal_dcm && margin >= half_width {
            return Err(MpcError::Config(format!(
                "constraints.terminal_dcm_margin_m = {margin} leaves no room on a sole of half \
                 width {half_width} m: it must be below it"
            )));
        }
        let model = WalkingModel::new(robot, cfg);
        let problem = model.try_problem().map_err(|e| {
            MpcError::Config(format!(
                "the model's numbers overflow with these weights and robot values ({e:?})"
            ))
        })?;
        let mut solver = BranchAndBound::with_thread_setup(&problem, cfg.solver.settings(), setup)
            .map_err(MpcError::Setup)?;
        solver
            .set_difference_boxes(&model.difference_boxes())
            .map_err(MpcError::Update)?;
        solver
            .set_branch_last(&model.branch_last())
            .map_err(MpcError::Update)?;
        let tick_shift = if cfg.solver.reuse_tree && cfg.solver.warm_start {
            model.tick_shift()
        } else {
            None
        };
        let reuse_tree = tick_shift.is_some();
        if let Some(shift) = tick_shift.clone() {
            solver.set_shift(shift).map_err(MpcError::Update)?;
        }
        let n = model.layout().n;
        Ok(Mpc {
            model,
            solver,
            period: t,
            com_height: robot.com_height_m,
            omega2: robot.gravity_mps2 / robot.com_height_m,
            cop_input: cfg.horizon.input == crate::config::PreviewInput::Cop,
            warm_start: cfg.solver.warm_start,
            reuse_tree,
            tick_shift,
            deadline: (cfg.solver.deadline_ms > 0.0)
                .then(|| Duration::from_secs_f64(cfg.solver.deadline_ms * 1e-3)),
            history: ContactHistory::default(),
            last_swing_left: None,
            have_solution: false,
            solution_tick: 0,
            failed_in_a_row: 0,
            reset_warm_start_after: cfg.runtime.reset_warm_start_after.max(1),
            solution: vec![0.0; n],
            shifted: vec![0.0; n],
            stay: vec![0.0; n],
            last_valid: Arc::new(LastValidPlan::new(t, robot.com_height_m)),
            last_accepted: None,
            limits: StateLimits::new(robot),
            max_time_jump: cfg.runtime.max_time_jump_s,
            pos_ref: None,
            max_velocity: robot.limits.max_velocity(),
            last_vel_ref: [0.0; 2],
            lead: cfg.weights.position_lead_m,
            debug_delay_every: cfg.runtime.debug_delay_every,
            debug_delay_burst: cfg.runtime.debug_delay_burst.max(1),
            debug_delay: Duration::from_secs_f64(cfg.runtime.debug_delay_ms.max(0.0) * 1e-3),
            dump_dir: None,
            ticks: 0,
            last_params: None,
        })
    }

    /// Forgets everything learnt from earlier states, as for the first state of a new session:
    /// the contact history, the warm start, the last valid plan, the clock check and the position
    /// reference. The model, the solver's set-up and every buffer stay. Allocation-free.
    pub fn reset(&mut self) {
        self.history = ContactHistory::default();
        self.last_swing_left = None;
        self.have_solution = false;
        self.solution_tick = 0;
        self.failed_in_a_row = 0;
        self.last_accepted = None;
        self.pos_ref = None;
        self.last_vel_ref = [0.0; 2];
        self.last_valid.clear();
    }

    /// Makes `token` stop the solver's solves (the SIGINT/SIGTERM handler cancels it: a solve
    /// without a deadline can otherwise run for seconds). Call it before the first tick (it
    /// allocates).
    pub fn set_cancel_token(&mut self, token: miqp::CancelToken) {
        self.solver.set_cancel_token(token);
    }

    /// The solve budget per tick (`solver.deadline_ms`), `None` without one.
    pub fn deadline(&self) -> Option<Duration> {
        self.deadline
    }

    /// The last valid plan, shared (the watchdog thread holds a clone of the handle).
    pub fn last_valid_plan(&self) -> &Arc<LastValidPlan> {
        &self.last_valid
    }

    /// Ticks run so far (states that passed validation).
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Answers a state that [`Mpc::tick`] rejected (or that could not be solved at all) with the
    /// fallback plan, numbered like a tick. A time that is not finite or goes backwards is
    /// replaced by the last accepted one; a state that is not finite holds the last accepted
    /// state when there is no valid plan yet.
    pub fn fallback(&self, state: &RobotState, plan: &mut Plan) {
        let mut s = *state;
        if let Some(last) = &self.last_accepted {
            if !(s.t.is_finite() && s.t >= last.t) {
                s.t = last.t;
            }
            let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
            if !(finite(&s.com_pos)
                && finite(&s.com_vel)
                && finite(&s.cop)
                && finite(&s.feet[0].pos)
                && finite(&s.feet[1].pos))
            {
                s = RobotState {
                    seq: state.seq,
                    t: s.t,
                    ..*last
                };
            }
        }
        self.last_valid.fallback_into(&s, self.ticks, plan);
    }

    /// Writes every tick's MIQP as `miqp-instance/1` into `dir` (allocates; analysis only).
    pub fn set_dump_dir(&mut self, dir: Option<&Path>) -> Result<(), MpcError> {
        if let Some(d) = dir {
            std::fs::create_dir_all(d)
                .map_err(|e| MpcError::Dump(format!("{}: {e}", d.display())))?;
        }
        self.dump_dir = dir.map(Path::to_path_buf);
        Ok(())
    }

    /// The walking model (layout, rows), for inspection.
    pub fn model(&self) -> &WalkingModel {
        &self.model
    }

    /// The model's parameters of the last tick that reached the model (local frame), for
    /// replaying a run's ticks through [`WalkingModel::update`] (tests, benchmarks).
    pub fn last_tick_params(&self) -> Option<&TickParams> {
        self.last_params.as_ref()
    }

    /// Answers one state sample: fills `plan` and says how it was obtained. The solve budget
    /// (`solver.deadline_ms`) starts now.
    pub fn tick(&mut self, state: &RobotState, plan: &mut Plan) -> Result<TickReport, MpcError> {
        let deadline = self.deadline.map(|d| Instant::now() + d);
        self.tick_until(state, plan, deadline)
    }

    /// [`Mpc::tick`] with an explicit deadline for the solve (e.g. the budget counted from when
    /// the state was received); `None` = no deadline. A rejected state
    /// ([`MpcError::BadState`]) leaves the controller unchanged and `plan` unwritten.
    pub fn tick_until(
        &mut self,
        state: &RobotState,
        plan: &mut Plan,
        deadline: Option<Instant>,
    ) -> Result<TickReport, MpcError> {
        self.tick_with(state, plan, Some(deadline))
    }

    /// A tick whose solve failed: everything [`Mpc::tick_until`] does to the history, the
    /// position reference, the warm start (a failed tick, counted towards
    /// `runtime.reset_warm_start_after`) and the tick count, and the fallback plan, as after a
    /// deadline miss that found no incumbent. The solve is started with its deadline already
    /// expired and its outcome ignored: the solver's state afterwards is that of a solve the
    /// deadline stopped at once (exactly what a tick delayed past its deadline leaves; a solve
    /// stopped half-way leaves a tree this cannot reproduce). `controller replay` answers a
    /// recorded fallback with it. A rejected state is rejected as by [`Mpc::tick_until`].
    pub fn tick_failed(
        &mut self,
        state: &RobotState,
        plan: &mut Plan,
    ) -> Result<TickReport, MpcError> {
        self.tick_with(state, plan, None)
    }

    /// [`Mpc::tick_until`] without a deadline but with the search stopped after `max_nodes`
    /// nodes: with one solver thread the search is deterministic, so a solve the deadline cut
    /// short after `n` nodes (a feasible, uncertified plan) is reproduced by the limit `n`, with
    /// the same incumbent and the same tree left for the next tick (unless the deadline
    /// interrupted a node's QP half-way). `controller replay` answers a recorded uncertified
    /// plan with it.
    pub fn tick_node_limited(
        &mut self,
        state: &RobotState,
        plan: &mut Plan,
        max_nodes: u32,
    ) -> Result<TickReport, MpcError> {
        let settings = *self.solver.settings();
        let limited = settings.max_nodes(max_nodes.max(1));
        // Same thread count, valid settings: cannot fail.
        let _ = self.solver.set_settings(limited);
        let r = self.tick_with(state, plan, Some(None));
        let _ = self.solver.set_settings(settings);
        r
    }

    /// [`Mpc::tick_until`] with `solve = Some(deadline)`; `None` skips the solve
    /// ([`Mpc::tick_failed`]).
    fn tick_with(
        &mut self,
        state: &RobotState,
        plan: &mut Plan,
        solve: Option<Option<Instant>>,
    ) -> Result<TickReport, MpcError> {
        let time_jump = self.accept(state)?;
        let mut params = self.observe(state);
        params.pos_ref = self.advance_pos_ref(state, params.vel_ref);
        self.last_accepted = Some(*state);
        let origin = [
            0.5 * (params.a0[0] + params.b0[0]),
            0.5 * (params.a0[1] + params.b0[1]),
        ];
        let local = to_local(&params, origin);
        self.update_problem(&local)?;
        let tick = self.ticks;
        self.ticks += 1;

        self.fill_stay(&local);
        // The binary grid moves with the tick: with slots of `ratio` ticks the old solution lines
        // up with the new grid only every `ratio` ticks (otherwise no shifted candidate).
        let ratio = self.model.layout().ratio;
        let elapsed = (tick - self.solution_tick) as usize;
        let shifted = self.warm_start && self.have_solution && elapsed.is_multiple_of(ratio);
        if shifted {
            self.fill_shifted(elapsed / ratio);
        }
        // The previous tick's tree lines up when the last solution is one tick old.
        let reused = self.reuse_tree && shifted && elapsed == 1 && self.solver.shift_tree();
        // The candidates: the last solution shifted (when it lines up), then "stay".
        let both: [&[f64]; 2] = [&self.shifted, &self.stay];
        let candidates = if shifted { &both[..] } else { &both[1..] };
        if self.dump_dir.is_some() {
            self.dump(tick, state.t, candidates, reused)?;
        }
        // Ticks every, every + 1, …, every + burst − 1, then 2·every, … (ticks count from 1).
        if self.debug_delay_every > 0
            && self.ticks >= self.debug_delay_every
            && self.ticks % self.debug_delay_every < self.debug_delay_burst
        {
            std::thread::sleep(self.debug_delay);
        }
        let solve_start_ns = shared_types::monotonic_ns();
        let (report, deadline_missed) = match solve {
            Some(deadline) => {
                let report = self.solver.solve(candidates, deadline);
                let missed = report.status != Status::Optimal
                    && deadline.is_some_and(|d| Instant::now() >= d);
                (report, missed)
            }
            None => {
                // The solve a deadline cut short: started with the deadline already expired, so
                // that it stops where such a solve stops, leaves the solver's state as it does,
                // and its outcome is not used.
                let _ = self.solver.solve(candidates, Some(Instant::now()));
                (miqp::Report::not_run(), true)
            }
        };
        let solve_end_ns = shared_types::monotonic_ns();
        let ok = matches!(report.status, Status::Optimal | Status::Feasible);
        let mut warm_start_dropped = false;
        let status = if ok {
            self.solution.copy_from_slice(self.solver.solution());
            self.have_solution = true;
            self.solution_tick = tick;
            self.failed_in_a_row = 0;
            self.decode(state, &local, origin, plan);
            if report.status == Status::Optimal {
                PlanStatus::Optimal
            } else {
                PlanStatus::Feasible
            }
        } else {
            self.failed_in_a_row += 1;
            if self.failed_in_a_row >= self.reset_warm_start_after && self.have_solution {
                self.have_solution = false;
                warm_start_dropped = true;
            }
            self.last_valid.fallback_into(state, self.ticks, plan);
            PlanStatus::Fallback
        };
        plan.status = status;
        plan.timing.solve_start_ns = solve_start_ns;
        plan.timing.solve_end_ns = solve_end_ns;
        plan.solve_time_us = report.solve_time.as_micros() as u64;
        plan.gap = report.gap;
        plan.objective = report.objective;
        plan.nodes = report.nodes;
        plan.qp_solves = report.qp_solves;
        plan.clarabel_solves = report.clarabel_solves;
        plan.terminal_slack = if ok && self.model.layout().terminal {
            let [sx, sy] = self.model.terminal_slack(&self.solution);
            sx.max(sy).max(0.0)
        } else {
            f64::NAN
        };
        if ok {
            // A fallback keeps the reference of the plan it re-samples.
            plan.vel_ref = local.vel_ref;
            self.last_valid.store(plan);
        }
        Ok(TickReport {
            status,
            solver_status: report.status,
            solve_time: report.solve_time,
            nodes: report.nodes,
            qp_solves: report.qp_solves,
            clarabel_solves: report.clarabel_solves,
            gap: report.gap,
            deadline_missed,
            warm_start_dropped,
            terminal_slack: plan.terminal_slack,
            velocity_clamped: local.vel_ref != state.vel_ref,
            time_jump,
        })
    }

    /// Checks `state` ([`check::check`]); a time more than `runtime.max_time_jump_s` after the
    /// last accepted state starts afresh ([`Mpc::reset`]). Returns whether it did.
    fn accept(&mut self, state: &RobotState) -> Result<bool, MpcError> {
        check::check(state, &self.limits, self.last_accepted.map(|s| s.t))
            .map_err(MpcError::BadState)?;
        let time_jump = self
            .last_accepted
            .is_some_and(|last| state.t - last.t > self.max_time_jump);
        if time_jump {
            self.reset();
        }
        Ok(time_jump)
    }

    /// The model's numbers for `local`, then the solver's (row and variable bounds, cost, floor).
    fn update_problem(&mut self, local: &TickParams) -> Result<(), MpcError> {
        self.model.update(local);
        self.last_params = Some(*local);
        let (lo, hi) = self.model.row_bounds();
        self.solver
            .update_row_bounds(lo, hi)
            .map_err(MpcError::Update)?;
        let (vlo, vhi) = self.model.var_bounds();
        self.solver
            .update_var_bounds(vlo, vhi)
            .map_err(MpcError::Update)?;
        let (q, r) = self.model.cost();
        self.solver.update_q(q).map_err(MpcError::Update)?;
        self.solver.update_r(r).map_err(MpcError::Update)?;
        self.solver
            .update_objective_floor(self.model.objective_floor())
            .map_err(MpcError::Update)?;
        Ok(())
    }

    /// Writes this tick's MIQP with the candidates its solve is given (`--dump-miqp`) as the
    /// file's `warm_start`, and the tick shift when the search starts from the previous tree.
    fn dump(&self, tick: u64, t: f64, candidates: &[&[f64]], reused: bool) -> Result<(), MpcError> {
        let Some(dir) = &self.dump_dir else {
            return Ok(());
        };
        let instance = miqp::instance::Instance {
            name: format!("tick {tick} t={t:.3}"),
            problem: self.model.problem(),
            optimum: None,
            warm_start: candidates.iter().map(|c| c.to_vec()).collect(),
            objective_floor: Some(self.model.objective_floor()).filter(|c| c.is_finite()),
            difference_boxes: self.model.difference_boxes(),
            branch_last: self.model.branch_last(),
            shift: self.tick_shift.clone().filter(|_| reused),
        };
        instance
            .save(dir.join(format!("tick_{tick:05}.json")))
            .map_err(|e| MpcError::Dump(e.to_string()))
    }

    /// Records the contact state of a checked sample and derives the tick parameters (world
    /// frame).
    fn observe(&mut self, s: &RobotState) -> TickParams {
        let l = s.feet[Foot::Left as usize];
        let r = s.feet[Foot::Right as usize];
        let (lc, rc) = (l.in_contact != 0, r.in_contact != 0);
        let sample = match (lc, rc) {
            (true, true) => ContactSample {
                t: s.t,
                a: [l.pos[0].max(r.pos[0]), l.pos[1].max(r.pos[1])],
                b: [l.pos[0].min(r.pos[0]), l.pos[1].min(r.pos[1])],
                double_support: true,
            },
            (true, false) => ContactSample {
                t: s.t,
                a: l.pos,
                b: l.pos,
                double_support: false,
            },
            // (false, false) is rejected by the check.
            (false, _) => ContactSample {
                t: s.t,
                a: r.pos,
                b: r.pos,
                double_support: false,
            },
        };
        if !sample.double_support {
            // The foot in the air is the last one that lifted off.
            self.last_swing_left = Some(!lc);
        }
        self.history.push(sample);

        // Walk back through the history for the start of the current phase.
        let mut phase_steps = u32::MAX;
        let mut last_event = [false; 4];
        let mut swing_origin_sum = [0.0; 2];
        let mut newer = sample;
        for older in self.history.newest_first().skip(1) {
            if changed(&older, &newer) {
                // Counted in control periods of the robot clock, not in samples received: a
                // realtime controller may skip samples.
                phase_steps = ((s.t - newer.t) / self.period).round().max(0.0) as u32;
                last_event = [
                    (older.a[0] - newer.a[0]).abs() > SAME_POS,
                    (older.a[1] - newer.a[1]).abs() > SAME_POS,
                    (older.b[0] - newer.b[0]).abs() > SAME_POS,
                    (older.b[1] - newer.b[1]).abs() > SAME_POS,
                ];
                if older.double_support && !newer.double_support {
                    swing_origin_sum = [older.a[0] + older.b[0], older.a[1] + older.b[1]];
                } else if !newer.double_support {
                    // Single support that did not start with a lift-off we saw (skipped samples,
                    // the stance foot moved): its lift-off time and origin are unknown.
                    phase_steps = u32::MAX;
                }
                break;
            }
            newer = older;
        }
        let delta = !sample.double_support || (l.pos[0] - r.pos[0]) * (l.pos[1] - r.pos[1]) >= 0.0;
        let acc = |i: usize| self.omega2 * (s.com_pos[i] - s.cop[i]);
        TickParams {
            com: [
                [s.com_pos[0], s.com_vel[0], acc(0)],
                [s.com_pos[1], s.com_vel[1], acc(1)],
            ],
            a0: sample.a,
            b0: sample.b,
            double_support: sample.double_support,
            delta,
            vel_ref: [0, 1]
                .map(|i| s.vel_ref[i].clamp(-self.max_velocity[i], self.max_velocity[i])),
            pos_ref: s.com_pos,
            phase_steps,
            last_event,
            swing_origin_sum,
            last_swing_left: self.last_swing_left,
        }
    }

    /// The position reference at `state` (world frame): the last one moved by the last velocity
    /// reference over the time since, then held within `lead` of the CoM per axis. Standing
    /// (a zero velocity reference) it is the CoM itself: a robot pushed while standing stops
    /// where its steps took it, instead of being pulled back to where it stood.
    /// `vel_ref` is the state's clamped velocity reference.
    fn advance_pos_ref(&mut self, state: &RobotState, vel_ref: [f64; 2]) -> [f64; 2] {
        let v = std::mem::replace(&mut self.last_vel_ref, vel_ref);
        let mut r = match (self.pos_ref, &self.last_accepted) {
            _ if vel_ref == [0.0; 2] => state.com_pos,
            (Some(r), Some(last)) => {
                let dt = state.t - last.t;
                [r[0] + v[0] * dt, r[1] + v[1] * dt]
            }
            _ => state.com_pos,
        };
        for (i, ri) in r.iter_mut().enumerate() {
            let c = state.com_pos[i];
            *ri = ri.clamp(c - self.lead[i], c + self.lead[i]);
        }
        self.pos_ref = Some(r);
        r
    }

    /// Candidate: keep the current contact over the whole preview.
    fn fill_stay(&mut self, p: &TickParams) {
        let lay = *self.model.layout();
        self.stay.iter_mut().for_each(|v| *v = 0.0);
        for s in 0..lay.slots {
            self.stay[lay.bin(s, Bin::Gamma)] = f64::from(u8::from(p.double_support));
            self.stay[lay.bin(s, Bin::Delta)] = f64::from(u8::from(p.delta));
        }
    }

    /// Candidate: the last solution shifted by `by` slots (one per tick since it was found; the
    /// last slot's contact is kept to the end of the preview, without events).
    fn fill_shifted(&mut self, by: usize) {
        let lay = *self.model.layout();
        self.shifted.copy_from_slice(&self.solution);
        for s in 0..lay.slots {
            for b in Bin::ALL {
                let v = if s + by < lay.slots {
                    self.solution[lay.bin(s + by, b)]
                } else if matches!(b, Bin::Gamma | Bin::Delta) {
                    self.solution[lay.bin(lay.slots - 1, b)]
                } else {
                    0.0
                };
                self.shifted[lay.bin(s, b)] = v;
            }
        }
    }

    /// Turns the solution into a plan (world frame).
    fn decode(&self, state: &RobotState, p: &TickParams, origin: [f64; 2], plan: &mut Plan) {
        let lay = *self.model.layout();
        let x = &self.solution;
        let t = self.period;
        self.plan_header(state, plan);
        plan.len = (lay.steps + 1) as u32;
        let mut com = p.com;
        let mut feet = state.feet;
        let mut footsteps = 0usize;
        plan.samples[0] = PlanSample {
            com_pos: [com[0][0] + origin[0], com[1][0] + origin[1]],
            com_vel: [com[0][1], com[1][1]],
            com_acc: [com[0][2], com[1][2]],
            jerk: [0.0; 2],
            cop: [
                com[0][0] - com[0][2] / self.omega2 + origin[0],
                com[1][0] - com[1][2] / self.omega2 + origin[1],
            ],
            upper: [p.a0[0] + origin[0], p.a0[1] + origin[1]],
            lower: [p.b0[0] + origin[0], p.b0[1] + origin[1]],
            double_support: u8::from(p.double_support),
            delta: u8::from(p.delta),
            feet,
        };
        let mut prev_ds = p.double_support;
        let omega = self.omega2.sqrt();
        let (ch, sh) = ((omega * t).cosh(), (omega * t).sinh());
        for j in 1..=lay.steps {
            let s = lay.slot_of(j);
            let mut jerk = [0.0; 2];
            let mut cop = [0.0; 2];
            for axis in 0..2 {
                let u = x[lay.u(j, axis)];
                let [h, v, a] = com[axis];
                if self.cop_input {
                    // The pendulum with the CoP u held over the period.
                    let (h1, v1) = (
                        u + (h - u) * ch + v / omega * sh,
                        (h - u) * omega * sh + v * ch,
                    );
                    com[axis] = [h1, v1, self.omega2 * (h1 - u)];
                    cop[axis] = u;
                } else {
                    jerk[axis] = u;
                    com[axis] = [
                        h + v * t + a * t * t / 2.0 + u * t * t * t / 6.0,
                        v + a * t + u * t * t / 2.0,
                        a + u * t,
                    ];
                    cop[axis] = com[axis][0] - com[axis][2] / self.omega2;
                }
            }
            let a = [x[lay.a(s, 0)] + origin[0], x[lay.a(s, 1)] + origin[1]];
            let b = [x[lay.b(s, 0)] + origin[0], x[lay.b(s, 1)] + origin[1]];
            let ds = x[lay.bin(s, Bin::Gamma)] > 0.5;
            let delta = x[lay.bin(s, Bin::Delta)] > 0.5;
            if j == lay.slot_start(s) && ds != prev_ds {
                if !ds {
                    // Lift-off: the foot standing on a (= b) stays.
                    let stance = nearest_foot(&feet, a);
                    feet[stance as usize].pos = a;
                    feet[stance.other() as usize].in_contact = 0;
                } else {
                    // Touchdown: the foot in the air lands on the corner of the box that is not
                    // the stance foot.
                    let swing = if feet[Foot::Left as usize].in_contact == 0 {
                        Foot::Left
                    } else {
                        Foot::Right
                    };
                    let stance = feet[swing.other() as usize].pos;
                    let (c1, c2) = if delta {
                        (a, b)
                    } else {
                        ([a[0], b[1]], [b[0], a[1]])
                    };
                    let land = if dist2(c1, stance) >= dist2(c2, stance) {
                        c1
                    } else {
                        c2
                    };
                    feet[swing as usize] = FootState {
                        pos: land,
                        in_contact: 1,
                    };
                    if footsteps < MAX_FOOTSTEPS {
                        plan.footsteps[footsteps] = Footstep {
                            t: state.t + j as f64 * t,
                            foot: swing,
                            pos: land,
                        };
                        footsteps += 1;
                    }
                }
                prev_ds = ds;
            }
            plan.samples[j] = PlanSample {
                com_pos: [com[0][0] + origin[0], com[1][0] + origin[1]],
                com_vel: [com[0][1], com[1][1]],
                com_acc: [com[0][2], com[1][2]],
                jerk,
                cop: [cop[0] + origin[0], cop[1] + origin[1]],
                upper: a,
                lower: b,
                double_support: u8::from(ds),
                delta: u8::from(delta),
                feet,
            };
        }
        plan.footstep_count = footsteps as u32;
    }

    fn plan_header(&self, state: &RobotState, plan: &mut Plan) {
        plan.seq = self.ticks;
        plan.session = state.session;
        plan.state_seq = state.seq;
        plan.live_session = state.session;
        plan.timing.state_sent_ns = state.sent_ns;
        plan.t_start = state.t;
        plan.period = self.period;
        plan.com_height = self.com_height;
        plan.input = if self.cop_input {
            PlanInput::Cop
        } else {
            PlanInput::Jerk
        };
    }
}

fn changed(a: &ContactSample, b: &ContactSample) -> bool {
    a.double_support != b.double_support
        || (0..2).any(|i| (a.a[i] - b.a[i]).abs() > SAME_POS || (a.b[i] - b.b[i]).abs() > SAME_POS)
}

fn to_local(p: &TickParams, o: [f64; 2]) -> TickParams {
    let mut l = *p;
    for i in 0..2 {
        l.com[i][0] -= o[i];
        l.pos_ref[i] -= o[i];
        l.a0[i] -= o[i];
        l.b0[i] -= o[i];
        l.swing_origin_sum[i] -= if p.double_support {
            p.swing_origin_sum[i]
        } else {
            2.0 * o[i]
        };
    }
    l
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

fn nearest_foot(feet: &[FootState; 2], p: [f64; 2]) -> Foot {
    if dist2(feet[0].pos, p) <= dist2(feet[1].pos, p) {
        Foot::Left
    } else {
        Foot::Right
    }
}

#[cfg(test)]
mod tests;

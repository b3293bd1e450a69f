//! Allocation-free steady state: 1 000 in-process MPC ticks of a standing robot with small CoM
//! velocity changes, counted by the controller's own global allocator.
//!
//! Per tick the controller must allocate exactly once per clarabel QP solve (clarabel's timer
//! `HashMap`, docs/design.md), on whichever thread of the search solved it: our own code, the
//! dense node solver and the hand-over to the helper thread included, allocates nothing. With
//! the pool switched on, none of those allocations may reach the system allocator, and the pool
//! must not grow (no leak).
//!
//! Everything runs in one test function: the steady-state switch is process-wide. The shipped
//! configuration searches on two threads, so its phase counts the whole process's allocations
//! (it comes first and is short: the test harness allocates for its "running for over 60
//! seconds" message); the 1 000-tick phase runs on one thread and counts that thread's, with
//! every tick recorded as `controller run --mcap` does (the copy into the ring is in the
//! count; the MCAP writer thread allocates from the system, never from the pool).

use controller::alloc::{self, CountingAllocator};
use controller::config::RobotConfig;
use controller::mcap_log::{ControllerLog, Outcome};
use controller::mpc::Mpc;
use miqp::NodeSolver;
use shared_types::{FootState, Plan, PlanStatus, RobotState};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

fn standing(k: u64, robot: &RobotConfig, period: f64) -> RobotState {
    let w = robot.nominal_foot_width_m / 2.0;
    let phase = k as f64 * 0.37;
    RobotState {
        session: 1,
        seq: k,
        sent_ns: 0,
        t: k as f64 * period,
        com_pos: [0.002 * phase.sin(), 0.001 * phase.cos()],
        com_vel: [0.02 * (0.5 * phase).sin(), 0.01 * (0.7 * phase).cos()],
        cop: [0.001 * phase.cos(), 0.0],
        com_height: robot.com_height_m,
        feet: [
            FootState {
                pos: [0.0, w],
                in_contact: 1,
            },
            FootState {
                pos: [0.0, -w],
                in_contact: 1,
            },
        ],
        vel_ref: [0.0, 0.0],
    }
}

struct Phase {
    ticks: u64,
    allocations: u64,
    /// clarabel's solves (one allocation each).
    qp_solves: u64,
    /// Every QP solve, the dense node solver's included.
    all_qp: u64,
    max_per_tick: u64,
    system: u64,
    steady_system: u64,
    /// Every allocation of the thread during the phase (ticks and the loop around them).
    all: u64,
    /// A warm-up tick that allocated more than its QP solves: (tick, allocations, solves).
    first_extra: Option<(u64, u64, u32)>,
}

/// The allocations counted: the whole process's, or the calling thread's.
fn allocations(process_wide: bool) -> (u64, u64, u64) {
    if process_wide {
        let c = alloc::counts();
        (
            c.allocations,
            c.system_allocations,
            c.steady_system_allocations,
        )
    } else {
        let c = alloc::thread_counts();
        (
            c.allocations,
            c.system_allocations,
            c.steady_system_allocations,
        )
    }
}

/// Runs `n` ticks from state `from` (of `robot`, every `period`); `strict`: assert allocations == clarabel solves on every
/// tick (counted process-wide or on this thread).
fn run_ticks(
    mpc: &mut Mpc,
    (robot, period): (&RobotConfig, f64),
    from: u64,
    n: u64,
    strict: bool,
    process_wide: bool,
    mut mcap: Option<&mut ControllerLog>,
) -> Phase {
    let mut plan = Box::new(Plan::default());
    let mut p = Phase {
        ticks: n,
        allocations: 0,
        qp_solves: 0,
        all_qp: 0,
        max_per_tick: 0,
        system: 0,
        steady_system: 0,
        all: 0,
        first_extra: None,
    };
    let start = allocations(process_wide);
    for k in from..from + n {
        let state = standing(k, robot, period);
        let before = allocations(process_wide).0;
        let report = mpc.tick(&state, &mut plan).expect("tick");
        if let Some(log) = mcap.as_deref_mut() {
            // What the control loop records per tick (runtime.rs).
            log.plan(&plan);
            log.commit(|r| {
                r.log_ns = k;
                r.state = state;
                r.has_state = true;
                r.outcome = Some(Outcome::Ticked);
                r.report = Some(report);
            });
        }
        let made = allocations(process_wide).0 - before;
        assert_ne!(report.status, PlanStatus::Fallback, "tick {k}");
        if !strict && made != report.clarabel_solves as u64 && p.first_extra.is_none() {
            // Printed after the loop: printing allocates (the harness captures the output).
            p.first_extra = Some((k, made, report.clarabel_solves));
        }
        assert!(
            !strict || made == report.clarabel_solves as u64,
            "tick {k}: {made} allocations for {} clarabel solves (our own code allocated)",
            report.clarabel_solves
        );
        p.allocations += made;
        p.qp_solves += report.clarabel_solves as u64;
        p.all_qp += report.qp_solves as u64;
        p.max_per_tick = p.max_per_tick.max(made);
    }
    let end = allocations(process_wide);
    p.system = end.1 - start.1;
    p.all = end.0 - start.0;
    if let Some((k, made, qp)) = p.first_extra {
        println!("warm-up tick {k}: {made} allocations, {qp} QP solves");
    }
    p.steady_system = end.2 - start.2;
    p
}

/// The recorder of `controller run --mcap` (its writer thread starts here, at start-up).
fn open_recorder(robot: &RobotConfig, path: &std::path::Path) -> ControllerLog {
    let (r, c) = (test_support::robot_file(), test_support::controller_file());
    ControllerLog::open(path, robot, &r, &c, &[]).unwrap()
}

/// The recorder's 1 000 ticks: all handed over (or counted as dropped), and its writer thread,
/// which encoded and wrote while the ticks ran, allocated from the system only (none of its
/// requests came from the pool) without counting as steady-state system allocations.
fn check_recorder(
    mcap: ControllerLog,
    path: &std::path::Path,
    from: &alloc::Counts,
    to: &alloc::Counts,
) {
    let recorded = mcap.finish();
    let _ = std::fs::remove_file(path);
    assert_eq!(recorded.error, None);
    assert_eq!(recorded.records + recorded.dropped, 1000, "{recorded:?}");
    assert!(recorded.records > 0, "{recorded:?}");
    assert!(recorded.writer_allocations > 0, "{recorded:?}");
    assert_eq!(recorded.writer_pool_allocations, 0, "{recorded:?}");
    assert_eq!(to.steady_system_allocations, from.steady_system_allocations);
    println!(
        "recorded: {} records, {} dropped; the writer made {} allocations, all from the system",
        recorded.records, recorded.dropped, recorded.writer_allocations
    );
}

#[test]
fn steady_state_ticks_allocate_once_per_clarabel_solve_and_never_reach_the_system() {
    let (robot, mut cfg) = test_support::configs();
    // No deadline: every tick solves to optimality, so the count is deterministic.
    cfg.solver.deadline_ms = 0.0;
    let period = cfg.horizon.period_s;
    // The shipped 1.0 s horizon and node solver (the dense dual active set: no allocation at
    // all) for 100 steady-state ticks, and a 0.6 s horizon with every node solved by clarabel
    // (one allocation per solve, served by the pool) for the 1 000-tick run, which keeps the
    // test short; what allocates does not depend on the horizon.
    let mut shipped = Mpc::new(&robot, &cfg).unwrap();
    assert!(
        cfg.solver.threads > 1,
        "the shipped config searches on helper threads too"
    );
    let mut short_cfg = cfg;
    short_cfg.horizon.steps = 6;
    short_cfg.solver.node_solver = NodeSolver::Clarabel;
    short_cfg.solver.threads = 1;
    let mut short = Mpc::new(&robot, &short_cfg).unwrap();
    let pool = alloc::reserve_pool(8 << 20).unwrap();
    let mcap_path = std::env::temp_dir().join(format!("allocations-{}.mcap", std::process::id()));
    let mut mcap = open_recorder(&robot, &mcap_path);

    // Start-up and the first ticks: the system allocator.
    let warm = run_ticks(&mut shipped, (&robot, period), 0, 20, false, true, None);
    assert_eq!(
        warm.system, warm.all,
        "without the pool every allocation goes to the system"
    );
    run_ticks(&mut short, (&robot, period), 0, 20, false, false, None);

    // Steady state: the pool.
    alloc::enter_steady_state();
    let full = run_ticks(&mut shipped, (&robot, period), 20, 100, true, true, None);
    // A new session (the robot side restarted): the controller forgets the old one and starts
    // again from t = 0 without allocating beyond clarabel's.
    shipped.reset();
    let restarted = run_ticks(&mut shipped, (&robot, period), 0, 20, true, true, None);
    let recorded_from = alloc::counts();
    let first = run_ticks(
        &mut short,
        (&robot, period),
        20,
        100,
        true,
        false,
        Some(&mut mcap),
    );
    let in_use_mid = alloc::counts().pool_blocks_in_use;
    let rest = run_ticks(
        &mut short,
        (&robot, period),
        120,
        900,
        true,
        false,
        Some(&mut mcap),
    );
    let in_use_end = alloc::counts().pool_blocks_in_use;
    let counts = alloc::counts();
    alloc::leave_steady_state();
    check_recorder(mcap, &mcap_path, &recorded_from, &counts);

    for p in [&full, &restarted, &first, &rest] {
        assert_eq!(
            p.steady_system, 0,
            "a steady-state tick reached the system allocator"
        );
    }
    assert_eq!(
        in_use_mid, in_use_end,
        "pool blocks in use grew from {in_use_mid} to {in_use_end} over 900 ticks"
    );
    let ticks = first.ticks + rest.ticks;
    let allocations = first.allocations + rest.allocations;
    let qp = first.qp_solves + rest.qp_solves;
    assert_eq!(allocations, qp);
    assert!(
        qp >= ticks,
        "the clarabel path ran ({qp} solves in {ticks} ticks)"
    );
    assert!(full.all_qp >= full.ticks, "the shipped path solved QPs");
    let per = |p: &Phase| p.allocations as f64 / p.ticks as f64;
    println!(
        "without pool (1.0 s horizon): {} ticks, {} allocations ({:.2}/tick, max {}), all {} \
         from the system",
        warm.ticks,
        warm.allocations,
        per(&warm),
        warm.max_per_tick,
        warm.system
    );
    println!(
        "with pool ({} KiB), 1.0 s horizon: {} ticks, {} QP solves, {} allocations = {} clarabel \
         solves ({:.2}/tick, max {}), system {}",
        pool.bytes / 1024,
        full.ticks,
        full.all_qp,
        full.allocations,
        full.qp_solves,
        per(&full),
        full.max_per_tick,
        full.steady_system
    );
    println!(
        "with pool, 0.6 s horizon, clarabel nodes: {ticks} ticks, {allocations} allocations = {qp} \
         clarabel solves \
         ({:.2}/tick, max {}), ours 0, system {}; process-wide in steady state: {} system \
         allocations, {} system frees, {} pool allocations",
        allocations as f64 / ticks as f64,
        first.max_per_tick.max(rest.max_per_tick),
        first.steady_system + rest.steady_system,
        counts.steady_system_allocations,
        counts.steady_system_frees,
        counts.pool_allocations
    );
}

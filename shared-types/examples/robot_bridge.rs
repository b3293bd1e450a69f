//! What a bridge between a real robot and `controller run` does, with nothing but shared-types.
//!
//! Run the controller, then this bridge with the same prefix:
//!
//! ```text
//! target/release/controller run --ipc-prefix demo_
//! cargo run --release -p shared-types --example robot_bridge -- demo_ [TICKS]
//! ```
//!
//! Each control period the bridge publishes a [`RobotState`], notifies `STATE_EVENT`, waits
//! (bounded) for the [`Plan`] answering that state and reads it. A real robot would measure its
//! state and hand the plan to its low-level controller; this one stands in for both by assuming
//! perfect tracking: its next state is the plan's sample one period ahead. The starting pose is
//! the iCub of `config/robots/icub.toml` (the controller's default robot). Ctrl-C ends it.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use shared_types::protocol::{
    create_node, new_session_id, remove_domain_if_empty, Endpoint, RobotPorts,
};
use shared_types::{monotonic_ns, FootState, Plan, PlanStatus, RobotState};

/// How long to wait for the answer to one state before giving up on it.
const PLAN_TIMEOUT: Duration = Duration::from_millis(500);

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let endpoint = match args.next() {
        Some(prefix) => Endpoint::with_prefix(prefix),
        None => Endpoint::default(),
    };
    let ticks: u64 = args.next().map_or(Ok(u64::MAX), |s| s.parse())?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))?;

    // Set-up (allocates): the node, the five services and the robot side's ports.
    let (node, _) = create_node(&endpoint, "robot_bridge")?;
    let ports = RobotPorts::open(&node, &endpoint)?;

    // One session number per run: the controller starts afresh for a new one, and refuses it
    // while another robot side's session is live.
    let mut state = RobotState {
        session: new_session_id(),
        com_height: 0.53,
        feet: [
            FootState::planted([0.0, 0.08]),
            FootState::planted([0.0, -0.08]),
        ],
        vel_ref: [0.1, 0.0],
        ..RobotState::default()
    };
    let mut plan = Plan::default();
    let mut answered = 0u64;
    while !stop.load(Ordering::Relaxed) && state.seq < ticks {
        let period_start = Instant::now();
        // 1. Publish the state and tell the controller it is there.
        state.sent_ns = monotonic_ns();
        ports.state_publisher.send_copy(state)?;
        ports.state_notifier.notify()?;
        // 2. Wait for the plan that answers it (older answers and other sessions' are skipped;
        //    a refusal ends the bridge).
        let got = loop {
            if let Some(sample) = ports.plan_subscriber.receive()? {
                if sample.session != state.session {
                    continue;
                }
                if sample.status == PlanStatus::Refused {
                    return Err(format!(
                        "the controller serves another robot side (session {:#x})",
                        sample.live_session
                    )
                    .into());
                }
                if sample.state_seq == state.seq {
                    plan = *sample;
                    break true;
                }
                continue;
            }
            let waited = period_start.elapsed();
            if waited >= PLAN_TIMEOUT || stop.load(Ordering::Relaxed) {
                break false;
            }
            ports.plan_listener.timed_wait(
                |_| {},
                (PLAN_TIMEOUT - waited).min(Duration::from_millis(20)),
            )?;
        };
        if !got {
            eprintln!("state {}: no plan within {PLAN_TIMEOUT:?}", state.seq);
            continue;
        }
        answered += 1;
        // 3. Read it: status, solve time, the next touchdown.
        let next = plan.footsteps().first();
        println!(
            "state {:3} t {:5.2} s: plan {:3} {:8} {:6} us, CoM x {:+.3} m, next step {}",
            state.seq,
            state.t,
            plan.seq,
            plan.status.name(),
            plan.solve_time_us,
            state.com_pos[0],
            next.map_or("none".into(), |f| format!(
                "{} at t {:.2} s, x {:+.3} m",
                f.foot.name(),
                f.t,
                f.pos[0]
            ))
        );
        // 4. "Execute" it: the next state is the plan's sample one period ahead.
        if let Some(s) = plan.samples().get(1) {
            state.com_pos = s.com_pos;
            state.com_vel = s.com_vel;
            state.cop = s.cop;
            state.feet = s.feet;
        }
        state.t += plan.period;
        state.seq += 1;
        // A real robot runs at its control period: sleep out the rest of it.
        let period = Duration::from_secs_f64(plan.period);
        std::thread::sleep(period.saturating_sub(period_start.elapsed()));
    }
    let mut telemetry = None;
    while let Some(t) = ports.telemetry_subscriber.receive()? {
        telemetry = Some(*t);
    }
    if let Some(t) = telemetry {
        println!("controller: {} ticks, {} fallbacks", t.ticks, t.fallbacks);
    }
    println!("{answered} of {} states answered", state.seq);
    // Clean-up: ports before the node; the prefix's last file goes with its last node.
    drop(ports);
    drop(node);
    remove_domain_if_empty(&endpoint)?;
    Ok(())
}

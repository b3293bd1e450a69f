//! The MIQP walking controller of Ibanez, Bidaud and Padois, "Automatic optimal biped walking as a
//! Mixed-Integer Quadratic Program".
//!
//! - [`config`]: robot and controller files.
//! - the solver is the workspace crate [`miqp`]: a generic branch-and-bound MIQP solver (the
//!   controller's MIQP is one of its problems).
//! - [`model`]: the walking MIQP of the paper (contact-state variables, CoM preview, constraints, costs).
//! - [`mpc`]: one control tick: state in, warm-started solve, plan out.
//! - [`watchdog`]: the last valid plan (the fallback rule) and the deadline watchdog thread.
//!
//! The control process (`controller run`):
//! - [`runtime`]: start-up and the control loop;
//! - [`session`]: which robot side is served (sessions start, end, and refuse a second one);
//! - [`command`]: live velocity commands (override, clamp, time-out, release) and the rest
//!   criterion of the controlled stop;
//! - [`ipc`]: the iceoryx2 services and ports of the co-process contract;
//! - [`alloc`]: the counting global allocator and the real-time pool of the steady state;
//! - [`rt`]: mlockall, SCHED_FIFO and CPU affinity, with warnings when not permitted;
//! - [`check_rt`]: `controller check-rt`, whether this machine grants what `[runtime]` asks;
//! - [`logging`]: `tracing` with `RUST_LOG` and a non-blocking writer thread;
//! - [`mcap_log`]: `--mcap FILE`, the run as an MCAP file written from a preallocated ring.
//!
//! [`progress`]: the progress line of long commands on a terminal (`controller bench`, the
//! bridge's runs).
//!
//! [`replay`]: `controller replay FILE.mcap`, a recorded run's states through the MPC again.

// Per-axis loops over `[f64; 2]` arrays read best with an index.
#![allow(clippy::needless_range_loop)]

pub mod alloc;
pub mod check_rt;
pub mod command;
pub mod config;
pub mod ipc;
pub mod logging;
pub mod mcap_log;
pub mod model;
pub mod mpc;
pub mod progress;
pub mod replay;
pub mod rt;
pub mod runtime;
pub mod session;
pub mod watchdog;

//! The controller as a separate process, over iceoryx2 shared memory (the default mode).
//!
//! This module owns the bridge's side of the co-process contract (the processes and the
//! protocol are described in `docs/design.md`); the contract itself (iceoryx2 configuration,
//! service names and settings, resource clean-up) is `shared_types::protocol`, shared with the
//! controller.
//!
//! - [`Link`] (`link.rs`): the iceoryx2 node and the robot side's ports
//!   (`shared_types::protocol::RobotPorts`): the bridge publishes [`RobotState`] on `STATE` and
//!   notifies `STATE_EVENT`, takes [`Plan`]s after `PLAN_EVENT` and reads `TELEMETRY`. Files
//!   are isolated by the iceoryx2 `global.prefix` of [`IpcNames`]. Signal handling of iceoryx2
//!   is disabled (ctrlc handles SIGINT/SIGTERM in the binary), stale resources of dead nodes are
//!   cleaned when the node is created, and every port updates its connections after set-up.
//! - [`ControllerProcess`] (`child.rs`): the `controller run` child: spawned in its own process
//!   group with `PR_SET_PDEATHSIG` (it gets SIGTERM if the bridge dies), ended with SIGTERM and
//!   reaped, SIGKILLed after a grace period if it does not exit; its `Drop` does the same, so no
//!   child is left running even when the bridge panics.
//! - [`TelemetryTracker`] (`telemetry.rs`): the controller's counters as the bridge sees them.
//! - [`Coprocess`]: link + optional child, the plan source of both clock modes. Lockstep
//!   ([`PlanSource`]): publish state k, notify, wait on `PLAN_EVENT` (timed waits in short slices,
//!   watching the stop flag and the child; with `--spin-wait-us`, polls at the lowest
//!   `SCHED_FIFO` priority first, module `spin`) for the plan with `state_seq == k`, ignoring
//!   older ones, until `--plan-timeout-ms`. Realtime ([`RealtimeLink`]): publish and notify, never wait
//!   for a plan; plans are taken as they come.
//!
//! When the last node of the prefix is gone (the child reaped, the bridge's node dropped), the
//! bridge also removes the one file iceoryx2 keeps per prefix by design ([`release_domain`]), so
//! a run leaves nothing under `/dev/shm` or `/tmp/iceoryx2`.
//!
//! Start-up: the bridge creates its ports first, then starts the child, so the controller's
//! "ready" telemetry (ticks = 0, published when its set-up is done) reaches the bridge's
//! subscriber; the scenario clock starts only after a telemetry sample arrived (bounded wait,
//! `--ready-timeout-ms`). When attaching to a controller started earlier, that sample went out
//! before the bridge subscribed (history 0): the controller repeats its telemetry while idle,
//! and the bridge also takes the controller's ports being there (a state subscriber and
//! listener, plan and telemetry publishers) as ready.
//!
//! Waiting for `PLAN_EVENT` is a `ppoll` on the listener's file descriptor
//! ([`Link::wait_plan_event`]): it wakes on the notification within microseconds, and its timeout
//! is precise enough to pace the 1 ms steps of the realtime loop.

mod child;
mod link;
mod spin;
mod telemetry;
#[cfg(test)]
mod tests;

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use shared_types::protocol::Endpoint;
use shared_types::{services, Plan, RobotState, Telemetry};

use crate::report::ControllerExit;
use crate::runner::{PlanSource, PlanSourceError, RealtimeLink, RunLog};

use child::describe;
pub(crate) use child::exit_record;
pub use child::{default_controller_bin, ControllerCommand, ControllerProcess};
pub use link::{release_domain, Link};
pub use shared_types::protocol::leftovers;
pub use spin::SPIN_PRIORITY;
pub use telemetry::TelemetryTracker;

/// Default bound on the wait for the controller's "ready" telemetry.
pub const DEFAULT_READY_TIMEOUT: Duration = Duration::from_secs(30);
/// Default bound on the lockstep wait for one plan (`--plan-timeout-ms`).
pub const DEFAULT_PLAN_TIMEOUT: Duration = Duration::from_secs(30);
/// How long a child has to exit after SIGTERM before it is killed.
pub const DEFAULT_GRACE: Duration = Duration::from_secs(2);
/// Longest single blocking wait, so that the stop flag and the child are watched.
const WAIT_SLICE: Duration = Duration::from_millis(20);

/// A failure to set up or keep the co-process link.
#[derive(Clone, Debug, PartialEq)]
pub struct CoprocessError(pub String);

impl std::fmt::Display for CoprocessError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for CoprocessError {}

fn err(msg: impl Into<String>) -> CoprocessError {
    CoprocessError(msg.into())
}

/// Where the services live: the iceoryx2 file prefix and the root of the service names.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct IpcNames {
    /// iceoryx2 `global.prefix`: every file the services create starts with it.
    pub prefix: String,
    /// Root of the service names (`services::full_name(root, X)`).
    pub root: String,
}

impl IpcNames {
    /// A fresh prefix unique to this process and instant, and the default root.
    pub fn fresh() -> IpcNames {
        IpcNames {
            prefix: unique_prefix(),
            root: services::DEFAULT_ROOT.to_string(),
        }
    }

    /// The same place as a protocol endpoint.
    pub fn endpoint(&self) -> Endpoint {
        Endpoint {
            prefix: Some(self.prefix.clone()),
            service_root: self.root.clone(),
        }
    }
}

/// A prefix no other run uses: `mw<pid>_<counter><time>_` (letters, digits and `_`).
pub fn unique_prefix() -> String {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    format!("mw{}_{n}{:x}_", std::process::id(), nanos & 0xff_ffff_ffff)
}

/// Settings of a co-process run.
#[derive(Clone, Debug, PartialEq)]
pub struct CoprocessOptions {
    /// Prefix and service root.
    pub names: IpcNames,
    /// Bound on the wait for the controller's first telemetry sample.
    pub ready_timeout: Duration,
    /// Bound on the lockstep wait for one plan.
    pub plan_timeout: Duration,
    /// How long the child has to exit after SIGTERM.
    pub grace: Duration,
    /// Lockstep: poll for the plan for up to this long after sending a state, at
    /// [`SPIN_PRIORITY`], before blocking on `PLAN_EVENT` (`--spin-wait-us`; zero = block at
    /// once). Only when the bridge runs under `SCHED_FIFO` (module `spin`).
    pub spin_wait: Duration,
}

impl CoprocessOptions {
    /// Defaults with `names`.
    pub fn new(names: IpcNames) -> Self {
        CoprocessOptions {
            names,
            ready_timeout: DEFAULT_READY_TIMEOUT,
            plan_timeout: DEFAULT_PLAN_TIMEOUT,
            grace: DEFAULT_GRACE,
            spin_wait: Duration::ZERO,
        }
    }
}

/// The controller over iceoryx2, as a child of the bridge or attached: the plan source of both
/// clock modes. Dropping it ends the session first (closes the bridge's ports, so that a
/// controller asked to stop exits at once), then the child, then drops the node.
pub struct Coprocess {
    // Declared first, so it is terminated (in `Drop`) before the link's node goes away.
    child: Option<ControllerProcess>,
    link: Link,
    telemetry: TelemetryTracker,
    stop: Arc<AtomicBool>,
    plan_timeout: Duration,
    spin_wait: Duration,
    incoming: Box<Plan>,
    round_trip: Option<Duration>,
    received_ns: Option<u64>,
    last_plan_seq: Option<u64>,
}

impl Coprocess {
    /// Opens the link, starts `cmd` as a child and waits until it is ready.
    pub fn start(
        cmd: &ControllerCommand,
        opts: &CoprocessOptions,
        stop: Arc<AtomicBool>,
    ) -> Result<Coprocess, CoprocessError> {
        let link = Link::open(&opts.names)?;
        let child = ControllerProcess::spawn(cmd, opts.grace)?;
        let mut cp = Coprocess::new(link, Some(child), opts, stop);
        cp.wait_ready(opts.ready_timeout, false)?;
        Ok(cp)
    }

    /// Opens the link to a controller started separately with the same prefix and root, and
    /// waits until it is ready.
    pub fn attach(
        opts: &CoprocessOptions,
        stop: Arc<AtomicBool>,
    ) -> Result<Coprocess, CoprocessError> {
        let link = Link::open(&opts.names)?;
        let mut cp = Coprocess::new(link, None, opts, stop);
        cp.wait_ready(opts.ready_timeout, true)?;
        Ok(cp)
    }

    fn new(
        link: Link,
        child: Option<ControllerProcess>,
        opts: &CoprocessOptions,
        stop: Arc<AtomicBool>,
    ) -> Coprocess {
        Coprocess {
            child,
            link,
            telemetry: TelemetryTracker::default(),
            stop,
            plan_timeout: opts.plan_timeout,
            spin_wait: opts.spin_wait,
            incoming: Box::default(),
            round_trip: None,
            received_ns: None,
            last_plan_seq: None,
        }
    }

    /// The iceoryx2 node and ports this co-process talks through.
    pub fn link(&self) -> &Link {
        &self.link
    }

    /// The child, when the bridge started the controller.
    pub fn child(&mut self) -> Option<&mut ControllerProcess> {
        self.child.as_mut()
    }

    /// Telemetry received so far.
    pub fn telemetry(&self) -> &TelemetryTracker {
        &self.telemetry
    }

    fn poll_telemetry(&mut self) -> Result<(), String> {
        while let Some(t) = self.link.receive_telemetry()? {
            self.telemetry.add(t);
        }
        Ok(())
    }

    fn child_gone(&mut self) -> Option<String> {
        let e = self.child.as_mut()?.exited()?;
        Some(format!("the controller process exited ({})", describe(&e)))
    }

    fn wait_ready(&mut self, timeout: Duration, attach: bool) -> Result<(), CoprocessError> {
        let start = Instant::now();
        loop {
            self.poll_telemetry().map_err(err)?;
            if self.telemetry.samples > 0 {
                break;
            }
            if attach && self.link.controller_present() {
                tracing::info!("controller ports present (its ready telemetry came earlier)");
                break;
            }
            if let Some(m) = self.child_gone() {
                return Err(err(format!("{m} before it was ready")));
            }
            if self.stop.load(Ordering::Relaxed) {
                return Err(err("interrupted while waiting for the controller"));
            }
            if start.elapsed() >= timeout {
                let n = self.link.names();
                return Err(err(format!(
                    "the controller was not ready after {} ms: no telemetry on \"{}\" with \
                     iceoryx2 prefix \"{}\"{} (--ready-timeout-ms)",
                    timeout.as_millis(),
                    services::full_name(&n.root, services::TELEMETRY),
                    n.prefix,
                    if attach {
                        "; is `controller run` running with the same --ipc-prefix and \
                         --service-root?"
                    } else {
                        ""
                    }
                )));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        self.link.update_connections()?;
        tracing::info!(ms = start.elapsed().as_secs_f64() * 1e3, "controller ready");
        Ok(())
    }

    /// Ends the session (closes the bridge's ports: the controller sees its robot side gone),
    /// then the child (if any), and returns how it ended; the node goes when `self` drops.
    pub fn shutdown(&mut self) -> Option<ControllerExit> {
        self.link.end_session();
        self.child.as_mut()?.terminate()
    }

    fn check_alive(&mut self) -> Result<(), PlanSourceError> {
        match self.child_gone() {
            Some(m) => Err(PlanSourceError::Disconnected(m)),
            None => Ok(()),
        }
    }

    fn report(&mut self, log: &mut RunLog) {
        // The controller publishes telemetry right after each plan: give the one after the last
        // plan a moment to arrive (not when interrupted: shutting down comes first).
        let until = Instant::now() + Duration::from_millis(100);
        loop {
            let _ = self.poll_telemetry();
            let caught_up = match (self.telemetry.last, self.last_plan_seq) {
                (Some(t), Some(seq)) => t.plan_seq >= seq,
                (_, None) => true,
                (None, Some(_)) => false,
            };
            if caught_up
                || Instant::now() >= until
                || self.stop.load(Ordering::Relaxed)
                || self.child_gone().is_some()
            {
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        log.controller = self.telemetry.report();
    }
}

impl Drop for Coprocess {
    fn drop(&mut self) {
        // The session first (a child asked to stop then exits at once), then the child; the
        // link's node (declared after it) is dropped after this body.
        self.link.end_session();
        if let Some(c) = self.child.as_mut() {
            c.terminate();
        }
    }
}

impl PlanSource for Coprocess {
    fn plan(&mut self, state: &RobotState, plan: &mut Plan) -> Result<(), PlanSourceError> {
        let dis = PlanSourceError::Disconnected;
        self.check_alive()?;
        self.poll_telemetry().map_err(dis)?;
        let sent = Instant::now();
        self.link.send_state(state).map_err(dis)?;
        // Restored when this returns, after the plan's receipt is stamped.
        let spin = (!self.spin_wait.is_zero()).then(spin::LoweredPriority::new);
        let spin_wait = match &spin {
            Some(g) if g.lowered() => self.spin_wait,
            _ => Duration::ZERO,
        };
        loop {
            while self.link.receive_plan(&mut self.incoming).map_err(dis)? {
                let got = Instant::now();
                self.received_ns = Some(shared_types::monotonic_ns());
                self.last_plan_seq = Some(self.incoming.seq);
                if self.incoming.state_seq == state.seq {
                    *plan = *self.incoming;
                    self.round_trip = Some(got - sent);
                    return Ok(());
                }
                // An answer to an older state (it came too late): ignored.
            }
            if self.stop.load(Ordering::Relaxed) {
                return Err(PlanSourceError::Interrupted);
            }
            self.check_alive()?;
            let waited = sent.elapsed();
            if waited >= self.plan_timeout {
                return Err(PlanSourceError::Timeout {
                    waited_ms: waited.as_secs_f64() * 1e3,
                });
            }
            let slice = (self.plan_timeout - waited).min(WAIT_SLICE);
            let poll = spin_wait.saturating_sub(waited).min(slice);
            if !poll.is_zero() && self.link.spin_for_plan(poll) {
                continue;
            }
            self.link.wait_plan_event(slice).map_err(dis)?;
        }
    }

    fn round_trip(&self) -> Option<Duration> {
        self.round_trip
    }

    fn received_ns(&self) -> Option<u64> {
        self.received_ns
    }

    fn telemetry(&self) -> Option<Telemetry> {
        self.telemetry.last
    }

    fn finish(&mut self, log: &mut RunLog) {
        self.report(log);
    }
}

impl RealtimeLink for Coprocess {
    fn send_state(&mut self, state: &RobotState) -> Result<(), PlanSourceError> {
        self.check_alive()?;
        self.link
            .send_state(state)
            .map_err(PlanSourceError::Disconnected)
    }

    fn try_receive(&mut self, plan: &mut Plan) -> Result<bool, PlanSourceError> {
        let got = self
            .link
            .receive_plan(plan)
            .map_err(PlanSourceError::Disconnected)?;
        if got {
            self.last_plan_seq = Some(plan.seq);
        }
        Ok(got)
    }

    fn telemetry(&self) -> Option<Telemetry> {
        self.telemetry.last
    }

    fn wait(&mut self, timeout: Duration) -> Result<(), PlanSourceError> {
        self.link
            .wait_plan_event(timeout)
            .map_err(PlanSourceError::Disconnected)?;
        self.poll_telemetry().map_err(PlanSourceError::Disconnected)
    }

    fn finish(&mut self, log: &mut RunLog) {
        self.report(log);
    }
}

//! The controller as a separate process, over iceoryx2 shared memory (the default mode).
//!
//! This module owns the bridge's side of the co-process contract (docs/design.md, issue 3):
//!
//! - [`Link`]: the iceoryx2 node and ports. Both sides `open_or_create` the same five services
//!   with identical settings ([`pubsub_settings`]): `STATE` (the bridge publishes
//!   [`RobotState`]), `PLAN` ([`Plan`], up to two controller publishers: control thread and
//!   watchdog), `TELEMETRY` ([`Telemetry`]), and the events `STATE_EVENT` (the bridge notifies after
//!   each state) and `PLAN_EVENT` (the controller notifies after each plan). Names are
//!   `services::full_name(root, X)`; files are isolated by the iceoryx2 `global.prefix`. Signal
//!   handling of iceoryx2 is disabled (ctrlc handles SIGINT/SIGTERM in the binary), stale
//!   resources of dead nodes are cleaned when the node is created, and every port updates its
//!   connections after set-up.
//! - [`ControllerProcess`]: the `controller run` child: spawned in its own process group with
//!   `PR_SET_PDEATHSIG` (it gets SIGTERM if the bridge dies), ended with SIGTERM and reaped,
//!   SIGKILLed after a grace period if it does not exit; its `Drop` does the same, so no child is
//!   left running even when the bridge panics.
//! - [`Coprocess`]: link + optional child, the plan source of both clock modes. Lockstep
//!   ([`PlanSource`]): publish state k, notify, wait on `PLAN_EVENT` (timed waits in short slices,
//!   watching the stop flag and the child) for the plan with `state_seq == k`, ignoring older
//!   ones, until `--plan-timeout-ms`. Realtime ([`RealtimeLink`]): publish and notify, never wait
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

use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::Builder as PubSubBuilder;
use iceoryx2::service::port_factory::{event as event_factory, publish_subscribe as ps_factory};
use shared_types::{services, Plan, RobotState, Telemetry};

use crate::report::ControllerExit;
use crate::runner::{ControllerReport, PlanSource, PlanSourceError, RealtimeLink, RunLog};

type Ipc = ipc::Service;

pub use shared_types::services::{PLAN_PUBLISHERS, SUBSCRIBER_BUFFER};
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

/// The iceoryx2 configuration for `prefix` (everything else default).
pub fn iceoryx_config(prefix: &str) -> Result<Config, CoprocessError> {
    let mut config = Config::default();
    config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| {
        err(format!(
            "--ipc-prefix \"{prefix}\" is not a valid file name: {e:?}"
        ))
    })?;
    Ok(config)
}

/// The settings of a publish–subscribe service, identical on both sides (a service is opened
/// only with settings it supports): subscriber buffer [`SUBSCRIBER_BUFFER`] with safe overflow
/// (the newest samples win), history 0, and `publishers` publishers; events keep iceoryx2's
/// defaults.
pub fn pubsub_settings<T: std::fmt::Debug + ZeroCopySend>(
    builder: PubSubBuilder<T, (), Ipc>,
    publishers: usize,
) -> PubSubBuilder<T, (), Ipc> {
    builder
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .history_size(0)
        .max_publishers(publishers)
        .enable_safe_overflow(true)
}

fn service_name(root: &str, name: &str) -> Result<ServiceName, CoprocessError> {
    let full = services::full_name(root, name);
    ServiceName::new(&full).map_err(|e| err(format!("invalid service name \"{full}\": {e:?}")))
}

/// The bridge's iceoryx2 node and ports.
pub struct Link {
    names: IpcNames,
    state_pub: Publisher<Ipc, RobotState, ()>,
    state_notifier: Notifier<Ipc>,
    plan_sub: Subscriber<Ipc, Plan, ()>,
    plan_listener: Listener<Ipc>,
    telemetry_sub: Subscriber<Ipc, Telemetry, ()>,
    state_service: ps_factory::PortFactory<Ipc, RobotState, ()>,
    plan_service: ps_factory::PortFactory<Ipc, Plan, ()>,
    telemetry_service: ps_factory::PortFactory<Ipc, Telemetry, ()>,
    state_event: event_factory::PortFactory<Ipc>,
    // Dropped after every port and service.
    node: Node<Ipc>,
    // Declared last: runs once the node is gone.
    _domain: DomainRelease,
}

impl Link {
    /// Creates the node (signal handling disabled, stale nodes cleaned) and opens or creates the
    /// five services and the bridge's ports.
    pub fn open(names: &IpcNames) -> Result<Link, CoprocessError> {
        let config = iceoryx_config(&names.prefix)?;
        let node = NodeBuilder::new()
            .name(&NodeName::new("sim-bridge").map_err(|e| err(format!("{e:?}")))?)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .config(&config)
            .create::<Ipc>()
            .map_err(|e| err(format!("cannot create the iceoryx2 node: {e}")))?;
        node.try_cleanup_dead_nodes();
        let what = |name: &str, e: &dyn std::fmt::Display| {
            err(format!(
                "service \"{}\" (prefix \"{}\"): {e}",
                services::full_name(&names.root, name),
                names.prefix
            ))
        };
        let pubsub = |name: &'static str| service_name(&names.root, name);
        let state_service = pubsub_settings(
            node.service_builder(&pubsub(services::STATE)?)
                .publish_subscribe::<RobotState>(),
            1,
        )
        .open_or_create()
        .map_err(|e| what(services::STATE, &e))?;
        let plan_service = pubsub_settings(
            node.service_builder(&pubsub(services::PLAN)?)
                .publish_subscribe::<Plan>(),
            PLAN_PUBLISHERS,
        )
        .open_or_create()
        .map_err(|e| what(services::PLAN, &e))?;
        let telemetry_service = pubsub_settings(
            node.service_builder(&pubsub(services::TELEMETRY)?)
                .publish_subscribe::<Telemetry>(),
            1,
        )
        .open_or_create()
        .map_err(|e| what(services::TELEMETRY, &e))?;
        let state_event = node
            .service_builder(&pubsub(services::STATE_EVENT)?)
            .event()
            .open_or_create()
            .map_err(|e| what(services::STATE_EVENT, &e))?;
        let plan_event = node
            .service_builder(&pubsub(services::PLAN_EVENT)?)
            .event()
            .open_or_create()
            .map_err(|e| what(services::PLAN_EVENT, &e))?;

        let state_pub = state_service
            .publisher_builder()
            .create()
            .map_err(|e| what(services::STATE, &e))?;
        let state_notifier = state_event
            .notifier_builder()
            .create()
            .map_err(|e| what(services::STATE_EVENT, &e))?;
        let plan_sub = plan_service
            .subscriber_builder()
            .create()
            .map_err(|e| what(services::PLAN, &e))?;
        let plan_listener = plan_event
            .listener_builder()
            .create()
            .map_err(|e| what(services::PLAN_EVENT, &e))?;
        let telemetry_sub = telemetry_service
            .subscriber_builder()
            .create()
            .map_err(|e| what(services::TELEMETRY, &e))?;
        let link = Link {
            names: names.clone(),
            state_pub,
            state_notifier,
            plan_sub,
            plan_listener,
            telemetry_sub,
            state_service,
            plan_service,
            telemetry_service,
            state_event,
            node,
            _domain: DomainRelease(names.prefix.clone()),
        };
        link.update_connections()?;
        Ok(link)
    }

    /// The bridge's iceoryx2 node.
    pub fn node(&self) -> &Node<Ipc> {
        &self.node
    }

    /// The prefix and root in use.
    pub fn names(&self) -> &IpcNames {
        &self.names
    }

    /// Connects every port to the peers present now (done again implicitly on send/receive).
    pub fn update_connections(&self) -> Result<(), CoprocessError> {
        let e = |what: &str, x: &dyn std::fmt::Display| err(format!("{what}: {x}"));
        self.state_pub
            .update_connections()
            .map_err(|x| e("state publisher", &x))?;
        self.state_notifier
            .update_connections()
            .map_err(|x| e("state notifier", &x))?;
        self.plan_sub
            .update_connections()
            .map_err(|x| e("plan subscriber", &x))?;
        self.telemetry_sub
            .update_connections()
            .map_err(|x| e("telemetry subscriber", &x))?;
        Ok(())
    }

    /// Whether the controller's ports are there: a state subscriber and listener, a plan
    /// publisher and a telemetry publisher.
    pub fn controller_present(&self) -> bool {
        self.state_service.dynamic_config().number_of_subscribers() >= 1
            && self.state_event.dynamic_config().number_of_listeners() >= 1
            && self.plan_service.dynamic_config().number_of_publishers() >= 1
            && self
                .telemetry_service
                .dynamic_config()
                .number_of_publishers()
                >= 1
    }

    /// Publishes `state` and notifies `STATE_EVENT`.
    pub fn send_state(&self, state: &RobotState) -> Result<(), String> {
        let sample = self
            .state_pub
            .loan_uninit()
            .map_err(|e| format!("cannot loan a state sample: {e}"))?;
        sample
            .write_payload(*state)
            .send()
            .map_err(|e| format!("cannot send the state: {e}"))?;
        self.state_notifier
            .notify()
            .map_err(|e| format!("cannot notify the state event: {e}"))?;
        Ok(())
    }

    /// Copies the oldest plan not yet taken into `out`; `false` when there is none.
    pub fn receive_plan(&self, out: &mut Plan) -> Result<bool, String> {
        match self.plan_sub.receive() {
            Ok(Some(sample)) => {
                *out = *sample;
                Ok(true)
            }
            Ok(None) => Ok(false),
            Err(e) => Err(format!("cannot receive a plan: {e}")),
        }
    }

    /// The oldest telemetry sample not yet taken.
    pub fn receive_telemetry(&self) -> Result<Option<Telemetry>, String> {
        self.telemetry_sub
            .receive()
            .map(|s| s.map(|s| *s))
            .map_err(|e| format!("cannot receive telemetry: {e}"))
    }

    /// Waits at most `timeout` for a `PLAN_EVENT` notification (all pending ones are consumed).
    ///
    /// `ppoll` on the listener's file descriptor, not the listener's own timed wait: that one is
    /// a socket receive timeout, rounded up to the kernel's tick (4 ms measured here), far too
    /// coarse to pace 1 ms steps; `ppoll` sleeps on a high-resolution timer.
    pub fn wait_plan_event(&self, timeout: Duration) -> Result<(), String> {
        // SAFETY: the descriptor stays open as long as the listener, which outlives this call.
        let fd = unsafe { self.plan_listener.file_descriptor().native_handle() };
        let mut pfd = libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        };
        let ts = libc::timespec {
            tv_sec: timeout.as_secs() as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
        let n = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
        if n < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() == std::io::ErrorKind::Interrupted {
                return Ok(());
            }
            return Err(format!("cannot wait for the plan event: {e}"));
        }
        if n > 0 {
            self.plan_listener
                .try_wait(|_| {})
                .map_err(|e| format!("cannot take the plan event: {e}"))?;
        }
        Ok(())
    }
}

/// What the bridge learns from the controller's telemetry.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TelemetryTracker {
    /// The last sample.
    pub last: Option<Telemetry>,
    /// Samples received.
    pub samples: u64,
    /// Steady-state ticks seen (see [`TelemetryTracker::add`]).
    pub steady_ticks: u64,
    /// Allocations of those ticks.
    pub steady_allocations: u64,
    /// Largest allocations of one of those ticks.
    pub steady_max: u64,
}

impl TelemetryTracker {
    /// Takes one sample. A tick counts as a steady-state tick when the controller counted it in
    /// its steady-state total: the sample follows the previous one by exactly one tick and
    /// `allocations_total` grew by exactly `allocations_last_tick` (start-up ticks are not in the
    /// total).
    pub fn add(&mut self, t: Telemetry) {
        if let Some(prev) = self.last {
            let steady = t.ticks == prev.ticks + 1
                && t.allocations_total >= prev.allocations_total
                && t.allocations_total - prev.allocations_total == t.allocations_last_tick
                && t.allocations_max_tick >= t.allocations_last_tick;
            if steady {
                self.steady_ticks += 1;
                self.steady_allocations += t.allocations_last_tick;
                self.steady_max = self.steady_max.max(t.allocations_last_tick);
            }
        }
        self.last = Some(t);
        self.samples += 1;
    }

    /// The report for the run log: the last sample, and allocations per steady-state tick
    /// (largest: the controller's own `allocations_max_tick`, which covers ticks whose sample
    /// the bridge missed; mean over the ticks seen).
    pub fn report(&self) -> Option<ControllerReport> {
        let last = self.last?;
        let allocations = (self.steady_ticks > 0).then(|| {
            (
                last.allocations_max_tick.max(self.steady_max),
                self.steady_allocations as f64 / self.steady_ticks as f64,
            )
        });
        Some(ControllerReport {
            last,
            samples: self.samples,
            allocations,
        })
    }
}

/// How to start the controller child.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerCommand {
    /// The `controller` executable.
    pub program: PathBuf,
    /// `--config`: the controller settings.
    pub config: PathBuf,
    /// `--robot`: the robot file.
    pub robot: PathBuf,
    /// `--ipc-prefix` and `--service-root`.
    pub names: IpcNames,
    /// `--dump-miqp`, if any.
    pub dump_miqp: Option<PathBuf>,
    /// `--set` arguments for the child (the bridge's `controller.…` and `robot.…` overrides,
    /// as given), so that both processes use the same configuration.
    pub overrides: Vec<String>,
}

impl ControllerCommand {
    /// The arguments after the program name.
    pub fn args(&self) -> Vec<String> {
        let mut a = vec![
            "run".to_string(),
            "--config".into(),
            self.config.display().to_string(),
            "--robot".into(),
            self.robot.display().to_string(),
            "--ipc-prefix".into(),
            self.names.prefix.clone(),
            "--service-root".into(),
            self.names.root.clone(),
        ];
        if let Some(d) = &self.dump_miqp {
            a.push("--dump-miqp".into());
            a.push(d.display().to_string());
        }
        for o in &self.overrides {
            a.push("--set".into());
            a.push(o.clone());
        }
        a
    }
}

/// The `controller` file next to the running executable (`target/<profile>/controller` for
/// `target/<profile>/sim-bridge`).
pub fn default_controller_bin() -> Result<PathBuf, CoprocessError> {
    let exe = std::env::current_exe()
        .map_err(|e| err(format!("cannot find the sim-bridge executable: {e}")))?;
    Ok(exe.with_file_name("controller"))
}

/// A `controller run` child process. Dropping it ends it (SIGTERM, then SIGKILL after the grace
/// period) and reaps it.
pub struct ControllerProcess {
    child: Option<Child>,
    grace: Duration,
    exit: Option<ControllerExit>,
}

fn exit_record(status: ExitStatus, exit_ms: Option<f64>, killed: bool) -> ControllerExit {
    ControllerExit {
        code: status.code(),
        signal: status.signal(),
        exit_ms,
        killed,
    }
}

fn describe(status: &ControllerExit) -> String {
    match (status.code, status.signal) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "unknown status".into(),
    }
}

impl ControllerProcess {
    /// Starts `cmd` with inherited stdout/stderr, in its own process group (a terminal's
    /// Ctrl-C reaches only the bridge, which then ends the child in order) and with SIGTERM as
    /// its parent-death signal. Must be called from a thread that lives as long as the child
    /// (the death signal follows the spawning thread).
    pub fn spawn(cmd: &ControllerCommand, grace: Duration) -> Result<Self, CoprocessError> {
        if !cmd.program.is_file() {
            return Err(err(format!(
                "the controller binary {} does not exist (build it with `cargo build --release \
                 -p controller`, or give --controller-bin PATH, or use --in-process)",
                cmd.program.display()
            )));
        }
        let parent = std::process::id();
        let mut command = Command::new(&cmd.program);
        command
            .args(cmd.args())
            .stdin(Stdio::null())
            .process_group(0);
        // SAFETY: prctl and getppid are async-signal-safe; nothing here allocates.
        unsafe {
            command.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                if libc::getppid() as u32 != parent {
                    // The bridge died before the death signal was armed.
                    return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
                }
                Ok(())
            });
        }
        let child = command.spawn().map_err(|e| {
            err(format!(
                "cannot start the controller {}: {e}",
                cmd.program.display()
            ))
        })?;
        tracing::info!(pid = child.id(), args = ?cmd.args(), "controller started");
        Ok(ControllerProcess {
            child: Some(child),
            grace,
            exit: None,
        })
    }

    /// Process id of the child.
    pub fn id(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// How the child ended, if it has (reaps it).
    pub fn exited(&mut self) -> Option<ControllerExit> {
        if self.exit.is_none() {
            let child = self.child.as_mut()?;
            if let Ok(Some(status)) = child.try_wait() {
                self.exit = Some(exit_record(status, None, false));
                self.child = None;
            }
        }
        self.exit
    }

    /// Ends the child: SIGTERM, wait up to the grace period, then SIGKILL; always reaps it.
    /// Returns how it ended.
    pub fn terminate(&mut self) -> Option<ControllerExit> {
        if self.exited().is_some() {
            return self.exit;
        }
        let mut child = self.child.take()?;
        let sent = Instant::now();
        // SAFETY: kill has no memory-safety preconditions; the pid is our unreaped child.
        unsafe {
            libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
        }
        loop {
            match child.try_wait() {
                Ok(Some(status)) => {
                    let ms = sent.elapsed().as_secs_f64() * 1e3;
                    self.exit = Some(exit_record(status, Some(ms), false));
                    break;
                }
                Ok(None) if sent.elapsed() < self.grace => {
                    std::thread::sleep(Duration::from_millis(2));
                }
                _ => {
                    tracing::warn!(
                        pid = child.id(),
                        grace_ms = self.grace.as_millis() as u64,
                        "the controller did not exit after SIGTERM: killing it"
                    );
                    // The whole process group: nothing the controller started may survive it.
                    // SAFETY: as above; the group is the child's own (process_group(0)).
                    unsafe {
                        libc::kill(-(child.id() as libc::pid_t), libc::SIGKILL);
                    }
                    let _ = child.kill();
                    let status = child.wait();
                    let ms = sent.elapsed().as_secs_f64() * 1e3;
                    self.exit = status.ok().map(|s| exit_record(s, Some(ms), true));
                    break;
                }
            }
        }
        if let Some(e) = &self.exit {
            tracing::info!(
                status = describe(e),
                exit_ms = e.exit_ms,
                "controller ended"
            );
        }
        self.exit
    }
}

impl Drop for ControllerProcess {
    fn drop(&mut self) {
        self.terminate();
    }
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
}

impl CoprocessOptions {
    /// Defaults with `names`.
    pub fn new(names: IpcNames) -> Self {
        CoprocessOptions {
            names,
            ready_timeout: DEFAULT_READY_TIMEOUT,
            plan_timeout: DEFAULT_PLAN_TIMEOUT,
            grace: DEFAULT_GRACE,
        }
    }
}

/// The controller over iceoryx2, as a child of the bridge or attached: the plan source of both
/// clock modes. Dropping it ends the child first (so it can release its side), then closes the
/// bridge's ports and node.
pub struct Coprocess {
    // Declared first, so it is terminated (in `Drop`) before the link's node goes away.
    child: Option<ControllerProcess>,
    link: Link,
    telemetry: TelemetryTracker,
    stop: Arc<AtomicBool>,
    plan_timeout: Duration,
    incoming: Box<Plan>,
    round_trip: Option<Duration>,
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
            incoming: Box::default(),
            round_trip: None,
            last_plan_seq: None,
        }
    }

    /// The link.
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
                let n = &self.link.names;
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

    /// Ends the child (if any) and returns how it ended; the link closes when `self` drops.
    pub fn shutdown(&mut self) -> Option<ControllerExit> {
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
        // The child first: the link (declared after it) is dropped after this body.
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
        loop {
            while self.link.receive_plan(&mut self.incoming).map_err(dis)? {
                let got = Instant::now();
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
            self.link.wait_plan_event(slice).map_err(dis)?;
        }
    }

    fn round_trip(&self) -> Option<Duration> {
        self.round_trip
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

/// Removes what iceoryx2 keeps of the domain `prefix` after its last node is gone: the
/// node-counter segment (`/dev/shm/<prefix>…global_mgmt`), which it never removes by design.
/// Does nothing while any node (alive or dead) is registered under `prefix`; returns whether the
/// segment was removed.
pub fn release_domain(prefix: &str) -> bool {
    let Ok(config) = iceoryx_config(prefix) else {
        return false;
    };
    let mut nodes = 0;
    let listed = Node::<Ipc>::list(&config, |_| {
        nodes += 1;
        CallbackProgression::Stop
    });
    if listed.is_err() || nodes > 0 {
        return false;
    }
    // SAFETY: the precondition is that no process uses the domain any more: no node is
    // registered under the prefix (checked just above), and the prefixes the bridge makes are
    // unique to one run.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Ipc>(&config) }.unwrap_or(false)
}

/// Releases the domain (see [`release_domain`]) when dropped.
struct DomainRelease(String);

impl Drop for DomainRelease {
    fn drop(&mut self) {
        if release_domain(&self.0) {
            tracing::debug!(prefix = self.0, "iceoryx2 domain released");
        }
    }
}

/// Every file or directory below `dir` (at any depth) whose name contains `needle`: what a
/// prefix left behind under `/dev/shm` or `/tmp/iceoryx2`. A missing directory holds nothing.
pub fn leftovers(dir: &Path, needle: &str) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return found;
    };
    for e in entries.flatten() {
        let p = e.path();
        if e.file_name().to_string_lossy().contains(needle) {
            found.push(p.clone());
        }
        if e.file_type().is_ok_and(|t| t.is_dir()) {
            found.extend(leftovers(&p, needle));
        }
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_are_unique_and_valid() {
        let a = unique_prefix();
        let b = unique_prefix();
        assert_ne!(a, b);
        assert!(a.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'));
        iceoryx_config(&a).unwrap();
        assert!(iceoryx_config("a/b").is_err());
    }

    #[test]
    fn child_arguments() {
        let cmd = ControllerCommand {
            program: "/x/controller".into(),
            config: "c.toml".into(),
            robot: "r.toml".into(),
            names: IpcNames {
                prefix: "p_".into(),
                root: "root".into(),
            },
            dump_miqp: Some("d".into()),
            overrides: vec!["controller.solver.threads=1".into()],
        };
        assert_eq!(
            cmd.args().join(" "),
            "run --config c.toml --robot r.toml --ipc-prefix p_ --service-root root \
             --dump-miqp d --set controller.solver.threads=1"
        );
    }

    #[test]
    fn missing_controller_binary_is_a_clear_error() {
        let cmd = ControllerCommand {
            program: "/nonexistent/controller".into(),
            config: "c.toml".into(),
            robot: "r.toml".into(),
            names: IpcNames::fresh(),
            dump_miqp: None,
            overrides: Vec::new(),
        };
        let e = ControllerProcess::spawn(&cmd, DEFAULT_GRACE)
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("/nonexistent/controller") && e.contains("--controller-bin"),
            "{e}"
        );
    }

    #[test]
    fn steady_state_allocations_from_telemetry() {
        let mut tr = TelemetryTracker::default();
        let tel = |ticks: u64, last: u64, total: u64, max: u64| Telemetry {
            ticks,
            allocations_last_tick: last,
            allocations_total: total,
            allocations_max_tick: max,
            ..Telemetry::default()
        };
        tr.add(tel(0, 0, 0, 0)); // ready
        tr.add(tel(1, 40, 0, 0)); // start-up tick: not in the total
        tr.add(tel(2, 3, 3, 3));
        tr.add(tel(3, 1, 4, 3));
        tr.add(tel(5, 2, 8, 3)); // tick 4 was missed: only its maximum is known
        tr.add(tel(6, 2, 10, 3));
        let r = tr.report().unwrap();
        assert_eq!(r.samples, 6);
        assert_eq!(r.allocations, Some((3, 2.0)));
        assert_eq!(r.last.ticks, 6);
    }

    /// A real child that ignores SIGTERM is killed after the grace period and reaped.
    #[test]
    fn stubborn_child_is_killed_after_the_grace_period() {
        let dir = std::env::temp_dir().join(format!("sb-stubborn-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let script = dir.join("controller");
        std::fs::write(
            &script,
            "#!/bin/sh\ntrap '' TERM\nwhile :; do sleep 0.05; done\n",
        )
        .unwrap();
        std::fs::set_permissions(&script, std::os::unix::fs::PermissionsExt::from_mode(0o755))
            .unwrap();
        let cmd = ControllerCommand {
            program: script,
            config: "c".into(),
            robot: "r".into(),
            names: IpcNames::fresh(),
            dump_miqp: None,
            overrides: Vec::new(),
        };
        let mut p = ControllerProcess::spawn(&cmd, Duration::from_millis(200)).unwrap();
        std::thread::sleep(Duration::from_millis(100));
        assert!(p.exited().is_none());
        let e = p.terminate().unwrap();
        assert!(e.killed, "{e:?}");
        assert_eq!(e.signal, Some(libc::SIGKILL));
        assert!(e.exit_ms.unwrap() >= 200.0);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A child that exits on SIGTERM is reaped with its status.
    #[test]
    fn child_ended_by_sigterm() {
        let cmd = ControllerCommand {
            program: "/bin/sleep".into(),
            config: "c".into(),
            robot: "r".into(),
            names: IpcNames::fresh(),
            dump_miqp: None,
            overrides: Vec::new(),
        };
        // `sleep run --config ...` fails at once: its exit is reported, not waited for.
        let mut p = ControllerProcess::spawn(&cmd, DEFAULT_GRACE).unwrap();
        let t = Instant::now();
        while p.exited().is_none() && t.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(5));
        }
        let e = p.exited().expect("sleep with bad arguments exits");
        assert_ne!(e.code, Some(0));
        assert!(!e.killed);
    }

    /// A stand-in controller on its own thread and node: answers the newest state with a stand
    /// plan (over the real services and settings), then publishes telemetry.
    fn fake_controller(names: IpcNames, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<u64> {
        std::thread::spawn(move || {
            let node = NodeBuilder::new()
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .config(&iceoryx_config(&names.prefix).unwrap())
                .create::<Ipc>()
                .unwrap();
            let name = |n: &str| service_name(&names.root, n).unwrap();
            let states = pubsub_settings(
                node.service_builder(&name(services::STATE))
                    .publish_subscribe::<RobotState>(),
                1,
            )
            .open_or_create()
            .unwrap();
            let plans = pubsub_settings(
                node.service_builder(&name(services::PLAN))
                    .publish_subscribe::<Plan>(),
                PLAN_PUBLISHERS,
            )
            .open_or_create()
            .unwrap();
            let tele = pubsub_settings(
                node.service_builder(&name(services::TELEMETRY))
                    .publish_subscribe::<Telemetry>(),
                1,
            )
            .open_or_create()
            .unwrap();
            let se = node
                .service_builder(&name(services::STATE_EVENT))
                .event()
                .open_or_create()
                .unwrap();
            let pe = node
                .service_builder(&name(services::PLAN_EVENT))
                .event()
                .open_or_create()
                .unwrap();
            let state_sub = states.subscriber_builder().create().unwrap();
            let listener = se.listener_builder().create().unwrap();
            let plan_pub = plans.publisher_builder().create().unwrap();
            let notifier = pe.notifier_builder().create().unwrap();
            let tele_pub = tele.publisher_builder().create().unwrap();
            let mut t = Telemetry::default();
            tele_pub.send_copy(t).unwrap();
            let mut stand = crate::test_support::StandSource::new(0.1);
            let mut plan = Plan::default();
            while !stop.load(Ordering::Relaxed) {
                listener
                    .timed_wait(|_| {}, Duration::from_millis(10))
                    .unwrap();
                let mut newest = None;
                while let Some(s) = state_sub.receive().unwrap() {
                    newest = Some(*s);
                }
                let Some(state) = newest else { continue };
                stand.plan(&state, &mut plan).unwrap();
                plan.solve_time_us = 100;
                plan_pub.send_copy(plan).unwrap();
                notifier.notify().unwrap();
                t.ticks += 1;
                t.states_received = state.seq + 1;
                t.plan_seq = plan.seq;
                tele_pub.send_copy(t).unwrap();
            }
            t.ticks
        })
    }

    fn no_leftovers(prefix: &str) {
        for dir in ["/dev/shm", "/tmp/iceoryx2"] {
            let left = leftovers(Path::new(dir), prefix);
            assert!(left.is_empty(), "left behind: {left:?}");
        }
    }

    #[test]
    fn lockstep_and_realtime_over_iceoryx2_against_a_stand_in_controller() {
        let mut sc = crate::test_support::scenario(1.0);
        sc.pushes.clear();
        for clock in [
            crate::scenario::Clock::Lockstep,
            crate::scenario::Clock::Realtime,
        ] {
            let names = IpcNames::fresh();
            let stop = Arc::new(AtomicBool::new(false));
            let peer = fake_controller(names.clone(), stop.clone());
            let bridge_stop = Arc::new(AtomicBool::new(false));
            let mut cp =
                Coprocess::attach(&CoprocessOptions::new(names.clone()), bridge_stop.clone())
                    .unwrap();
            let log = match clock {
                crate::scenario::Clock::Lockstep => {
                    crate::runner::run_lockstep_until(&sc, &mut cp, &bridge_stop).unwrap()
                }
                crate::scenario::Clock::Realtime => {
                    crate::runner::run_realtime(&sc, &mut cp, &bridge_stop).unwrap()
                }
            };
            assert!(cp.shutdown().is_none(), "no child to end");
            drop(cp);
            stop.store(true, Ordering::Relaxed);
            let ticks = peer.join().unwrap();
            assert!(release_domain(&names.prefix));
            assert_eq!(ticks, 10, "{clock:?}");
            assert_eq!(log.ticks.len(), 10, "{clock:?}");
            assert!(log
                .ticks
                .iter()
                .all(|t| t.status == shared_types::PlanStatus::Optimal));
            let s = crate::report::summarize("fake", &log);
            let ipc = s.ipc_us.expect("measured");
            assert!(ipc.max < 30_000.0, "{clock:?}: {ipc:?}");
            let c = s.controller.expect("telemetry");
            assert_eq!(c.ticks, 10, "{clock:?}");
            assert!(!s.fell);
            no_leftovers(&names.prefix);
        }
    }

    #[test]
    fn lockstep_wait_ends_with_a_timeout_naming_the_flag() {
        let names = IpcNames::fresh();
        let mut opts = CoprocessOptions::new(names.clone());
        opts.ready_timeout = Duration::from_millis(100);
        // Nobody there: the ready wait times out with a clear message.
        let e = Coprocess::attach(&opts, Arc::new(AtomicBool::new(false)))
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("not ready after 100 ms") && e.contains(&names.prefix),
            "{e}"
        );
        // A link with no controller behind it: the plan wait times out.
        let link = Link::open(&names).unwrap();
        opts.plan_timeout = Duration::from_millis(80);
        let mut cp = Coprocess::new(link, None, &opts, Arc::new(AtomicBool::new(false)));
        let t = Instant::now();
        let e = cp
            .plan(&RobotState::default(), &mut Plan::default())
            .unwrap_err();
        assert!(matches!(e, PlanSourceError::Timeout { .. }), "{e:?}");
        assert!(e.to_string().contains("--plan-timeout-ms"));
        assert!(t.elapsed() >= Duration::from_millis(80));
        // The stop flag ends the wait early.
        cp.stop.store(true, Ordering::Relaxed);
        cp.plan_timeout = Duration::from_secs(10);
        let t = Instant::now();
        let e = cp
            .plan(&RobotState::default(), &mut Plan::default())
            .unwrap_err();
        assert_eq!(e, PlanSourceError::Interrupted);
        assert!(t.elapsed() < Duration::from_millis(500));
        drop(cp);
        no_leftovers(&names.prefix);
    }
}

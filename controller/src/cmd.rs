//! `controller cmd`: publishes [`VelocityCommand`]s to a running controller the way a joystick
//! node does, and reports what the controller made of them from its telemetry.
//!
//! - `--vel VX VY`: velocity commands at `--rate` Hz until Ctrl-C or `--for` seconds (`--once`:
//!   one); the controller tracks them (clamped to the robot's limits) until they stop for
//!   longer than its `runtime.command_timeout_ms`, then stops the robot.
//! - `--release`: hands the reference back to the robot side.
//! - `--stop` (`--now`): asks for the controlled stop (an immediate exit), repeated until the
//!   controller is gone.
//!
//! Exit codes: 0 done, 1 no controller under the prefix and root (or it did not answer, or did
//! not exit after a stop within `--for`), 2 usage errors.

use std::io::Write;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::Args;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use shared_types::protocol::{
    create_node, remove_domain_if_empty, telemetry_service, velocity_command_service, Endpoint,
    Ipc, PubSubService,
};
use shared_types::{
    monotonic_ns, services, CommandKind, Telemetry, VelocityCommand, VelocitySource,
};

/// How long to wait for the controller's telemetry (it publishes at least every
/// `runtime.wait_timeout_ms`, at most 500 ms).
const ANSWER: Duration = Duration::from_secs(2);
/// How long `--stop` waits for the controller to exit unless `--for` says otherwise.
const STOP_WAIT: Duration = Duration::from_secs(60);

/// The options of `controller cmd`.
#[derive(Args, Debug)]
#[command(group = clap::ArgGroup::new("what").required(true).args(["vel", "release", "stop"]))]
pub struct CmdArgs {
    /// Command this CoM velocity (m/s, world frame: x forward, y left).
    #[arg(long, num_args = 2, value_names = ["VX", "VY"], allow_negative_numbers = true,
          value_parser = finite)]
    vel: Option<Vec<f64>>,
    /// Hand the velocity reference back to the robot side (its scenario or planner).
    #[arg(long)]
    release: bool,
    /// Bring the robot to rest in double support, then make the controller exit.
    #[arg(long)]
    stop: bool,
    /// With --stop: make the controller exit at once, wherever the robot is.
    #[arg(long, requires = "stop")]
    now: bool,
    /// Send one velocity command and exit (the controller holds it until its
    /// runtime.command_timeout_ms).
    #[arg(long, conflicts_with_all = ["release", "stop", "for_s"])]
    once: bool,
    /// Commands per second while repeating.
    #[arg(long, value_name = "HZ", default_value_t = 20.0, value_parser = rate)]
    rate: f64,
    /// Repeat for this long (s) instead of until Ctrl-C; with --stop, how long to wait for the
    /// controller to exit (default 60).
    #[arg(long = "for", value_name = "SECONDS", value_parser = seconds)]
    for_s: Option<f64>,
    /// iceoryx2 file prefix of the controller (default: iceoryx2's own).
    #[arg(long, value_name = "P")]
    ipc_prefix: Option<String>,
    /// Root of the controller's service names.
    #[arg(long, value_name = "R", default_value = services::DEFAULT_ROOT)]
    service_root: String,
}

fn finite(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("must be a finite number (m/s), got `{text}`")),
    }
}

fn rate(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && (0.1..=1000.0).contains(&v) => Ok(v),
        _ => Err(format!("must be between 0.1 and 1000 Hz, got `{text}`")),
    }
}

fn seconds(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 86_400.0 => Ok(v),
        _ => Err(format!(
            "must be a number of seconds above 0 (at most a day), got `{text}`"
        )),
    }
}

/// The command publisher and telemetry subscriber of one `controller cmd`.
struct Client {
    // Ports before the services and the node: fields drop in order.
    publisher: Publisher<Ipc, VelocityCommand, ()>,
    telemetry: Subscriber<Ipc, Telemetry, ()>,
    commands: PubSubService<VelocityCommand>,
    telemetry_service: PubSubService<Telemetry>,
    _node: Node<Ipc>,
    seq: u64,
    last: Option<Telemetry>,
}

impl Client {
    fn open(endpoint: &Endpoint) -> Result<Client, String> {
        let (node, _) = create_node(endpoint, "controller_cmd").map_err(|e| e.to_string())?;
        let commands = velocity_command_service(&node, endpoint).map_err(|e| e.to_string())?;
        let telemetry_service = telemetry_service(&node, endpoint).map_err(|e| e.to_string())?;
        let publisher = commands
            .publisher_builder()
            .create()
            .map_err(|e| format!("cannot create the velocity command publisher: {e:?}"))?;
        let telemetry = telemetry_service
            .subscriber_builder()
            .create()
            .map_err(|e| format!("cannot create the telemetry subscriber: {e:?}"))?;
        Ok(Client {
            publisher,
            telemetry,
            commands,
            telemetry_service,
            _node: node,
            seq: 0,
            last: None,
        })
    }

    /// Whether a controller's ports are there (its command subscriber, its telemetry publisher).
    fn controller_present(&self) -> bool {
        self.commands.dynamic_config().number_of_subscribers() >= 1
            && self
                .telemetry_service
                .dynamic_config()
                .number_of_publishers()
                >= 1
    }

    fn send(&mut self, kind: CommandKind, vel: [f64; 2]) -> Result<u64, String> {
        self.seq += 1;
        let sent_ns = monotonic_ns();
        self.publisher
            .send_copy(VelocityCommand {
                seq: self.seq,
                sent_ns,
                vel,
                kind,
            })
            .map_err(|e| format!("cannot send the command: {e:?}"))?;
        Ok(sent_ns)
    }

    /// The newest telemetry sample so far (drains the subscriber).
    fn poll(&mut self) -> Option<Telemetry> {
        while let Ok(Some(t)) = self.telemetry.receive() {
            self.last = Some(*t);
        }
        self.last
    }

    /// Waits up to [`ANSWER`] for a telemetry sample for which `ok` holds.
    fn wait_for(&mut self, ok: impl Fn(&Telemetry) -> bool) -> Option<Telemetry> {
        let end = Instant::now() + ANSWER;
        while Instant::now() < end {
            if let Some(t) = self.poll().filter(|t| ok(t)) {
                return Some(t);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        None
    }
}

fn where_(e: &Endpoint) -> String {
    format!(
        "service root `{}`, iceoryx2 prefix `{}`",
        e.service_root,
        e.prefix.as_deref().unwrap_or("(iceoryx2's default)")
    )
}

/// What the controller did with the command sent at `sent_ns`, in words.
fn describe(t: &Telemetry, commanded: Option<[f64; 2]>, clamped_before: u64) -> String {
    let clamped = t.commands_clamped > clamped_before;
    let applied = format!("[{:.3}, {:.3}] m/s", t.vel_ref[0], t.vel_ref[1]);
    match (commanded, t.vel_source) {
        (Some(_), VelocitySource::Command) if clamped => {
            format!("the controller tracks {applied}: clamped to the robot's limits.max_velocity")
        }
        (Some(_), VelocitySource::Command) => format!("the controller tracks {applied}"),
        (Some(_), _) if clamped => "the controller took the command, clamped to the robot's \
                                    limits.max_velocity (no robot side ticking yet)"
            .to_string(),
        (Some(_), _) => {
            "the controller took the command (no robot side ticking yet: it applies it at the \
             first state)"
                .to_string()
        }
        (None, s) => format!("the controller's reference: {applied} ({})", s.name()),
    }
}

/// `controller cmd`.
pub fn main(a: &CmdArgs) -> ExitCode {
    let endpoint = Endpoint {
        prefix: a.ipc_prefix.clone(),
        service_root: a.service_root.clone(),
    };
    let code = match run(a, &endpoint) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("controller cmd: {e}");
            ExitCode::from(1)
        }
    };
    // The client's node is dropped by now: remove the domain if it was the last one.
    let _ = remove_domain_if_empty(&endpoint);
    code
}

fn run(a: &CmdArgs, endpoint: &Endpoint) -> Result<(), String> {
    let mut client = Client::open(endpoint)?;
    let before = client
        .controller_present()
        .then(|| client.wait_for(|_| true))
        .flatten();
    let Some(before) = before else {
        return Err(format!(
            "no controller is running under {} (start `controller run` with the same \
             --ipc-prefix and --service-root)",
            where_(endpoint)
        ));
    };
    let mut out = std::io::stdout().lock();
    if a.stop {
        let kind = if a.now {
            CommandKind::StopNow
        } else {
            CommandKind::Stop
        };
        let wait = a.for_s.map_or(STOP_WAIT, Duration::from_secs_f64);
        return stop(&mut client, kind, a.rate, wait, &mut out);
    }
    let (kind, vel) = match &a.vel {
        Some(v) => (CommandKind::Velocity, Some([v[0], v[1]])),
        None => (CommandKind::Release, None),
    };
    let sent = client.send(kind, vel.unwrap_or([0.0; 2]))?;
    let ack = client
        .wait_for(|t| t.last_command_sent_ns >= sent)
        .ok_or_else(|| {
            format!(
                "the controller under {} did not take the command",
                where_(endpoint)
            )
        })?;
    let _ = writeln!(out, "{}", describe(&ack, vel, before.commands_clamped));
    if a.once || a.release {
        return Ok(());
    }
    repeat(&mut client, vel.unwrap_or([0.0; 2]), a, ack, &mut out)
}

/// Repeats the velocity command until Ctrl-C or `--for`, reporting changes of the controller's
/// reference source.
fn repeat(
    client: &mut Client,
    vel: [f64; 2],
    a: &CmdArgs,
    ack: Telemetry,
    out: &mut impl Write,
) -> Result<(), String> {
    let interrupted = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&interrupted);
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
        .map_err(|e| format!("cannot install the SIGINT/SIGTERM handler: {e}"))?;
    let start = Instant::now();
    let period = Duration::from_secs_f64(1.0 / a.rate);
    let end = a.for_s.map(|s| start + Duration::from_secs_f64(s));
    let mut source = ack.vel_source;
    let mut n = 1u64;
    while !interrupted.load(Ordering::Relaxed) && end.is_none_or(|e| Instant::now() < e) {
        std::thread::sleep(
            period.min(end.map_or(period, |e| e.saturating_duration_since(Instant::now()))),
        );
        if !client.controller_present() {
            return Err("the controller is gone".to_string());
        }
        client.send(CommandKind::Velocity, vel)?;
        n += 1;
        if let Some(t) = client.poll() {
            if t.vel_source != source {
                source = t.vel_source;
                let _ = writeln!(out, "{}", describe(&t, Some(vel), ack.commands_clamped));
            }
        }
    }
    let _ = writeln!(
        out,
        "sent {n} commands in {:.1} s; the controller's reference falls to zero once its \
         runtime.command_timeout_ms passes without one (--release hands it back to the robot side)",
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Repeats the stop command until the controller is gone, at most `wait`.
fn stop(
    client: &mut Client,
    kind: CommandKind,
    rate: f64,
    wait: Duration,
    out: &mut impl Write,
) -> Result<(), String> {
    let start = Instant::now();
    let period = Duration::from_secs_f64(1.0 / rate);
    let mut told = false;
    while client.controller_present() {
        if start.elapsed() >= wait {
            return Err(format!(
                "the controller is still running {:.1} s after the {} command",
                wait.as_secs_f64(),
                kind.name()
            ));
        }
        client.send(kind, [0.0; 2])?;
        if let Some(t) = client.poll() {
            if !told && t.vel_source == VelocitySource::Stopping {
                told = true;
                let _ = writeln!(
                    out,
                    "the controller is stopping: reference zero, waiting for the robot to rest"
                );
            }
        }
        std::thread::sleep(period);
    }
    let last = client.poll();
    let _ = writeln!(
        out,
        "the controller exited {:.2} s after the {} command{}",
        start.elapsed().as_secs_f64(),
        kind.name(),
        last.map_or(String::new(), |t| format!(
            " (its last telemetry: {} ticks, reference {})",
            t.ticks,
            t.vel_source.name()
        ))
    );
    Ok(())
}

//! Resident memory of the `controller run` process over many ticks: a measurement, not a test.
//!
//! Starts `controller run` with a controller file (default: the shipped `config/controller.toml`,
//! so the real-time pool and `mlockall` are as shipped, where permitted), plays the robot side of
//! the co-process contract itself (a standing robot whose CoM velocity wobbles a little, one state
//! per plan, as fast as the controller answers), and reads the process's `VmRSS` and `VmHWM` from
//! `/proc/<pid>/status` after 1 000, 10 000 and 50 000 ticks and at the end. It prints one line per
//! sample and writes the result as JSON (`miqp-memory/1`) with the commit, date, CPU model and the
//! search's thread count. Exit code 1 when the resident memory grew by more than
//! [`GROWTH_LIMIT_KIB`] between the first and the last sample (a leak), 2 on a usage or set-up
//! error.
//!
//! Run it with `bench/memory.sh [--ticks N] [--out FILE]` (it builds what it needs), or
//! `cargo run --release -p controller --example memory -- --help`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use controller::config::ControllerConfig;
use iceoryx2::prelude::*;
use shared_types::protocol::{create_node, remove_domain_if_empty, Endpoint, Ipc, RobotPorts};
use shared_types::{FootState, Plan, PlanStatus, RobotState};

/// Largest growth of `VmRSS` between the first and the last sample that is not a leak (KiB).
const GROWTH_LIMIT_KIB: u64 = 1024;

/// Ticks after which memory is sampled (besides the last one).
const MARKS: [u64; 3] = [1_000, 10_000, 50_000];

/// Longest wait for one plan or one telemetry sample.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(30);

const USAGE: &str = "usage: memory [--ticks N] [--out FILE] [--config FILE] [--robot FILE] \
                     [--controller-bin FILE]";

/// What the command line asks for.
struct Options {
    ticks: u64,
    out: Option<PathBuf>,
    config: PathBuf,
    robot: PathBuf,
    controller_bin: PathBuf,
}

/// The working directory: relative paths on the command line are taken from it, and the
/// report names files relative to it (`bench/memory.sh` runs from the repository root).
fn work_dir() -> PathBuf {
    std::env::current_dir().unwrap_or_else(|_| PathBuf::from("."))
}

fn parse_options() -> Result<Options, String> {
    let mut o = Options {
        ticks: 100_000,
        out: None,
        config: PathBuf::from("config/controller.toml"),
        robot: PathBuf::from("config/robots/icub.toml"),
        // target/<profile>/examples/memory → target/<profile>/controller
        controller_bin: std::env::current_exe()
            .map_err(|e| format!("cannot locate this executable: {e}"))?
            .parent()
            .and_then(Path::parent)
            .map(|d| d.join("controller"))
            .ok_or("cannot locate target/<profile>/")?,
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value\n{USAGE}"));
        match a.as_str() {
            "--ticks" => {
                let v = value()?;
                o.ticks = v
                    .parse()
                    .ok()
                    .filter(|&n| n > 0)
                    .ok_or(format!("--ticks {v}: not a positive integer"))?;
            }
            "--out" => o.out = Some(value()?.into()),
            "--config" => o.config = value()?.into(),
            "--robot" => o.robot = value()?.into(),
            "--controller-bin" => o.controller_bin = value()?.into(),
            "-h" | "--help" => return Err(USAGE.to_string()),
            _ => return Err(format!("unknown option {a}\n{USAGE}")),
        }
    }
    Ok(o)
}

/// The robot side: the contract's robot ports (`shared_types::protocol::RobotPorts`).
struct Robot {
    // Ports before the node: fields drop in order.
    ports: RobotPorts,
    _node: Node<Ipc>,
}

impl Robot {
    fn open(endpoint: &Endpoint) -> Result<Robot, String> {
        let (node, _) = create_node(endpoint, "memory_bench").map_err(|e| e.to_string())?;
        let ports = RobotPorts::open(&node, endpoint).map_err(|e| e.to_string())?;
        Ok(Robot { ports, _node: node })
    }

    fn send(&self, s: &RobotState) -> Result<(), String> {
        self.ports
            .state_publisher
            .send_copy(*s)
            .map_err(|e| format!("send: {e}"))?;
        self.ports
            .state_notifier
            .notify()
            .map(|_| ())
            .map_err(|e| format!("notify: {e}"))
    }

    /// The plan answering state `seq` (older ones are skipped).
    fn plan_for(&self, seq: u64) -> Result<Plan, String> {
        let end = Instant::now() + ANSWER_TIMEOUT;
        while Instant::now() < end {
            while let Some(p) = self
                .ports
                .plan_subscriber
                .receive()
                .map_err(|e| format!("receive: {e}"))?
            {
                if p.state_seq == seq {
                    return Ok(*p);
                }
            }
            let _ = self
                .ports
                .plan_listener
                .timed_wait(|_| {}, Duration::from_millis(10));
        }
        Err(format!("no plan for state {seq} within {ANSWER_TIMEOUT:?}"))
    }

    /// Waits for the controller's first telemetry sample (it is ready).
    fn wait_ready(&self) -> Result<(), String> {
        let end = Instant::now() + ANSWER_TIMEOUT;
        while Instant::now() < end {
            if self
                .ports
                .telemetry_subscriber
                .receive()
                .map_err(|e| format!("telemetry: {e}"))?
                .is_some()
            {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Err(format!(
            "the controller was not ready within {ANSWER_TIMEOUT:?}"
        ))
    }
}

/// A standing robot at tick `seq`, its CoM velocity wobbling so that every solve differs.
fn standing(seq: u64) -> RobotState {
    RobotState {
        seq,
        t: seq as f64 * 0.1,
        com_vel: [0.01 * (seq as f64).sin(), 0.0],
        com_height: 0.53,
        feet: [
            FootState::planted([0.0, 0.08]),
            FootState::planted([0.0, -0.08]),
        ],
        ..RobotState::default()
    }
}

/// `VmRSS` and `VmHWM` of process `pid` (KiB).
fn rss_kib(pid: u32) -> Result<(u64, u64), String> {
    let path = format!("/proc/{pid}/status");
    let status = std::fs::read_to_string(&path).map_err(|e| format!("{path}: {e}"))?;
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
            .ok_or(format!("{path}: no {name}"))
    };
    Ok((field("VmRSS:")?, field("VmHWM:")?))
}

/// One memory sample.
struct Sample {
    tick: u64,
    rss_kib: u64,
    hwm_kib: u64,
    elapsed_s: f64,
}

/// The controller child: ended (SIGTERM, then SIGKILL) and reaped when dropped.
struct Controller(Child);

impl Drop for Controller {
    fn drop(&mut self) {
        // SAFETY: kill has no memory-safety preconditions; the pid is our unreaped child.
        unsafe {
            libc::kill(self.0.id() as libc::pid_t, libc::SIGTERM);
        }
        let end = Instant::now() + Duration::from_secs(5);
        while Instant::now() < end {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Drives `ticks` states through the controller and samples its memory.
fn measure(o: &Options, endpoint: &Endpoint) -> Result<(Vec<Sample>, u64), String> {
    let child = Command::new(&o.controller_bin)
        .arg("run")
        .arg("--config")
        .arg(&o.config)
        .arg("--robot")
        .arg(&o.robot)
        .arg("--ipc-prefix")
        .arg(endpoint.prefix.as_deref().unwrap_or_default())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .map_err(|e| format!("cannot start {}: {e}", o.controller_bin.display()))?;
    let controller = Controller(child);
    let pid = controller.0.id();
    let robot = Robot::open(endpoint)?;
    robot.wait_ready()?;
    let mut samples = Vec::new();
    let mut fallbacks = 0;
    let start = Instant::now();
    for seq in 1..=o.ticks {
        robot.send(&standing(seq))?;
        if robot.plan_for(seq)?.status == PlanStatus::Fallback {
            fallbacks += 1;
        }
        if MARKS.contains(&seq) || seq == o.ticks {
            let (rss_kib, hwm_kib) = rss_kib(pid)?;
            let s = Sample {
                tick: seq,
                rss_kib,
                hwm_kib,
                elapsed_s: start.elapsed().as_secs_f64(),
            };
            println!(
                "tick {}: VmRSS {:.1} MiB, VmHWM {:.1} MiB ({:.0} s)",
                s.tick,
                s.rss_kib as f64 / 1024.0,
                s.hwm_kib as f64 / 1024.0,
                s.elapsed_s
            );
            samples.push(s);
        }
    }
    drop(controller);
    drop(robot);
    let _ = remove_domain_if_empty(endpoint);
    Ok((samples, fallbacks))
}

/// Runs git in the working directory; its trimmed output, or `None` outside a repository.
fn git(args: &[&str]) -> Option<String> {
    Command::new("git")
        .args(args)
        .current_dir(work_dir())
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

/// The CPU model from `/proc/cpuinfo`, or `unknown`.
fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".to_string())
}

/// Now as an ISO 8601 UTC date and time.
fn utc_now() -> String {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Civil date from days since 1970-01-01 (proleptic Gregorian calendar).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3_600,
        rem % 3_600 / 60,
        rem % 60
    )
}

/// A path as written in the result: relative to the working directory when inside it, else its
/// file name (no machine paths in the result).
fn shown(path: &Path) -> String {
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let (p, root) = (abs(path), abs(&work_dir()));
    p.strip_prefix(&root).map_or_else(
        |_| {
            p.file_name()
                .map_or(String::new(), |f| f.to_string_lossy().into_owned())
        },
        |r| r.display().to_string(),
    )
}

fn run() -> Result<bool, String> {
    let o = parse_options()?;
    let cfg = ControllerConfig::load(&o.config).map_err(|e| e.to_string())?;
    let endpoint = Endpoint {
        prefix: Some(format!("memory{}_", std::process::id())),
        ..Endpoint::default()
    };
    let (samples, fallbacks) = measure(&o, &endpoint)?;
    let (first, last) = (&samples[0], &samples[samples.len() - 1]);
    let growth = last.rss_kib as i64 - first.rss_kib as i64;
    let leak = growth > GROWTH_LIMIT_KIB as i64;
    let json = serde_json::json!({
        "format": "miqp-memory/1",
        "meta": {
            // The commit this program was built from, and whether the checkout differs from it
            // (as in `controller bench`'s meta).
            "commit": env!("MIQP_GIT_COMMIT"),
            "dirty": match git(&["rev-parse", "--short", "HEAD"]) {
                Some(head) if head != env!("MIQP_GIT_COMMIT") => true,
                Some(_) => git(&["status", "--porcelain"]).is_some_and(|s| !s.is_empty()),
                None => false,
            },
            "date": utc_now(),
            "cpu_model": cpu_model(),
            "cpus": std::thread::available_parallelism().map_or(1, |n| n.get()),
            "threads": cfg.solver.threads,
            "config": shown(&o.config),
            "robot": shown(&o.robot),
        },
        "ticks": o.ticks,
        "fallbacks": fallbacks,
        "samples": samples.iter().map(|s| serde_json::json!({
            "tick": s.tick,
            "vm_rss_kib": s.rss_kib,
            "vm_hwm_kib": s.hwm_kib,
            "elapsed_s": s.elapsed_s,
        })).collect::<Vec<_>>(),
        "rss_growth_kib": growth,
        "growth_limit_kib": GROWTH_LIMIT_KIB,
        "leak": leak,
    });
    let text = serde_json::to_string_pretty(&json).expect("JSON values serialise") + "\n";
    match &o.out {
        Some(path) => {
            std::fs::write(path, &text).map_err(|e| format!("{}: {e}", path.display()))?;
            println!("wrote {}", path.display());
        }
        None => print!("{text}"),
    }
    if leak {
        eprintln!(
            "resident memory grew from {} KiB at tick {} to {} KiB at tick {}",
            first.rss_kib, first.tick, last.rss_kib, last.tick
        );
    }
    Ok(!leak)
}

fn main() {
    match run() {
        Ok(true) => {}
        Ok(false) => std::process::exit(1),
        Err(e) => {
            eprintln!("memory: {e}");
            std::process::exit(2);
        }
    }
}

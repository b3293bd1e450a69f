//! `controller check-rt`: does this machine grant what the controller file's `[runtime]` asks?
//!
//! Each setting is one [`Check`] with a [`Verdict`]: `ok`, `warning` (it works, but the timing
//! will be worse than it could be, or the configuration does not ask for the setting) or `fail`
//! (the configuration asks for something this machine does not grant: `controller run` would
//! start and warn, but would not be real time as configured). Every verdict that is not `ok`
//! comes with its fix in one line.
//!
//! - [`facts`]: what is read and tried on the machine (the trials are undone or run on a
//!   throwaway thread);
//! - [`verdicts`]: the decisions, on given facts;
//! - [`parse`]: the kernel's text formats.
//!
//! The checks are: locked memory, `SCHED_FIFO` at the configured priorities, the kernel's
//! real-time throttling, the CPUs of `cpu_affinity` (online, pinning permitted, enough for the
//! solver threads), their isolation (`isolcpus`, `nohz_full`, default IRQ affinity), their
//! frequency governor, the clock source, the kernel's preemption model, room in `/dev/shm` for
//! the iceoryx2 services ([`shm_estimate`]), and whether logind would remove the user's shared
//! memory at logout.

pub mod facts;
pub mod parse;
pub mod verdicts;

#[cfg(test)]
mod tests;

use std::fmt;

use shared_types::{Plan, RobotState, Telemetry};

use crate::config::ControllerConfig;
pub use facts::Facts;

/// CPU indices are below this (the kernel's `cpu_set_t`).
pub const CPU_LIMIT: usize = crate::config::CPU_INDEX_LIMIT as usize;

/// `/dev/shm` with less free space than this many times [`shm_estimate`] is a warning.
pub const SHM_MARGIN: u64 = 4;

/// What a check found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Verdict {
    /// Granted as configured.
    Ok,
    /// Works, but not as well as it could, or not asked for.
    Warning,
    /// The configuration asks for it and this machine does not grant it.
    Fail,
}

impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Verdict::Ok => "ok",
            Verdict::Warning => "warning",
            Verdict::Fail => "fail",
        })
    }
}

/// One checked setting.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Check {
    /// What was checked (short, fixed).
    pub name: &'static str,
    /// The verdict.
    pub verdict: Verdict,
    /// What was found.
    pub detail: String,
    /// How to put it right (for a warning or a failure).
    pub fix: Option<String>,
}

impl Check {
    fn ok(name: &'static str, detail: impl Into<String>) -> Check {
        Check {
            name,
            verdict: Verdict::Ok,
            detail: detail.into(),
            fix: None,
        }
    }

    fn warning(name: &'static str, detail: impl Into<String>, fix: impl Into<String>) -> Check {
        Check {
            name,
            verdict: Verdict::Warning,
            detail: detail.into(),
            fix: Some(fix.into()),
        }
    }

    fn fail(name: &'static str, detail: impl Into<String>, fix: impl Into<String>) -> Check {
        Check {
            name,
            verdict: Verdict::Fail,
            ..Check::warning(name, detail, fix)
        }
    }
}

/// What the controller file asks of the machine.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Asked {
    /// `[runtime] mlockall`.
    pub mlockall: bool,
    /// `[runtime] sched_fifo_priority` (0 = not asked).
    pub priority: i32,
    /// The watchdog thread runs (`[runtime] hard_deadline_ms > 0`), one priority above.
    pub watchdog: bool,
    /// `[runtime] cpu_affinity`.
    pub cpus: Vec<i64>,
    /// `[solver] threads`.
    pub threads: usize,
}

impl Asked {
    /// What `cfg` asks.
    pub fn from_config(cfg: &ControllerConfig) -> Asked {
        let r = &cfg.runtime;
        Asked {
            mlockall: r.mlockall,
            priority: r.sched_fifo_priority,
            watchdog: r.hard_deadline_ms > 0.0,
            cpus: r.cpu_affinity.as_slice().to_vec(),
            threads: cfg.solver.threads,
        }
    }
}

/// Every check of one machine against one configuration.
#[derive(Clone, Debug)]
pub struct Report {
    /// The checks, in a fixed order.
    pub checks: Vec<Check>,
}

impl Report {
    /// Reads and tries the machine for `cfg` (see [`Facts::probe`]).
    pub fn of_machine(cfg: &ControllerConfig) -> Report {
        let asked = Asked::from_config(cfg);
        let facts = Facts::probe(&cfg.runtime, asked.watchdog);
        Report::decide(&asked, &facts)
    }

    /// The checks of `facts` against `asked`.
    pub fn decide(asked: &Asked, facts: &Facts) -> Report {
        Report {
            checks: verdicts::all(asked, facts),
        }
    }

    /// How many checks have the verdict `v`.
    pub fn count(&self, v: Verdict) -> usize {
        self.checks.iter().filter(|c| c.verdict == v).count()
    }

    /// Everything the configuration asks for is granted (warnings allowed).
    pub fn honoured(&self) -> bool {
        self.count(Verdict::Fail) == 0
    }
}

/// Width of the verdict and name columns.
const VERDICT_WIDTH: usize = 8;
const NAME_WIDTH: usize = 18;

impl fmt::Display for Report {
    /// One line per check (`verdict  name  detail`), a `fix:` line under each that is not ok,
    /// and the summary line.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for c in &self.checks {
            let verdict = c.verdict.to_string();
            writeln!(
                f,
                "{verdict:<VERDICT_WIDTH$} {:<NAME_WIDTH$} {}",
                c.name, c.detail
            )?;
            if let Some(fix) = &c.fix {
                writeln!(f, "{:VERDICT_WIDTH$} {:<NAME_WIDTH$} fix: {fix}", "", "")?;
            }
        }
        write!(
            f,
            "summary: {} ok, {} warning, {} fail: {}",
            self.count(Verdict::Ok),
            self.count(Verdict::Warning),
            self.count(Verdict::Fail),
            if self.honoured() {
                "this machine grants what the configuration asks"
            } else {
                "this machine does NOT grant what the configuration asks"
            }
        )
    }
}

/// Allowance per sample for iceoryx2's chunk headers and alignment (bytes).
const CHUNK_OVERHEAD: u64 = 256;
/// Allowance for the services' management segments, the event services and the nodes (bytes).
const MANAGEMENT: u64 = 256 * 1024;

/// The bytes of `/dev/shm` the six services of one controller and its robot side take (with
/// every velocity command publisher there may be): every
/// publisher's data segment holds `max_subscribers × (subscriber buffer + borrowed samples) +
/// loaned samples` samples (iceoryx2's rule, with its default settings, which the protocol
/// keeps but for the buffer and the publisher counts), plus an allowance for the management
/// segments, the event services and the nodes.
pub fn shm_estimate() -> u64 {
    use shared_types::services::{
        COMMAND_PUBLISHERS, PLAN_PUBLISHERS, STATE_PUBLISHERS, SUBSCRIBER_BUFFER,
    };
    let d = iceoryx2::config::Config::default()
        .defaults
        .publish_subscribe;
    let samples = (d.max_subscribers * (SUBSCRIBER_BUFFER + d.subscriber_max_borrowed_samples)
        + d.publisher_max_loaned_samples) as u64;
    let segment = |size: usize, publishers: usize| {
        samples * (size as u64 + CHUNK_OVERHEAD) * publishers as u64
    };
    segment(size_of::<Plan>(), PLAN_PUBLISHERS)
        + segment(size_of::<RobotState>(), STATE_PUBLISHERS)
        + segment(size_of::<Telemetry>(), 1)
        + segment(
            size_of::<shared_types::VelocityCommand>(),
            COMMAND_PUBLISHERS,
        )
        + MANAGEMENT
}

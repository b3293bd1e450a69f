//! `[runtime]` of the controller file: the settings of the `controller run` process
//! ([`RuntimeConfig`], with the CPU list of its affinity, [`CpuList`]). Validated with the rest
//! of the file in [`super::ControllerConfig::validate`].

use std::fmt;

use serde::Deserialize;

/// Largest number of CPUs a [`CpuList`] holds.
pub const MAX_AFFINITY_CPUS: usize = 16;
/// CPU indices must be below this (the size of the kernel's `cpu_set_t`).
pub const CPU_INDEX_LIMIT: i64 = 1024;

/// A short list of CPU indices (`cpu_affinity = [2, 3]`), fixed-size so that the configuration
/// stays `Copy`. Parsing keeps the values as written; [`super::ControllerConfig::validate`] checks them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CpuList {
    cpus: [i64; MAX_AFFINITY_CPUS],
    len: usize,
    /// More entries were given than fit (reported by validation).
    pub(super) overflow: bool,
}

impl CpuList {
    /// A list of the given CPUs (at most [`MAX_AFFINITY_CPUS`] are kept).
    pub fn new(cpus: &[i64]) -> Self {
        let mut l = CpuList::default();
        for &c in cpus {
            l.push(c);
        }
        l
    }

    fn push(&mut self, c: i64) {
        if self.len < MAX_AFFINITY_CPUS {
            self.cpus[self.len] = c;
            self.len += 1;
        } else {
            self.overflow = true;
        }
    }

    /// The CPUs, as written.
    pub fn as_slice(&self) -> &[i64] {
        &self.cpus[..self.len]
    }

    /// No CPU given (no pinning).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl<'de> Deserialize<'de> for CpuList {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visit;
        impl<'de> serde::de::Visitor<'de> for Visit {
            type Value = CpuList;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a list of CPU indices, e.g. [2, 3]")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<CpuList, A::Error> {
                let mut l = CpuList::default();
                while let Some(c) = seq.next_element::<i64>()? {
                    l.push(c);
                }
                Ok(l)
            }
        }
        d.deserialize_seq(Visit)
    }
}

/// The `controller run` process: real-time settings, the deadline watchdog, the allocation pool,
/// logging and debug knobs (`[runtime]`, optional: every field has a default).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RuntimeConfig {
    /// Lock all memory (`mlockall`) after start-up; only a warning when not permitted.
    pub mlockall: bool,
    /// `SCHED_FIFO` priority of the control thread (1–98; the watchdog thread runs one above);
    /// 0 = leave the scheduler alone.
    pub sched_fifo_priority: i32,
    /// CPUs the control, solver helper and watchdog threads are pinned to; empty = no pinning.
    pub cpu_affinity: CpuList,
    /// Guard of the guard: when no plan answered a state within this time after it was received
    /// (ms), the watchdog thread publishes the last valid plan as a fallback; 0 = no watchdog.
    /// Must exceed `solver.deadline_ms` when both are set.
    pub hard_deadline_ms: f64,
    /// Drop the warm start after this many consecutive failed ticks (ticks whose solve gave no
    /// plan: time limit, node limit, infeasible or numerical error).
    pub reset_warm_start_after: u32,
    /// Longest wait for a state before the loop checks for shutdown (ms); ≤ 500 so that a
    /// SIGTERM ends the process within a second.
    pub wait_timeout_ms: f64,
    /// After answering a state, poll for the next one for up to this long (µs) before blocking
    /// on `STATE_EVENT`; 0 = block at once. A robot side that answers a plan at once (lockstep)
    /// then wakes the controller without a scheduler wake-up; a spin that finds nothing costs
    /// this much CPU once per tick.
    pub spin_wait_us: f64,
    /// A session whose states stopped for longer than this is over (ms): the controller then
    /// accepts another robot side's session. It also notices a dead or closed robot side
    /// (iceoryx2's dead-node detection, its state publisher gone) while states are missing.
    pub session_timeout_ms: f64,
    /// A state whose time lies more than this after the last accepted one starts the tick
    /// afresh (contact history, warm start, last valid plan), counted as a time jump (s).
    pub max_time_jump_s: f64,
    /// A live velocity command ([`shared_types::VelocityCommand`]) not repeated for longer than
    /// this (ms) times out: the velocity reference falls to zero (a lost joystick stops the
    /// robot) and stays zero until the next command.
    pub command_timeout_ms: f64,
    /// A controlled stop (SIGTERM, SIGINT, `controller cmd --stop`) waits at most this long
    /// for the robot to come to rest before the process exits anyway (s); 0 = exit at once.
    pub stop_timeout_s: f64,
    /// Size of the real-time allocation pool that serves the steady state (KiB).
    pub alloc_pool_kib: usize,
    /// Log a debug summary of the counters every this many ticks (outside the tick); 0 = never.
    pub log_every_ticks: u64,
    /// Debug: sleep `debug_delay_ms` inside every N-th tick, before the solve; 0 = off.
    pub debug_delay_every: u64,
    /// Debug: the injected delay (ms).
    pub debug_delay_ms: f64,
    /// Debug: each `debug_delay_every`-th tick starts a run of this many consecutive delayed
    /// ticks (1 = isolated delays); between 1 and `debug_delay_every`.
    pub debug_delay_burst: u64,
}

impl Default for RuntimeConfig {
    fn default() -> Self {
        RuntimeConfig {
            mlockall: true,
            sched_fifo_priority: 0,
            cpu_affinity: CpuList::default(),
            hard_deadline_ms: 0.0,
            reset_warm_start_after: 3,
            wait_timeout_ms: 100.0,
            spin_wait_us: 250.0,
            session_timeout_ms: 200.0,
            max_time_jump_s: 1.0,
            command_timeout_ms: 500.0,
            stop_timeout_s: 5.0,
            alloc_pool_kib: 8192,
            log_every_ticks: 0,
            debug_delay_every: 0,
            debug_delay_ms: 0.0,
            debug_delay_burst: 1,
        }
    }
}

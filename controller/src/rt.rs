//! Real-time settings of the operating system: locked memory, `SCHED_FIFO` priority and CPU
//! affinity.
//!
//! This module owns the three system calls and the decision what to do when one is not
//! permitted: the controller keeps running (a development machine rarely grants them) and each
//! function returns a [`RtOutcome`] whose [`RtOutcome::Warning`] says clearly what was not done,
//! why, and what would permit it; the caller logs it. Everything here is called once, at the end
//! of start-up: it formats messages and must not be called from the control tick.

use std::fmt;

use crate::config::CpuList;

/// What a real-time setting did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RtOutcome {
    /// The setting is in force; the text says what was done.
    Applied(String),
    /// Nothing was asked for.
    Off,
    /// The setting could not be applied (or only partly); the text says what, why and how to
    /// permit it.
    Warning(String),
}

impl fmt::Display for RtOutcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RtOutcome::Applied(m) | RtOutcome::Warning(m) => f.write_str(m),
            RtOutcome::Off => f.write_str("off"),
        }
    }
}

fn errno_text() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Capability number `bit` is in the effective set (Linux; false when unknown).
pub(crate) fn has_capability(bit: u32) -> bool {
    let Ok(status) = std::fs::read_to_string("/proc/self/status") else {
        return false;
    };
    status
        .lines()
        .find_map(|l| l.strip_prefix("CapEff:"))
        .and_then(|v| u64::from_str_radix(v.trim(), 16).ok())
        .is_some_and(|caps| caps >> bit & 1 == 1)
}

/// `CAP_IPC_LOCK`: lock any amount of memory.
pub(crate) const CAP_IPC_LOCK: u32 = 14;
/// `CAP_SYS_NICE`: real-time priorities beyond `RLIMIT_RTPRIO`.
pub(crate) const CAP_SYS_NICE: u32 = 23;

/// The soft limit of `resource` (`RLIMIT_MEMLOCK` in bytes, `RLIMIT_RTPRIO` a priority), `None`
/// when unlimited; 0 when it cannot be read.
pub(crate) fn soft_limit(resource: libc::__rlimit_resource_t) -> Option<u64> {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: `r` is a valid out-pointer.
    if unsafe { libc::getrlimit(resource, &mut r) } != 0 {
        return Some(0);
    }
    // `rlim_t` is `u64` on the 64-bit targets we build for, `u32` on some 32-bit ones.
    #[allow(clippy::useless_conversion)]
    let cur = u64::from(r.rlim_cur);
    (r.rlim_cur != libc::RLIM_INFINITY).then_some(cur)
}

/// The soft `RLIMIT_MEMLOCK` (bytes), `None` when unlimited.
fn memlock_limit() -> Option<u64> {
    soft_limit(libc::RLIMIT_MEMLOCK)
}

/// Locks the process's memory (`mlockall`), so that no page fault happens on the control tick.
///
/// With `CAP_IPC_LOCK` or an unlimited `RLIMIT_MEMLOCK` it locks current and future pages
/// (`MCL_CURRENT | MCL_FUTURE`). Otherwise future pages are not locked, because with a finite
/// limit a later mapping (iceoryx2 maps the shared memory of every peer that connects) would fail
/// once the limit is reached; only the pages mapped now are locked, if they fit, and the outcome
/// is a warning.
pub fn lock_memory(on: bool) -> RtOutcome {
    if !on {
        return RtOutcome::Off;
    }
    let limit = memlock_limit();
    let privileged = has_capability(CAP_IPC_LOCK) || limit.is_none();
    if privileged {
        // SAFETY: plain system call.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
            return RtOutcome::Applied("mlockall: current and future pages locked".to_string());
        }
        return RtOutcome::Warning(format!(
            "mlockall(MCL_CURRENT | MCL_FUTURE) failed: {}; memory is NOT locked, page faults \
             may delay control ticks",
            errno_text()
        ));
    }
    let limit = limit.unwrap_or(0);
    // SAFETY: plain system call.
    if unsafe { libc::mlockall(libc::MCL_CURRENT) } == 0 {
        RtOutcome::Warning(format!(
            "mlockall: only the pages mapped now are locked; future mappings are not (no \
             CAP_IPC_LOCK and RLIMIT_MEMLOCK is {} KiB; raise it with `ulimit -l unlimited` or \
             grant CAP_IPC_LOCK to lock everything)",
            limit / 1024
        ))
    } else {
        RtOutcome::Warning(format!(
            "mlockall not permitted: {}; memory is NOT locked (RLIMIT_MEMLOCK is {} KiB, the \
             process needs more; raise it with `ulimit -l unlimited` or grant CAP_IPC_LOCK)",
            errno_text(),
            limit / 1024
        ))
    }
}

/// Runs the calling thread under `SCHED_FIFO` at `priority` (1–99); 0 leaves the scheduler
/// alone.
pub fn set_fifo_priority(priority: i32) -> RtOutcome {
    if priority == 0 {
        return RtOutcome::Off;
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: the calling thread's handle and a valid parameter block.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc == 0 {
        RtOutcome::Applied(format!("SCHED_FIFO priority {priority}"))
    } else {
        RtOutcome::Warning(format!(
            "SCHED_FIFO priority {priority} not permitted: {}; the thread keeps the default \
             scheduler (needs CAP_SYS_NICE or an RLIMIT_RTPRIO of at least {priority})",
            std::io::Error::from_raw_os_error(rc)
        ))
    }
}

/// Pins the calling thread to `cpus`; an empty list leaves the affinity alone.
pub fn set_affinity(cpus: &CpuList) -> RtOutcome {
    if cpus.is_empty() {
        return RtOutcome::Off;
    }
    // SAFETY: an all-zero cpu_set_t is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus.as_slice() {
        // SAFETY: `c` is below CPU_SETSIZE (checked by the configuration).
        unsafe { libc::CPU_SET(c as usize, &mut set) };
    }
    // SAFETY: the calling thread (0) and a valid set of the right size.
    let rc = unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) };
    if rc == 0 {
        RtOutcome::Applied(format!("pinned to CPUs {:?}", cpus.as_slice()))
    } else {
        RtOutcome::Warning(format!(
            "CPU affinity {:?} not applied: {}; the thread may run on any CPU (are these CPUs \
             online and allowed for this process?)",
            cpus.as_slice(),
            errno_text()
        ))
    }
}

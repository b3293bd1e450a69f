//! What `controller check-rt` finds out about the machine: files of `/proc` and `/sys`, resource
//! limits, capabilities, and trials of the settings the configuration asks for (a `mlockall`
//! undone at once, `SCHED_FIFO` and CPU pinning on a throwaway thread). Everything the decisions
//! need is kept as read, so that [`super::verdicts`] can be tested on given contents.

use std::path::Path;

use crate::config::RuntimeConfig;
use crate::rt;

/// Locked memory: the limit, the capability, and the trial.
#[derive(Clone, Debug, Default)]
pub struct MemoryFacts {
    /// Soft `RLIMIT_MEMLOCK` in bytes; `None` = unlimited.
    pub memlock_limit: Option<u64>,
    /// `CAP_IPC_LOCK` is in the effective set.
    pub cap_ipc_lock: bool,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`, undone at once: tried only when the controller
    /// would try it (capability or unlimited limit), `None` otherwise.
    pub trial: Option<Result<(), String>>,
}

/// Real-time scheduling: the limit, the capability, the trials, the kernel's throttling.
#[derive(Clone, Debug, Default)]
pub struct SchedFacts {
    /// Soft `RLIMIT_RTPRIO`; `None` = unlimited.
    pub rtprio_limit: Option<u64>,
    /// `CAP_SYS_NICE` is in the effective set.
    pub cap_sys_nice: bool,
    /// `SCHED_FIFO` at each priority the controller's threads use, tried on a throwaway thread.
    pub trials: Vec<(i32, Result<(), String>)>,
    /// `/proc/sys/kernel/sched_rt_runtime_us`.
    pub rt_runtime_us: Option<String>,
    /// `/proc/sys/kernel/sched_rt_period_us`.
    pub rt_period_us: Option<String>,
}

/// The CPUs: which exist, which this process may use, which are isolated, how they are clocked.
#[derive(Clone, Debug, Default)]
pub struct CpuFacts {
    /// `/sys/devices/system/cpu/online`.
    pub online: Option<String>,
    /// `/sys/devices/system/cpu/isolated`.
    pub isolated: Option<String>,
    /// `/sys/devices/system/cpu/nohz_full` (absent without `CONFIG_NO_HZ_FULL`).
    pub nohz_full: Option<String>,
    /// `/proc/irq/default_smp_affinity`.
    pub default_irq_affinity: Option<String>,
    /// Pinning a throwaway thread to the configured CPUs; `None` when none are configured.
    pub pin_trial: Option<Result<(), String>>,
    /// `scaling_governor` of each online CPU (`None`: no cpufreq for that CPU).
    pub governors: Vec<(usize, Option<String>)>,
    /// `/sys/devices/system/clocksource/clocksource0/current_clocksource`.
    pub clocksource: Option<String>,
    /// `…/available_clocksource`.
    pub available_clocksources: Option<String>,
}

/// Shared memory for iceoryx2.
#[derive(Clone, Debug)]
pub struct ShmFacts {
    /// Bytes available to this user under `/dev/shm` (`statvfs`), or why it could not be read.
    pub available: Result<u64, String>,
    /// What the controller's services need, [`super::shm_estimate`].
    pub needed: u64,
}

/// The kernel.
#[derive(Clone, Debug, Default)]
pub struct KernelFacts {
    /// `uname -r`.
    pub release: String,
    /// `uname -v` (names the preemption model: `PREEMPT_RT`, `PREEMPT`, `PREEMPT_DYNAMIC`).
    pub version: String,
    /// `/sys/kernel/realtime` (`1` on a PREEMPT_RT kernel).
    pub realtime: Option<String>,
    /// `/sys/kernel/debug/sched/preempt` (the active model of a PREEMPT_DYNAMIC kernel; needs
    /// debugfs and root).
    pub preempt: Option<String>,
    /// `/proc/cmdline`.
    pub cmdline: Option<String>,
}

/// Whose shared memory this is, and whether logind removes it at logout.
#[derive(Clone, Debug, Default)]
pub struct UserFacts {
    /// The real user id.
    pub uid: u32,
    /// `/etc/login.defs`.
    pub login_defs: Option<String>,
    /// `logind.conf` and its drop-ins, in the order logind reads them.
    pub logind: Vec<String>,
}

/// Everything [`super::verdicts`] decides on.
#[derive(Clone, Debug)]
pub struct Facts {
    /// Locked memory.
    pub memory: MemoryFacts,
    /// Real-time scheduling.
    pub sched: SchedFacts,
    /// CPUs.
    pub cpus: CpuFacts,
    /// `/dev/shm`.
    pub shm: ShmFacts,
    /// The kernel.
    pub kernel: KernelFacts,
    /// The user.
    pub user: UserFacts,
}

fn read(path: impl AsRef<Path>) -> Option<String> {
    std::fs::read_to_string(path).ok()
}

fn os_error(rc: i32) -> String {
    std::io::Error::from_raw_os_error(rc).to_string()
}

/// `mlockall(MCL_CURRENT | MCL_FUTURE)` then `munlockall`.
fn try_mlockall() -> Result<(), String> {
    // SAFETY: plain system calls; the lock is undone at once.
    unsafe {
        if libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) != 0 {
            return Err(std::io::Error::last_os_error().to_string());
        }
        libc::munlockall();
    }
    Ok(())
}

/// On a thread of its own that ends at once: `SCHED_FIFO` at each of `priorities`, then pinning
/// to `cpus` (when any).
type TrialResults = (Vec<(i32, Result<(), String>)>, Option<Result<(), String>>);

fn try_on_thread(priorities: Vec<i32>, cpus: Vec<usize>) -> TrialResults {
    let tried = priorities.clone();
    let run = move || {
        let fifo = tried
            .iter()
            .map(|&p| {
                let param = libc::sched_param { sched_priority: p };
                // SAFETY: this thread's handle and a valid parameter block.
                let rc = unsafe {
                    libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param)
                };
                (p, if rc == 0 { Ok(()) } else { Err(os_error(rc)) })
            })
            .collect();
        let pin = (!cpus.is_empty()).then(|| {
            // SAFETY: an all-zero cpu_set_t is the empty set.
            let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
            for &c in &cpus {
                // SAFETY: `c` is below CPU_SETSIZE (checked by the configuration).
                unsafe { libc::CPU_SET(c, &mut set) };
            }
            // SAFETY: this thread (0) and a valid set of the right size.
            let rc =
                unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) };
            if rc == 0 {
                Ok(())
            } else {
                Err(std::io::Error::last_os_error().to_string())
            }
        });
        (fifo, pin)
    };
    match std::thread::Builder::new()
        .name("check-rt".into())
        .spawn(run)
    {
        Ok(h) => h.join().unwrap_or_else(|_| (Vec::new(), None)),
        Err(e) => {
            let e = format!("cannot start the trial thread: {e}");
            (
                priorities.iter().map(|&p| (p, Err(e.clone()))).collect(),
                Some(Err(e)),
            )
        }
    }
}

fn shm_available(dir: &str) -> Result<u64, String> {
    let path = std::ffi::CString::new(dir).map_err(|e| e.to_string())?;
    // SAFETY: an all-zero statvfs is a valid out-buffer.
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: a NUL-terminated path and a valid out-buffer.
    if unsafe { libc::statvfs(path.as_ptr(), &mut s) } != 0 {
        return Err(std::io::Error::last_os_error().to_string());
    }
    #[allow(clippy::useless_conversion)]
    Ok(u64::from(s.f_bavail) * u64::from(s.f_frsize))
}

fn uname() -> (String, String) {
    // SAFETY: an all-zero utsname is a valid out-buffer.
    let mut u: libc::utsname = unsafe { std::mem::zeroed() };
    // SAFETY: a valid out-buffer.
    if unsafe { libc::uname(&mut u) } != 0 {
        return (String::new(), String::new());
    }
    let text = |f: &[libc::c_char]| {
        let bytes: Vec<u8> = f
            .iter()
            .take_while(|&&c| c != 0)
            .map(|&c| c as u8)
            .collect();
        String::from_utf8_lossy(&bytes).into_owned()
    };
    (text(&u.release), text(&u.version))
}

fn logind_files() -> Vec<String> {
    let mut files: Vec<String> = read("/etc/systemd/logind.conf").into_iter().collect();
    let mut dropins: Vec<_> = [
        "/usr/lib/systemd/logind.conf.d",
        "/etc/systemd/logind.conf.d",
    ]
    .iter()
    .filter_map(|d| std::fs::read_dir(d).ok())
    .flatten()
    .filter_map(Result::ok)
    .map(|e| e.path())
    .filter(|p| p.extension().is_some_and(|x| x == "conf"))
    .collect();
    // logind reads the drop-ins of all directories sorted by file name.
    dropins.sort_by(|a, b| a.file_name().cmp(&b.file_name()));
    files.extend(dropins.iter().filter_map(read));
    files
}

impl Facts {
    /// Reads the machine and tries what `rtc` asks for (`watchdog`: the watchdog thread runs one
    /// priority above the control thread).
    pub fn probe(rtc: &RuntimeConfig, watchdog: bool) -> Facts {
        let memlock_limit = rt::soft_limit(libc::RLIMIT_MEMLOCK);
        let cap_ipc_lock = rt::has_capability(rt::CAP_IPC_LOCK);
        let trial = (rtc.mlockall && (cap_ipc_lock || memlock_limit.is_none())).then(try_mlockall);
        let mut priorities = Vec::new();
        if rtc.sched_fifo_priority > 0 {
            priorities.push(rtc.sched_fifo_priority);
            if watchdog {
                priorities.push(rtc.sched_fifo_priority + 1);
            }
        }
        let pin: Vec<usize> = rtc
            .cpu_affinity
            .as_slice()
            .iter()
            .filter_map(|&c| usize::try_from(c).ok())
            .collect();
        let (trials, pin_trial) = try_on_thread(priorities, pin);
        let sys = "/sys/devices/system";
        let online = read(format!("{sys}/cpu/online"));
        let online_set = online
            .as_deref()
            .and_then(|t| super::parse::cpu_list(t).ok())
            .unwrap_or_default();
        let governors = online_set
            .iter()
            .map(|&c| {
                (
                    c,
                    read(format!("{sys}/cpu/cpu{c}/cpufreq/scaling_governor")),
                )
            })
            .collect();
        let (release, version) = uname();
        Facts {
            memory: MemoryFacts {
                memlock_limit,
                cap_ipc_lock,
                trial,
            },
            sched: SchedFacts {
                rtprio_limit: rt::soft_limit(libc::RLIMIT_RTPRIO),
                cap_sys_nice: rt::has_capability(rt::CAP_SYS_NICE),
                trials,
                rt_runtime_us: read("/proc/sys/kernel/sched_rt_runtime_us"),
                rt_period_us: read("/proc/sys/kernel/sched_rt_period_us"),
            },
            cpus: CpuFacts {
                online,
                isolated: read(format!("{sys}/cpu/isolated")),
                nohz_full: read(format!("{sys}/cpu/nohz_full")),
                default_irq_affinity: read("/proc/irq/default_smp_affinity"),
                pin_trial,
                governors,
                clocksource: read(format!(
                    "{sys}/clocksource/clocksource0/current_clocksource"
                )),
                available_clocksources: read(format!(
                    "{sys}/clocksource/clocksource0/available_clocksource"
                )),
            },
            shm: ShmFacts {
                available: shm_available("/dev/shm"),
                needed: super::shm_estimate(),
            },
            kernel: KernelFacts {
                release,
                version,
                realtime: read("/sys/kernel/realtime"),
                preempt: read("/sys/kernel/debug/sched/preempt"),
                cmdline: read("/proc/cmdline"),
            },
            user: UserFacts {
                // SAFETY: getuid cannot fail.
                uid: unsafe { libc::getuid() },
                login_defs: read("/etc/login.defs"),
                logind: logind_files(),
            },
        }
    }
}

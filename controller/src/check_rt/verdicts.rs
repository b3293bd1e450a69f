//! The decisions of `controller check-rt`: from [`Facts`] and what the configuration asks
//! ([`Asked`]), one [`Check`] per setting. A `fail` only where the configuration asks for
//! something this machine does not grant; what it does not ask for, and what would only make
//! the timing worse, is a `warning`.

use std::collections::BTreeSet;

use super::facts::{CpuFacts, Facts, KernelFacts, MemoryFacts, SchedFacts, ShmFacts, UserFacts};
use super::parse::{self, cpus_named, format_cpus};
use super::{Asked, Check};

/// Every check, in the order they are printed.
pub fn all(asked: &Asked, f: &Facts) -> Vec<Check> {
    vec![
        memory(asked, &f.memory),
        fifo(asked, &f.sched),
        throttling(asked, &f.sched),
        affinity(asked, &f.cpus),
        isolation(asked, &f.cpus, &f.kernel),
        governor(asked, &f.cpus),
        clock_source(&f.cpus),
        preemption(&f.kernel),
        shm(&f.shm),
        ipc_lifetime(&f.user),
    ]
}

fn kib(bytes: u64) -> String {
    format!("{} KiB", bytes / 1024)
}

/// `[runtime] mlockall`: the controller locks current and future pages only with
/// `CAP_IPC_LOCK` or an unlimited `RLIMIT_MEMLOCK` (`controller::rt::lock_memory`).
pub fn memory(asked: &Asked, m: &MemoryFacts) -> Check {
    const NAME: &str = "memory lock";
    const FIX: &str = "LimitMEMLOCK=infinity in the unit (deploy/), `ulimit -l unlimited`, or \
                       grant CAP_IPC_LOCK";
    if !asked.mlockall {
        return Check::warning(
            NAME,
            "not asked ([runtime] mlockall = false): page faults may delay control ticks",
            "set [runtime] mlockall = true",
        );
    }
    let why = if m.cap_ipc_lock {
        "CAP_IPC_LOCK".to_string()
    } else if m.memlock_limit.is_none() {
        "RLIMIT_MEMLOCK unlimited".to_string()
    } else {
        let limit = kib(m.memlock_limit.unwrap_or(0));
        return Check::fail(
            NAME,
            format!(
                "RLIMIT_MEMLOCK is {limit} and no CAP_IPC_LOCK: the controller would lock only \
                 the pages mapped at start-up, not the later ones"
            ),
            FIX,
        );
    };
    match &m.trial {
        Some(Ok(())) => Check::ok(
            NAME,
            format!("mlockall of current and future pages permitted ({why}; tried and undone)"),
        ),
        Some(Err(e)) => Check::fail(
            NAME,
            format!("mlockall(MCL_CURRENT | MCL_FUTURE) failed although {why}: {e}"),
            FIX,
        ),
        None => Check::fail(NAME, "mlockall was not tried", FIX),
    }
}

/// `[runtime] sched_fifo_priority`: `SCHED_FIFO` at the control thread's priority, and one above
/// for the watchdog, tried on a throwaway thread.
pub fn fifo(asked: &Asked, s: &SchedFacts) -> Check {
    const NAME: &str = "SCHED_FIFO";
    let p = asked.priority;
    if p == 0 {
        return Check::warning(
            NAME,
            "not asked ([runtime] sched_fifo_priority = 0): the control thread runs under the \
             default scheduler, behind any busy process",
            "set [runtime] sched_fifo_priority (e.g. 80) and grant LimitRTPRIO in the unit",
        );
    }
    let top = if asked.watchdog { p + 1 } else { p };
    let limit = s
        .rtprio_limit
        .map_or("unlimited".to_string(), |l| l.to_string());
    let refused: Vec<String> = s
        .trials
        .iter()
        .filter_map(|(prio, r)| r.as_ref().err().map(|e| format!("{prio}: {e}")))
        .collect();
    if s.trials.is_empty() {
        return Check::fail(NAME, "not tried", "report this as a bug");
    }
    if refused.is_empty() {
        let what = if asked.watchdog {
            format!("priorities {p} (control, solver helpers) and {top} (watchdog)")
        } else {
            format!("priority {p} (control, solver helpers)")
        };
        return Check::ok(
            NAME,
            format!("{what} permitted (tried on a throwaway thread)"),
        );
    }
    let limit_allows = s.cap_sys_nice || s.rtprio_limit.is_none_or(|l| l >= top as u64);
    let fix = if limit_allows {
        "the limit permits it but the kernel refused: give the service's cgroup real-time runtime \
         (cpu.rt_runtime_us, CONFIG_RT_GROUP_SCHED) and check sched_rt_runtime_us"
            .to_string()
    } else {
        format!(
            "LimitRTPRIO={top} in the unit (deploy/), `ulimit -r {top}` (limits.conf `rtprio`), or \
             grant CAP_SYS_NICE"
        )
    };
    Check::fail(
        NAME,
        format!(
            "refused at {} (RLIMIT_RTPRIO {limit}, CAP_SYS_NICE {})",
            refused.join(", "),
            if s.cap_sys_nice { "yes" } else { "no" }
        ),
        fix,
    )
}

/// The kernel's real-time throttling (`sched_rt_runtime_us` per `sched_rt_period_us`).
pub fn throttling(asked: &Asked, s: &SchedFacts) -> Check {
    const NAME: &str = "RT throttling";
    let num = |t: &Option<String>| t.as_deref().and_then(|t| t.trim().parse::<i64>().ok());
    let (Some(runtime), period) = (num(&s.rt_runtime_us), num(&s.rt_period_us)) else {
        return Check::warning(
            NAME,
            "cannot read /proc/sys/kernel/sched_rt_runtime_us",
            "check that /proc is mounted",
        );
    };
    let period = period.unwrap_or(1_000_000).max(1);
    if runtime < 0 {
        return Check::ok(
            NAME,
            "off (sched_rt_runtime_us = -1): a runaway real-time thread can starve its CPU",
        );
    }
    let share = runtime as f64 / period as f64;
    let detail = format!("real-time threads may run {runtime} µs of every {period} µs");
    let fix = format!(
        "sysctl kernel.sched_rt_runtime_us={} (the kernel's default, 95 %)",
        period * 95 / 100
    );
    if runtime == 0 && asked.priority > 0 {
        Check::fail(
            NAME,
            format!("{detail}: the SCHED_FIFO threads would never run"),
            fix,
        )
    } else if share < 0.5 {
        Check::warning(NAME, format!("{detail}: a long tick is throttled"), fix)
    } else {
        Check::ok(NAME, detail)
    }
}

/// The configured CPUs as indices.
fn asked_cpus(asked: &Asked) -> BTreeSet<usize> {
    asked
        .cpus
        .iter()
        .filter_map(|&c| usize::try_from(c).ok())
        .collect()
}

/// `[runtime] cpu_affinity`: the CPUs are online and a thread can be pinned to them.
pub fn affinity(asked: &Asked, c: &CpuFacts) -> Check {
    const NAME: &str = "CPU affinity";
    let cpus = asked_cpus(asked);
    if cpus.is_empty() {
        return Check::warning(
            NAME,
            "not asked ([runtime] cpu_affinity = []): the control threads may run on any CPU",
            "set [runtime] cpu_affinity to CPUs kept free for them (isolcpus)",
        );
    }
    let named = cpus_named(&cpus);
    let online = match c.online.as_deref().map(parse::cpu_list) {
        Some(Ok(o)) => o,
        Some(Err(e)) => return Check::fail(NAME, format!("cannot read the online CPUs: {e}"), "-"),
        None => {
            return Check::fail(
                NAME,
                "cannot read /sys/devices/system/cpu/online",
                "check that /sys is mounted",
            )
        }
    };
    let missing: BTreeSet<usize> = cpus.difference(&online).copied().collect();
    if !missing.is_empty() {
        return Check::fail(
            NAME,
            format!(
                "{} not online (online: {})",
                cpus_named(&missing),
                format_cpus(&online)
            ),
            "set [runtime] cpu_affinity to online CPUs",
        );
    }
    match &c.pin_trial {
        Some(Ok(())) => {}
        Some(Err(e)) => {
            return Check::fail(
                NAME,
                format!("pinning to {named} refused: {e}"),
                "allow these CPUs to the service (its cgroup's cpuset, systemd AllowedCPUs=)",
            )
        }
        None => return Check::fail(NAME, "pinning was not tried", "report this as a bug"),
    }
    if cpus.len() < asked.threads {
        return Check::warning(
            NAME,
            format!(
                "{named}: {} for {} solver threads, which then take turns",
                cpus.len(),
                asked.threads
            ),
            "give [runtime] cpu_affinity at least [solver] threads CPUs, or lower threads",
        );
    }
    Check::ok(
        NAME,
        format!("{named} online, pinning permitted (tried on a throwaway thread)"),
    )
}

/// The configured CPUs are isolated from the scheduler (`isolcpus`), the tick (`nohz_full`,
/// which implies `rcu_nocbs`) and the default IRQ affinity.
pub fn isolation(asked: &Asked, c: &CpuFacts, k: &KernelFacts) -> Check {
    const NAME: &str = "CPU isolation";
    let cpus = asked_cpus(asked);
    if cpus.is_empty() {
        return Check::warning(
            NAME,
            "no control CPUs to isolate ([runtime] cpu_affinity = [])",
            "pin the control threads ([runtime] cpu_affinity) to CPUs isolated with isolcpus=",
        );
    }
    let set = |t: &Option<String>| {
        t.as_deref()
            .and_then(|t| parse::cpu_list(t).ok())
            .unwrap_or_default()
    };
    let isolated = set(&c.isolated);
    let nohz = set(&c.nohz_full);
    let list = format_cpus(&cpus);
    // The CPUs a problem concerns, left out when it is all of them (the line names them).
    let which = |sub: &BTreeSet<usize>| {
        if *sub == cpus {
            String::new()
        } else {
            format!("{} ", cpus_named(sub))
        }
    };
    let mut problems = Vec::new();
    let not_isolated: BTreeSet<usize> = cpus.difference(&isolated).copied().collect();
    if !not_isolated.is_empty() {
        problems.push(format!(
            "{}not isolated (isolated: {})",
            which(&not_isolated),
            format_cpus(&isolated)
        ));
    }
    let ticking: BTreeSet<usize> = cpus.difference(&nohz).copied().collect();
    if !ticking.is_empty() {
        problems.push(format!(
            "{}the scheduler tick still runs (nohz_full: {})",
            which(&ticking),
            c.nohz_full
                .as_deref()
                .map_or("not built in".to_string(), |_| format_cpus(&nohz))
        ));
    }
    if let Some(Ok(irq)) = c.default_irq_affinity.as_deref().map(parse::cpu_mask) {
        let hit: BTreeSet<usize> = cpus.intersection(&irq).copied().collect();
        if !hit.is_empty() {
            problems.push(format!("{}in the default IRQ affinity", which(&hit)));
        }
    }
    if problems.is_empty() {
        let rcu = k
            .cmdline
            .as_deref()
            .and_then(|l| parse::cmdline_value(l, "rcu_nocbs"))
            .map_or(String::new(), |v| format!(", rcu_nocbs={v}"));
        return Check::ok(
            NAME,
            format!(
                "{} isolated, nohz_full, outside the default IRQ affinity{rcu}",
                cpus_named(&cpus)
            ),
        );
    }
    Check::warning(
        NAME,
        format!("{}: {}", cpus_named(&cpus), problems.join("; ")),
        format!(
            "boot with isolcpus=domain,managed_irq,{list} nohz_full={list} rcu_nocbs={list} \
             irqaffinity=<the other CPUs> (docs/deploying.md)"
        ),
    )
}

/// The frequency governor of the control CPUs (every online CPU when none is configured).
pub fn governor(asked: &Asked, c: &CpuFacts) -> Check {
    const NAME: &str = "CPU governor";
    let cpus = asked_cpus(asked);
    let relevant: Vec<&(usize, Option<String>)> = c
        .governors
        .iter()
        .filter(|(cpu, _)| cpus.is_empty() || cpus.contains(cpu))
        .collect();
    let which = |f: &dyn Fn(Option<&str>) -> bool| -> BTreeSet<usize> {
        relevant
            .iter()
            .filter(|(_, g)| f(g.as_deref().map(str::trim)))
            .map(|(cpu, _)| *cpu)
            .collect()
    };
    let absent = which(&|g| g.is_none());
    let slow: Vec<String> = relevant
        .iter()
        .filter_map(|(cpu, g)| {
            let g = g.as_deref()?.trim();
            (g != "performance").then(|| format!("CPU {cpu}: {g}"))
        })
        .collect();
    const FIX: &str = "cpupower frequency-set -g performance (or write `performance` to \
                       /sys/devices/system/cpu/cpuN/cpufreq/scaling_governor at boot)";
    if relevant.is_empty() {
        return Check::warning(
            NAME,
            "no online CPU to read a governor of",
            "check that /sys is mounted and the control CPUs are online",
        );
    }
    if !slow.is_empty() {
        return Check::warning(NAME, slow.join(", "), FIX);
    }
    if !absent.is_empty() {
        return Check::warning(
            NAME,
            format!(
                "no cpufreq for {}: the frequency is up to the firmware or hypervisor, it \
                 cannot be checked here",
                cpus_named(&absent)
            ),
            "make sure the firmware keeps the control CPUs at a fixed frequency",
        );
    }
    Check::ok(NAME, "performance")
}

/// The clock source behind `clock_gettime`: `tsc` (x86) and `arch_sys_counter` (aarch64) are
/// read without a system call; the others are slower to read.
pub fn clock_source(c: &CpuFacts) -> Check {
    const NAME: &str = "clock source";
    let Some(current) = c.clocksource.as_deref().map(str::trim) else {
        return Check::warning(
            NAME,
            "cannot read the current clock source",
            "check that /sys is mounted",
        );
    };
    if matches!(current, "tsc" | "arch_sys_counter") {
        return Check::ok(NAME, current.to_string());
    }
    let available = c.available_clocksources.as_deref().unwrap_or("").trim();
    let fix = if available.split_whitespace().any(|s| s == "tsc") {
        "boot with clocksource=tsc (it is available)".to_string()
    } else {
        format!("available: {available}; a kernel that marked tsc unstable says why in dmesg")
    };
    Check::warning(
        NAME,
        format!("{current}: every clock read is slower than with tsc or arch_sys_counter"),
        fix,
    )
}

/// The kernel's preemption model: PREEMPT_RT best, full preemption (a lowlatency kernel) good,
/// voluntary or none a warning.
pub fn preemption(k: &KernelFacts) -> Check {
    const NAME: &str = "kernel preemption";
    const FIX: &str = "a PREEMPT_RT kernel (Debian linux-image-rt-*) or boot with preempt=full";
    let v = &k.version;
    let words: Vec<&str> = v.split_whitespace().collect();
    let kernel = format!("{} ({})", k.release, v.trim());
    if k.realtime.as_deref().map(str::trim) == Some("1") || words.contains(&"PREEMPT_RT") {
        return Check::ok(NAME, format!("PREEMPT_RT: {kernel}"));
    }
    if words.contains(&"PREEMPT_DYNAMIC") {
        let cmdline = k
            .cmdline
            .as_deref()
            .and_then(|c| parse::cmdline_value(c, "preempt"));
        let active = k.preempt.as_deref().and_then(parse::active_preempt_model);
        return match active.or(cmdline) {
            Some(m @ ("full" | "lazy")) => {
                Check::ok(NAME, format!("{m} preemption (PREEMPT_DYNAMIC): {kernel}"))
            }
            Some(m) => Check::warning(NAME, format!("{m} preemption: {kernel}"), FIX),
            None => Check::warning(
                NAME,
                format!(
                    "PREEMPT_DYNAMIC, active model unknown (no preempt= on the command line, \
                     /sys/kernel/debug/sched/preempt not readable): {kernel}"
                ),
                FIX,
            ),
        };
    }
    if words.contains(&"PREEMPT") {
        return Check::ok(NAME, format!("full preemption: {kernel}"));
    }
    Check::warning(NAME, format!("no full preemption: {kernel}"), FIX)
}

/// `/dev/shm` has room for the services ([`super::shm_estimate`]), with a margin.
pub fn shm(s: &ShmFacts) -> Check {
    const NAME: &str = "/dev/shm";
    const FIX: &str = "mount -o remount,size=64M /dev/shm (and the same size in /etc/fstab)";
    let need = kib(s.needed);
    match &s.available {
        Err(e) => Check::fail(NAME, format!("cannot read /dev/shm: {e}"), FIX),
        Ok(free) if *free < s.needed => Check::fail(
            NAME,
            format!("{} free, the services need about {need}", kib(*free)),
            FIX,
        ),
        Ok(free) if *free < s.needed * super::SHM_MARGIN => Check::warning(
            NAME,
            format!(
                "{} free, the services need about {need}: less than {}× that",
                kib(*free),
                super::SHM_MARGIN
            ),
            FIX,
        ),
        Ok(free) => Check::ok(
            NAME,
            format!(
                "{} MiB free, the services need about {need}",
                free / (1024 * 1024)
            ),
        ),
    }
}

/// The shared memory survives the user's logout: a system user, or logind's `RemoveIPC=no`.
pub fn ipc_lifetime(u: &UserFacts) -> Check {
    const NAME: &str = "IPC lifetime";
    let max = parse::sys_uid_max(u.login_defs.as_deref());
    if u.uid <= max {
        return Check::ok(
            NAME,
            format!(
                "uid {} is a system user (≤ SYS_UID_MAX {max}): logind never removes its \
                 shared memory",
                u.uid
            ),
        );
    }
    const FIX: &str = "run as a system user (deploy/install.sh creates one) or set RemoveIPC=no \
                       in /etc/systemd/logind.conf.d/";
    match parse::remove_ipc(&u.logind) {
        Ok(false) => Check::ok(
            NAME,
            format!(
                "uid {} is not a system user, but logind keeps its shared memory (RemoveIPC=no)",
                u.uid
            ),
        ),
        Ok(true) => Check::warning(
            NAME,
            format!(
                "uid {} is not a system user (> SYS_UID_MAX {max}) and logind has RemoveIPC=yes: \
                 its /dev/shm files are removed at its last logout, under a running controller",
                u.uid
            ),
            FIX,
        ),
        Err(e) => Check::warning(NAME, format!("logind.conf: cannot read {e}"), FIX),
    }
}

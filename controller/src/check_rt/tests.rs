//! The decisions of `check-rt` on given file contents and trial results, so they run anywhere.

use std::collections::BTreeSet;

use super::facts::*;
use super::parse::*;
use super::verdicts::*;
use super::{Asked, Report, Verdict};

fn set(v: &[usize]) -> BTreeSet<usize> {
    v.iter().copied().collect()
}

fn s(t: &str) -> Option<String> {
    Some(t.to_string())
}

/// A well set-up 4-CPU robot computer, with the control threads on CPUs 2 and 3 at priority 80.
fn good() -> (Asked, Facts) {
    let asked = Asked {
        mlockall: true,
        priority: 80,
        watchdog: true,
        cpus: vec![2, 3],
        threads: 2,
    };
    let facts = Facts {
        memory: MemoryFacts {
            memlock_limit: None,
            cap_ipc_lock: false,
            trial: Some(Ok(())),
        },
        sched: SchedFacts {
            rtprio_limit: Some(81),
            cap_sys_nice: false,
            trials: vec![(80, Ok(())), (81, Ok(()))],
            rt_runtime_us: s("950000\n"),
            rt_period_us: s("1000000\n"),
        },
        cpus: CpuFacts {
            online: s("0-3\n"),
            isolated: s("2-3\n"),
            nohz_full: s("2-3\n"),
            // CPUs 0 and 1.
            default_irq_affinity: s("3\n"),
            pin_trial: Some(Ok(())),
            governors: (0..4).map(|c| (c, s("performance\n"))).collect(),
            clocksource: s("arch_sys_counter\n"),
            available_clocksources: s("arch_sys_counter \n"),
        },
        shm: ShmFacts {
            available: Ok(512 << 20),
            needed: 2 << 20,
        },
        kernel: KernelFacts {
            release: "6.12.0-rt-arm64".into(),
            version: "#1 SMP PREEMPT_RT Debian 6.12".into(),
            realtime: s("1\n"),
            preempt: None,
            cmdline: s("isolcpus=domain,managed_irq,2-3 nohz_full=2-3 rcu_nocbs=2-3"),
        },
        user: UserFacts {
            uid: 998,
            login_defs: s("SYS_UID_MAX 999\n"),
            logind: vec![],
        },
    };
    (asked, facts)
}

fn verdicts(r: &Report) -> Vec<(&'static str, Verdict)> {
    r.checks.iter().map(|c| (c.name, c.verdict)).collect()
}

#[test]
fn a_well_set_up_machine_passes_every_check() {
    let (a, f) = good();
    let r = Report::decide(&a, &f);
    for c in &r.checks {
        assert_eq!(c.verdict, Verdict::Ok, "{c:?}");
        assert!(c.fix.is_none(), "{c:?}");
    }
    assert!(r.honoured());
    assert_eq!(r.checks.len(), 10);
    let text = r.to_string();
    assert!(
        text.ends_with(
            "summary: 10 ok, 0 warning, 0 fail: this machine grants what the configuration asks"
        ),
        "{text}"
    );
    assert!(
        text.lines()
            .next()
            .unwrap()
            .starts_with("ok       memory lock"),
        "{text}"
    );
}

#[test]
fn a_finite_memlock_limit_fails_mlockall_and_off_is_only_a_warning() {
    let (mut a, mut f) = good();
    f.memory = MemoryFacts {
        memlock_limit: Some(8 << 20),
        cap_ipc_lock: false,
        trial: None,
    };
    let c = memory(&a, &f.memory);
    assert_eq!(c.verdict, Verdict::Fail);
    assert!(c.detail.contains("8192 KiB"), "{c:?}");
    assert!(c.fix.as_deref().unwrap().contains("LimitMEMLOCK=infinity"));
    // With the capability the trial decides.
    f.memory.cap_ipc_lock = true;
    f.memory.trial = Some(Err("Cannot allocate memory".into()));
    let c = memory(&a, &f.memory);
    assert_eq!(c.verdict, Verdict::Fail);
    assert!(c.detail.contains("Cannot allocate memory"), "{c:?}");
    f.memory.trial = Some(Ok(()));
    assert_eq!(memory(&a, &f.memory).verdict, Verdict::Ok);
    a.mlockall = false;
    assert_eq!(memory(&a, &f.memory).verdict, Verdict::Warning);
}

#[test]
fn a_refused_priority_fails_with_the_limit_to_grant() {
    let (mut a, mut f) = good();
    f.sched.rtprio_limit = Some(0);
    f.sched.trials = vec![
        (80, Err("Operation not permitted".into())),
        (81, Err("x".into())),
    ];
    let c = fifo(&a, &f.sched);
    assert_eq!(c.verdict, Verdict::Fail);
    assert!(c.detail.contains("80: Operation not permitted"), "{c:?}");
    assert!(
        c.fix.as_deref().unwrap().contains("LimitRTPRIO=81"),
        "{c:?}"
    );
    // The limit allows it and still refused: the cgroup's real-time runtime.
    f.sched.rtprio_limit = Some(99);
    let c = fifo(&a, &f.sched);
    assert!(
        c.fix.as_deref().unwrap().contains("cpu.rt_runtime_us"),
        "{c:?}"
    );
    // Only the watchdog's priority refused (limit one too low).
    f.sched.rtprio_limit = Some(80);
    f.sched.trials = vec![(80, Ok(())), (81, Err("Operation not permitted".into()))];
    let c = fifo(&a, &f.sched);
    assert_eq!(c.verdict, Verdict::Fail);
    assert!(!c.detail.contains("80:"), "{c:?}");
    assert!(
        c.fix.as_deref().unwrap().contains("LimitRTPRIO=81"),
        "{c:?}"
    );
    a.priority = 0;
    assert_eq!(fifo(&a, &f.sched).verdict, Verdict::Warning);
}

#[test]
fn rt_throttling_is_judged_by_its_share_of_the_period() {
    let (a, mut f) = good();
    assert_eq!(throttling(&a, &f.sched).verdict, Verdict::Ok);
    f.sched.rt_runtime_us = s("-1");
    let c = throttling(&a, &f.sched);
    assert_eq!(c.verdict, Verdict::Ok);
    assert!(c.detail.contains("starve"), "{c:?}");
    f.sched.rt_runtime_us = s("200000");
    assert_eq!(throttling(&a, &f.sched).verdict, Verdict::Warning);
    f.sched.rt_runtime_us = s("0");
    let c = throttling(&a, &f.sched);
    assert_eq!(c.verdict, Verdict::Fail);
    assert!(c.fix.as_deref().unwrap().contains("950000"), "{c:?}");
    f.sched.rt_runtime_us = None;
    assert_eq!(throttling(&a, &f.sched).verdict, Verdict::Warning);
}

#[test]
fn cpus_that_are_not_online_or_cannot_be_pinned_fail() {
    let (mut a, mut f) = good();
    a.cpus = vec![2, 5];
    let c = affinity(&a, &f.cpus);
    assert_eq!(c.verdict, Verdict::Fail);
    assert!(c.detail.contains("CPU 5 not online (online: 0-3)"), "{c:?}");
    a.cpus = vec![2, 3];
    f.cpus.pin_trial = Some(Err("Invalid argument".into()));
    let c = affinity(&a, &f.cpus);
    assert_eq!(c.verdict, Verdict::Fail);
    assert!(c.detail.contains("Invalid argument"), "{c:?}");
    f.cpus.pin_trial = Some(Ok(()));
    a.threads = 3;
    let c = affinity(&a, &f.cpus);
    assert_eq!(c.verdict, Verdict::Warning);
    assert!(c.detail.contains("2 for 3 solver threads"), "{c:?}");
    a.cpus.clear();
    assert_eq!(affinity(&a, &f.cpus).verdict, Verdict::Warning);
}

#[test]
fn isolation_names_each_missing_kernel_option() {
    let (a, mut f) = good();
    f.cpus.isolated = s("\n");
    f.cpus.nohz_full = s("(null)\n");
    f.cpus.default_irq_affinity = s("f\n");
    let c = isolation(&a, &f.cpus, &f.kernel);
    assert_eq!(c.verdict, Verdict::Warning);
    assert_eq!(
        c.detail,
        "CPUs 2-3: not isolated (isolated: none); the scheduler tick still runs (nohz_full: \
         none); in the default IRQ affinity"
    );
    assert!(
        c.fix
            .as_deref()
            .unwrap()
            .contains("isolcpus=domain,managed_irq,2-3"),
        "{c:?}"
    );
    // A kernel without NO_HZ_FULL has no nohz_full file.
    f.cpus.isolated = s("2-3");
    f.cpus.nohz_full = None;
    // Mask 9: CPUs 0 and 3.
    f.cpus.default_irq_affinity = s("9");
    let c = isolation(&a, &f.cpus, &f.kernel);
    assert_eq!(
        c.detail,
        "CPUs 2-3: the scheduler tick still runs (nohz_full: not built in); CPU 3 in the \
         default IRQ affinity"
    );
}

#[test]
fn governors_other_than_performance_or_unknown_warn() {
    let (mut a, mut f) = good();
    f.cpus.governors[0].1 = s("powersave\n");
    // CPU 0 is not a control CPU.
    assert_eq!(governor(&a, &f.cpus).verdict, Verdict::Ok);
    a.cpus.clear();
    let c = governor(&a, &f.cpus);
    assert_eq!(c.verdict, Verdict::Warning);
    assert_eq!(c.detail, "CPU 0: powersave");
    f.cpus.governors = (0..2).map(|c| (c, None)).collect();
    let c = governor(&a, &f.cpus);
    assert_eq!(c.verdict, Verdict::Warning);
    assert!(c.detail.starts_with("no cpufreq for CPUs 0-1"), "{c:?}");
}

#[test]
fn clock_sources_without_a_fast_read_warn() {
    let (_, mut f) = good();
    f.cpus.clocksource = s("tsc\n");
    assert_eq!(clock_source(&f.cpus).verdict, Verdict::Ok);
    f.cpus.clocksource = s("hpet\n");
    f.cpus.available_clocksources = s("tsc hpet acpi_pm \n");
    let c = clock_source(&f.cpus);
    assert_eq!(c.verdict, Verdict::Warning);
    assert!(
        c.fix.as_deref().unwrap().contains("clocksource=tsc"),
        "{c:?}"
    );
    f.cpus.available_clocksources = s("hpet acpi_pm\n");
    let c = clock_source(&f.cpus);
    assert!(c.fix.as_deref().unwrap().contains("dmesg"), "{c:?}");
}

#[test]
fn the_preemption_model_is_read_from_the_version_debugfs_or_command_line() {
    let (_, f) = good();
    let k = |version: &str, preempt: Option<&str>, cmdline: &str| KernelFacts {
        release: "6.8".into(),
        version: version.into(),
        realtime: None,
        preempt: preempt.map(String::from),
        cmdline: s(cmdline),
    };
    assert_eq!(preemption(&f.kernel).verdict, Verdict::Ok);
    let cases = [
        (
            k("#1 SMP PREEMPT_RT Tue", None, ""),
            Verdict::Ok,
            "PREEMPT_RT",
        ),
        (k("#1 SMP PREEMPT Tue", None, ""), Verdict::Ok, "full"),
        (
            k(
                "#1 SMP PREEMPT_DYNAMIC",
                Some("none voluntary (full) lazy\n"),
                "",
            ),
            Verdict::Ok,
            "full",
        ),
        (
            k(
                "#1 SMP PREEMPT_DYNAMIC",
                Some("none (voluntary) full\n"),
                "preempt=full",
            ),
            Verdict::Warning,
            "voluntary",
        ),
        (
            k("#1 SMP PREEMPT_DYNAMIC", None, "ro preempt=full"),
            Verdict::Ok,
            "full",
        ),
        (
            k("#1 SMP PREEMPT_DYNAMIC", None, "ro"),
            Verdict::Warning,
            "unknown",
        ),
        (
            k("#1 SMP Debian", None, ""),
            Verdict::Warning,
            "no full preemption",
        ),
    ];
    for (kernel, verdict, needle) in cases {
        let c = preemption(&kernel);
        assert_eq!(c.verdict, verdict, "{kernel:?}: {c:?}");
        assert!(c.detail.contains(needle), "{kernel:?}: {c:?}");
    }
}

#[test]
fn shm_needs_the_estimate_and_warns_within_the_margin() {
    let (_, mut f) = good();
    let at = |free: Result<u64, String>| {
        shm(&ShmFacts {
            available: free,
            needed: 1 << 20,
        })
    };
    assert_eq!(at(Ok(1 << 30)).verdict, Verdict::Ok);
    assert_eq!(at(Ok(3 << 20)).verdict, Verdict::Warning);
    let c = at(Ok(512 << 10));
    assert_eq!(c.verdict, Verdict::Fail);
    assert_eq!(c.detail, "512 KiB free, the services need about 1024 KiB");
    assert_eq!(
        at(Err("No such file or directory".into())).verdict,
        Verdict::Fail
    );
    f.shm.needed = super::shm_estimate();
    assert!(f.shm.needed > 1 << 20, "{}", f.shm.needed);
}

#[test]
fn logind_removes_a_login_users_ipc_unless_told_not_to() {
    let (_, mut f) = good();
    assert_eq!(ipc_lifetime(&f.user).verdict, Verdict::Ok);
    f.user.uid = 1000;
    assert_eq!(ipc_lifetime(&f.user).verdict, Verdict::Warning);
    f.user.logind = vec![
        "[Login]\n#RemoveIPC=yes\n".into(),
        "[Login]\nRemoveIPC=no\n".into(),
    ];
    assert_eq!(ipc_lifetime(&f.user).verdict, Verdict::Ok);
    f.user.logind.push("[Other]\nRemoveIPC=yes\n".into());
    assert_eq!(ipc_lifetime(&f.user).verdict, Verdict::Ok, "not in [Login]");
    f.user.logind.push("[Login]\nRemoveIPC=maybe\n".into());
    assert_eq!(ipc_lifetime(&f.user).verdict, Verdict::Warning);
    f.user.login_defs = s("# SYS_UID_MAX 100\nSYS_UID_MAX\t1999\n");
    assert_eq!(ipc_lifetime(&f.user).verdict, Verdict::Ok);
}

#[test]
fn the_kernel_text_formats_parse() {
    assert_eq!(
        cpu_list("0-3,6,8-9\n").unwrap(),
        set(&[0, 1, 2, 3, 6, 8, 9])
    );
    assert_eq!(cpu_list("").unwrap(), set(&[]));
    assert_eq!(cpu_list("(null)\n").unwrap(), set(&[]));
    for bad in ["3-1", "a", "1,,2", "0-7:2", "5000"] {
        assert!(cpu_list(bad).is_err(), "{bad}");
    }
    assert_eq!(cpu_mask("f\n").unwrap(), set(&[0, 1, 2, 3]));
    assert_eq!(cpu_mask("00000001,00000002").unwrap(), set(&[1, 32]));
    assert!(cpu_mask("xz").is_err() && cpu_mask("").is_err());
    let cmdline = "BOOT_IMAGE=/vmlinuz isolcpus=nohz,domain,2-3,5 rcu_nocbs=2-3 quiet";
    assert_eq!(isolcpus(cmdline).unwrap(), set(&[2, 3, 5]));
    assert_eq!(cmdline_value(cmdline, "rcu_nocbs"), Some("2-3"));
    assert_eq!(cmdline_value(cmdline, "nohz"), None);
    assert_eq!(
        active_preempt_model("none voluntary (full) lazy"),
        Some("full")
    );
    assert_eq!(sys_uid_max(None), 999);
    assert_eq!(format_cpus(&set(&[0, 1, 2, 5, 7, 8])), "0-2,5,7-8");
    assert_eq!(format_cpus(&set(&[])), "none");
}

#[test]
fn a_failure_anywhere_makes_the_report_not_honoured() {
    let (a, mut f) = good();
    f.shm.available = Ok(0);
    let r = Report::decide(&a, &f);
    assert!(!r.honoured());
    assert!(verdicts(&r).contains(&("/dev/shm", Verdict::Fail)));
    let text = r.to_string();
    assert!(text.contains("fix: mount -o remount"), "{text}");
    assert!(
        text.ends_with("1 fail: this machine does NOT grant what the configuration asks"),
        "{text}"
    );
    // Every fix line follows the line of its check.
    let lines: Vec<&str> = text.lines().collect();
    for (i, l) in lines.iter().enumerate() {
        if l.trim_start().starts_with("fix:") {
            assert!(!lines[i - 1].trim_start().starts_with("fix:"), "{text}");
        }
    }
}

//! Parsers of the kernel's text formats that `controller check-rt` reads: CPU lists
//! (`0-3,6`), hexadecimal CPU masks (`/proc/irq/default_smp_affinity`), the kernel command line,
//! `login.defs` and `logind.conf` settings. Each takes the file's contents, so the decisions can
//! be tested on given text.

use std::collections::BTreeSet;

/// A text the kernel gave that does not have the expected format.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParseError(pub String);

impl std::fmt::Display for ParseError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// A CPU list as the kernel writes it (`/sys/devices/system/cpu/online`, `isolated`,
/// `nohz_full`, `rcu_nocbs=`): comma-separated indices and ranges, `0-3,6,8-9`. An empty text
/// (or the kernel's `(null)`) is the empty set. A stride (`0-7:2`) is not supported.
pub fn cpu_list(text: &str) -> Result<BTreeSet<usize>, ParseError> {
    let text = text.trim();
    let mut set = BTreeSet::new();
    if text.is_empty() || text == "(null)" {
        return Ok(set);
    }
    let bad = |part: &str| ParseError(format!("`{part}` in the CPU list `{text}`"));
    for part in text.split(',') {
        let part = part.trim();
        let num = |s: &str| s.parse::<usize>().map_err(|_| bad(part));
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (num(a)?, num(b)?);
                if a > b || b >= super::CPU_LIMIT {
                    return Err(bad(part));
                }
                set.extend(a..=b);
            }
            None => {
                let c = num(part)?;
                if c >= super::CPU_LIMIT {
                    return Err(bad(part));
                }
                set.insert(c);
            }
        }
    }
    Ok(set)
}

/// A hexadecimal CPU mask (`/proc/irq/default_smp_affinity`: `f`, `00000000,0000000f`): bit
/// `n` counted from the right is CPU `n`.
pub fn cpu_mask(text: &str) -> Result<BTreeSet<usize>, ParseError> {
    let digits: Vec<char> = text.trim().chars().filter(|&c| c != ',').collect();
    if digits.is_empty() {
        return Err(ParseError(format!("empty CPU mask `{}`", text.trim())));
    }
    let mut set = BTreeSet::new();
    for (i, c) in digits.iter().rev().enumerate() {
        let v = c
            .to_digit(16)
            .ok_or_else(|| ParseError(format!("`{c}` in the CPU mask `{}`", text.trim())))?;
        for bit in 0..4 {
            if v >> bit & 1 == 1 {
                set.insert(i * 4 + bit);
            }
        }
    }
    Ok(set)
}

/// The value of `key=` on the kernel command line (`/proc/cmdline`), the last one if repeated.
pub fn cmdline_value<'a>(cmdline: &'a str, key: &str) -> Option<&'a str> {
    cmdline
        .split_whitespace()
        .rev()
        .find_map(|w| w.strip_prefix(key)?.strip_prefix('='))
}

/// The CPUs of `isolcpus=`, whose value may start with flags (`isolcpus=nohz,domain,2-3`).
pub fn isolcpus(cmdline: &str) -> Result<BTreeSet<usize>, ParseError> {
    let Some(v) = cmdline_value(cmdline, "isolcpus") else {
        return Ok(BTreeSet::new());
    };
    let cpus: Vec<&str> = v
        .split(',')
        .filter(|p| p.starts_with(|c: char| c.is_ascii_digit()))
        .collect();
    cpu_list(&cpus.join(","))
}

/// `SYS_UID_MAX` of `/etc/login.defs` (the largest uid of a system user); 999 when not set,
/// which is what `useradd` assumes then.
pub fn sys_uid_max(login_defs: Option<&str>) -> u32 {
    login_defs
        .into_iter()
        .flat_map(str::lines)
        .rev()
        .find_map(|l| {
            let mut w = l.split_whitespace();
            (w.next() == Some("SYS_UID_MAX")).then(|| w.next()?.parse().ok())?
        })
        .unwrap_or(999)
}

/// The effective `RemoveIPC=` of logind: the files in the order logind reads them
/// (`logind.conf`, then the drop-ins in name order), the last setting in `[Login]` wins;
/// `true` (logind's default) when none sets it.
pub fn remove_ipc(files_in_order: &[String]) -> Result<bool, ParseError> {
    let mut value = true;
    for text in files_in_order {
        let mut in_login = false;
        for line in text.lines().map(str::trim) {
            if line.starts_with('[') {
                in_login = line == "[Login]";
            } else if let Some(v) = line.strip_prefix("RemoveIPC=").filter(|_| in_login) {
                value = match v.trim() {
                    "yes" | "true" | "1" | "on" => true,
                    "no" | "false" | "0" | "off" => false,
                    other => return Err(ParseError(format!("RemoveIPC={other}"))),
                };
            }
        }
    }
    Ok(value)
}

/// The active model in `/sys/kernel/debug/sched/preempt` (`none voluntary (full) lazy`): the
/// word in parentheses.
pub fn active_preempt_model(text: &str) -> Option<&str> {
    text.split_whitespace()
        .find_map(|w| w.strip_prefix('(')?.strip_suffix(')'))
}

/// A CPU set written as the kernel writes lists (`0-3,6`).
pub fn format_cpus(cpus: &BTreeSet<usize>) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut it = cpus.iter().copied().peekable();
    while let Some(a) = it.next() {
        let mut b = a;
        while it.peek() == Some(&(b + 1)) {
            b = it.next().unwrap_or(b);
        }
        out.push(if a == b {
            a.to_string()
        } else {
            format!("{a}-{b}")
        });
    }
    if out.is_empty() {
        "none".to_string()
    } else {
        out.join(",")
    }
}

/// `CPU 3` or `CPUs 2-3`.
pub fn cpus_named(cpus: &BTreeSet<usize>) -> String {
    let plural = if cpus.len() == 1 { "" } else { "s" };
    format!("CPU{plural} {}", format_cpus(cpus))
}

//! The metadata of a bench run ([`Meta`]): which code, when, on what machine, with how many
//! threads. It is what makes a committed number checkable; it holds no machine path.

use std::process::Command;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

/// Where and on what a bench run was made (the `meta` object of the `--json` file).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Meta {
    /// The commit this binary was built from (`git rev-parse --short HEAD` at build time),
    /// `unknown` when it was built outside a repository or without git.
    pub commit: String,
    /// The working directory's checkout is not exactly that commit: it has uncommitted changes
    /// (`git status --porcelain` not empty) or another commit is checked out. False when it is
    /// that commit, or when there is no checkout to compare with (git missing, not a repository).
    pub dirty: bool,
    /// When the run started, UTC, ISO 8601 (`2026-01-31T12:00:00Z`).
    pub date: String,
    /// The CPU's `model name` from `/proc/cpuinfo`, `unknown` where there is none.
    pub cpu_model: String,
    /// CPUs available to the process ([`std::thread::available_parallelism`]).
    pub cpus: usize,
    /// Threads per solve (the solver's `threads` setting used).
    pub threads: usize,
}

impl Meta {
    /// The metadata of a run starting now with `threads` threads per solve.
    pub fn collect(threads: usize) -> Self {
        // The binary's own commit: the numbers belong to the code that ran, whatever directory the
        // bench is started in.
        let commit = env!("MIQP_GIT_COMMIT").to_string();
        let dirty = match git(&["rev-parse", "--short", "HEAD"]) {
            Some(head) if head.trim() != commit => true,
            Some(_) => git(&["status", "--porcelain"]).is_some_and(|s| !s.trim().is_empty()),
            None => false,
        };
        Meta {
            commit,
            dirty,
            date: utc_iso8601(
                SystemTime::now()
                    .duration_since(UNIX_EPOCH)
                    .map_or(0, |d| d.as_secs()),
            ),
            cpu_model: std::fs::read_to_string("/proc/cpuinfo")
                .ok()
                .and_then(|text| cpu_model(&text))
                .unwrap_or_else(|| "unknown".to_string()),
            cpus: std::thread::available_parallelism().map_or(1, |n| n.get()),
            threads,
        }
    }
}

/// The standard output of `git ARGS` in the working directory, `None` if git is missing or fails.
fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).into_owned())
}

/// The first `model name` of a `/proc/cpuinfo` text.
pub fn cpu_model(cpuinfo: &str) -> Option<String> {
    cpuinfo.lines().find_map(|l| {
        let (key, value) = l.split_once(':')?;
        (key.trim() == "model name")
            .then(|| value.trim().to_string())
            .filter(|v| !v.is_empty())
    })
}

/// `secs` after the Unix epoch as `YYYY-MM-DDThh:mm:ssZ` (proleptic Gregorian calendar, UTC).
pub fn utc_iso8601(secs: u64) -> String {
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (h, m, s) = (rem / 3600, rem / 60 % 60, rem % 60);
    // Count from 1 March of year 0, so that the leap day ends a year: 719 468 days before the
    // epoch. A 400-year era has 146 097 days.
    let z = days + 719_468;
    let (era, doe) = (z / 146_097, z % 146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153; // month from March = 0
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = era * 400 + yoe + u64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}T{h:02}:{m:02}:{s:02}Z")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates() {
        assert_eq!(utc_iso8601(0), "1970-01-01T00:00:00Z");
        assert_eq!(utc_iso8601(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(utc_iso8601(946_684_799), "1999-12-31T23:59:59Z");
        assert_eq!(utc_iso8601(1_797_581_277), "2026-12-18T08:07:57Z");
        assert_eq!(utc_iso8601(4_107_585_600), "2100-03-01T12:00:00Z");
    }

    #[test]
    fn cpu_model_is_the_first_model_name() {
        let text = "processor\t: 0\nvendor_id\t: X\nmodel name\t: Some CPU 3000\n\n\
                    processor\t: 1\nmodel name\t: Other\n";
        assert_eq!(cpu_model(text).as_deref(), Some("Some CPU 3000"));
        assert_eq!(cpu_model("processor : 0\n"), None);
    }

    #[test]
    fn collect_fills_every_field() {
        let m = Meta::collect(3);
        assert_eq!(m.threads, 3);
        assert!(m.cpus >= 1);
        assert!(!m.commit.is_empty() && !m.cpu_model.is_empty());
        assert_eq!(m.date.len(), "2026-01-31T12:00:00Z".len());
    }
}

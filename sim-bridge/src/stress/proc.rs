//! The processes the stress runs and the soak start beside the bridge: the `controller run` child
//! with its log captured to a file ([`LoggedController`]), `stress-ng` ([`Background`]), both
//! in their own process group with a parent-death signal, ended with SIGTERM (the whole group),
//! SIGKILLed after a grace period, and always reaped (also when dropped); and what `/proc` says
//! of a process ([`vm_rss_kib`]).

use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::coprocess::exit_record;
use crate::report::ControllerExit;

/// How long a child has to exit after SIGTERM before its group is killed.
const GRACE: Duration = Duration::from_secs(3);

/// A child in its own process group, ended and reaped when dropped.
pub struct Guarded {
    child: Option<Child>,
    what: String,
    exit: Option<ControllerExit>,
}

impl Guarded {
    /// Starts `cmd` (stdin closed) in its own process group with `death_signal` sent to it if
    /// the bridge dies; `what` names it in messages. Call it from a thread that outlives the
    /// child (the death signal follows the spawning thread).
    pub fn spawn(what: &str, cmd: &mut Command, death_signal: i32) -> Result<Guarded, String> {
        let parent = std::process::id();
        cmd.stdin(Stdio::null()).process_group(0);
        // SAFETY: prctl and getppid are async-signal-safe; nothing here allocates.
        unsafe {
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, death_signal) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                if libc::getppid() as u32 != parent {
                    return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
                }
                Ok(())
            });
        }
        let child = cmd
            .spawn()
            .map_err(|e| format!("cannot start {what}: {e}"))?;
        tracing::info!(pid = child.id(), what, "started");
        Ok(Guarded {
            child: Some(child),
            what: what.to_string(),
            exit: None,
        })
    }

    /// Process id, while it has not been reaped.
    pub fn id(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// How it ended, if it has (reaps it).
    pub fn exited(&mut self) -> Option<ControllerExit> {
        if self.exit.is_none() {
            let child = self.child.as_mut()?;
            if let Ok(Some(status)) = child.try_wait() {
                self.exit = Some(exit_record(status, None, false));
                self.child = None;
            }
        }
        self.exit
    }

    /// Ends it: SIGTERM to its process group, then SIGKILL to the group after the grace
    /// period; reaps it. Returns how it ended.
    pub fn terminate(&mut self) -> Option<ControllerExit> {
        if self.exited().is_some() {
            return self.exit;
        }
        let mut child = self.child.take()?;
        let group = -(child.id() as libc::pid_t);
        let sent = Instant::now();
        // SAFETY: kill has no memory-safety preconditions; the group is our child's own.
        unsafe {
            libc::kill(group, libc::SIGTERM);
        }
        loop {
            match child.try_wait() {
                Ok(Some(status)) => {
                    let ms = sent.elapsed().as_secs_f64() * 1e3;
                    self.exit = Some(exit_record(status, Some(ms), false));
                    break;
                }
                Ok(None) if sent.elapsed() < GRACE => std::thread::sleep(Duration::from_millis(2)),
                _ => {
                    tracing::warn!(what = self.what, "did not exit after SIGTERM: killing it");
                    // SAFETY: as above.
                    unsafe {
                        libc::kill(group, libc::SIGKILL);
                    }
                    let _ = child.kill();
                    let status = child.wait();
                    let ms = sent.elapsed().as_secs_f64() * 1e3;
                    self.exit = status.ok().map(|s| exit_record(s, Some(ms), true));
                    break;
                }
            }
        }
        // Workers the child forked into its group (stress-ng) may outlive it by a moment.
        // SAFETY: as above; ESRCH when the group is already empty.
        unsafe {
            libc::kill(group, libc::SIGKILL);
        }
        self.exit
    }
}

impl Drop for Guarded {
    fn drop(&mut self) {
        self.terminate();
    }
}

/// `controller run` as a child of the bridge, its stdout and stderr written to a log file.
pub struct LoggedController {
    /// The process.
    pub proc: Guarded,
    /// Its log.
    pub log: PathBuf,
}

impl LoggedController {
    /// Starts `program` with `args` (after `run`), logging to `log` at `RUST_LOG=info` unless
    /// the environment says otherwise.
    pub fn spawn(program: &Path, args: &[String], log: &Path) -> Result<Self, String> {
        if !program.is_file() {
            return Err(format!(
                "the controller binary {} does not exist (build it with `cargo build --release \
                 -p controller`, or give --controller-bin PATH)",
                program.display()
            ));
        }
        let file = File::create(log).map_err(|e| format!("{}: {e}", log.display()))?;
        let err = file
            .try_clone()
            .map_err(|e| format!("{}: {e}", log.display()))?;
        let mut cmd = Command::new(program);
        cmd.args(args).stdout(file).stderr(err);
        if std::env::var_os("RUST_LOG").is_none() {
            cmd.env("RUST_LOG", "info");
        }
        let proc = Guarded::spawn("the controller", &mut cmd, libc::SIGTERM)?;
        Ok(LoggedController {
            proc,
            log: log.to_path_buf(),
        })
    }

    /// The last `n` lines of the log (for error messages).
    pub fn tail(&self, n: usize) -> String {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(n)..].join("\n")
    }
}

/// What the controller's log says about IPC errors: the count of its final "controller stopped"
/// line (`None` when the line is missing: it did not stop cleanly).
pub fn logged_ipc_errors(log: &str) -> Option<u64> {
    let line = log
        .lines()
        .rev()
        .find(|l| l.contains("controller stopped:"))?;
    let before = line.split(" IPC errors").next()?;
    before.rsplit(' ').next()?.trim().parse().ok()
}

/// Whether process `pid` has ended: gone, or a zombie not yet reaped (`/proc/<pid>/stat`).
pub fn has_ended(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state follows the command name, which is in parentheses and may hold any byte.
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_none_or(|state| state == "Z" || state == "X"),
        Err(_) => true,
    }
}

/// A thread that raises `stop` when the process `pid` has ended or `outer` is raised (checked
/// every 5 ms); it ends when dropped.
pub struct Watch {
    done: Arc<AtomicBool>,
    ended: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Watch {
    /// Starts watching.
    pub fn start(pid: u32, outer: Arc<AtomicBool>, stop: Arc<AtomicBool>) -> Watch {
        let done = Arc::new(AtomicBool::new(false));
        let ended = Arc::new(AtomicBool::new(false));
        let (d, e) = (done.clone(), ended.clone());
        let thread = std::thread::spawn(move || {
            while !d.load(Ordering::Relaxed) {
                if has_ended(pid) {
                    e.store(true, Ordering::Relaxed);
                    stop.store(true, Ordering::Relaxed);
                    break;
                }
                if outer.load(Ordering::Relaxed) {
                    stop.store(true, Ordering::Relaxed);
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        });
        Watch {
            done,
            ended,
            thread: Some(thread),
        }
    }

    /// Whether the process ended while watched.
    pub fn ended(&self) -> bool {
        self.ended.load(Ordering::Relaxed)
    }
}

impl Drop for Watch {
    fn drop(&mut self) {
        self.done.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The system allocations in steady state of the controller's final "controller stopped" line
/// (`pool N / system M in steady state`); `None` when the line is missing.
pub fn logged_system_allocations(log: &str) -> Option<u64> {
    let line = log
        .lines()
        .rev()
        .find(|l| l.contains("controller stopped:"))?;
    let after = line.split(" / system ").nth(1)?;
    after.split_whitespace().next()?.parse().ok()
}

/// A program run beside a stress run (`stress-ng`), killed and reaped after it.
pub type Background = Guarded;

/// Whether `program` is on the `PATH` (an executable file in one of its directories).
pub fn on_path(program: &str) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::env::var_os("PATH").is_some_and(|paths| {
        std::env::split_paths(&paths).any(|d| {
            std::fs::metadata(d.join(program))
                .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        })
    })
}

/// The resident memory of process `pid` (`VmRSS` of `/proc/<pid>/status`, KiB).
pub fn vm_rss_kib(pid: u32) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    parse_vm_rss(&text)
}

fn parse_vm_rss(status: &str) -> Option<u64> {
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rss_of_this_process_and_a_status_text() {
        assert!(vm_rss_kib(std::process::id()).unwrap() > 0);
        assert_eq!(parse_vm_rss("Name:\tx\nVmRSS:\t   1234 kB\n"), Some(1234));
        assert_eq!(parse_vm_rss("Name:\tx\n"), None);
    }

    #[test]
    fn ipc_errors_of_the_final_line() {
        let log = "INFO controller ready\nINFO controller stopped: 60 ticks, 3 warm-start \
                   resets, 0 MPC errors, 7 IPC errors\n";
        assert_eq!(logged_ipc_errors(log), Some(7));
        let alloc = "INFO controller stopped: allocations per steady tick max 5 total 8612, pool \
                     8670 / system 3 in steady state, 0 IPC errors";
        assert_eq!(logged_system_allocations(alloc), Some(3));
        assert_eq!(logged_system_allocations(log), None);
        assert_eq!(logged_ipc_errors("INFO controller ready\n"), None);
    }

    #[test]
    fn a_background_group_is_ended_and_reaped() {
        let mut g = Guarded::spawn(
            "sh",
            Command::new("sh").args(["-c", "sleep 30 & sleep 30"]),
            libc::SIGKILL,
        )
        .unwrap();
        let pid = g.id().unwrap() as libc::pid_t;
        assert!(g.exited().is_none());
        let e = g.terminate().unwrap();
        assert_eq!(e.signal, Some(libc::SIGTERM));
        // The leader is reaped; the other member (the background sleep, now init's child) may
        // take a moment to be reaped by init: wait for the group to be gone, bounded.
        let until = std::time::Instant::now() + std::time::Duration::from_secs(5);
        // SAFETY: signal 0 only checks whether the group still has a member.
        while unsafe { libc::kill(-pid, 0) } == 0 && std::time::Instant::now() < until {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        // SAFETY: as above.
        let alive = unsafe { libc::kill(-pid, 0) };
        assert_eq!(alive, -1, "group {pid} still exists");
        assert!(has_ended(pid as u32));
        assert!(!has_ended(std::process::id()));
        assert!(on_path("sh") && !on_path("no-such-program-xyz"));
    }
}

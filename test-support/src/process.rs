//! Child processes in tests: a guard that never leaves one running or unreaped, and a command's
//! exit code and output as text.

use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// How long a dropped [`Proc`] waits after SIGTERM before it kills the process.
pub const GRACE: Duration = Duration::from_secs(3);

/// A child process that is ended and reaped when dropped (also when the test panics): SIGTERM,
/// then SIGKILL if it is still running after [`GRACE`].
pub struct Proc {
    child: Option<Child>,
    what: String,
}

impl Proc {
    /// Starts `cmd` with stdin closed; `what` names it in messages. Panics if it cannot start.
    pub fn spawn(what: &str, cmd: &mut Command) -> Proc {
        let child = cmd
            .stdin(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {what}: {e}"));
        Proc {
            child: Some(child),
            what: what.to_string(),
        }
    }

    /// The process id; panics once the process has been reaped.
    pub fn pid(&self) -> libc::pid_t {
        self.child.as_ref().expect("running").id() as libc::pid_t
    }

    /// Sends the signal `sig`; panics if that fails.
    pub fn signal(&self, sig: libc::c_int) {
        // SAFETY: kill has no memory-safety preconditions; the pid is our unreaped child.
        let r = unsafe { libc::kill(self.pid(), sig) };
        assert_eq!(r, 0, "cannot signal {}", self.what);
    }

    /// Waits at most `limit` for the process to exit and reaps it; `None` if it is still running.
    pub fn wait_for(&mut self, limit: Duration) -> Option<ExitStatus> {
        let start = Instant::now();
        loop {
            let child = self.child.as_mut()?;
            if let Some(s) = child.try_wait().expect("try_wait") {
                self.child = None;
                return Some(s);
            }
            if start.elapsed() >= limit {
                return None;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Waits for the process to exit on its own; panics after `limit`.
    pub fn finish(&mut self, limit: Duration) -> ExitStatus {
        match self.wait_for(limit) {
            Some(s) => s,
            None => panic!("{} still running after {limit:?}", self.what),
        }
    }

    /// SIGTERM, then waits at most `limit`: the exit status (`None` if still running) and how
    /// long it took from the signal.
    pub fn terminate(&mut self, limit: Duration) -> (Option<ExitStatus>, Duration) {
        let start = Instant::now();
        self.signal(libc::SIGTERM);
        let status = self.wait_for(limit);
        (status, start.elapsed())
    }

    /// Ends the process if it is still running (SIGTERM, SIGKILL after [`GRACE`]) and reaps it.
    /// Returns whether it was still running. Never panics.
    pub fn stop(&mut self) -> bool {
        let Some(child) = self.child.as_mut() else {
            return false;
        };
        if child.try_wait().ok().flatten().is_some() {
            self.child = None;
            return false;
        }
        // SAFETY: as in `signal`; the result is ignored (the kill below follows anyway).
        unsafe {
            libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
        }
        if self.wait_for(GRACE).is_none() {
            if let Some(mut c) = self.child.take() {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
        true
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Runs `cmd` to its end and returns its exit code (`None` when a signal ended it), stdout and
/// stderr (lossy UTF-8). Panics if it cannot start.
pub fn output(cmd: &mut Command) -> (Option<i32>, String, String) {
    let out = cmd.output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Runs the executable `bin` with `args` and `RUST_BACKTRACE=1` (so that a panic would show a
/// backtrace) and returns its exit code and stderr: for the tests of bad command lines and files.
pub fn run_for_errors(bin: &str, args: &[&str]) -> (Option<i32>, String) {
    let (code, _out, err) = output(Command::new(bin).env("RUST_BACKTRACE", "1").args(args));
    (code, err)
}

/// Panics when `stderr` shows a panic or a backtrace.
pub fn assert_no_panic(stderr: &str) {
    assert!(
        !stderr.contains("panicked") && !stderr.contains("stack backtrace"),
        "{stderr}"
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dropped_process_is_ended_and_reaped() {
        let mut p = Proc::spawn("sleep", Command::new("sleep").arg("30"));
        let pid = p.pid();
        assert!(p.wait_for(Duration::ZERO).is_none());
        drop(p);
        // SAFETY: signal 0 only checks whether the pid exists; it was reaped, so it does not
        // (unless reused, which a short test does not see).
        assert_eq!(unsafe { libc::kill(pid, 0) }, -1, "{pid} still exists");
    }

    #[test]
    fn terminate_reports_the_status() {
        let mut p = Proc::spawn("sleep", Command::new("sleep").arg("30"));
        let (status, _) = p.terminate(Duration::from_secs(5));
        assert_eq!(status.and_then(|s| s.code()), None, "ended by the signal");
        assert!(!p.stop());
    }
}

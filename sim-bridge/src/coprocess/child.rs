//! The `controller run` child process: its command line ([`ControllerCommand`]) and its life
//! ([`ControllerProcess`]): spawned in its own process group with `PR_SET_PDEATHSIG` (it gets
//! SIGTERM if the bridge dies), ended with SIGTERM and reaped, SIGKILLed after a grace period if
//! it does not exit; its `Drop` does the same, so no child is left running even when the bridge
//! panics.

use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use super::{err, CoprocessError, IpcNames};
use crate::report::ControllerExit;

/// How to start the controller child.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerCommand {
    /// The `controller` executable.
    pub program: PathBuf,
    /// `--config`: the controller settings.
    pub config: PathBuf,
    /// `--robot`: the robot file.
    pub robot: PathBuf,
    /// `--ipc-prefix` and `--service-root`.
    pub names: IpcNames,
    /// `--dump-miqp`, if any.
    pub dump_miqp: Option<PathBuf>,
    /// `--mcap`, if any.
    pub mcap: Option<PathBuf>,
    /// `--set` arguments for the child (the bridge's `controller.…` and `robot.…` overrides,
    /// as given), so that both processes use the same configuration.
    pub overrides: Vec<String>,
}

impl ControllerCommand {
    /// The arguments after the program name.
    pub fn args(&self) -> Vec<String> {
        let mut a = vec![
            "run".to_string(),
            "--config".into(),
            self.config.display().to_string(),
            "--robot".into(),
            self.robot.display().to_string(),
            "--ipc-prefix".into(),
            self.names.prefix.clone(),
            "--service-root".into(),
            self.names.root.clone(),
        ];
        if let Some(d) = &self.dump_miqp {
            a.push("--dump-miqp".into());
            a.push(d.display().to_string());
        }
        if let Some(m) = &self.mcap {
            a.push("--mcap".into());
            a.push(m.display().to_string());
        }
        for o in &self.overrides {
            a.push("--set".into());
            a.push(o.clone());
        }
        a
    }
}

/// The `controller` file next to the running executable (`target/<profile>/controller` for
/// `target/<profile>/sim-bridge`).
pub fn default_controller_bin() -> Result<PathBuf, CoprocessError> {
    let exe = std::env::current_exe()
        .map_err(|e| err(format!("cannot find the sim-bridge executable: {e}")))?;
    Ok(exe.with_file_name("controller"))
}

/// A `controller run` child process. Dropping it ends it (SIGTERM, then SIGKILL after the grace
/// period) and reaps it.
pub struct ControllerProcess {
    child: Option<Child>,
    grace: Duration,
    exit: Option<ControllerExit>,
    /// The thread that forwards the child's stderr (a terminal's bridge only, see
    /// [`ControllerProcess::spawn`]); joined once the child has ended.
    log_forward: Option<std::thread::JoinHandle<()>>,
}

/// Copies the child's stderr to ours line by line through the progress-aware writer.
fn forward_log(from: std::process::ChildStderr) -> Option<std::thread::JoinHandle<()>> {
    use std::io::{BufRead, Write};
    use tracing_subscriber::fmt::MakeWriter;
    std::thread::Builder::new()
        .name("controller-log".into())
        .spawn(move || {
            let mut lines = std::io::BufReader::new(from);
            let mut line = Vec::with_capacity(512);
            while lines.read_until(b'\n', &mut line).is_ok_and(|n| n > 0) {
                let _ = controller::progress::LogWriter
                    .make_writer()
                    .write_all(&line);
                line.clear();
            }
        })
        .ok()
}

pub(crate) fn exit_record(
    status: ExitStatus,
    exit_ms: Option<f64>,
    killed: bool,
) -> ControllerExit {
    ControllerExit {
        code: status.code(),
        signal: status.signal(),
        exit_ms,
        killed,
    }
}

pub(super) fn describe(status: &ControllerExit) -> String {
    match (status.code, status.signal) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "unknown status".into(),
    }
}

impl ControllerProcess {
    /// Starts `cmd` with inherited stdout/stderr, in its own process group (a terminal's
    /// Ctrl-C reaches only the bridge, which then ends the child in order) and with SIGTERM as
    /// its parent-death signal. Must be called from a thread that lives as long as the child
    /// (the death signal follows the spawning thread). When our stderr is a terminal the child's
    /// goes through a pipe instead, each line printed above the bridge's progress line.
    pub fn spawn(cmd: &ControllerCommand, grace: Duration) -> Result<Self, CoprocessError> {
        if !cmd.program.is_file() {
            return Err(err(format!(
                "the controller binary {} does not exist (build it with `cargo build --release \
                 -p controller`, or give --controller-bin PATH, or use --in-process)",
                cmd.program.display()
            )));
        }
        let parent = std::process::id();
        let mut command = Command::new(&cmd.program);
        command
            .args(cmd.args())
            .stdin(Stdio::null())
            .process_group(0);
        // SAFETY: prctl and getppid are async-signal-safe; nothing here allocates.
        unsafe {
            command.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                if libc::getppid() as u32 != parent {
                    // The bridge died before the death signal was armed.
                    return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
                }
                Ok(())
            });
        }
        let terminal = std::io::IsTerminal::is_terminal(&std::io::stderr());
        if terminal {
            command.stderr(Stdio::piped());
        }
        let mut child = command.spawn().map_err(|e| {
            err(format!(
                "cannot start the controller {}: {e}",
                cmd.program.display()
            ))
        })?;
        let log_forward = child.stderr.take().and_then(forward_log);
        tracing::info!(pid = child.id(), args = ?cmd.args(), "controller started");
        Ok(ControllerProcess {
            child: Some(child),
            grace,
            exit: None,
            log_forward,
        })
    }

    /// Process id of the child.
    pub fn id(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// How the child ended, if it has (reaps it).
    pub fn exited(&mut self) -> Option<ControllerExit> {
        if self.exit.is_none() {
            let child = self.child.as_mut()?;
            if let Ok(Some(status)) = child.try_wait() {
                self.exit = Some(exit_record(status, None, false));
                self.child = None;
                self.join_log();
            }
        }
        self.exit
    }

    /// Ends the child: SIGTERM, wait up to the grace period, then SIGKILL; always reaps it.
    /// Returns how it ended.
    pub fn terminate(&mut self) -> Option<ControllerExit> {
        if self.exited().is_some() {
            return self.exit;
        }
        let mut child = self.child.take()?;
        let sent = Instant::now();
        // SAFETY: kill has no memory-safety preconditions; the pid is our unreaped child.
        unsafe {
            libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
        }
        loop {
            match child.try_wait() {
                Ok(Some(status)) => {
                    let ms = sent.elapsed().as_secs_f64() * 1e3;
                    self.exit = Some(exit_record(status, Some(ms), false));
                    break;
                }
                Ok(None) if sent.elapsed() < self.grace => {
                    std::thread::sleep(Duration::from_millis(2));
                }
                _ => {
                    tracing::warn!(
                        pid = child.id(),
                        grace_ms = self.grace.as_millis() as u64,
                        "the controller did not exit after SIGTERM: killing it"
                    );
                    // The whole process group: nothing the controller started may survive it.
                    // SAFETY: as above; the group is the child's own (process_group(0)).
                    unsafe {
                        libc::kill(-(child.id() as libc::pid_t), libc::SIGKILL);
                    }
                    let _ = child.kill();
                    let status = child.wait();
                    let ms = sent.elapsed().as_secs_f64() * 1e3;
                    self.exit = status.ok().map(|s| exit_record(s, Some(ms), true));
                    break;
                }
            }
        }
        self.join_log();
        if let Some(e) = &self.exit {
            tracing::info!(
                status = describe(e),
                exit_ms = e.exit_ms,
                "controller ended"
            );
        }
        self.exit
    }
}

impl ControllerProcess {
    /// Waits for the last lines of an ended child's stderr (its pipe is closed: the thread ends
    /// at once unless something else the child started still holds the pipe).
    fn join_log(&mut self) {
        if let Some(t) = self.log_forward.take() {
            let _ = t.join();
        }
    }
}

impl Drop for ControllerProcess {
    fn drop(&mut self) {
        self.terminate();
    }
}

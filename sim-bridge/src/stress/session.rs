//! One co-process session of a stress row or of the soak: the bridge's link, `controller run`
//! as a child with its log in the run's directory, and a watch on the child.
//!
//! The child is started with the scenario's robot and controller files, the run's `--set`
//! overrides and a fresh `--ipc-prefix`; the bridge then attaches to it ([`Coprocess::attach`]:
//! the existing link, readiness and plan handling of `sim-bridge --attach`). The bridge starts
//! the child itself, rather than through [`Coprocess::start`], to capture its log (the IPC error
//! count of its final line, the soak's check) and its process id (its resident memory). A
//! [`Watch`] raises the session's stop flag when the child ends, so that no wait outlives it.
//!
//! Closing ([`Session::close`]) ends the bridge's session (its ports), then the child (SIGTERM,
//! reaped), then drops the link, whose node is the prefix's last: the prefix's last file goes
//! with it.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crate::coprocess::{ControllerCommand, Coprocess, CoprocessOptions, IpcNames};
use crate::report::ControllerExit;
use crate::scenario::Scenario;

use super::proc::{LoggedController, Watch};

/// How long the controller may take to be ready.
const READY: Duration = Duration::from_secs(30);

/// The link, the child and the watch of one run.
pub struct Session {
    /// The bridge's side (attached).
    pub cp: Coprocess,
    /// The controller child.
    pub ctl: LoggedController,
    watch: Watch,
    /// Raised when the child ends or the outer stop flag is raised.
    pub stop: Arc<AtomicBool>,
    /// The iceoryx2 names in use.
    pub names: IpcNames,
}

impl Session {
    /// Starts `program` for `scenario` with the controller and robot overrides `sets` (as given
    /// on a command line), its log at `log`, and attaches to it. `outer` is the command's stop
    /// flag (SIGINT/SIGTERM).
    pub fn start(
        program: &Path,
        scenario: &Scenario,
        sets: &[String],
        log: &Path,
        outer: &Arc<AtomicBool>,
    ) -> Result<Session, String> {
        let names = IpcNames::fresh();
        let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
        let cmd = ControllerCommand {
            program: program.to_path_buf(),
            config: abs(&scenario.controller_path),
            robot: abs(&scenario.robot_path),
            names: names.clone(),
            dump_miqp: None,
            mcap: None,
            overrides: sets.to_vec(),
        };
        let mut ctl = LoggedController::spawn(program, &cmd.args(), log)?;
        let pid = ctl.proc.id().expect("just started");
        let stop = Arc::new(AtomicBool::new(false));
        let watch = Watch::start(pid, outer.clone(), stop.clone());
        let mut opts = CoprocessOptions::new(names.clone());
        opts.ready_timeout = READY;
        match Coprocess::attach(&opts, stop.clone()) {
            Ok(cp) => Ok(Session {
                cp,
                ctl,
                watch,
                stop,
                names,
            }),
            Err(e) => {
                let exit = ctl.proc.terminate();
                Err(if watch.ended() {
                    format!(
                        "the controller exited ({}) before it was ready; the end of its log {}:\n{}",
                        describe(exit),
                        ctl.log.display(),
                        ctl.tail(8)
                    )
                } else {
                    e.0
                })
            }
        }
    }

    /// The controller's process id.
    pub fn pid(&self) -> Option<u32> {
        self.ctl.proc.id()
    }

    /// Whether the controller ended by itself during the run.
    pub fn controller_ended(&self) -> bool {
        self.watch.ended()
    }

    /// Ends the bridge's session (its ports closed: the controller's controlled stop ends at
    /// once), then the controller (SIGTERM, reaped), and closes the link; returns how the
    /// controller ended and its log file.
    pub fn close(self) -> (Option<ControllerExit>, PathBuf) {
        let Session {
            mut cp,
            mut ctl,
            watch,
            ..
        } = self;
        drop(watch);
        cp.shutdown();
        let exit = ctl.proc.terminate();
        drop(cp);
        (exit, ctl.log.clone())
    }

    /// Whether the run was asked to stop (the controller ended, or SIGINT/SIGTERM).
    pub fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// How a process ended, in words.
pub fn describe(exit: Option<ControllerExit>) -> String {
    match exit {
        Some(ControllerExit { code: Some(c), .. }) => format!("exit code {c}"),
        Some(ControllerExit {
            signal: Some(s), ..
        }) => format!("signal {s}"),
        _ => "unknown status".into(),
    }
}

//! MCAP logs (`--mcap FILE` on `controller run` and `sim-bridge`): the run's states, plans,
//! telemetry, solver statistics and velocity references as JSON messages with JSON Schemas
//! (Foxglove opens them), plus the configs, the build and the command line as metadata
//! (docs/outputs.md has the channels and records).
//!
//! Real time: the control thread only copies fixed-size [`TickRecord`]s into a preallocated
//! ring ([`Recorder::stage`], [`Recorder::commit`]; no lock, no allocation, never waits with
//! [`WhenFull::Drop`]: a record that does not fit is dropped and counted). A writer thread,
//! which opts out of the real-time allocation pool ([`crate::alloc::use_system_allocator`]),
//! empties the ring: JSON encoding, zstd chunks, the file. The drop count is logged at the end
//! and written into the file (metadata `recorder`).
//!
//! Log times are `CLOCK_MONOTONIC` nanoseconds ([`shared_types::monotonic_ns`], the clock of
//! [`RobotState::sent_ns`] and [`shared_types::PlanTiming`]): one clock for the controller's
//! and the bridge's files on one machine, increasing across sessions (the robot clock
//! `RobotState::t` restarts with each session; it is in every message as `t`). The controller
//! logs a tick at the state's reception, the bridge a state when it sent it and a plan when it
//! received it; publish times are the sender's (`sent_ns`, `timing.published_ns`). The metadata
//! `run` holds the wall clock and the monotonic clock read together at the start, to map one to
//! the other.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use shared_types::{Plan, PlanStatus, RobotState, Telemetry, VelocityCommand, VelocitySource};

use crate::mpc::TickReport;

pub mod json;
pub mod read;
pub mod ring;
mod writer;

pub use writer::{start, McapError, RecorderReport, WriterHandle};

/// Slots of the controller's ring: about 9 KB each, so about 4.5 MB, 5 s of ticks at 100 Hz.
pub const CONTROLLER_RING: usize = 512;

/// The MCAP profile written in the header (none of the well-known ones fits JSON messages).
pub const PROFILE: &str = "";

/// What the control thread did with one state (the `/solver` channel's `outcome`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// The MPC ticked: it solved (the plan's status says how) or its solve failed (fallback).
    Ticked,
    /// The MPC's state check rejected the state: fallback plan, MPC unchanged.
    Rejected,
    /// Rejected before the MPC (sequence number, session 0): fallback plan, MPC unchanged.
    NotAdmitted,
    /// The MPC failed outside the solve (a solver update error): fallback plan.
    Failed,
}

impl Outcome {
    /// The name written in `/solver`.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Ticked => "ticked",
            Outcome::Rejected => "rejected",
            Outcome::NotAdmitted => "not_admitted",
            Outcome::Failed => "failed",
        }
    }

    /// The outcome of a name written by [`Outcome::name`].
    pub fn from_name(name: &str) -> Option<Outcome> {
        [
            Outcome::Ticked,
            Outcome::Rejected,
            Outcome::NotAdmitted,
            Outcome::Failed,
        ]
        .into_iter()
        .find(|o| o.name() == name)
    }
}

/// One slot of the ring: what a tick (controller) or a step of the loop (bridge) logs.
/// Fixed-size and `Copy`: the producer fills it in place.
#[derive(Clone, Copy, Debug, Default)]
pub struct TickRecord {
    /// Log time (`CLOCK_MONOTONIC`, ns).
    pub log_ns: u64,
    /// `state` is valid.
    pub has_state: bool,
    /// The state sample.
    pub state: RobotState,
    /// `plan` is valid.
    pub has_plan: bool,
    /// The plan: the controller's is the one its MPC wrote (also when the watchdog answered
    /// first and it was not sent); the bridge's is the one it received.
    pub plan: Plan,
    /// The controller's counters after the tick (the controller's allocation fields are as of
    /// the previous tick: this tick's count ends after its record is written); the bridge's
    /// last telemetry sample.
    pub telemetry: Option<Telemetry>,
    /// The controller's own account of the tick (`None` in the bridge's files).
    pub outcome: Option<Outcome>,
    /// The state started a session (the MPC was reset before the tick).
    pub session_start: bool,
    /// Why the state was rejected.
    pub rejection: Option<&'static str>,
    /// The status of the plan sent, if this thread sent it.
    pub published: Option<PlanStatus>,
    /// The watchdog had answered the state first: the plan was not sent.
    pub late: bool,
    /// The MPC's report of the tick.
    pub report: Option<TickReport>,
    /// The newest live command (`controller cmd`, a joystick node) drained since the previous
    /// tick, written to `/velocity_command`.
    pub velocity_command: Option<VelocityCommand>,
    /// Where the state's velocity reference comes from: the robot side, or a live command that
    /// replaced it (`/velocity_reference`'s `source`).
    pub vel_source: VelocitySource,
}

impl TickRecord {
    /// Clears every field but the two large ones, which are marked invalid instead (a
    /// slot is reused: copying a whole default record would cost as much as the plan).
    fn clear(&mut self) {
        self.log_ns = 0;
        self.has_state = false;
        self.has_plan = false;
        self.telemetry = None;
        self.outcome = None;
        self.session_start = false;
        self.rejection = None;
        self.published = None;
        self.late = false;
        self.report = None;
        self.velocity_command = None;
        self.vel_source = VelocitySource::RobotSide;
    }
}

/// What the producer does when the ring is full.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WhenFull {
    /// Drop the record and count it (the controller: the tick never waits).
    Drop,
    /// Wait for the writer (the lockstep bridge, which is not real-time: its file is complete).
    Wait,
}

/// What the file records about the run (metadata `configs`, `build`, `run`).
#[derive(Clone, Debug, Default)]
pub struct RunMetadata {
    /// Who wrote the file: `controller` or `sim-bridge`.
    pub writer: String,
    /// The robot file as named on the command line (or in the scenario).
    pub robot_file: PathBuf,
    /// The controller file.
    pub controller_file: PathBuf,
    /// The robot file as loaded: merged with the files it extends and with the `--set robot.…`
    /// overrides, as TOML (`controller replay` rebuilds the `RobotConfig` from it).
    pub robot_toml: String,
    /// The controller file as loaded, likewise.
    pub controller_toml: String,
    /// The `--set` overrides as given.
    pub overrides: Vec<String>,
    /// The command line.
    pub command_line: Vec<String>,
    /// Anything else (`key` → `value`) for the `run` record, e.g. the bridge's scenario.
    pub extra: BTreeMap<String, String>,
}

impl RunMetadata {
    /// The metadata of a process that loads `robot` and `controller` with `overrides`: the
    /// resolved TOML of both (read again here, at start-up), this process's command line.
    pub fn for_files(
        writer: &str,
        robot: &Path,
        controller: &Path,
        overrides: &[crate::config::Override],
    ) -> Result<RunMetadata, crate::config::ConfigError> {
        use crate::config::{Document, Role};
        let resolved = |path: &Path, role: Role| -> Result<String, crate::config::ConfigError> {
            let mut doc = Document::load(path)?;
            doc.apply(overrides, role)?;
            toml::to_string(doc.table()).map_err(|e| crate::config::ConfigError {
                file: path.to_path_buf(),
                field: String::new(),
                message: format!("cannot write the merged values as TOML: {e}"),
            })
        };
        Ok(RunMetadata {
            writer: writer.to_string(),
            robot_file: robot.to_path_buf(),
            controller_file: controller.to_path_buf(),
            robot_toml: resolved(robot, Role::Robot)?,
            controller_toml: resolved(controller, Role::Controller)?,
            overrides: overrides.iter().map(|o| o.given.clone()).collect(),
            command_line: std::env::args().collect(),
            extra: BTreeMap::new(),
        })
    }
}

/// The control thread's end of the recorder: copies records into the ring.
pub struct Recorder {
    ring: ring::Producer<TickRecord>,
    when_full: WhenFull,
    /// The slot being filled: `Some(true)` reserved, `Some(false)` the ring was full (this
    /// record is dropped), `None` nothing staged.
    staged: Option<bool>,
    /// The writer thread stopped (a write error): waiting for room would never end.
    writer_gone: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl Recorder {
    /// Fills part of the next record in place (reserving its slot on the first call since the
    /// last commit). Allocation-free; with [`WhenFull::Drop`] it never waits.
    pub fn stage(&mut self, fill: impl FnOnce(&mut TickRecord)) {
        if self.staged.is_none() {
            let reserved = match self.when_full {
                WhenFull::Drop => self.ring.slot().is_some(),
                WhenFull::Wait => self.wait_for_slot(),
            };
            if reserved {
                if let Some(slot) = self.ring.slot() {
                    slot.clear();
                }
            }
            self.staged = Some(reserved);
        }
        if self.staged == Some(true) {
            if let Some(slot) = self.ring.slot() {
                fill(slot);
            }
        }
    }

    /// Fills the rest of the record and hands it to the writer, or counts it as dropped when
    /// the ring had no room for it.
    pub fn commit(&mut self, fill: impl FnOnce(&mut TickRecord)) {
        self.stage(fill);
        match self.staged.take() {
            Some(true) => self.ring.commit(),
            _ => self.ring.drop_record(),
        }
    }

    /// Records dropped so far (the ring was full).
    pub fn dropped(&self) -> u64 {
        self.ring.dropped()
    }

    fn wait_for_slot(&mut self) -> bool {
        use std::sync::atomic::Ordering;
        loop {
            if self.ring.slot().is_some() {
                return true;
            }
            if self.writer_gone.load(Ordering::Acquire) {
                return false;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }
}

/// `controller run --mcap FILE`: the recorder and its writer thread, as the control loop uses
/// them.
pub struct ControllerLog {
    recorder: Recorder,
    writer: WriterHandle,
}

impl ControllerLog {
    /// Start-up: creates `path` with the metadata of this run (the files as loaded) and starts
    /// the writer with a ring of [`CONTROLLER_RING`] records that drops when full.
    pub fn open(
        path: &Path,
        robot: &crate::config::RobotConfig,
        robot_file: &Path,
        controller_file: &Path,
        overrides: &[crate::config::Override],
    ) -> Result<ControllerLog, McapError> {
        let meta = RunMetadata::for_files("controller", robot_file, controller_file, overrides)
            .map_err(|e| McapError(format!("--mcap {}: {e}", path.display())))?;
        let (recorder, writer) = start(
            path,
            &meta,
            CONTROLLER_RING,
            WhenFull::Drop,
            robot.limits.max_velocity(),
        )?;
        Ok(ControllerLog { recorder, writer })
    }

    /// In the tick, once the MPC wrote `plan`: copies it into the tick's record.
    pub fn plan(&mut self, plan: &Plan) {
        self.recorder.stage(|r| {
            r.plan = *plan;
            r.has_plan = true;
        });
    }

    /// At the end of the tick: the rest of the record, then hands it to the writer (or counts
    /// it as dropped).
    pub fn commit(&mut self, fill: impl FnOnce(&mut TickRecord)) {
        self.recorder.commit(fill);
    }

    /// Shutdown: the writer writes what is left and closes the file.
    pub fn finish(self) -> RecorderReport {
        self.writer.finish(self.recorder)
    }
}

//! `sim-bridge --mcap FILE`: the bridge's view of the run as an MCAP file (the same channels and
//! metadata as `controller run --mcap`, [`controller::mcap_log`]): every state sent, every plan
//! received, the controller's last telemetry sample with each plan, and the scenario's configs.
//!
//! The bridge is not real-time: the lockstep loop waits for the writer when the ring is full
//! (its file is complete, `controller replay` can use it); the realtime loop drops records
//! instead and counts them, so the 1 ms loop never waits for the disk. Either way a record is
//! one copy into a preallocated ring; encoding and writing are the writer thread's.

use std::path::Path;

use controller::config::Override;
use controller::mcap_log::{
    self, McapError, Recorder, RecorderReport, RunMetadata, WhenFull, WriterHandle,
};
use shared_types::{monotonic_ns, Plan, RobotState, Telemetry};

use crate::runner::{PlanSource, PlanSourceError, RealtimeLink, RunLog};
use crate::scenario::{Clock, Scenario};

/// Records in the bridge's ring.
pub const BRIDGE_RING: usize = 1024;

/// The bridge's recorder and its writer thread.
pub struct BridgeLog {
    recorder: Recorder,
    writer: WriterHandle,
}

impl BridgeLog {
    /// Creates `path` with the scenario's configs (its robot and controller files with the
    /// `overrides`), the scenario file and the run `mode` as metadata.
    pub fn open(
        path: &Path,
        scenario_file: &Path,
        scenario: &Scenario,
        overrides: &[Override],
        mode: &str,
    ) -> Result<BridgeLog, McapError> {
        let mut meta = RunMetadata::for_files(
            "sim-bridge",
            &scenario.robot_path,
            &scenario.controller_path,
            overrides,
        )
        .map_err(|e| McapError(format!("--mcap {}: {e}", path.display())))?;
        meta.extra
            .insert("scenario_file".into(), scenario_file.display().to_string());
        meta.extra.insert("scenario".into(), scenario.name.clone());
        meta.extra.insert("mode".into(), mode.to_string());
        if mode == "attach" {
            meta.extra.insert(
                "configs_note".into(),
                "the scenario's files: the attached controller may have been started with others"
                    .into(),
            );
        }
        let when_full = match scenario.clock {
            Clock::Lockstep => WhenFull::Wait,
            Clock::Realtime => WhenFull::Drop,
        };
        let (recorder, writer) = mcap_log::start(
            path,
            &meta,
            BRIDGE_RING,
            when_full,
            scenario.robot.limits.max_velocity(),
        )?;
        Ok(BridgeLog { recorder, writer })
    }

    fn record(
        &mut self,
        state: Option<&RobotState>,
        plan: Option<&Plan>,
        log_ns: u64,
        telemetry: Option<Telemetry>,
    ) {
        self.recorder.commit(|r| {
            r.log_ns = log_ns;
            if let Some(s) = state {
                r.state = *s;
                r.has_state = true;
            }
            if let Some(p) = plan {
                r.plan = *p;
                r.has_plan = true;
            }
            r.telemetry = telemetry;
        });
    }

    /// Writes what is left and closes the file.
    pub fn finish(self) -> RecorderReport {
        self.writer.finish(self.recorder)
    }
}

/// A [`PlanSource`] that records each state and the plan answering it.
pub struct RecordedSource<'a> {
    /// The source recorded.
    pub inner: &'a mut dyn PlanSource,
    /// Where to.
    pub log: &'a mut BridgeLog,
}

impl PlanSource for RecordedSource<'_> {
    fn plan(&mut self, state: &RobotState, plan: &mut Plan) -> Result<(), PlanSourceError> {
        let r = self.inner.plan(state, plan);
        let sent = if state.sent_ns > 0 {
            state.sent_ns
        } else {
            monotonic_ns()
        };
        let answered = r.is_ok().then_some(&*plan);
        self.log
            .record(Some(state), answered, sent, self.inner.telemetry());
        r
    }

    fn round_trip(&self) -> Option<std::time::Duration> {
        self.inner.round_trip()
    }

    fn received_ns(&self) -> Option<u64> {
        self.inner.received_ns()
    }

    fn telemetry(&self) -> Option<Telemetry> {
        self.inner.telemetry()
    }

    fn finish(&mut self, log: &mut RunLog) {
        self.inner.finish(log);
    }
}

/// A [`RealtimeLink`] that records each state sent and each plan received.
pub struct RecordedLink<'a> {
    /// The link recorded.
    pub inner: &'a mut dyn RealtimeLink,
    /// Where to.
    pub log: &'a mut BridgeLog,
}

impl RealtimeLink for RecordedLink<'_> {
    fn send_state(&mut self, state: &RobotState) -> Result<(), PlanSourceError> {
        let r = self.inner.send_state(state);
        let sent = if state.sent_ns > 0 {
            state.sent_ns
        } else {
            monotonic_ns()
        };
        self.log.record(Some(state), None, sent, None);
        r
    }

    fn try_receive(&mut self, plan: &mut Plan) -> Result<bool, PlanSourceError> {
        let got = self.inner.try_receive(plan)?;
        if got {
            self.log
                .record(None, Some(plan), monotonic_ns(), self.inner.telemetry());
        }
        Ok(got)
    }

    fn wait(&mut self, timeout: std::time::Duration) -> Result<(), PlanSourceError> {
        self.inner.wait(timeout)
    }

    fn telemetry(&self) -> Option<Telemetry> {
        self.inner.telemetry()
    }

    fn finish(&mut self, log: &mut RunLog) {
        self.inner.finish(log);
    }
}

//! The control loop's live commands and controlled stop: the [`Runtime`] methods that apply the
//! rules of [`crate::command`] (the rules themselves are there).
//!
//! - Commands are drained once per pass of the loop, before the states (outside the tick: a new
//!   command publisher's memory is mapped by `connect_new_peers` first).
//! - A stop (the first SIGTERM/SIGINT, or a `stop` command) sets the reference to zero and keeps
//!   the loop serving the session until the robot is at rest ([`crate::command::at_rest`] for
//!   [`REST_TICKS`] answered states in a row), the session is over, or `runtime.stop_timeout_s`
//!   has passed; a second signal or a `stop now` command ends the loop at once. With no live
//!   session, a stop ends the loop at once.

use std::time::{Duration, Instant};

use shared_types::{CommandKind, RobotState, VelocityCommand, VelocitySource};
use tracing::{info, warn};

use super::{Runtime, TickOutcome};
use crate::command::{at_rest, CommandDrain, StopRequest, REST_TICKS};

/// The loop's part of the stop: when it started, and the answered states at rest in a row.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct StopState {
    since: Option<Instant>,
    rest_ticks: u32,
}

/// What `--mcap` records of a drain: its newest velocity or release command, or its stop.
fn taken_command(d: &CommandDrain) -> Option<VelocityCommand> {
    let kind = match d.stop {
        StopRequest::Now => CommandKind::StopNow,
        StopRequest::Controlled => CommandKind::Stop,
        StopRequest::None => return d.newest,
    };
    Some(VelocityCommand {
        seq: 0,
        sent_ns: d.last_sent_ns,
        vel: [0.0; 2],
        kind,
    })
}

impl Runtime {
    /// Drains the velocity command subscriber into the command state, and its counters into
    /// the telemetry (published with the next tick, or the idle heartbeat).
    pub(super) fn take_commands(&mut self) {
        match self.ports.take_commands() {
            Ok(d) if d.received > 0 => {
                self.cmd.take(&d, Instant::now());
                self.command_taken = taken_command(&d).or(self.command_taken);
            }
            Ok(_) => return,
            Err(e) => return self.c.ipc_error(e),
        }
        let t = &mut self.c.telemetry;
        let (received, clamped, timeouts, sent_ns) = self.cmd.counts();
        t.commands_received = received;
        t.commands_clamped = clamped;
        t.command_timeouts = timeouts;
        t.last_command_sent_ns = sent_ns;
        if self.cmd.stop() != StopRequest::None {
            t.vel_ref = [0.0; 2];
            t.vel_source = VelocitySource::Stopping;
        }
    }

    /// The state the MPC answers: `state` with the velocity reference the command state gives
    /// at `now`, and where that reference comes from.
    pub(super) fn commanded(
        &mut self,
        state: &RobotState,
        now: Instant,
    ) -> (RobotState, VelocitySource) {
        let (vel_ref, source) = self.cmd.reference(state.vel_ref, now);
        (RobotState { vel_ref, ..*state }, source)
    }

    /// Records the tick's velocity reference in the telemetry and whether the state it answered
    /// was at rest.
    pub(super) fn note_velocity(
        &mut self,
        state: &RobotState,
        out: &TickOutcome,
        source: VelocitySource,
    ) {
        let t = &mut self.c.telemetry;
        t.vel_ref = self.cmd.clamped(state.vel_ref);
        t.vel_source = source;
        t.command_timeouts = self.cmd.counts().2;
        let rest = out.published_status.is_some()
            && out.rejected.is_none()
            && at_rest(state, out.footsteps);
        self.stop.rest_ticks = if rest { self.stop.rest_ticks + 1 } else { 0 };
    }

    /// Whether the loop goes on, given the number of SIGINT/SIGTERM received so far; starts the
    /// controlled stop on the first one (or on a stop command) and logs why the loop ends.
    pub(super) fn keep_running(&mut self, signals: u32) -> bool {
        if signals >= 2 {
            info!("stop: a second signal: exiting at once");
            return false;
        }
        if signals == 1 && self.cmd.stop() == StopRequest::None {
            self.cmd.request_stop(StopRequest::Controlled);
            self.c.telemetry.vel_ref = [0.0; 2];
            self.c.telemetry.vel_source = VelocitySource::Stopping;
        }
        match self.cmd.stop() {
            StopRequest::None => true,
            StopRequest::Now => {
                info!("stop: `stop now` command: exiting at once");
                false
            }
            StopRequest::Controlled => self.stopping(),
        }
    }

    /// One check of the controlled stop; false when the loop should end.
    fn stopping(&mut self) -> bool {
        let now = Instant::now();
        let since = match self.stop.since {
            Some(s) => s,
            None => {
                self.stop.since = Some(now);
                // A robot side that closed its ports before asking is gone at once.
                if let Some(p) = self.sessions.live_publisher() {
                    let gone = self.ports.publisher_gone(p);
                    if let Some(id) = self.sessions.peer_gone(gone) {
                        self.end_session(id);
                    }
                }
                info!(
                    "stop: velocity reference zero; exiting once the robot is at rest in double \
                     support (at most {} s)",
                    self.rtc.stop_timeout_s
                );
                now
            }
        };
        if !self.sessions.is_live() {
            info!("stop: no live session: exiting");
            return false;
        }
        if self.stop.rest_ticks >= REST_TICKS {
            info!(
                "stop: the robot is at rest in double support after {:.2} s: exiting",
                now.duration_since(since).as_secs_f64()
            );
            return false;
        }
        if now.duration_since(since) >= Duration::from_secs_f64(self.rtc.stop_timeout_s) {
            warn!(
                "stop: the robot is not at rest after runtime.stop_timeout_s = {} s: exiting \
                 anyway",
                self.rtc.stop_timeout_s
            );
            return false;
        }
        true
    }

    /// Between ticks: command events, and clamped commands at most once per second.
    pub(super) fn log_commands(&mut self) {
        let ev = self.cmd.take_events();
        if let Some(v) = ev.started {
            info!(
                "velocity command live: [{:.3}, {:.3}] m/s overrides the robot side's reference",
                v[0], v[1]
            );
        }
        if ev.timed_out {
            warn!(
                "velocity command timed out (none for {} ms): reference zero until the next \
                 command",
                self.rtc.command_timeout_ms
            );
        }
        if ev.released {
            info!("velocity command released: the robot side's reference again");
        }
        if let Some((commanded, applied)) = self.cmd.clamp_warning_due(Instant::now()) {
            warn!(
                "velocity command [{:.3}, {:.3}] m/s clamped to [{:.3}, {:.3}] m/s (the robot's \
                 limits.max_velocity); {} clamped so far",
                commanded[0],
                commanded[1],
                applied[0],
                applied[1],
                self.cmd.counts().1
            );
        }
    }
}

//! Live velocity commands and the controlled stop: the rules, as pure logic the control loop
//! calls (allocation-free, no I/O, no clock of its own: every call is given `now`).
//!
//! - [`CommandDrain`]: what one drain of the `velocity_command` subscriber found: the newest
//!   velocity or release command (by [`VelocityCommand::sent_ns`], over every publisher), and
//!   whether any stop was asked (a stop is never lost to a newer velocity sample).
//! - [`Commands`]: which velocity reference the MPC tracks ([`Commands::reference`]):
//!   - with no live command, the robot side's [`RobotState::vel_ref`](shared_types::RobotState)
//!     (scenario schedules keep working);
//!   - a velocity command overrides it, clamped per axis to the robot's
//!     `limits.max_velocity()` (counted, and a warning is due at most once per second);
//!   - a command not repeated within `runtime.command_timeout_ms` times out: the reference
//!     falls to zero and stays zero until the next velocity command (a lost joystick stops the
//!     robot);
//!   - a release command hands the reference back to the robot side;
//!   - a new session starts with no live command;
//!   - once a stop is asked (a stop command or a signal), the reference is zero whatever comes.
//! - [`at_rest`]: the rest criterion of the controlled stop.

use std::time::{Duration, Instant};

use shared_types::{CommandKind, RobotState, VelocityCommand, VelocitySource};

/// The CoM speed (m/s, norm of the horizontal velocity) below which a robot in double support
/// counts as at rest for the controlled stop.
pub const REST_SPEED_MPS: f64 = 0.03;
/// Consecutive answered states that must be at rest before a controlled stop exits.
pub const REST_TICKS: u32 = 2;
/// Shortest time between two clamp warnings in the log.
pub const CLAMP_WARNING_EVERY: Duration = Duration::from_secs(1);

/// Whether the state `s`, answered by a plan that plans `footsteps` touchdowns, is at rest: both
/// feet in contact, the CoM speed below [`REST_SPEED_MPS`], and no step planned.
pub fn at_rest(s: &RobotState, footsteps: u32) -> bool {
    let speed = s.com_vel[0].hypot(s.com_vel[1]);
    s.feet.iter().all(|f| f.in_contact == 1) && speed < REST_SPEED_MPS && footsteps == 0
}

/// A stop asked for, by a command or a signal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Default)]
pub enum StopRequest {
    /// None.
    #[default]
    None,
    /// Bring the robot to rest, then exit.
    Controlled,
    /// Exit at once.
    Now,
}

/// What one drain of the command subscriber found (filled sample by sample with
/// [`CommandDrain::add`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CommandDrain {
    /// The newest velocity or release command.
    pub newest: Option<VelocityCommand>,
    /// The strongest stop asked by any sample.
    pub stop: StopRequest,
    /// Samples taken.
    pub received: u64,
    /// The largest `sent_ns` of all samples.
    pub last_sent_ns: u64,
}

impl CommandDrain {
    /// Takes one sample into account.
    pub fn add(&mut self, c: &VelocityCommand) {
        self.received += 1;
        self.last_sent_ns = self.last_sent_ns.max(c.sent_ns);
        match c.kind {
            CommandKind::Velocity | CommandKind::Release => {
                if self.newest.is_none_or(|n| c.sent_ns >= n.sent_ns) {
                    self.newest = Some(*c);
                }
            }
            CommandKind::Stop => self.stop = self.stop.max(StopRequest::Controlled),
            CommandKind::StopNow => self.stop = StopRequest::Now,
        }
    }
}

/// What happened to the commands since the last log (the tick records, the loop logs).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CommandEvents {
    /// A velocity command became live (none was): its clamped velocity.
    pub started: Option<[f64; 2]>,
    /// The live command timed out.
    pub timed_out: bool,
    /// A release handed the reference back to the robot side.
    pub released: bool,
}

#[derive(Clone, Copy, Debug)]
struct Live {
    /// As commanded.
    commanded: [f64; 2],
    /// Clamped to the robot's limits.
    applied: [f64; 2],
    at: Instant,
}

/// The live-command state machine (see the module documentation).
#[derive(Clone, Copy, Debug)]
pub struct Commands {
    timeout: Duration,
    max_velocity: [f64; 2],
    live: Option<Live>,
    /// The last live command timed out and no velocity command came since.
    timed_out: bool,
    stop: StopRequest,
    /// Samples received, velocity commands clamped, time-outs.
    received: u64,
    clamped: u64,
    timeouts: u64,
    last_sent_ns: u64,
    /// The last clamped command (commanded, applied) not logged yet, and when one was logged.
    clamp_unlogged: Option<([f64; 2], [f64; 2])>,
    clamp_logged_at: Option<Instant>,
    events: CommandEvents,
}

impl Commands {
    /// No command yet; commands time out after `timeout` and are clamped to `max_velocity`.
    pub fn new(timeout: Duration, max_velocity: [f64; 2]) -> Self {
        Commands {
            timeout,
            max_velocity,
            live: None,
            timed_out: false,
            stop: StopRequest::None,
            received: 0,
            clamped: 0,
            timeouts: 0,
            last_sent_ns: 0,
            clamp_unlogged: None,
            clamp_logged_at: None,
            events: CommandEvents::default(),
        }
    }

    fn clamp(&self, v: [f64; 2]) -> [f64; 2] {
        let m = self.max_velocity;
        [v[0].clamp(-m[0], m[0]), v[1].clamp(-m[1], m[1])]
    }

    /// Takes what a drain found, received at `now`.
    pub fn take(&mut self, d: &CommandDrain, now: Instant) {
        self.received += d.received;
        self.last_sent_ns = self.last_sent_ns.max(d.last_sent_ns);
        self.request_stop(d.stop);
        let Some(c) = d.newest else { return };
        match c.kind {
            CommandKind::Release => {
                self.events.released |= self.live.is_some() || self.timed_out;
                self.live = None;
                self.timed_out = false;
            }
            _ => {
                let applied = self.clamp(c.vel);
                // A NaN is clamped to NaN: refused as a zero command, counted as clamped.
                let applied = if applied.iter().all(|v| v.is_finite()) {
                    applied
                } else {
                    [0.0; 2]
                };
                if applied != c.vel {
                    self.clamped += 1;
                    self.clamp_unlogged = Some((c.vel, applied));
                }
                if self.live.is_none() {
                    self.events.started = Some(applied);
                }
                self.live = Some(Live {
                    commanded: c.vel,
                    applied,
                    at: now,
                });
                self.timed_out = false;
            }
        }
    }

    /// Asks for a stop (the strongest request so far holds).
    pub fn request_stop(&mut self, r: StopRequest) {
        self.stop = self.stop.max(r);
    }

    /// The stop asked for so far.
    pub fn stop(&self) -> StopRequest {
        self.stop
    }

    /// A new session: no live command (a timed-out one is forgotten too).
    pub fn new_session(&mut self) {
        self.live = None;
        self.timed_out = false;
    }

    /// The velocity reference for a state whose robot side asks for `robot_side`, at `now`: the
    /// value the MPC tracks (the robot side's as sent, which the MPC clamps itself; a live
    /// command already clamped) and where it comes from. A live command older than the timeout
    /// times out here.
    pub fn reference(&mut self, robot_side: [f64; 2], now: Instant) -> ([f64; 2], VelocitySource) {
        if self.stop != StopRequest::None {
            return ([0.0; 2], VelocitySource::Stopping);
        }
        if let Some(l) = self.live {
            if now.saturating_duration_since(l.at) <= self.timeout {
                return (l.applied, VelocitySource::Command);
            }
            self.live = None;
            self.timed_out = true;
            self.timeouts += 1;
            self.events.timed_out = true;
        }
        if self.timed_out {
            ([0.0; 2], VelocitySource::TimedOut)
        } else {
            (robot_side, VelocitySource::RobotSide)
        }
    }

    /// `v` clamped to the robot's limits (what the MPC makes of a robot side's reference).
    pub fn clamped(&self, v: [f64; 2]) -> [f64; 2] {
        self.clamp(v)
    }

    /// The live command as commanded, if one is live.
    pub fn commanded(&self) -> Option<[f64; 2]> {
        self.live.map(|l| l.commanded)
    }

    /// Samples received, velocity commands clamped, time-outs, and the newest `sent_ns`.
    pub fn counts(&self) -> (u64, u64, u64, u64) {
        (
            self.received,
            self.clamped,
            self.timeouts,
            self.last_sent_ns,
        )
    }

    /// The events since the last call (for the log).
    pub fn take_events(&mut self) -> CommandEvents {
        std::mem::take(&mut self.events)
    }

    /// The last clamped command (commanded, applied) if one came since the last warning and the
    /// last warning is at least [`CLAMP_WARNING_EVERY`] old; marks it logged.
    pub fn clamp_warning_due(&mut self, now: Instant) -> Option<([f64; 2], [f64; 2])> {
        let due = self
            .clamp_logged_at
            .is_none_or(|at| now.saturating_duration_since(at) >= CLAMP_WARNING_EVERY);
        if !due {
            return None;
        }
        let w = self.clamp_unlogged.take()?;
        self.clamp_logged_at = Some(now);
        Some(w)
    }
}

#[cfg(test)]
mod tests;

//! Messages exchanged between the controller and the robot (or the simulator standing in for it).
//!
//! Every type here is `#[repr(C)]`, `Copy` and fixed-size: no heap, no pointers, no nalgebra or
//! heapless types, so the same structs can later travel through zero-copy shared memory unchanged.
//! Positions are in the world frame (x forward, y left), in metres; times in seconds.
//!
//! [`protocol`] holds the rest of the co-process contract: the iceoryx2 configuration, the
//! service names and settings, each side's ports and the resource clean-up. With the `serde`
//! feature, the messages except [`Plan`] (its arrays are longer than serde supports) implement
//! `Serialize` and `Deserialize`.

use iceoryx2::prelude::ZeroCopySend;

pub mod stats;

/// Largest number of preview steps a [`Plan`] can carry (the default horizon uses 10).
pub const MAX_PREVIEW: usize = 40;
/// Largest number of touchdowns listed in a [`Plan`].
pub const MAX_FOOTSTEPS: usize = 16;

/// Which foot.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, ZeroCopySend)]
pub enum Foot {
    /// The left foot (larger y when the feet do not cross).
    #[default]
    Left = 0,
    /// The right foot.
    Right = 1,
}

impl Foot {
    /// The other foot.
    pub fn other(self) -> Foot {
        match self {
            Foot::Left => Foot::Right,
            Foot::Right => Foot::Left,
        }
    }

    /// Lower-case name, as written in logs and summaries.
    pub fn name(self) -> &'static str {
        match self {
            Foot::Left => "left",
            Foot::Right => "right",
        }
    }
}

/// Position and contact flag of one foot (feet stay parallel to the ground and to the x axis).
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, ZeroCopySend)]
pub struct FootState {
    /// Centre of the sole, world frame (m).
    pub pos: [f64; 2],
    /// 1 when the sole is on the ground, 0 when swinging.
    pub in_contact: u8,
}

impl FootState {
    /// A foot on the ground at `pos`.
    pub fn planted(pos: [f64; 2]) -> Self {
        FootState { pos, in_contact: 1 }
    }
}

/// One sample of the robot state, sent by the robot side every control tick.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, ZeroCopySend)]
pub struct RobotState {
    /// The robot side's session: a non-zero number the bridge draws once per run and writes into
    /// every sample. A state of another session starts a new one (once the previous session is
    /// over) or is refused (while it is live); 0 is not a session and is rejected.
    pub session: u64,
    /// Sequence number, increasing by one per sample within a session.
    pub seq: u64,
    /// When the sample was published, on the publishing machine's `CLOCK_MONOTONIC` (ns; 0 =
    /// unknown): the start of the round trip the controller breaks down ([`PlanTiming`]).
    pub sent_ns: u64,
    /// Time of the sample on the robot clock (s).
    pub t: f64,
    /// Horizontal CoM position (m).
    pub com_pos: [f64; 2],
    /// Horizontal CoM velocity (m/s).
    pub com_vel: [f64; 2],
    /// Measured centre of pressure (m) (from the contact forces).
    pub cop: [f64; 2],
    /// Height of the CoM above the ground (m).
    pub com_height: f64,
    /// Left and right foot, indexed by [`Foot`] as `usize`.
    pub feet: [FootState; 2],
    /// CoM velocity reference the controller must track from now on (m/s).
    pub vel_ref: [f64; 2],
}

/// How a plan was obtained.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, ZeroCopySend)]
pub enum PlanStatus {
    /// The MIQP was solved to the certified optimality gap.
    #[default]
    Optimal = 0,
    /// A feasible plan whose optimality is not certified (deadline or node limit hit with an incumbent).
    Feasible = 1,
    /// The last valid plan shifted to the current time: this tick's solve missed its deadline or failed.
    Fallback = 2,
    /// Not a plan: the controller is serving another session ([`RobotState::session`]) and
    /// refuses this one's states; the plan carries no sample (`len` 0) and must not be executed.
    Refused = 3,
}

impl PlanStatus {
    /// Lower-case name, as written in logs and summaries.
    pub fn name(self) -> &'static str {
        match self {
            PlanStatus::Optimal => "optimal",
            PlanStatus::Feasible => "feasible",
            PlanStatus::Fallback => "fallback",
            PlanStatus::Refused => "refused",
        }
    }
}

/// What a plan holds constant over each interval between its samples ([`Plan::input`]).
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, ZeroCopySend)]
pub enum PlanInput {
    /// The CoM jerk (`PlanSample::jerk` of the sample ending the interval): the CoM is a cubic
    /// in time and the CoP `h − ḧ/ω²` moves within the interval (the paper's model).
    #[default]
    Jerk = 0,
    /// The CoP (`PlanSample::cop` of the sample ending the interval): the CoM follows the
    /// linear inverted pendulum `ḧ = ω²(h − p)` exactly, and the CoP jumps at sample instants.
    Cop = 1,
}

impl PlanInput {
    /// Lower-case name, as written in configuration files.
    pub fn name(self) -> &'static str {
        match self {
            PlanInput::Jerk => "jerk",
            PlanInput::Cop => "cop",
        }
    }
}

/// One sample of a plan, at `t_start + j * period`.
///
/// Sample 0 is the state the plan starts from. For `j ≥ 1`, the input of the interval that ends
/// at sample `j` is `jerk` (constant CoM jerk) or `cop` (constant CoP), as [`Plan::input`] says,
/// and the contact fields describe the support from sample `j` on (an event at sample `j`
/// happens at its instant).
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, ZeroCopySend)]
pub struct PlanSample {
    /// CoM position (m).
    pub com_pos: [f64; 2],
    /// CoM velocity (m/s).
    pub com_vel: [f64; 2],
    /// CoM acceleration (m/s²) (with [`PlanInput::Cop`], at the end of the interval ending here).
    pub com_acc: [f64; 2],
    /// CoM jerk over the interval ending here (m/s³) (zero at sample 0, and with
    /// [`PlanInput::Cop`]).
    pub jerk: [f64; 2],
    /// Centre of pressure (m): with [`PlanInput::Jerk`] the one implied by the CoM motion at this
    /// instant, `h − (z_c/g)·ḧ`; with [`PlanInput::Cop`] the constant CoP of the interval ending
    /// here. At sample 0, the measured one.
    pub cop: [f64; 2],
    /// Upper bound `a` of the centres of the feet in contact (m).
    pub upper: [f64; 2],
    /// Lower bound `b` of the centres of the feet in contact (m).
    pub lower: [f64; 2],
    /// 1 in double support, 0 in single support.
    pub double_support: u8,
    /// Foot configuration δ of the paper (1: one foot holds the upper bound in both directions).
    pub delta: u8,
    /// Left and right foot as planned at this sample (a swinging foot keeps its last position).
    pub feet: [FootState; 2],
}

/// A planned touchdown.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, ZeroCopySend)]
pub struct Footstep {
    /// Planned touchdown time (s).
    pub t: f64,
    /// The foot that lands.
    pub foot: Foot,
    /// Landing position (m).
    pub pos: [f64; 2],
}

/// Instants of one state's way through the controller, on `CLOCK_MONOTONIC` (ns; 0 = not
/// reached). With [`RobotState::sent_ns`] and the robot side's receipt of the plan they break the
/// round trip down: publish → controller wake-up (`received_ns`), state check and model update
/// (→ `solve_start_ns`), the solve (→ `solve_end_ns`), plan extraction and publish
/// (→ `published_ns`), then → the robot side's wake-up.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, ZeroCopySend)]
pub struct PlanTiming {
    /// [`RobotState::sent_ns`] of the state answered.
    pub state_sent_ns: u64,
    /// The control thread took the state from its subscriber.
    pub received_ns: u64,
    /// The solve started (state checked, model and solver updated).
    pub solve_start_ns: u64,
    /// The solve ended.
    pub solve_end_ns: u64,
    /// The plan was written and is being sent.
    pub published_ns: u64,
}

/// `CLOCK_MONOTONIC` now (ns), the clock of [`RobotState::sent_ns`] and [`PlanTiming`]: one
/// clock for every process of a machine. Allocation-free.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid timespec for clock_gettime to fill.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The controller's answer to one [`RobotState`].
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
pub struct Plan {
    /// Sequence number of the plan.
    pub seq: u64,
    /// Session of the state this plan answers ([`RobotState::session`]): a robot side takes only
    /// the plans of its own session.
    pub session: u64,
    /// Sequence number of the state sample this plan answers.
    pub state_seq: u64,
    /// The session the controller is serving ([`PlanStatus::Refused`] plans name it; otherwise
    /// equal to `session`).
    pub live_session: u64,
    /// Where the round trip of this plan's state went (controller side).
    pub timing: PlanTiming,
    /// Time of sample 0 (s) (robot clock).
    pub t_start: f64,
    /// Time between samples (s).
    pub period: f64,
    /// CoM height used by the plan (m).
    pub com_height: f64,
    /// What is constant over each interval between samples: the jerk or the CoP.
    pub input: PlanInput,
    /// Number of valid entries of `samples` (preview steps + 1).
    pub len: u32,
    /// Number of valid entries of `footsteps`.
    pub footstep_count: u32,
    /// How the plan was obtained.
    pub status: PlanStatus,
    /// Wall-clock time spent in the solver (µs).
    pub solve_time_us: u64,
    /// Certified relative optimality gap of the solve (0 when optimal to tolerance, +inf if unknown).
    pub gap: f64,
    /// Objective value of the MIQP solution.
    pub objective: f64,
    /// Branch-and-bound nodes explored.
    pub nodes: u32,
    /// QP relaxations solved.
    pub qp_solves: u32,
    /// Of those, the ones clarabel solved (the rest: the dense dual active-set node solver).
    pub clarabel_solves: u32,
    /// Slack of the terminal DCM condition, the larger of its two axes (m): 0 when the plan ends
    /// with the capture point inside its last support (shrunk by the margin); positive when no
    /// plan of the model does, i.e. a fall is unavoidable within the model; NaN for a fallback
    /// plan or without the condition.
    pub terminal_slack: f64,
    /// The CoM velocity reference the plan tracks (m/s, world frame): the state's
    /// [`RobotState::vel_ref`] or the live [`VelocityCommand`] that overrides it, clamped to the
    /// robot's largest velocity.
    pub vel_ref: [f64; 2],
    /// The samples; only the first `len` are valid.
    pub samples: [PlanSample; MAX_PREVIEW + 1],
    /// Touchdowns in the preview; only the first `footstep_count` are valid.
    pub footsteps: [Footstep; MAX_FOOTSTEPS],
}

impl Default for Plan {
    fn default() -> Self {
        Plan {
            seq: 0,
            session: 0,
            state_seq: 0,
            live_session: 0,
            timing: PlanTiming::default(),
            t_start: 0.0,
            period: 0.1,
            com_height: 0.0,
            input: PlanInput::Jerk,
            len: 0,
            footstep_count: 0,
            status: PlanStatus::Fallback,
            solve_time_us: 0,
            gap: f64::INFINITY,
            objective: f64::NAN,
            nodes: 0,
            qp_solves: 0,
            clarabel_solves: 0,
            terminal_slack: f64::NAN,
            vel_ref: [0.0; 2],
            samples: [PlanSample::default(); MAX_PREVIEW + 1],
            footsteps: [Footstep::default(); MAX_FOOTSTEPS],
        }
    }
}

impl Plan {
    /// The valid samples.
    pub fn samples(&self) -> &[PlanSample] {
        &self.samples[..self.len as usize]
    }

    /// The valid footsteps.
    pub fn footsteps(&self) -> &[Footstep] {
        &self.footsteps[..self.footstep_count as usize]
    }

    /// Time at which the plan's last sample lies (s).
    pub fn t_end(&self) -> f64 {
        self.t_start + self.period * (self.len.saturating_sub(1)) as f64
    }
}

/// Controller counters, published after every tick.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, ZeroCopySend)]
pub struct Telemetry {
    /// Sequence number of the last plan published.
    pub plan_seq: u64,
    /// State samples received.
    pub states_received: u64,
    /// State samples rejected by validation (all kinds; per kind in `rejections`).
    pub states_rejected: u64,
    /// Rejected or repaired state samples, per kind.
    pub rejections: StateRejections,
    /// The session being served (0 before the first).
    pub session: u64,
    /// Sessions started (the first one included).
    pub sessions_started: u64,
    /// Sessions that ended: their bridge closed its port, its node died, or its states stopped
    /// for longer than `runtime.session_timeout_ms`.
    pub sessions_ended: u64,
    /// States of another session refused while one was live.
    pub sessions_refused: u64,
    /// Ticks run (one per accepted state sample).
    pub ticks: u64,
    /// Ticks whose solve hit the deadline.
    pub deadline_misses: u64,
    /// Ticks answered with the last valid plan.
    pub fallbacks: u64,
    /// Ticks answered by the watchdog thread because the control thread stalled.
    pub watchdog_fallbacks: u64,
    /// Ticks solved to the certified gap.
    pub optimal_ticks: u64,
    /// Heap allocations made by the last tick (all code in the process).
    pub allocations_last_tick: u64,
    /// Largest number of heap allocations of one steady-state tick so far.
    pub allocations_max_tick: u64,
    /// Heap allocations of all steady-state ticks so far.
    pub allocations_total: u64,
    /// Solve time of the last tick (µs).
    pub last_solve_us: u64,
    /// The velocity reference of the last tick (m/s, world frame, clamped): what the MPC tracked.
    pub vel_ref: [f64; 2],
    /// Where `vel_ref` came from.
    pub vel_source: VelocitySource,
    /// [`VelocityCommand`] samples received (all publishers, all kinds).
    pub commands_received: u64,
    /// Velocity commands above the robot's `limits.max_velocity` on an axis, clamped to it.
    pub commands_clamped: u64,
    /// Times the live command timed out (`runtime.command_timeout_ms`) and the reference fell to
    /// zero.
    pub command_timeouts: u64,
    /// [`VelocityCommand::sent_ns`] of the newest command taken (0 = none yet).
    pub last_command_sent_ns: u64,
}

/// Where the controller's velocity reference comes from ([`Telemetry::vel_source`]).
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, ZeroCopySend)]
pub enum VelocitySource {
    /// The robot side's [`RobotState::vel_ref`] (no live command, or released).
    #[default]
    RobotSide = 0,
    /// A live [`VelocityCommand`].
    Command = 1,
    /// Zero: the live command stopped for longer than `runtime.command_timeout_ms`.
    TimedOut = 2,
    /// Zero: the controller is bringing the robot to rest before it exits.
    Stopping = 3,
}

impl VelocitySource {
    /// Lower-case name, as written in logs and reports.
    pub fn name(self) -> &'static str {
        match self {
            VelocitySource::RobotSide => "robot side",
            VelocitySource::Command => "live command",
            VelocitySource::TimedOut => "command timed out",
            VelocitySource::Stopping => "stopping",
        }
    }
}

/// What a [`VelocityCommand`] asks for.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, ZeroCopySend)]
pub enum CommandKind {
    /// Track [`VelocityCommand::vel`] instead of the robot side's reference, until the command
    /// times out (repeat it to keep it live).
    #[default]
    Velocity = 0,
    /// Hand the reference back to the robot side's [`RobotState::vel_ref`].
    Release = 1,
    /// Bring the robot to rest (reference zero, double support), then exit.
    Stop = 2,
    /// Exit at once, wherever the robot is.
    StopNow = 3,
}

impl CommandKind {
    /// Lower-case name, as written in logs.
    pub fn name(self) -> &'static str {
        match self {
            CommandKind::Velocity => "velocity",
            CommandKind::Release => "release",
            CommandKind::Stop => "stop",
            CommandKind::StopNow => "stop now",
        }
    }
}

/// A live command to the controller (`<root>/velocity_command`), as a joystick node or
/// `controller cmd` publishes it. Any number of publishers may exist; the controller takes the
/// newest sample at its next tick.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, ZeroCopySend)]
pub struct VelocityCommand {
    /// Sequence number, increasing by one per sample of one publisher.
    pub seq: u64,
    /// When the sample was published ([`monotonic_ns`]): the newest of one drain wins.
    pub sent_ns: u64,
    /// The CoM velocity reference (m/s, world frame like [`RobotState::vel_ref`]); used with
    /// [`CommandKind::Velocity`].
    pub vel: [f64; 2],
    /// What the command asks for.
    pub kind: CommandKind,
}

/// What the controller did with state samples that are not usable as they are, per kind
/// (counted in [`Telemetry::rejections`]). Every kind but `seq_gaps` and `time_jumps` is
/// rejected and answered with the last valid plan.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, ZeroCopySend)]
pub struct StateRejections {
    /// A field is NaN or infinite.
    pub non_finite: u64,
    /// A value outside what a walking robot can show (CoM far from the feet, speeds, heights).
    pub out_of_range: u64,
    /// The time went backwards within the session.
    pub time_backwards: u64,
    /// The sequence number repeated or went backwards within the session.
    pub seq_not_increasing: u64,
    /// Contact flags inconsistent with the feet (a flag not 0 or 1, feet crossed or too far
    /// apart while both are on the ground).
    pub contact_inconsistent: u64,
    /// No foot in contact.
    pub no_contact: u64,
    /// Session 0 (no session).
    pub no_session: u64,
    /// Accepted, repaired: sequence numbers skipped by the robot side (count of numbers).
    pub seq_gaps: u64,
    /// Accepted, repaired: the time jumped forward by more than `runtime.max_time_jump_s`; the
    /// contact history and the warm start were reset.
    pub time_jumps: u64,
}

impl StateRejections {
    /// The rejected ones (all kinds but the repaired `seq_gaps` and `time_jumps`).
    pub fn rejected(&self) -> u64 {
        self.non_finite
            + self.out_of_range
            + self.time_backwards
            + self.seq_not_increasing
            + self.contact_inconsistent
            + self.no_contact
            + self.no_session
    }
}

pub mod protocol;

/// The service names and the numbers of their settings (see [`protocol::services`]).
pub use protocol::services;

#[cfg(all(test, feature = "serde"))]
mod serde_tests {
    use super::*;

    #[test]
    fn telemetry_round_trips_through_json_with_its_field_names() {
        let t = Telemetry {
            ticks: 7,
            allocations_max_tick: 3,
            ..Telemetry::default()
        };
        let json = serde_json::to_value(t).unwrap();
        assert_eq!(json["ticks"], 7);
        assert_eq!(json["allocations_max_tick"], 3);
        assert_eq!(serde_json::from_value::<Telemetry>(json).unwrap(), t);
        let s = RobotState {
            feet: [FootState::planted([0.0, 0.08]), FootState::default()],
            ..RobotState::default()
        };
        let back: RobotState = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        assert_eq!(back, s);
    }
}

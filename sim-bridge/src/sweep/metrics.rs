//! What the sweep measures on one run: the mean velocity over whole gait cycles of a window, how it
//! tracks the command (error along it, drift across it), the gait phases of a walking run, and
//! whether a pushed robot recovered (docs/robustness.md).

use serde::Serialize;

use crate::runner::RunLog;
use crate::simulator::DT_S;

/// A pushed robot recovered when its mean velocity after the push is this close to the command
/// (m/s), norm of the difference.
pub const RECOVERY_TOLERANCE_MPS: f64 = 0.05;

/// Target of a walking run: the mean velocity along the command within this fraction of it.
pub const VELOCITY_TOLERANCE: f64 = 0.03;

/// Target of a walking run: the mean velocity across the command at most this (m/s); with a zero
/// command, the mean speed at most this.
pub const DRIFT_TOLERANCE_MPS: f64 = 0.005;

/// Target of a walking run: the feet in double support at least the robot's
/// `min_lateral_separation_m` apart, less this (m).
pub const SEPARATION_SLACK_M: f64 = 0.001;

/// Below this a command counts as zero (m/s).
const ZERO_COMMAND_MPS: f64 = 1e-9;

/// The mean CoM velocity over a window of a run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct WindowMean {
    /// Start of the averaging (s).
    pub t0: f64,
    /// End of the averaging (s).
    pub t1: f64,
    /// Mean CoM velocity (m/s).
    pub velocity: [f64; 2],
    /// Steps (touchdown to touchdown) averaged over, an even number with alternating feet; 0 when
    /// the window held no whole gait cycle and the plain mean over it was taken.
    pub steps: usize,
}

/// The mean CoM velocity over whole gait cycles of `[start, end]` (`end` clipped to the run).
///
/// A gait cycle runs from a touchdown of one foot to the next touchdown of the same foot (two
/// steps when the feet alternate), so a mean over whole cycles neither sees the sway from foot to
/// foot nor the speed changes within a step. The window ends at the last touchdown at or before
/// `end` and starts at the earliest touchdown of the same foot at or after `start`. When no such
/// touchdown lies in `[start, end]` (a step takes more than half the window), the last whole
/// cycle is used if it starts at or after `earliest` (≤ `start`: the end of the push, the last
/// change of the command). Otherwise, and when no touchdown lies in `[start, end]` (standing),
/// the plain mean over `[start, end]`. `None` when the run holds no step of the window.
pub fn window_mean(log: &RunLog, start: f64, end: f64, earliest: f64) -> Option<WindowMean> {
    let end = end.min(log.rows.len() as f64 * DT_S);
    let eps = DT_S / 2.0;
    let tds: Vec<_> = log
        .touchdowns
        .iter()
        .filter(|t| t.t >= earliest - eps && t.t <= end + eps)
        .collect();
    let cycle = tds
        .last()
        .filter(|last| last.t >= start - eps)
        .and_then(|last| {
            let same: Vec<f64> = tds
                .iter()
                .filter(|t| t.foot == last.foot && t.t < last.t - eps)
                .map(|t| t.t)
                .collect();
            let first = same
                .iter()
                .copied()
                .find(|&t| t >= start - eps)
                .or_else(|| same.last().copied())?;
            let steps = tds
                .iter()
                .filter(|t| t.t >= first - eps && t.t < last.t - eps)
                .count();
            Some((first, last.t, steps))
        });
    let (t0, t1, steps) = cycle.unwrap_or((start, end, 0));
    let (mut sum, mut n) = ([0.0, 0.0], 0usize);
    for r in log
        .rows
        .iter()
        .filter(|r| r.t >= t0 - eps && r.t < t1 - eps)
    {
        sum[0] += r.com_vel[0];
        sum[1] += r.com_vel[1];
        n += 1;
    }
    (n > 0).then(|| WindowMean {
        t0,
        t1,
        velocity: [sum[0] / n as f64, sum[1] / n as f64],
        steps,
    })
}

/// How a mean velocity tracks a command.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Tracking {
    /// The command (m/s).
    pub command: [f64; 2],
    /// The mean velocity (m/s).
    pub velocity: [f64; 2],
    /// Component of the velocity along the command minus the command's norm (m/s); `None` for a
    /// zero command.
    pub along_error_mps: Option<f64>,
    /// `along_error_mps` in % of the command's norm.
    pub along_error_pct: Option<f64>,
    /// Norm of velocity minus command (m/s).
    pub error_mps: f64,
    /// Component of the velocity across the command, positive to its left (m/s); `None` for a
    /// zero command.
    pub drift_mps: Option<f64>,
}

impl Tracking {
    /// How `velocity` tracks `command`.
    pub fn new(velocity: [f64; 2], command: [f64; 2]) -> Tracking {
        let norm = command[0].hypot(command[1]);
        let error_mps = (velocity[0] - command[0]).hypot(velocity[1] - command[1]);
        let (along, drift) = if norm > ZERO_COMMAND_MPS {
            let c = [command[0] / norm, command[1] / norm];
            (
                Some(velocity[0] * c[0] + velocity[1] * c[1] - norm),
                Some(-velocity[0] * c[1] + velocity[1] * c[0]),
            )
        } else {
            (None, None)
        };
        Tracking {
            command,
            velocity,
            along_error_mps: along,
            along_error_pct: along.map(|e| 100.0 * e / norm),
            error_mps,
            drift_mps: drift,
        }
    }

    /// The velocity target: along the command within [`VELOCITY_TOLERANCE`] of it (a zero command:
    /// the speed at most [`DRIFT_TOLERANCE_MPS`]).
    pub fn velocity_ok(&self) -> bool {
        match self.along_error_pct {
            Some(pct) => pct.abs() <= 100.0 * VELOCITY_TOLERANCE,
            None => self.error_mps <= DRIFT_TOLERANCE_MPS,
        }
    }

    /// The drift target: across the command at most [`DRIFT_TOLERANCE_MPS`] (a zero command: the
    /// speed).
    pub fn drift_ok(&self) -> bool {
        self.drift_mps.unwrap_or(self.error_mps).abs() <= DRIFT_TOLERANCE_MPS
    }

    /// Recovered from a push: within [`RECOVERY_TOLERANCE_MPS`] of the command.
    pub fn recovered(&self) -> bool {
        self.error_mps <= RECOVERY_TOLERANCE_MPS
    }
}

/// Instants of a walking run at which the sweep pushes, found from its contact flags.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct GaitPhases {
    /// Start of the first double support that begins at or after the time asked (s).
    pub double_support_start_s: f64,
    /// Its end (the next lift-off) (s).
    pub double_support_end_s: f64,
    /// The first lift-off at or after the time asked (s).
    pub liftoff_s: f64,
    /// The first touchdown at least [`PHASE_MARGIN_S`] after the time asked (s).
    pub touchdown_s: f64,
}

/// How far into single support the early push starts, and how far before the touchdown the late
/// one (s).
pub const PHASE_MARGIN_S: f64 = 0.05;

impl GaitPhases {
    /// The phases of `log` from `after` on; `None` when the run has no such lift-off, touchdown
    /// or double support (it did not walk).
    pub fn find(log: &RunLog, after: f64) -> Option<GaitPhases> {
        let rows = &log.rows;
        let eps = DT_S / 2.0;
        let both = |r: &crate::runner::LogRow| r.contact[0] && r.contact[1];
        // A change of contact between two rows happens at the second one's time.
        let mut ds_start = None;
        let mut ds_end = None;
        let mut liftoff = None;
        let mut touchdown = None;
        for w in rows.windows(2) {
            let (before, now) = (both(&w[0]), both(&w[1]));
            let t = w[1].t;
            if now && !before {
                if touchdown.is_none() && t >= after + PHASE_MARGIN_S - eps {
                    touchdown = Some(t);
                }
                if ds_start.is_none() && t >= after - eps {
                    ds_start = Some(t);
                }
            }
            if !now && before {
                if liftoff.is_none() && t >= after - eps {
                    liftoff = Some(t);
                }
                if ds_start.is_some() && ds_end.is_none() {
                    ds_end = Some(t);
                }
            }
        }
        Some(GaitPhases {
            double_support_start_s: ds_start?,
            double_support_end_s: ds_end?,
            liftoff_s: liftoff?,
            touchdown_s: touchdown?,
        })
    }

    /// Start of a push of `duration` centred on the double support (at its start when shorter).
    pub fn double_support_push(&self, duration: f64) -> f64 {
        let (a, b) = (self.double_support_start_s, self.double_support_end_s);
        a + ((b - a - duration) / 2.0).max(0.0)
    }

    /// Start of the push early in single support.
    pub fn early_single_support_push(&self) -> f64 {
        self.liftoff_s + PHASE_MARGIN_S
    }

    /// Start of the push late in single support.
    pub fn late_single_support_push(&self) -> f64 {
        self.touchdown_s - PHASE_MARGIN_S
    }
}

#[cfg(test)]
mod tests {
    use shared_types::{Foot, PlanStatus};

    use super::*;
    use crate::runner::LogRow;
    use crate::scenario::Clock;
    use crate::simulator::Touchdown;

    /// A synthetic run of `secs` seconds: velocity `v(t)`, contacts `c(t)`, touchdowns at `tds`
    /// (alternating feet).
    fn log(
        secs: f64,
        v: impl Fn(f64) -> [f64; 2],
        c: impl Fn(f64) -> [bool; 2],
        tds: &[f64],
    ) -> RunLog {
        let n = (secs / DT_S).round() as usize;
        let rows = (0..n)
            .map(|k| {
                let t = k as f64 * DT_S;
                LogRow {
                    t,
                    com_pos: [0.0; 2],
                    com_vel: v(t),
                    cop: [0.0; 2],
                    cop_cmd: [0.0; 2],
                    cop_plan: None,
                    feet: [[0.0, 0.08], [0.0, -0.08]],
                    contact: c(t),
                    force: [0.0; 2],
                    vel_ref: [0.0; 2],
                    plan_seq: 0,
                    plan_status: PlanStatus::Optimal,
                }
            })
            .collect();
        RunLog {
            planned_footsteps: Vec::new(),
            rows,
            ticks: Vec::new(),
            // Alternating, the right foot first.
            touchdowns: tds
                .iter()
                .enumerate()
                .map(|(k, &t)| Touchdown {
                    t,
                    foot: if k % 2 == 0 { Foot::Right } else { Foot::Left },
                    pos: [0.0; 2],
                })
                .collect(),
            initial_feet: [[0.0, 0.08], [0.0, -0.08]],
            foot_half: [0.06, 0.03],
            fall_time_s: None,
            refused_liftoffs: 0,
            control_period_s: 0.1,
            deadline_s: 0.1,
            clock: Clock::Lockstep,
            interrupted: false,
            stand_steps: 0,
            controller: None,
            realtime: None,
        }
    }

    /// A gait of one step per second (a cycle of 2 s): forward velocity 0.2 + 0.1 sin(2πt),
    /// lateral 0.05 cos(πt) (the sway towards the stance foot): their means over whole cycles
    /// are 0.2 and 0, over a single step they are not.
    #[test]
    fn the_window_runs_over_whole_gait_cycles() {
        use std::f64::consts::PI;
        let v = |t: f64| [0.2 + 0.1 * (2.0 * PI * t).sin(), 0.05 * (PI * t).cos()];
        let tds = [0.5, 1.5, 2.5, 3.5, 4.5, 5.5, 6.5, 7.5];
        let l = log(8.0, v, |_| [true, true], &tds);
        let near = |w: &WindowMean, v: [f64; 2]| {
            (w.velocity[0] - v[0]).abs() < 1e-6 && (w.velocity[1] - v[1]).abs() < 1e-6
        };
        // Two cycles inside [3.2, 8]: 3.5 (left) to 7.5 (left).
        let w = window_mean(&l, 3.2, 8.0, 0.0).unwrap();
        assert_eq!((w.t0, w.t1, w.steps), (3.5, 7.5, 4));
        assert!(near(&w, [0.2, 0.0]), "{w:?}");
        // The last 2 s hold one step: the last whole cycle, 5.5 to 7.5, reaches before them.
        let w = window_mean(&l, 6.0, 8.0, 0.0).unwrap();
        assert_eq!((w.t0, w.t1, w.steps), (5.5, 7.5, 2));
        assert!(near(&w, [0.2, 0.0]), "{w:?}");
        // ... unless it would start before `earliest`: then the plain mean, biased by the sway.
        let w = window_mean(&l, 6.2, 7.8, 6.2).unwrap();
        assert_eq!((w.t0, w.t1, w.steps), (6.2, 7.8, 0));
        assert!((w.velocity[1]).abs() > 0.01, "{w:?}");
        // A touchdown exactly at the start counts.
        let w = window_mean(&l, 1.5, 6.0, 0.0).unwrap();
        assert_eq!((w.t0, w.t1), (1.5, 5.5));
        // Standing: the plain mean; the window is clipped to the run.
        let still = log(3.0, |_| [0.0, 0.01], |_| [true, true], &[0.4, 1.1]);
        let w = window_mean(&still, 1.5, 5.0, 0.0).unwrap();
        assert_eq!((w.t0, w.t1, w.steps), (1.5, 3.0, 0));
        assert!((w.velocity[1] - 0.01).abs() < 1e-12);
        assert_eq!(window_mean(&still, 4.0, 5.0, 0.0), None);
    }

    #[test]
    fn tracking_error_and_drift() {
        // Walking at 45° to the left, a little slow and drifting to the right.
        let d = std::f64::consts::FRAC_1_SQRT_2;
        let cmd = [0.1 * d, 0.1 * d];
        let v = [0.0971 * d + 0.002 * d, 0.0971 * d - 0.002 * d];
        let t = Tracking::new(v, cmd);
        assert!((t.along_error_mps.unwrap() + 0.0029).abs() < 1e-12);
        assert!((t.along_error_pct.unwrap() + 2.9).abs() < 1e-9);
        assert!((t.drift_mps.unwrap() + 0.002).abs() < 1e-12, "{t:?}");
        assert!((t.error_mps - 0.0029f64.hypot(0.002)).abs() < 1e-12);
        assert!(t.velocity_ok() && t.drift_ok() && t.recovered());
        let slow = Tracking::new([0.09, 0.0], [0.1, 0.0]);
        assert!(!slow.velocity_ok() && slow.drift_ok());
        let drifting = Tracking::new([0.1, -0.006], [0.1, 0.0]);
        assert!(drifting.velocity_ok() && !drifting.drift_ok());
        // Sideways to the right: drift is positive to the left of the command, i.e. forward.
        let right = Tracking::new([0.004, -0.1], [0.0, -0.1]);
        assert!((right.drift_mps.unwrap() - 0.004).abs() < 1e-12);
        // A zero command: only the speed counts.
        let still = Tracking::new([0.003, 0.004], [0.0, 0.0]);
        assert_eq!((still.along_error_pct, still.drift_mps), (None, None));
        assert!(still.velocity_ok() && still.drift_ok());
        assert!(Tracking::new([0.04, 0.0], [0.0, 0.0]).recovered());
        assert!(!Tracking::new([0.04, 0.04], [0.0, 0.0]).recovered());
    }

    #[test]
    fn gait_phases_from_the_contact_flags() {
        // DS until 0.2, right foot up 0.2–0.5, DS 0.5–1.1, left up 1.1–1.7, DS 1.7–2.3,
        // right up 2.3–2.9, DS 2.9–3.5, left up 3.5–4.
        let c = |t: f64| {
            let p = [(0.2, 0.5, 1), (1.1, 1.7, 0), (2.3, 2.9, 1), (3.5, 4.1, 0)];
            let mut c = [true, true];
            for (a, b, foot) in p {
                if t >= a - 1e-9 && t < b - 1e-9 {
                    c[foot] = false;
                }
            }
            c
        };
        let l = log(4.0, |_| [0.2, 0.0], c, &[0.5, 1.7, 2.9]);
        let p = GaitPhases::find(&l, 2.0).unwrap();
        let near = |a: f64, b: f64| (a - b).abs() < 1e-9;
        assert!(near(p.double_support_start_s, 2.9), "{p:?}");
        assert!(near(p.double_support_end_s, 3.5), "{p:?}");
        assert!(near(p.liftoff_s, 2.3) && near(p.touchdown_s, 2.9), "{p:?}");
        assert!(near(p.double_support_push(0.1), 3.15));
        assert!(near(p.early_single_support_push(), 2.35));
        assert!(near(p.late_single_support_push(), 2.85));
        // A touchdown closer than the margin to the time asked is skipped.
        let p = GaitPhases::find(&l, 0.46).unwrap();
        assert!(
            near(p.touchdown_s, 1.7) && near(p.double_support_start_s, 0.5),
            "{p:?}"
        );
        assert!(
            near(p.liftoff_s, 1.1) && near(p.double_support_end_s, 1.1),
            "{p:?}"
        );
        // No touchdown late enough.
        assert_eq!(GaitPhases::find(&l, 2.86), None);
        assert_eq!(
            GaitPhases::find(&log(3.0, |_| [0.0; 2], |_| [true, true], &[]), 0.0),
            None
        );
    }
}

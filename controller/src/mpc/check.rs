//! What a state sample must satisfy before it reaches the model: [`StateFault`] (why one is
//! rejected) and [`StateLimits`] (the bounds, derived once from the robot file).
//!
//! The checks are coarse on purpose: they catch samples that no walking robot can produce (a
//! NaN, metres given in millimetres, feet in another frame, flags that are not flags), not
//! states the controller finds hard. A pushed robot keeps being answered; a broken sample is
//! answered with the last valid plan and counted. Allocation-free.

use shared_types::{Foot, RobotState, StateRejections};

use crate::config::RobotConfig;

/// Why a state sample was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StateFault {
    /// A field is NaN or infinite.
    NonFinite,
    /// A value outside [`StateLimits`].
    OutOfRange,
    /// The time went backwards.
    TimeBackwards,
    /// A contact flag is not 0 or 1, or the feet are crossed or too far apart on the ground.
    ContactInconsistent,
    /// No foot in contact.
    NoContact,
}

impl StateFault {
    /// What is wrong, in words.
    pub fn describe(self) -> &'static str {
        match self {
            StateFault::NonFinite => "a field is NaN or infinite",
            StateFault::OutOfRange => "a value is out of range for the robot",
            StateFault::TimeBackwards => "time went backwards",
            StateFault::ContactInconsistent => "contact flags inconsistent with the feet",
            StateFault::NoContact => "no foot in contact",
        }
    }

    /// Counts one of this kind in `r`.
    pub fn count(self, r: &mut StateRejections) {
        let n = match self {
            StateFault::NonFinite => &mut r.non_finite,
            StateFault::OutOfRange => &mut r.out_of_range,
            StateFault::TimeBackwards => &mut r.time_backwards,
            StateFault::ContactInconsistent => &mut r.contact_inconsistent,
            StateFault::NoContact => &mut r.no_contact,
        };
        *n += 1;
    }
}

/// Largest coordinate accepted (m): a world frame larger than this is a unit or frame error.
const MAX_COORD_M: f64 = 1e5;
/// Largest CoM speed accepted per axis (m/s): a pushed robot moves well under it.
const MAX_COM_SPEED_MPS: f64 = 10.0;

/// The bounds of the state check (`check`), from the robot file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateLimits {
    /// The model's CoM height; a state's must lie within half of it.
    com_height: f64,
    /// Largest horizontal CoM offset from the centre of the feet in contact, per axis (m).
    reach: [f64; 2],
    /// Largest distance between the feet on the ground, per axis (m).
    span: [f64; 2],
    /// How far the left foot may lie right of the right foot (m).
    cross: f64,
}

impl StateLimits {
    /// The bounds for `robot`: reach and span are twice the step limits plus a sole, so that
    /// any state the model or a pushed robot produces passes.
    pub fn new(robot: &RobotConfig) -> Self {
        let l = &robot.limits;
        let f = &robot.foot;
        let span = [
            2.0 * l.max_step_length_m + f.length_m,
            2.0 * l.max_step_width_m + f.width_m,
        ];
        StateLimits {
            com_height: robot.com_height_m,
            reach: [span[0] + robot.com_height_m, span[1] + robot.com_height_m],
            span,
            cross: f.width_m,
        }
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Checks `s` against `limits`; `last_t` is the time of the last accepted state of the session.
pub fn check(s: &RobotState, limits: &StateLimits, last_t: Option<f64>) -> Result<(), StateFault> {
    let [l, r] = [s.feet[Foot::Left as usize], s.feet[Foot::Right as usize]];
    if !(finite(&s.com_pos)
        && finite(&s.com_vel)
        && finite(&s.cop)
        && finite(&s.vel_ref)
        && finite(&l.pos)
        && finite(&r.pos)
        && s.t.is_finite()
        && s.com_height.is_finite())
    {
        return Err(StateFault::NonFinite);
    }
    if last_t.is_some_and(|t| s.t < t) {
        return Err(StateFault::TimeBackwards);
    }
    if l.in_contact > 1 || r.in_contact > 1 {
        return Err(StateFault::ContactInconsistent);
    }
    let (lc, rc) = (l.in_contact == 1, r.in_contact == 1);
    if !lc && !rc {
        return Err(StateFault::NoContact);
    }
    let coords = [s.com_pos, s.cop, l.pos, r.pos];
    if coords.iter().flatten().any(|x| x.abs() > MAX_COORD_M)
        || s.com_vel.iter().any(|v| v.abs() > MAX_COM_SPEED_MPS)
        || (s.com_height - limits.com_height).abs() > 0.5 * limits.com_height
    {
        return Err(StateFault::OutOfRange);
    }
    let centre = match (lc, rc) {
        (true, true) => [0.5 * (l.pos[0] + r.pos[0]), 0.5 * (l.pos[1] + r.pos[1])],
        (true, false) => l.pos,
        _ => r.pos,
    };
    if (0..2).any(|i| (s.com_pos[i] - centre[i]).abs() > limits.reach[i]) {
        return Err(StateFault::OutOfRange);
    }
    if l.pos[1] < r.pos[1] - limits.cross
        || (lc && rc && (0..2).any(|i| (l.pos[i] - r.pos[i]).abs() > limits.span[i]))
    {
        return Err(StateFault::ContactInconsistent);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::FootState;

    fn limits() -> StateLimits {
        StateLimits {
            com_height: 0.5,
            reach: [0.8, 0.6],
            span: [0.5, 0.4],
            cross: 0.05,
        }
    }

    fn good() -> RobotState {
        RobotState {
            session: 1,
            t: 1.0,
            com_height: 0.5,
            feet: [
                FootState::planted([0.0, 0.07]),
                FootState::planted([0.0, -0.07]),
            ],
            ..RobotState::default()
        }
    }

    #[test]
    fn each_kind_is_told_apart() {
        let lim = limits();
        assert_eq!(check(&good(), &lim, Some(0.9)), Ok(()));
        let with = |f: fn(&mut RobotState)| {
            let mut s = good();
            f(&mut s);
            check(&s, &lim, Some(0.9))
        };
        use StateFault::*;
        assert_eq!(with(|s| s.com_vel[1] = f64::NAN), Err(NonFinite));
        assert_eq!(with(|s| s.com_height = f64::INFINITY), Err(NonFinite));
        assert_eq!(with(|s| s.t = 0.5), Err(TimeBackwards));
        assert_eq!(with(|s| s.feet[0].in_contact = 7), Err(ContactInconsistent));
        assert_eq!(
            with(|s| s.feet.iter_mut().for_each(|f| f.in_contact = 0)),
            Err(NoContact)
        );
        assert_eq!(with(|s| s.com_pos[0] = 2e5), Err(OutOfRange));
        assert_eq!(with(|s| s.com_vel[0] = -20.0), Err(OutOfRange));
        assert_eq!(with(|s| s.com_height = 0.1), Err(OutOfRange));
        // The CoM a metre away from the feet: millimetres read as metres, another frame.
        assert_eq!(with(|s| s.com_pos[0] = 1.0), Err(OutOfRange));
        // The left foot right of the right one by more than a sole width.
        assert_eq!(
            with(|s| s.feet[0].pos = [0.0, -0.2]),
            Err(ContactInconsistent)
        );
        // Both on the ground 0.6 m apart along x.
        assert_eq!(
            with(|s| s.feet[0].pos = [0.6, 0.07]),
            Err(ContactInconsistent)
        );
        // The same feet with one of them swinging are fine (its position is where it lifted).
        assert_eq!(
            with(|s| {
                s.feet[0].pos = [0.45, 0.07];
                s.feet[0].in_contact = 0;
            }),
            Ok(())
        );
        let mut r = StateRejections::default();
        for k in [
            NonFinite,
            OutOfRange,
            TimeBackwards,
            ContactInconsistent,
            NoContact,
        ] {
            k.count(&mut r);
            assert!(!k.describe().is_empty());
        }
        assert_eq!(r.rejected(), 5);
    }
}

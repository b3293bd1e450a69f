//! Which robot side the controller serves: [`Sessions`], the session state machine.
//!
//! Every [`RobotState`] carries the session number its robot side drew at start-up. The first
//! state of a session starts it (the caller resets the MPC: contact history, warm start, last
//! valid plan, clock check); its later states continue it. A state of another session is
//! refused while the live one is live, and starts a new session once the live one is over:
//! - its robot side closed its state publisher, or its node died (iceoryx2's dead-node
//!   detection, run by the caller while the session's states are missing), or
//! - its states stopped for longer than `runtime.session_timeout_ms`.
//!
//! A session that timed out but whose states come back is resumed (the same robot side, late):
//! only a different session number starts afresh. Sequence numbers are checked per session:
//! a repeated or older number is refused, skipped numbers are counted. Allocation-free.

use std::time::{Duration, Instant};

use shared_types::RobotState;

/// Why a session ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EndReason {
    /// No state for longer than the session timeout.
    TimedOut,
    /// Its robot side is gone: no state publisher left, or a dead node was cleaned up.
    PeerGone,
}

impl EndReason {
    /// In words, for the log.
    pub fn describe(self) -> &'static str {
        match self {
            EndReason::TimedOut => "its states stopped for longer than the session timeout",
            EndReason::PeerGone => "its robot side is gone (port closed or node dead)",
        }
    }
}

/// What to do with a state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Admission {
    /// The live session's next state (`seq_gap` numbers were skipped since its last one).
    Continue {
        /// Sequence numbers skipped by the robot side.
        seq_gap: u64,
    },
    /// The first state of a new session: reset, then answer it.
    Start {
        /// The session it replaces, if there was one.
        previous: Option<u64>,
        /// That session was not over yet (its states had stopped for longer than the timeout,
        /// unnoticed until now): it ends with this state.
        ends_previous: bool,
    },
    /// A state of another session while `live` is live: answer with a refusal.
    Refuse {
        /// The session being served.
        live: u64,
    },
    /// The live session's state with a sequence number not above its last one.
    SeqNotIncreasing,
    /// Session 0.
    NoSession,
}

#[derive(Clone, Copy, Debug)]
struct Live {
    id: u64,
    /// The iceoryx2 id of the state publisher its states come from.
    publisher: u128,
    last_seq: u64,
    last_seen: Instant,
    ended: Option<EndReason>,
    /// Whether the dead-node check ran since the last state.
    probed: bool,
    /// When the dead-node check last ran for another session's state, and for which session.
    probed_for_other: Option<(Instant, u64)>,
}

/// The session state machine (see the module documentation).
#[derive(Clone, Copy, Debug)]
pub struct Sessions {
    live: Option<Live>,
    timeout: Duration,
}

impl Sessions {
    /// No session yet; sessions end after `timeout` without a state.
    pub fn new(timeout: Duration) -> Self {
        Sessions {
            live: None,
            timeout,
        }
    }

    /// The session being served (also after it ended, until another starts), 0 before the first.
    pub fn current(&self) -> u64 {
        self.live.map_or(0, |l| l.id)
    }

    /// Whether a session is live (started and not over).
    pub fn is_live(&self) -> bool {
        self.live.is_some_and(|l| l.ended.is_none())
    }

    /// The state publisher of the session being served (its iceoryx2 id), if one is live.
    pub fn live_publisher(&self) -> Option<u128> {
        self.live.filter(|l| l.ended.is_none()).map(|l| l.publisher)
    }

    /// Decides what to do with `s`, sent by the publisher `publisher` and received at `now`, and
    /// records it. `skipped` older samples were drained before it (their numbers are not a gap).
    pub fn admit(
        &mut self,
        s: &RobotState,
        publisher: u128,
        skipped: u64,
        now: Instant,
    ) -> Admission {
        if s.session == 0 {
            return Admission::NoSession;
        }
        match &mut self.live {
            Some(l) if l.id == s.session => {
                l.last_seen = now;
                l.publisher = publisher;
                l.probed = false;
                l.ended = None;
                if s.seq <= l.last_seq {
                    return Admission::SeqNotIncreasing;
                }
                let seq_gap = (s.seq - l.last_seq - 1).saturating_sub(skipped);
                l.last_seq = s.seq;
                Admission::Continue { seq_gap }
            }
            Some(l) if l.ended.is_none() && now.duration_since(l.last_seen) <= self.timeout => {
                Admission::Refuse { live: l.id }
            }
            other => {
                let previous = other.map(|l| l.id);
                let ends_previous = other.is_some_and(|l| l.ended.is_none());
                self.live = Some(Live {
                    id: s.session,
                    publisher,
                    last_seq: s.seq,
                    last_seen: now,
                    ended: None,
                    probed: false,
                    probed_for_other: None,
                });
                Admission::Start {
                    previous,
                    ends_previous,
                }
            }
        }
    }

    /// How long the caller may wait for a state before [`Sessions::poll`] is due: `wait`, or less
    /// when the live session times out sooner.
    pub fn wait_bound(&self, wait: Duration, now: Instant) -> Duration {
        match self.live {
            Some(l) if l.ended.is_none() => {
                let due = (l.last_seen + self.timeout).saturating_duration_since(now);
                wait.min(due.max(Duration::from_millis(1)))
            }
            _ => wait,
        }
    }

    /// Whether the live session's states are missing for half the timeout and the dead-node
    /// check has not run since its last state: the caller should run it and report with
    /// [`Sessions::peer_gone`].
    pub fn probe_due(&self, now: Instant) -> bool {
        self.live.is_some_and(|l| {
            l.ended.is_none() && !l.probed && now.duration_since(l.last_seen) >= self.timeout / 2
        })
    }

    /// Whether a state of session `other`, arriving at `now` while one is live, should run the
    /// dead-node check first (for each new session, then at most every half timeout for the
    /// same one): a robot side restarted right after a crash is then served at once instead of
    /// after the timeout.
    pub fn probe_for_other_due(&mut self, other: u64, now: Instant) -> bool {
        let half = self.timeout / 2;
        match self.live.as_mut() {
            Some(l)
                if l.ended.is_none()
                    && l.probed_for_other
                        .is_none_or(|(at, id)| id != other || now.duration_since(at) >= half) =>
            {
                l.probed_for_other = Some((now, other));
                true
            }
            _ => false,
        }
    }

    /// The dead-node check ran; `gone` = the live session's robot side is gone. Returns the
    /// session that ended, if it did.
    pub fn peer_gone(&mut self, gone: bool) -> Option<u64> {
        let l = self.live.as_mut()?;
        l.probed = true;
        if gone && l.ended.is_none() {
            l.ended = Some(EndReason::PeerGone);
            return Some(l.id);
        }
        None
    }

    /// Ends the live session if its states stopped for longer than the timeout; returns it.
    pub fn poll(&mut self, now: Instant) -> Option<u64> {
        let l = self.live.as_mut()?;
        if l.ended.is_none() && now.duration_since(l.last_seen) > self.timeout {
            l.ended = Some(EndReason::TimedOut);
            return Some(l.id);
        }
        None
    }

    /// Why the current session ended, if it did.
    pub fn end_reason(&self) -> Option<EndReason> {
        self.live.and_then(|l| l.ended)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(session: u64, seq: u64) -> RobotState {
        RobotState {
            session,
            seq,
            ..RobotState::default()
        }
    }

    #[test]
    fn a_session_starts_continues_refuses_others_and_ends() {
        let t0 = Instant::now();
        let ms = |n: u64| t0 + Duration::from_millis(n);
        let mut s = Sessions::new(Duration::from_millis(200));
        assert_eq!(s.admit(&state(0, 0), 1, 0, t0), Admission::NoSession);
        assert_eq!(
            s.admit(&state(7, 0), 7, 0, t0),
            Admission::Start {
                previous: None,
                ends_previous: false
            }
        );
        assert_eq!(
            s.admit(&state(7, 1), 7, 0, ms(100)),
            Admission::Continue { seq_gap: 0 }
        );
        // Two drained, one skipped by the robot side.
        assert_eq!(
            s.admit(&state(7, 5), 7, 2, ms(150)),
            Admission::Continue { seq_gap: 1 }
        );
        assert_eq!(
            s.admit(&state(7, 5), 7, 0, ms(160)),
            Admission::SeqNotIncreasing
        );
        assert_eq!(
            s.admit(&state(7, 3), 7, 0, ms(170)),
            Admission::SeqNotIncreasing
        );
        // Another robot side while session 7 is live.
        assert_eq!(
            s.admit(&state(9, 0), 9, 0, ms(250)),
            Admission::Refuse { live: 7 }
        );
        assert_eq!(s.current(), 7);
        // The wait is bounded by the timeout; the probe comes at half of it.
        assert_eq!(
            s.wait_bound(Duration::from_millis(100), ms(300)),
            Duration::from_millis(70)
        );
        assert!(!s.probe_due(ms(200)));
        assert!(s.probe_due(ms(270)));
        assert_eq!(s.peer_gone(false), None);
        assert!(!s.probe_due(ms(280)));
        assert_eq!(s.poll(ms(300)), None);
        assert_eq!(s.poll(ms(371)), Some(7));
        assert_eq!(s.end_reason(), Some(EndReason::TimedOut));
        assert!(!s.is_live());
        // Over: the other robot side is served now.
        assert_eq!(
            s.admit(&state(9, 4), 9, 0, ms(400)),
            Admission::Start {
                previous: Some(7),
                ends_previous: false
            }
        );
        assert_eq!(s.current(), 9);
        assert_eq!(s.live_publisher(), Some(9));
        // Another session's state runs the dead-node check at most every half timeout.
        assert!(s.probe_for_other_due(5, ms(410)));
        assert!(!s.probe_for_other_due(5, ms(450)));
        assert!(s.probe_for_other_due(6, ms(460)), "another new session");
        assert!(s.probe_for_other_due(6, ms(560)));
        // A dead peer ends it at once.
        assert_eq!(s.peer_gone(true), Some(9));
        assert_eq!(s.live_publisher(), None);
        assert_eq!(s.end_reason(), Some(EndReason::PeerGone));
        // A timed-out session whose states come back is resumed.
        let mut s = Sessions::new(Duration::from_millis(200));
        s.admit(&state(3, 0), 3, 0, t0);
        assert_eq!(s.poll(ms(500)), Some(3));
        assert_eq!(
            s.admit(&state(3, 1), 3, 0, ms(600)),
            Admission::Continue { seq_gap: 0 }
        );
        assert!(s.is_live());
        // A session whose states stopped is replaced by another without a poll in between.
        assert_eq!(
            s.admit(&state(4, 0), 4, 0, ms(900)),
            Admission::Start {
                previous: Some(3),
                ends_previous: true
            }
        );
    }
}

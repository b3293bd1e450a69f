//! The plan executor: turns a [`Plan`] into a CoP command, contact events and swing targets.
//!
//! This module owns the interpretation of a plan in time. A plan is executed time-indexed from its
//! `t_start`, so a late plan or a fallback plan is still well-defined:
//! - at time `t` inside interval `j` (`t_start + (j−1)·T ≤ t < t_start + j·T`, `1 ≤ j < len`), the
//!   planned CoM state is integrated from sample `j−1` with sample `j`'s constant jerk, and the
//!   planned CoP is `p_plan = h − (z_c/g)·ḧ`; for a plan whose input is the CoP
//!   ([`PlanInput::Cop`]), `p_plan` is sample `j`'s CoP and the state follows the pendulum
//!   `ḧ = ω²(h − p_plan)` from sample `j−1`;
//! - the commanded CoP adds a DCM tracking feedback that stands for the robot's low-level balance
//!   controller: `p_cmd = p_plan + (1 + k/ω)(ξ − ξ_plan)`, `ξ = h + ḣ/ω`, `ω = sqrt(g/z_c)`, which
//!   makes the DCM error decay as `e^{−kt}` while the CoP is not saturated. `k` is the scenario's
//!   `[simulator] dcm_gain`; `k = 0` turns the feedback off (`p_cmd = p_plan`; the formula itself
//!   at `k = 0` would only hold the DCM error constant);
//! - contact events happen at sample instants `j ≥ 1` and take sample `j`'s contact flags (sample 0
//!   is the state the plan starts from);
//! - past the last sample (and before the first plan) the last sample's contacts are kept and
//!   the robot stands on its own, as a robot's low-level balance does when its planner is silent
//!   (a controller that exited, crashed or stalls): the CoP steers the DCM to the centre of the
//!   support `c`, `p_cmd = ξ + (k_s/ω)(ξ − c)`, so that `ξ − c` decays as `e^{−k_s t}`
//!   ([`STAND_GAIN_PER_S`]; the simulator keeps the CoP inside the support). A CoP held at `c`
//!   would let a CoM left off the centre run away;
//! - a swinging foot heads for its landing position in the plan: its first entry in
//!   `plan.footsteps()`, else its position in the plan's last sample.

use controller::config::RobotConfig;
use shared_types::{Foot, Plan, PlanInput, PlanSample};

/// `k_s` of the stand past a plan's end (1/s): the DCM reaches the centre of the support with
/// the time constant `1/k_s`, slower than the pendulum's own `1/ω`, so that the CoP seldom
/// saturates at the support's edge.
pub const STAND_GAIN_PER_S: f64 = 2.0;

/// Tolerance when deciding which interval an instant falls in, in units of the plan period.
const T_EPS: f64 = 1e-9;

/// The planned CoM state and CoP at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlannedState {
    /// CoM position (m).
    pub pos: [f64; 2],
    /// CoM velocity (m/s).
    pub vel: [f64; 2],
    /// CoM acceleration (m/s²).
    pub acc: [f64; 2],
    /// CoP implied by the motion, `h − (z_c/g)·ḧ` (m).
    pub cop: [f64; 2],
}

/// Executes plans for one robot (see the module documentation).
#[derive(Clone, Copy, Debug)]
pub struct Executor {
    z_c: f64,
    g: f64,
    omega: f64,
    dcm_gain: f64,
}

impl Executor {
    /// An executor for `robot` with DCM feedback gain `dcm_gain` (1/s) (0 = no feedback).
    pub fn new(robot: &RobotConfig, dcm_gain: f64) -> Executor {
        Executor {
            z_c: robot.com_height_m,
            g: robot.gravity_mps2,
            omega: robot.omega(),
            dcm_gain,
        }
    }

    /// The interval `j` (1 ≤ j < len) that `t` falls in and the time `τ` since sample `j−1`, or
    /// `None` when `t` is at or past the last sample. Before `t_start`, interval 1 at `τ = 0`.
    pub fn interval(plan: &Plan, t: f64) -> Option<(usize, f64)> {
        let len = plan.len as usize;
        if len < 2 {
            return None;
        }
        let r = (t - plan.t_start) / plan.period;
        if r < 0.0 {
            return Some((1, 0.0));
        }
        let k = (r + T_EPS).floor() as usize;
        if k >= len - 1 {
            return None;
        }
        let tau = (t - plan.t_start - k as f64 * plan.period).max(0.0);
        Some((k + 1, tau))
    }

    /// The planned state `τ` after sample `j−1`, integrated with sample `j`'s jerk, or with the
    /// pendulum under sample `j`'s CoP ([`PlanInput::Cop`]).
    pub fn planned_in_interval(&self, plan: &Plan, j: usize, tau: f64) -> PlannedState {
        let s0: &PlanSample = &plan.samples[j - 1];
        let u = plan.samples[j].jerk;
        let mut st = PlannedState {
            pos: [0.0; 2],
            vel: [0.0; 2],
            acc: [0.0; 2],
            cop: [0.0; 2],
        };
        if plan.input == PlanInput::Cop {
            let p = plan.samples[j].cop;
            let (c, s) = ((self.omega * tau).cosh(), (self.omega * tau).sinh());
            for (i, &p) in p.iter().enumerate() {
                let (h, v) = (s0.com_pos[i], s0.com_vel[i]);
                st.pos[i] = p + (h - p) * c + v / self.omega * s;
                st.vel[i] = (h - p) * self.omega * s + v * c;
                st.acc[i] = self.omega * self.omega * (st.pos[i] - p);
                st.cop[i] = p;
            }
            return st;
        }
        for (i, &ui) in u.iter().enumerate() {
            let (h, v, a) = (s0.com_pos[i], s0.com_vel[i], s0.com_acc[i]);
            st.pos[i] = h + tau * (v + tau * (a / 2.0 + tau * ui / 6.0));
            st.vel[i] = v + tau * (a + tau * ui / 2.0);
            st.acc[i] = a + tau * ui;
            st.cop[i] = st.pos[i] - self.z_c / self.g * st.acc[i];
        }
        st
    }

    /// The planned state at time `t`, `None` at or past the last sample.
    pub fn planned_at(&self, plan: &Plan, t: f64) -> Option<PlannedState> {
        Self::interval(plan, t).map(|(j, tau)| self.planned_in_interval(plan, j, tau))
    }

    /// The CoP to command at time `t` given the measured CoM and the centre of the actual
    /// support (used past the end of the plan).
    pub fn command(
        &self,
        plan: &Plan,
        t: f64,
        com_pos: [f64; 2],
        com_vel: [f64; 2],
        support_centre: [f64; 2],
    ) -> [f64; 2] {
        self.command_from(self.planned_at(plan, t), com_pos, com_vel, support_centre)
    }

    /// [`Executor::command`] from the planned state at that instant (`None`: past the plan's end,
    /// the stand, which steers the DCM to the support centre).
    pub fn command_from(
        &self,
        planned: Option<PlannedState>,
        com_pos: [f64; 2],
        com_vel: [f64; 2],
        support_centre: [f64; 2],
    ) -> [f64; 2] {
        let Some(ps) = planned else {
            let k = STAND_GAIN_PER_S / self.omega;
            return [0, 1].map(|i| {
                let xi = com_pos[i] + com_vel[i] / self.omega;
                xi + k * (xi - support_centre[i])
            });
        };
        if self.dcm_gain == 0.0 {
            return ps.cop;
        }
        let gain = 1.0 + self.dcm_gain / self.omega;
        let mut p = ps.cop;
        for i in 0..2 {
            let xi = com_pos[i] + com_vel[i] / self.omega;
            let xi_plan = ps.pos[i] + ps.vel[i] / self.omega;
            p[i] += gain * (xi - xi_plan);
        }
        p
    }

    /// The contact flags `[left, right]` of the event at `t`, if `t` is a sample instant `j ≥ 1` of
    /// the plan (to half a simulation step).
    pub fn contact_event(plan: &Plan, t: f64) -> Option<[bool; 2]> {
        let r = (t - plan.t_start) / plan.period;
        let j = r.round();
        if j < 1.0 || j >= plan.len as f64 {
            return None;
        }
        if ((r - j) * plan.period).abs() >= 0.5 * crate::simulator::DT_S {
            return None;
        }
        let s = &plan.samples[j as usize];
        Some([s.feet[0].in_contact != 0, s.feet[1].in_contact != 0])
    }

    /// Where each foot should land according to the plan (indexed by [`Foot`]).
    pub fn swing_target(plan: &Plan, foot: Foot) -> [f64; 2] {
        if let Some(fs) = plan.footsteps().iter().find(|f| f.foot == foot) {
            return fs.pos;
        }
        match plan.samples().last() {
            Some(s) => s.feet[foot as usize].pos,
            None => [f64::NAN; 2],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::{FootState, Footstep, PlanStatus};

    /// A plan built by hand from given jerks, its samples integrated independently (as global
    /// polynomials summed over the elapsed intervals).
    fn jerk_plan(jerks: &[[f64; 2]], t_start: f64, period: f64, x0: [[f64; 2]; 3]) -> Plan {
        let mut plan = Plan {
            t_start,
            period,
            com_height: 0.53,
            len: jerks.len() as u32 + 1,
            status: PlanStatus::Optimal,
            ..Plan::default()
        };
        let state = |t: f64| -> [[f64; 2]; 3] {
            // h(t) = x0 + v0 t + a0 t²/2 + Σ_k u_k ((t − t_{k−1})₊³ − (t − t_k)₊³)/6 ...
            let mut out = [[0.0; 2]; 3];
            for i in 0..2 {
                let (h0, v0, a0) = (x0[0][i], x0[1][i], x0[2][i]);
                let mut h = h0 + v0 * t + a0 * t * t / 2.0;
                let mut v = v0 + a0 * t;
                let mut a = a0;
                for (k, u) in jerks.iter().enumerate() {
                    let on = |s: f64| (t - s).max(0.0);
                    let (s0, s1) = (k as f64 * period, (k + 1) as f64 * period);
                    h += u[i] * (on(s0).powi(3) - on(s1).powi(3)) / 6.0;
                    v += u[i] * (on(s0).powi(2) - on(s1).powi(2)) / 2.0;
                    a += u[i] * (on(s0) - on(s1));
                }
                out[0][i] = h;
                out[1][i] = v;
                out[2][i] = a;
            }
            out
        };
        for j in 0..plan.len as usize {
            let s = state(j as f64 * period);
            plan.samples[j] = PlanSample {
                com_pos: s[0],
                com_vel: s[1],
                com_acc: s[2],
                jerk: if j == 0 { [0.0; 2] } else { jerks[j - 1] },
                cop: [
                    s[0][0] - 0.53 / 9.81 * s[2][0],
                    s[0][1] - 0.53 / 9.81 * s[2][1],
                ],
                ..PlanSample::default()
            };
        }
        plan
    }

    fn exec() -> Executor {
        Executor::new(&crate::test_support::robot(), 2.0)
    }

    fn assert_close(a: [f64; 2], b: [f64; 2], what: &str) {
        for i in 0..2 {
            assert!((a[i] - b[i]).abs() < 1e-9, "{what}: {a:?} vs {b:?}");
        }
    }

    #[test]
    fn integrated_plan_matches_its_samples() {
        let jerks = [
            [1.5, -0.7],
            [-3.0, 2.0],
            [0.4, 0.0],
            [10.0, -12.0],
            [-6.0, 5.5],
        ];
        let x0 = [[0.02, -0.01], [0.1, 0.05], [-0.3, 0.2]];
        let plan = jerk_plan(&jerks, 2.5, 0.1, x0);
        let e = exec();
        for j in 1..plan.len as usize {
            let end = e.planned_in_interval(&plan, j, plan.period);
            let s = &plan.samples[j];
            assert_close(end.pos, s.com_pos, "pos");
            assert_close(end.vel, s.com_vel, "vel");
            assert_close(end.acc, s.com_acc, "acc");
            assert_close(end.cop, s.cop, "cop");
            // And by absolute time, at the sample instant (start of the next interval).
            if j + 1 < plan.len as usize {
                let at = e.planned_at(&plan, 2.5 + j as f64 * 0.1).unwrap();
                assert_close(at.pos, s.com_pos, "pos at sample instant");
            }
        }
        // Mid-interval against a finer hand-made plan (the same jerks, half the period).
        let fine_jerks: Vec<[f64; 2]> = jerks.iter().flat_map(|u| [*u, *u]).collect();
        let fine = jerk_plan(&fine_jerks, 2.5, 0.05, x0);
        for j in 1..fine.len as usize {
            let (k, tau) = (
                j.div_ceil(2),
                j as f64 * 0.05 - (j.div_ceil(2) - 1) as f64 * 0.1,
            );
            let st = e.planned_in_interval(&plan, k, tau);
            assert_close(st.pos, fine.samples[j].com_pos, "mid pos");
            assert_close(st.vel, fine.samples[j].com_vel, "mid vel");
            assert_close(st.acc, fine.samples[j].com_acc, "mid acc");
            if j % 2 == 1 {
                let at = e.planned_at(&plan, 2.5 + j as f64 * 0.05).unwrap();
                assert_close(at.pos, fine.samples[j].com_pos, "mid pos by time");
            }
        }
        // Past the end: no planned state.
        assert!(e.planned_at(&plan, 3.0).is_none());
        assert!(e.planned_at(&plan, 2.99).is_some());
    }

    /// A plan whose input is the CoP: within each interval the CoP is the sample's and the CoM
    /// follows the pendulum from the previous sample; the state at the interval's end, checked
    /// against a plan of twice as many samples integrated by the same closed form (an error in
    /// the hyperbolic terms would not cancel between the two), and against the pendulum's
    /// equation `ḧ = ω²(h − p)`.
    #[test]
    fn cop_plan_follows_the_pendulum() {
        let e = exec();
        let w = crate::test_support::robot().omega();
        let cops = [[0.03, -0.02], [0.05, 0.01], [-0.01, 0.02]];
        let build = |period: f64, per: usize| {
            let mut plan = Plan {
                t_start: 1.0,
                period,
                com_height: 0.53,
                input: PlanInput::Cop,
                len: (cops.len() * per) as u32 + 1,
                status: PlanStatus::Optimal,
                ..Plan::default()
            };
            let (mut h, mut v) = ([0.01, 0.0], [0.1, -0.05]);
            plan.samples[0].com_pos = h;
            plan.samples[0].com_vel = v;
            for j in 1..plan.len as usize {
                let p = cops[(j - 1) / per];
                let (c, s) = ((w * period).cosh(), (w * period).sinh());
                for i in 0..2 {
                    let h1 = p[i] + (h[i] - p[i]) * c + v[i] / w * s;
                    v[i] = (h[i] - p[i]) * w * s + v[i] * c;
                    h[i] = h1;
                }
                plan.samples[j].com_pos = h;
                plan.samples[j].com_vel = v;
                plan.samples[j].cop = p;
            }
            plan
        };
        let (plan, fine) = (build(0.1, 1), build(0.05, 2));
        for j in 1..fine.len as usize {
            let k = j.div_ceil(2);
            let st = e.planned_in_interval(&plan, k, j as f64 * 0.05 - (k - 1) as f64 * 0.1);
            assert_close(st.pos, fine.samples[j].com_pos, "pos");
            assert_close(st.vel, fine.samples[j].com_vel, "vel");
            assert_close(st.cop, cops[(j - 1) / 2], "cop");
            for i in 0..2 {
                assert!((st.acc[i] - w * w * (st.pos[i] - st.cop[i])).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn dcm_feedback_and_stand_past_the_end() {
        let plan = jerk_plan(&[[0.0; 2]; 3], 1.0, 0.1, [[0.0; 2]; 3]);
        let e = exec();
        let w = crate::test_support::robot().omega();
        // CoM 1 cm ahead of the plan at rest: ξ − ξ_plan = 0.01.
        let p = e.command(&plan, 1.05, [0.01, 0.0], [0.0, 0.0], [0.5, 0.5]);
        assert!((p[0] - (1.0 + 2.0 / w) * 0.01).abs() < 1e-12 && p[1] == 0.0);
        let p0 = Executor::new(&crate::test_support::robot(), 0.0).command(
            &plan,
            1.05,
            [0.01, 0.0],
            [0.0, 0.0],
            [0.5, 0.5],
        );
        assert_eq!(p0, [0.0, 0.0]);
        // Past the end: the CoP steers the DCM to the support centre c, p = ξ + (k_s/ω)(ξ − c),
        // so ξ̇ = ω(ξ − p) = −k_s(ξ − c).
        let (com, vel, c) = ([0.01, 0.0], [0.02, -0.01], [0.5, 0.5]);
        let p = e.command(&plan, 1.3, com, vel, c);
        for i in 0..2 {
            let xi = com[i] + vel[i] / w;
            assert!((p[i] - (xi + STAND_GAIN_PER_S / w * (xi - c[i]))).abs() < 1e-12);
            assert!((w * (xi - p[i]) + STAND_GAIN_PER_S * (xi - c[i])).abs() < 1e-12);
        }
        // At rest over the centre: the CoP stays there.
        assert_eq!(e.command(&plan, 1.3, c, [0.0; 2], c), c);
    }

    #[test]
    fn contact_events_and_targets() {
        let mut plan = jerk_plan(&[[0.0; 2]; 4], 0.2, 0.1, [[0.0; 2]; 3]);
        for (j, s) in plan.samples.iter_mut().enumerate().take(5) {
            s.feet = [
                FootState {
                    pos: [0.0, 0.08],
                    in_contact: (j != 2) as u8,
                },
                FootState {
                    pos: [0.0, -0.08],
                    in_contact: 1,
                },
            ];
        }
        assert_eq!(Executor::contact_event(&plan, 0.2), None);
        assert_eq!(Executor::contact_event(&plan, 0.25), None);
        assert_eq!(Executor::contact_event(&plan, 0.3), Some([true, true]));
        assert_eq!(Executor::contact_event(&plan, 0.4), Some([false, true]));
        assert_eq!(Executor::contact_event(&plan, 0.6), Some([true, true]));
        assert_eq!(Executor::contact_event(&plan, 0.7), None);
        assert_eq!(Executor::swing_target(&plan, Foot::Left), [0.0, 0.08]);
        plan.footsteps[0] = Footstep {
            t: 0.5,
            foot: Foot::Left,
            pos: [0.1, 0.09],
        };
        plan.footstep_count = 1;
        assert_eq!(Executor::swing_target(&plan, Foot::Left), [0.1, 0.09]);
        assert_eq!(Executor::swing_target(&plan, Foot::Right), [0.0, -0.08]);
    }
}

//! The simulated robot: a cart-table (linear inverted pendulum) with two real, rectangular feet.
//!
//! This module owns the robot's physical state and nothing about plans:
//! - the horizontal CoM position and velocity at the constant height `z_c` of the robot file;
//! - the two feet: axis-aligned sole rectangles (`robot.foot`), given by their centres, each with a
//!   contact flag; a foot that is not in contact is swinging towards a target;
//! - time, counted in integer steps of [`DT_S`] = 1 ms, so that it never drifts.
//!
//! # Dynamics
//! `ḧ = (g/z_c)(h − p) + F/m` per horizontal axis, with `p` the applied centre of pressure and `F`
//! the external push on the CoM. For `p` and `F` constant over a step this is integrated exactly:
//! with `ω = sqrt(g/z_c)` and `q = p − F/(m ω²)`,
//! `h(τ) = q + (h₀ − q) cosh ωτ + (ḣ₀/ω) sinh ωτ`.
//!
//! The applied CoP is the commanded one **projected onto the actual support polygon**, the convex
//! hull of the corners of the soles in contact (4 or 8 points), so an infeasible command cannot be
//! carried out: the robot drifts, and eventually falls. The measured CoP reported in the state is
//! the applied one.
//!
//! # Contacts
//! The executor sets the contact flags at plan sample instants ([`Simulator::set_contacts`]).
//! Touchdowns are processed before lift-offs, so a simultaneous swap passes through an instant of
//! double support. A lift-off is only allowed while the other foot is in contact; otherwise it is
//! ignored and counted ([`Simulator::refused_liftoffs`]). A swinging foot moves from where it lifted
//! off toward its target ([`Simulator::set_swing_target`]) at most `limits.max_swing_velocity_mps`
//! along each axis. At touchdown it lands where it is, clamped to what the legs can reach from the
//! stance foot (`|Δx| ≤ max_step_length_m`, `|Δy| ≤ max_step_width_m`, `|Δx| + |Δy| ≤
//! max_leg_span_m`). Every touchdown is recorded, however small the step (micro-steps are not hidden).
//!
//! # Falls
//! The robot has fallen when the horizontal distance from the CoM to the support polygon exceeds
//! the fall distance (scenario `[simulator] fall_distance_m`, default 0.15 m: a CoM tilt of about
//! 16° on the 0.53 m iCub pendulum, beyond any recovery by the ankles), or when no foot is in
//! contact. The first such instant is [`Simulator::fall_time`]; the runner stops there.

use controller::config::{LimitsConfig, RobotConfig};
use shared_types::{Foot, FootState, RobotState};

/// Simulation step (s).
pub const DT_S: f64 = 1e-3;
/// Simulation steps per second.
pub const STEPS_PER_SECOND: u64 = 1000;
/// Default fall distance: CoM farther than this from the support polygon means fallen (m).
pub const DEFAULT_FALL_DISTANCE_M: f64 = 0.15;

/// Where the robot starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InitialState {
    /// Horizontal CoM position (m).
    pub com_pos: [f64; 2],
    /// Horizontal CoM velocity (m/s).
    pub com_vel: [f64; 2],
    /// Centres of the left and right soles (indexed by [`Foot`]), both in contact (m).
    pub feet: [[f64; 2]; 2],
}

impl InitialState {
    /// Standing: feet at `(0, ±nominal_foot_width_m/2)`, CoM at rest above their midpoint.
    pub fn standing(robot: &RobotConfig) -> Self {
        let w = robot.nominal_foot_width_m / 2.0;
        InitialState {
            com_pos: [0.0, 0.0],
            com_vel: [0.0, 0.0],
            feet: [[0.0, w], [0.0, -w]],
        }
    }
}

/// A touchdown that happened in the simulation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Touchdown {
    /// Time of the touchdown (s).
    pub t: f64,
    /// The foot that landed.
    pub foot: Foot,
    /// Where its sole centre landed (m).
    pub pos: [f64; 2],
}

/// A convex polygon of at most 8 vertices, counter-clockwise (the support polygon).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Polygon {
    vertices: [[f64; 2]; 8],
    len: usize,
}

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

fn nearest_on_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    let d = [b[0] - a[0], b[1] - a[1]];
    let len2 = d[0] * d[0] + d[1] * d[1];
    if len2 == 0.0 {
        return a;
    }
    let s = (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / len2).clamp(0.0, 1.0);
    [a[0] + s * d[0], a[1] + s * d[1]]
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

impl Polygon {
    /// Convex hull of up to 8 points (monotone chain; collinear points are dropped).
    ///
    /// # Panics
    /// If `points` is empty or holds more than 8 points.
    pub fn hull(points: &[[f64; 2]]) -> Polygon {
        assert!(
            !points.is_empty() && points.len() <= 8,
            "hull of 1 to 8 points, got {}",
            points.len()
        );
        let mut sorted = [[0.0; 2]; 8];
        let n = points.len();
        sorted[..n].copy_from_slice(points);
        sorted[..n].sort_unstable_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
        // Lower hull then upper hull; each point is pushed at most twice.
        let mut chain = [[0.0; 2]; 17];
        let mut k = 0;
        for &p in &sorted[..n] {
            while k >= 2 && cross(chain[k - 2], chain[k - 1], p) <= 0.0 {
                k -= 1;
            }
            chain[k] = p;
            k += 1;
        }
        let lower = k + 1;
        for &p in sorted[..n.saturating_sub(1)].iter().rev() {
            while k >= lower && cross(chain[k - 2], chain[k - 1], p) <= 0.0 {
                k -= 1;
            }
            chain[k] = p;
            k += 1;
        }
        // The last point repeats the first (except for a single point).
        let len = if n == 1 { 1 } else { k - 1 };
        let mut vertices = [[0.0; 2]; 8];
        vertices[..len].copy_from_slice(&chain[..len]);
        Polygon { vertices, len }
    }

    /// The vertices, counter-clockwise.
    pub fn vertices(&self) -> &[[f64; 2]] {
        &self.vertices[..self.len]
    }

    /// Whether `p` lies inside or on the boundary (to 1e-12 m²).
    pub fn contains(&self, p: [f64; 2]) -> bool {
        let v = self.vertices();
        if v.len() < 3 {
            return v.iter().any(|&q| dist2(p, q) == 0.0);
        }
        (0..v.len()).all(|i| cross(v[i], v[(i + 1) % v.len()], p) >= -1e-12)
    }

    /// The point of the polygon nearest to `p` (`p` itself when inside).
    pub fn nearest(&self, p: [f64; 2]) -> [f64; 2] {
        if self.contains(p) {
            return p;
        }
        let v = self.vertices();
        let mut best = v[0];
        for i in 0..v.len() {
            let q = nearest_on_segment(p, v[i], v[(i + 1) % v.len()]);
            if dist2(p, q) < dist2(p, best) {
                best = q;
            }
        }
        best
    }

    /// Distance from `p` to the polygon (0 inside) (m).
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        dist2(p, self.nearest(p)).sqrt()
    }
}

/// Clamps the offset of a landing foot from the stance foot to the reach of the legs: the box
/// `|Δx| ≤ max_step_length_m`, `|Δy| ≤ max_step_width_m`, then the diamond `|Δx| + |Δy| ≤
/// max_leg_span_m` (Euclidean projection onto its face in the offset's quadrant), then the box again.
pub fn clamp_to_reach(delta: [f64; 2], limits: &LimitsConfig) -> [f64; 2] {
    let bx = limits.max_step_length_m;
    let by = limits.max_step_width_m;
    let mut ax = delta[0].abs().min(bx);
    let mut ay = delta[1].abs().min(by);
    let span = limits.max_leg_span_m;
    if ax + ay > span {
        let excess = (ax + ay - span) / 2.0;
        ax -= excess;
        ay -= excess;
        if ax < 0.0 {
            ay = span;
            ax = 0.0;
        } else if ay < 0.0 {
            ax = span;
            ay = 0.0;
        }
        ax = ax.min(bx);
        ay = ay.min(by);
    }
    [ax.copysign(delta[0]), ay.copysign(delta[1])]
}

#[derive(Clone, Copy, Debug)]
struct SimFoot {
    pos: [f64; 2],
    in_contact: bool,
    target: [f64; 2],
}

/// The robot (see the module documentation).
#[derive(Clone, Debug)]
pub struct Simulator {
    z_c: f64,
    omega: f64,
    mass: f64,
    foot_half: [f64; 2],
    limits: LimitsConfig,
    fall_distance: f64,
    /// cosh and sinh of ω·dt.
    ch: f64,
    sh: f64,
    step: u64,
    com_pos: [f64; 2],
    com_vel: [f64; 2],
    cop: [f64; 2],
    feet: [SimFoot; 2],
    fall_time: Option<f64>,
    refused_liftoffs: u32,
    touchdowns: Vec<Touchdown>,
}

impl Simulator {
    /// A robot at `initial`, both feet in contact, at time 0.
    pub fn new(robot: &RobotConfig, initial: &InitialState, fall_distance_m: f64) -> Simulator {
        let omega = robot.omega();
        let foot = |f: [f64; 2]| SimFoot {
            pos: f,
            in_contact: true,
            target: f,
        };
        let mut sim = Simulator {
            z_c: robot.com_height_m,
            omega,
            mass: robot.mass_kg,
            foot_half: robot.foot_half(),
            limits: robot.limits,
            fall_distance: fall_distance_m,
            ch: (omega * DT_S).cosh(),
            sh: (omega * DT_S).sinh(),
            step: 0,
            com_pos: initial.com_pos,
            com_vel: initial.com_vel,
            cop: initial.com_pos,
            feet: [foot(initial.feet[0]), foot(initial.feet[1])],
            fall_time: None,
            refused_liftoffs: 0,
            touchdowns: Vec::with_capacity(256),
        };
        sim.cop = sim.support().nearest(initial.com_pos);
        sim.check_fall();
        sim
    }

    /// Steps simulated so far.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// Current time (s) (`step_count · DT_S`, computed from the integer count).
    pub fn t(&self) -> f64 {
        self.step as f64 / STEPS_PER_SECOND as f64
    }

    /// Horizontal CoM position (m).
    pub fn com_pos(&self) -> [f64; 2] {
        self.com_pos
    }

    /// Horizontal CoM velocity (m/s).
    pub fn com_vel(&self) -> [f64; 2] {
        self.com_vel
    }

    /// CoP applied over the last step (at start: the CoM projected onto the support) (m).
    pub fn cop(&self) -> [f64; 2] {
        self.cop
    }

    /// Position and contact flag of one foot (a swinging foot reports where it is now).
    pub fn foot(&self, foot: Foot) -> FootState {
        let f = &self.feet[foot as usize];
        FootState {
            pos: f.pos,
            in_contact: f.in_contact as u8,
        }
    }

    /// Whether a foot is in contact.
    pub fn in_contact(&self, foot: Foot) -> bool {
        self.feet[foot as usize].in_contact
    }

    /// The support polygon: convex hull of the corners of the soles in contact. With no foot in
    /// contact (a fall), the hull of both soles.
    pub fn support(&self) -> Polygon {
        let mut corners = [[0.0; 2]; 8];
        let mut n = 0;
        let any = self.feet.iter().any(|f| f.in_contact);
        for f in self.feet.iter().filter(|f| f.in_contact || !any) {
            for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                corners[n] = [
                    f.pos[0] + sx * self.foot_half[0],
                    f.pos[1] + sy * self.foot_half[1],
                ];
                n += 1;
            }
        }
        Polygon::hull(&corners[..n])
    }

    /// Mean of the centres of the feet in contact (m).
    pub fn support_centre(&self) -> [f64; 2] {
        let mut c = [0.0; 2];
        let mut n = 0.0;
        for f in self.feet.iter().filter(|f| f.in_contact) {
            c[0] += f.pos[0];
            c[1] += f.pos[1];
            n += 1.0;
        }
        if n == 0.0 {
            return self.com_pos;
        }
        [c[0] / n, c[1] / n]
    }

    /// The state sample sent to the controller (the co-process link stamps its session and
    /// publish instant).
    pub fn robot_state(&self, seq: u64, vel_ref: [f64; 2]) -> RobotState {
        RobotState {
            session: 0,
            seq,
            sent_ns: 0,
            t: self.t(),
            com_pos: self.com_pos,
            com_vel: self.com_vel,
            cop: self.cop,
            com_height: self.z_c,
            feet: [self.foot(Foot::Left), self.foot(Foot::Right)],
            vel_ref,
        }
    }

    /// Where a swinging foot heads for (kept until changed; ignored while the foot is in contact,
    /// reset to the landing position at touchdown).
    pub fn set_swing_target(&mut self, foot: Foot, target: [f64; 2]) {
        self.feet[foot as usize].target = target;
    }

    /// Applies the contact flags wanted from now on: touchdowns first, then lift-offs (refused
    /// and counted when the other foot is not in contact).
    pub fn set_contacts(&mut self, contacts: [bool; 2]) {
        for foot in [Foot::Left, Foot::Right] {
            let i = foot as usize;
            if contacts[i] && !self.feet[i].in_contact {
                self.touch_down(foot);
            }
        }
        for foot in [Foot::Left, Foot::Right] {
            let i = foot as usize;
            if !contacts[i] && self.feet[i].in_contact {
                if self.feet[foot.other() as usize].in_contact {
                    self.feet[i].in_contact = false;
                } else {
                    self.refused_liftoffs += 1;
                    tracing::warn!(
                        t = self.t(),
                        foot = foot.name(),
                        "lift-off refused: the other foot is not in contact"
                    );
                }
            }
        }
    }

    fn touch_down(&mut self, foot: Foot) {
        let i = foot as usize;
        let stance = self.feet[foot.other() as usize];
        let mut pos = self.feet[i].pos;
        if stance.in_contact {
            let d = clamp_to_reach(
                [pos[0] - stance.pos[0], pos[1] - stance.pos[1]],
                &self.limits,
            );
            pos = [stance.pos[0] + d[0], stance.pos[1] + d[1]];
        }
        self.feet[i].pos = pos;
        self.feet[i].target = pos;
        self.feet[i].in_contact = true;
        self.touchdowns.push(Touchdown {
            t: self.t(),
            foot,
            pos,
        });
    }

    /// Advances one step of [`DT_S`] with CoP command `cop_cmd` and external force `force` (N) on
    /// the CoM; returns the CoP actually applied (the command projected onto the support polygon).
    pub fn step(&mut self, cop_cmd: [f64; 2], force: [f64; 2]) -> [f64; 2] {
        let p = self.support().nearest(cop_cmd);
        let w2 = self.omega * self.omega;
        for i in 0..2 {
            let q = p[i] - force[i] / (self.mass * w2);
            let e = self.com_pos[i] - q;
            let v = self.com_vel[i];
            self.com_pos[i] = q + e * self.ch + v / self.omega * self.sh;
            self.com_vel[i] = e * self.omega * self.sh + v * self.ch;
        }
        self.cop = p;
        let dmax = self.limits.max_swing_velocity_mps * DT_S;
        for f in self.feet.iter_mut().filter(|f| !f.in_contact) {
            for i in 0..2 {
                f.pos[i] += (f.target[i] - f.pos[i]).clamp(-dmax, dmax);
            }
        }
        self.step += 1;
        self.check_fall();
        p
    }

    fn check_fall(&mut self) {
        if self.fall_time.is_some() {
            return;
        }
        let no_contact = self.feet.iter().all(|f| !f.in_contact);
        if no_contact || self.support().distance(self.com_pos) > self.fall_distance {
            self.fall_time = Some(self.t());
        }
    }

    /// Time of the fall, if the robot has fallen (s).
    pub fn fall_time(&self) -> Option<f64> {
        self.fall_time
    }

    /// Every touchdown so far, in order.
    pub fn touchdowns(&self) -> &[Touchdown] {
        &self.touchdowns
    }

    /// Lift-offs refused because the other foot was not in contact.
    pub fn refused_liftoffs(&self) -> u32 {
        self.refused_liftoffs
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{scenario, StandSource};

    fn robot() -> RobotConfig {
        crate::test_support::robot()
    }

    fn sim() -> Simulator {
        let r = robot();
        Simulator::new(&r, &InitialState::standing(&r), DEFAULT_FALL_DISTANCE_M)
    }

    fn close(a: [f64; 2], b: [f64; 2], tol: f64) -> bool {
        (a[0] - b[0]).abs() <= tol && (a[1] - b[1]).abs() <= tol
    }

    #[test]
    fn standing_robot_stays_still() {
        let mut s = sim();
        for _ in 0..3000 {
            let c = s.com_pos();
            let p = s.step(c, [0.0, 0.0]);
            assert_eq!(p, c);
        }
        assert!(close(s.com_pos(), [0.0, 0.0], 1e-15), "{:?}", s.com_pos());
        assert!(close(s.com_vel(), [0.0, 0.0], 1e-15));
        assert_eq!(s.fall_time(), None);
        assert_eq!(s.t(), 3.0);
    }

    #[test]
    fn constant_cop_offset_diverges_like_cosh() {
        let r = robot();
        let w = r.omega();
        let mut s = sim();
        let p = [0.02, -0.01];
        for k in 1..=500 {
            s.step(p, [0.0, 0.0]);
            let t = k as f64 * DT_S;
            for (i, &pi) in p.iter().enumerate() {
                let h = pi + (0.0 - pi) * (w * t).cosh();
                let v = (0.0 - pi) * w * (w * t).sinh();
                assert!((s.com_pos()[i] - h).abs() < 1e-6, "t={t} axis {i}");
                assert!((s.com_vel()[i] - v).abs() < 1e-6, "t={t} axis {i}");
            }
        }
        // The test must be able to fail: the divergence is well above the tolerance.
        assert!(s.com_pos()[0] < -0.05);
    }

    #[test]
    fn push_force_acts_like_a_cop_shift() {
        let r = robot();
        let w = r.omega();
        let mut s = sim();
        let f = [60.0, -20.0];
        for _ in 0..100 {
            s.step([0.0, 0.0], f);
        }
        let t = 0.1;
        for (i, &fi) in f.iter().enumerate() {
            let q = -fi / (r.mass_kg * w * w);
            let h = q + (0.0 - q) * (w * t).cosh();
            assert!((s.com_pos()[i] - h).abs() < 1e-9);
        }
        assert!(s.com_vel()[0] > 0.15 && s.com_vel()[1] < -0.05);
    }

    #[test]
    fn hull_projection_single_foot() {
        let sole = [[-0.06, -0.03], [0.06, -0.03], [0.06, 0.03], [-0.06, 0.03]];
        let poly = Polygon::hull(&sole);
        assert_eq!(poly.vertices().len(), 4);
        // Inside: untouched.
        assert_eq!(poly.nearest([0.01, 0.02]), [0.01, 0.02]);
        // Outside an edge: onto the edge.
        assert!(close(poly.nearest([0.2, 0.01]), [0.06, 0.01], 1e-15));
        assert!(close(poly.nearest([0.0, -0.5]), [0.0, -0.03], 1e-15));
        // Outside a corner: onto the corner.
        assert!(close(poly.nearest([0.1, 0.1]), [0.06, 0.03], 1e-15));
        assert!((poly.distance([0.09, 0.07]) - 0.05).abs() < 1e-12);
    }

    #[test]
    fn hull_projection_staggered_double_support() {
        let r = robot();
        let init = InitialState {
            com_pos: [0.05, 0.0],
            com_vel: [0.0, 0.0],
            feet: [[0.1, 0.08], [0.0, -0.08]],
        };
        let s = Simulator::new(&r, &init, DEFAULT_FALL_DISTANCE_M);
        let poly = s.support();
        // Two staggered rectangles: 6 hull vertices.
        assert_eq!(poly.vertices().len(), 6, "{:?}", poly.vertices());
        // Between the feet (in the hull, in neither sole): untouched.
        assert_eq!(poly.nearest([0.05, 0.0]), [0.05, 0.0]);
        // Beyond the diagonal edge from (0.06, -0.11) to (0.16, 0.05): onto that edge.
        let (a, b) = ([0.06, -0.11], [0.16, 0.05]);
        let p = [0.2, -0.1];
        let q = poly.nearest(p);
        let d = [b[0] - a[0], b[1] - a[1]];
        let on_line = (q[0] - a[0]) * d[1] - (q[1] - a[1]) * d[0];
        let normal = (p[0] - q[0]) * d[0] + (p[1] - q[1]) * d[1];
        assert!(on_line.abs() < 1e-12 && normal.abs() < 1e-12, "{q:?}");
        assert!(q[0] > a[0] && q[0] < b[0]);
        // Beyond the other diagonal edge, from (0.04, 0.11) to (-0.06, -0.05).
        let q = poly.nearest([-0.1, 0.1]);
        let (a, b) = ([0.04, 0.11], [-0.06, -0.05]);
        let d = [b[0] - a[0], b[1] - a[1]];
        assert!(
            ((q[0] - a[0]) * d[1] - (q[1] - a[1]) * d[0]).abs() < 1e-12,
            "{q:?}"
        );
        // Beyond the front corner of the left foot.
        assert!(close(poly.nearest([0.3, 0.3]), [0.16, 0.11], 1e-15));
        // The commanded CoP is applied projected.
        let mut s = s;
        let applied = s.step([0.3, 0.3], [0.0, 0.0]);
        assert!(close(applied, [0.16, 0.11], 1e-15));
        assert_eq!(s.cop(), applied);
    }

    #[test]
    fn liftoff_with_other_foot_in_the_air_is_refused() {
        let mut s = sim();
        s.set_contacts([false, true]);
        assert!(!s.in_contact(Foot::Left));
        s.set_contacts([false, false]);
        assert!(
            s.in_contact(Foot::Right),
            "right foot lifted with the left in the air"
        );
        assert_eq!(s.refused_liftoffs(), 1);
        // Both at once from double support: the left lifts, the right is refused.
        let mut s = sim();
        s.set_contacts([false, false]);
        assert_eq!(
            (s.in_contact(Foot::Left), s.in_contact(Foot::Right)),
            (false, true)
        );
        assert_eq!(s.refused_liftoffs(), 1);
    }

    #[test]
    fn swing_foot_speed_is_limited_and_landing_clamped_to_reach() {
        let r = robot();
        let vmax = r.limits.max_swing_velocity_mps;
        let mut s = sim();
        s.set_contacts([false, true]);
        s.set_swing_target(Foot::Left, [1.0, 0.5]);
        let mut prev = s.foot(Foot::Left).pos;
        for _ in 0..300 {
            s.step(s.com_pos(), [0.0, 0.0]);
            let p = s.foot(Foot::Left).pos;
            for i in 0..2 {
                assert!((p[i] - prev[i]).abs() <= vmax * DT_S + 1e-15);
            }
            prev = p;
        }
        // 0.3 s at full speed along both axes.
        assert!(close(prev, [0.24, 0.08 + 0.24], 1e-12), "{prev:?}");
        s.set_contacts([true, true]);
        let left = s.foot(Foot::Left).pos;
        let right = s.foot(Foot::Right).pos;
        let (dx, dy) = (left[0] - right[0], left[1] - right[1]);
        let l = &r.limits;
        assert!(dx.abs() <= l.max_step_length_m + 1e-12, "{dx}");
        assert!(dy.abs() <= l.max_step_width_m + 1e-12, "{dy}");
        assert!(dx.abs() + dy.abs() <= l.max_leg_span_m + 1e-12);
        assert!(left != prev, "the landing was not clamped");
        let td = s.touchdowns();
        assert_eq!(td.len(), 1);
        assert_eq!((td[0].foot, td[0].pos, td[0].t), (Foot::Left, left, 0.3));
    }

    #[test]
    fn micro_step_counts_as_a_touchdown() {
        let mut s = sim();
        s.set_contacts([true, false]);
        s.set_swing_target(Foot::Right, [0.0, -0.08 + 1e-7]);
        s.step(s.com_pos(), [0.0, 0.0]);
        s.set_contacts([true, true]);
        assert_eq!(s.touchdowns().len(), 1);
        assert_eq!(s.touchdowns()[0].pos, [0.0, -0.08 + 1e-7]);
    }

    #[test]
    fn reach_clamp() {
        let l = robot().limits;
        assert_eq!(clamp_to_reach([0.1, 0.16], &l), [0.1, 0.16]);
        assert_eq!(clamp_to_reach([-0.5, 0.0], &l), [-0.23, 0.0]);
        let d = clamp_to_reach([0.23, -0.30], &l);
        assert!((d[0].abs() + d[1].abs() - 0.40).abs() < 1e-12, "{d:?}");
        assert!(d[0] > 0.0 && d[1] < 0.0);
    }

    #[test]
    fn big_push_falls_with_cop_held_at_centre() {
        let mut sc = scenario(3.0);
        sc.dcm_gain = 0.0;
        sc.pushes[0].force_n = [200.0, 0.0];
        let log = crate::runner::run_lockstep(&sc, &mut StandSource::new(0.1)).unwrap();
        let t = log.fall_time_s.expect("the robot should have fallen");
        assert!(t > 1.0 && t < 2.0, "fell at {t}");
        // The run stops at the fall.
        assert!((log.rows.last().unwrap().t - t).abs() < 2e-3);
    }

    #[test]
    fn tiny_push_with_dcm_feedback_is_absorbed() {
        let mut sc = scenario(4.0);
        sc.pushes[0].force_n = [5.0, -2.0];
        sc.dcm_gain = 2.0;
        let log = crate::runner::run_lockstep(&sc, &mut StandSource::new(0.1)).unwrap();
        assert_eq!(log.fall_time_s, None);
        let last = log.rows.last().unwrap();
        assert!(last.com_vel[0].abs() < 1e-3 && last.com_vel[1].abs() < 1e-3);
        // Without the feedback the same push tips the robot over.
        sc.dcm_gain = 0.0;
        let log = crate::runner::run_lockstep(&sc, &mut StandSource::new(0.1)).unwrap();
        assert!(log.fall_time_s.is_some());
    }
}

//! The capturability bound: the largest push from standstill that an ideal stepper could still
//! capture with the robot's step limits (docs/robustness.md).
//!
//! A push of force `F` along the unit direction `u` acts for [`PUSH_DURATION_S`] on the robot
//! standing at rest (feet at `(0, ±nominal_foot_width/2)`, CoM above their midpoint) with the CoP
//! held at the centre of the support (the controller learns of the push at its next tick). At the
//! end of the push the capture point is `ξ0 = u · F (e^{ωT_p} − 1) / (m ω²)`. The bound is the
//! largest `F` whose `ξ0` is N-step capturable (Koolen et al. 2012), tracked along `u` only: the
//! perpendicular component is ignored, so the bound is optimistic.
//!
//! The model, along `u`:
//! - the CoP sits at the extreme of the current support along `u` (a sole is the axis-aligned
//!   rectangle of half-size `(fx, fy)`, whose extent along `u` beyond its centre is
//!   `r(u) = fx|ux| + fy|uy|`), and the capture point moves as `ξ(t) = p + (ξ − p) e^{ωt}`;
//! - a step is a double support of `t_ds` (CoP at the extreme of both soles), then a single
//!   support on the stance foot of `t_ss ≥ max(min_ss, max(|Δx|, |Δy|) / v_swing)`, `Δ` the swing
//!   foot's travel ([`SwingTiming`]); it lands at `d` from the stance foot within the limits
//!   (`|dx| ≤ max_step_length`, the left foot left of the right one by `dy ∈
//!   [min_lateral_separation, max_step_width]`, `|dx| + |dy| ≤ max_leg_span`);
//! - the feet alternate, the first step may be either foot;
//! - capturable with 0 more steps: `ξ` along `u` at most the extent along `u` of the double
//!   support polygon.
//!
//! The bound is computed by dynamic programming over steps on a grid of landing offsets
//! ([`StepModel::grid`] × [`StepModel::grid`], filtered by the limits): the state after a step is
//! the offset of the other foot from the one that just landed, and its value the largest capture
//! point (along `u`, from the stance foot) capturable from there. `N = 0, 1, 2, …` until the values
//! stop changing.

use controller::config::RobotConfig;
use shared_types::Foot;

/// Duration of the push the bound is computed for (s).
pub const PUSH_DURATION_S: f64 = 0.1;

/// Default number of landing offsets per axis of the grid.
pub const DEFAULT_GRID: usize = 41;

/// Most steps the dynamic programme iterates over before it gives up converging.
const MAX_STEPS: usize = 1000;

/// The values (m) have converged when no step changes them by more than this.
const TOLERANCE_M: f64 = 1e-10;

/// How long a step's single support has to last for the swing foot to get there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SwingTiming {
    /// The swing foot's real travel, from where it lifted to where it lands, per axis (as the
    /// simulator moves it and as the model's swing-velocity rows limit it): the physical bound.
    Travel,
    /// The convention that times a step by its length along x from the stance foot (not the
    /// travel of the swing foot coming from behind it), lateral travel as in [`Travel`]: more
    /// optimistic, printed for comparison only.
    ///
    /// [`Travel`]: SwingTiming::Travel
    StepLength,
}

/// The robot as the bound sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CaptureModel {
    /// Mass (kg).
    pub mass_kg: f64,
    /// `√(g / z_c)` (1/s).
    pub omega: f64,
    /// Half the lateral distance between the feet when standing (m).
    pub half_width_m: f64,
    /// Half-size of the sole along x and y (m).
    pub foot_half: [f64; 2],
    /// Largest `|dx|` of a landing from the stance foot (m).
    pub max_step_length_m: f64,
    /// Largest lateral distance between the feet (m).
    pub max_step_width_m: f64,
    /// Largest `|dx| + |dy|` (m).
    pub max_leg_span_m: f64,
    /// Smallest lateral distance between the feet (m).
    pub min_lateral_separation_m: f64,
    /// Swing-foot speed per axis (m/s).
    pub max_swing_velocity_mps: f64,
    /// Shortest single support (s).
    pub min_single_support_s: f64,
    /// Duration of the push (s).
    pub push_s: f64,
}

impl CaptureModel {
    /// The bound's view of `robot`, for a push of [`PUSH_DURATION_S`].
    pub fn new(robot: &RobotConfig) -> Self {
        let l = &robot.limits;
        CaptureModel {
            mass_kg: robot.mass_kg,
            omega: robot.omega(),
            half_width_m: robot.nominal_foot_width_m / 2.0,
            foot_half: robot.foot_half(),
            max_step_length_m: l.max_step_length_m,
            max_step_width_m: l.max_step_width_m,
            max_leg_span_m: l.max_leg_span_m,
            min_lateral_separation_m: l.min_lateral_separation_m,
            max_swing_velocity_mps: l.max_swing_velocity_mps,
            min_single_support_s: l.min_single_support_s,
            push_s: PUSH_DURATION_S,
        }
    }

    /// The capture point at the end of a push of 1 N (m/N): `(e^{ωT_p} − 1) / (m ω²)`.
    pub fn capture_point_per_newton(&self) -> f64 {
        (self.omega * self.push_s).exp_m1() / (self.mass_kg * self.omega * self.omega)
    }

    /// The force (N) whose push leaves the capture point at `xi` (m) from where it started.
    pub fn force_for(&self, xi: f64) -> f64 {
        xi / self.capture_point_per_newton()
    }

    /// Extent of one sole along `u` beyond its centre, `fx|ux| + fy|uy|` (m).
    pub fn sole_extent(&self, u: [f64; 2]) -> f64 {
        self.foot_half[0] * u[0].abs() + self.foot_half[1] * u[1].abs()
    }

    /// The 0-step bound along `u` (N): the push that brings the capture point to the edge of the
    /// standing double support.
    pub fn zero_step_force(&self, u: [f64; 2]) -> f64 {
        self.force_for((self.half_width_m * u[1]).abs() + self.sole_extent(u))
    }
}

/// The stepping assumptions of one variant of the bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepModel {
    /// Double support before every lift-off (s).
    pub t_ds: f64,
    /// How the single support is timed.
    pub timing: SwingTiming,
    /// Landing offsets per axis of the grid (at least 2).
    pub grid: usize,
}

/// The bound along one direction for one [`StepModel`].
#[derive(Clone, Debug, PartialEq)]
pub struct Bound {
    /// The N-step bound (N) for N = 0, 1, 2, … up to convergence (non-decreasing).
    pub by_steps: Vec<f64>,
    /// The stance foot of the first step of the best 1-step capture, `None` when a step does not
    /// beat standing.
    pub one_step_stance: Option<Foot>,
    /// The stance foot of the first step of the best capture in any number of steps, `None` when
    /// steps do not beat standing.
    pub stance: Option<Foot>,
    /// The values converged within the step limit.
    pub converged: bool,
}

impl Bound {
    /// The 0-step bound (N).
    pub fn zero_step(&self) -> f64 {
        self.by_steps[0]
    }

    /// The 1-step bound (N).
    pub fn one_step(&self) -> f64 {
        self.by_steps.get(1).copied().unwrap_or(self.by_steps[0])
    }

    /// The bound in any number of steps (N).
    pub fn infinite(&self) -> f64 {
        *self.by_steps.last().expect("at least the 0-step bound")
    }
}

/// The landing offsets of the grid: for the left foot landing beside a right stance foot,
/// `(dx, dy)` with `dy > 0`; the right foot lands at `(dx, −dy)` from a left stance foot.
struct Landings {
    /// Offset along x (m).
    dx: Vec<f64>,
    /// Lateral distance (m), positive.
    dy: Vec<f64>,
    /// Index of `dx` on the grid.
    ix: Vec<usize>,
    /// Index of `dy` on the grid.
    iy: Vec<usize>,
}

impl Landings {
    fn new(m: &CaptureModel, n: usize) -> Landings {
        let mut l = Landings {
            dx: Vec::new(),
            dy: Vec::new(),
            ix: Vec::new(),
            iy: Vec::new(),
        };
        let (len, w0, w1) = (
            m.max_step_length_m,
            m.min_lateral_separation_m,
            m.max_step_width_m,
        );
        let last = (n - 1) as f64;
        for i in 0..n {
            let dx = -len + 2.0 * len * i as f64 / last;
            for j in 0..n {
                let dy = w0 + (w1 - w0) * j as f64 / last;
                if dx.abs() + dy <= m.max_leg_span_m + 1e-12 {
                    l.dx.push(dx);
                    l.dy.push(dy);
                    l.ix.push(i);
                    l.iy.push(j);
                }
            }
        }
        l
    }

    fn len(&self) -> usize {
        self.dx.len()
    }

    /// Landing `k` of the foot `swing` from the other one.
    fn offset(&self, k: usize, swing: Foot) -> [f64; 2] {
        match swing {
            Foot::Left => [self.dx[k], self.dy[k]],
            Foot::Right => [self.dx[k], -self.dy[k]],
        }
    }
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// The dynamic programme along one direction.
struct Programme<'a> {
    m: &'a CaptureModel,
    step: StepModel,
    u: [f64; 2],
    /// Sole extent along `u`.
    r: f64,
    landings: Landings,
    /// `e^{−ω t_ss}` by `(ix_shift + ix') · n + |iy − iy'|` (see [`Programme::factor_index`]).
    factors: Vec<f64>,
    /// `e^{−ω t_ds}`.
    ds_factor: f64,
}

impl<'a> Programme<'a> {
    fn new(m: &'a CaptureModel, u: [f64; 2], step: StepModel) -> Programme<'a> {
        let n = step.grid.max(2);
        let landings = Landings::new(m, n);
        let last = (n - 1) as f64;
        let (len, w0, w1) = (
            m.max_step_length_m,
            m.min_lateral_separation_m,
            m.max_step_width_m,
        );
        let mut factors = vec![0.0; (2 * n - 1) * n];
        for sx in 0..2 * n - 1 {
            // Travel: dx + dx' of two grid values; step length: dx' alone (sx < n).
            let ax = match step.timing {
                SwingTiming::Travel => (-2.0 * len + 2.0 * len * sx as f64 / last).abs(),
                SwingTiming::StepLength => (-len + 2.0 * len * sx as f64 / last).abs(),
            };
            for dj in 0..n {
                let ay = (w1 - w0) * dj as f64 / last;
                factors[sx * n + dj] = (-m.omega * m.ss_time(ax, ay)).exp();
            }
        }
        Programme {
            m,
            step: StepModel { grid: n, ..step },
            u,
            r: m.sole_extent(u),
            landings,
            factors,
            ds_factor: (-m.omega * step.t_ds).exp(),
        }
    }

    /// Index into `factors` of the step from the state "stance landed with offset `k`" to the
    /// landing `k2` of the other foot. The swing foot stands at `−offset(k)` from the stance
    /// foot, so its travel is `offset(k2) + offset(k)` along x (grid index `ix + ix'`) and
    /// `|dy − dy'|` laterally.
    fn factor_index(&self, k: usize, k2: usize) -> usize {
        let l = &self.landings;
        let shift = match self.step.timing {
            SwingTiming::Travel => l.ix[k],
            SwingTiming::StepLength => 0,
        };
        (shift + l.ix[k2]) * self.step.grid + l.iy[k].abs_diff(l.iy[k2])
    }

    /// The largest capture point (along `u`, from the stance foot) capturable by one more step
    /// from a support whose CoP extreme is `p1` (from the stance foot), given the step factors
    /// `factor(k2)` and the values `a[k2] = offset(k2)·u + V(k2) − r` after each landing.
    fn one_more(&self, p1: f64, a: &[f64], factor: impl Fn(usize) -> f64) -> f64 {
        let mut inner = f64::NEG_INFINITY;
        for (k2, &ak) in a.iter().enumerate() {
            inner = inner.max(ak * factor(k2));
        }
        p1 + (self.r + inner - p1) * self.ds_factor
    }

    /// The first step from standing, with `stance` as the stance foot: the largest capture point
    /// along `u` from the feet's midpoint; `values` are those of the swing foot's landings.
    fn first_step(&self, stance: Foot, values: &[f64]) -> f64 {
        let w = self.m.half_width_m;
        let centre = match stance {
            Foot::Left => [0.0, w],
            Foot::Right => [0.0, -w],
        };
        let other = [-centre[0] * 2.0, -centre[1] * 2.0];
        let swing = stance.other();
        let a = self.advantage(swing, values);
        let p1 = dot(other, self.u).max(0.0) + self.r;
        let x = self.one_more(p1, &a, |k2| {
            let d = self.landings.offset(k2, swing);
            let ax = match self.step.timing {
                SwingTiming::Travel => (d[0] - other[0]).abs(),
                SwingTiming::StepLength => d[0].abs(),
            };
            (-self.m.omega * self.m.ss_time(ax, (d[1] - other[1]).abs())).exp()
        });
        x + dot(centre, self.u)
    }

    /// `offset(k)·u + V(k) − r` for the landings of `swing`.
    fn advantage(&self, swing: Foot, values: &[f64]) -> Vec<f64> {
        (0..self.landings.len())
            .map(|k| dot(self.landings.offset(k, swing), self.u) + values[k] - self.r)
            .collect()
    }

    /// The 0-step values: the extent of the double support from the stance foot.
    fn zero_values(&self, stance: Foot) -> Vec<f64> {
        (0..self.landings.len())
            .map(|k| (-dot(self.landings.offset(k, stance), self.u)).max(0.0) + self.r)
            .collect()
    }

    /// One more step allowed: the new values of the states with stance `stance` from those of
    /// the other foot's landings; returns the largest change.
    fn improve(&self, stance: Foot, values: &mut [f64], other_values: &[f64]) -> f64 {
        let a = self.advantage(stance.other(), other_values);
        let mut change: f64 = 0.0;
        for (k, v) in values.iter_mut().enumerate() {
            let p1 = (-dot(self.landings.offset(k, stance), self.u)).max(0.0) + self.r;
            let x = self.one_more(p1, &a, |k2| self.factors[self.factor_index(k, k2)]);
            if x > *v {
                change = change.max(x - *v);
                *v = x;
            }
        }
        change
    }
}

impl CaptureModel {
    /// Single-support time for a swing travel of `(ax, ay)` (m).
    fn ss_time(&self, ax: f64, ay: f64) -> f64 {
        (ax.max(ay) / self.max_swing_velocity_mps).max(self.min_single_support_s)
    }

    /// The bound along the unit direction `u` (normalised here) for the stepping `step`.
    pub fn bound(&self, u: [f64; 2], step: StepModel) -> Bound {
        let norm = u[0].hypot(u[1]);
        let u = [u[0] / norm, u[1] / norm];
        let p = Programme::new(self, u, step);
        let zero = self.zero_step_force(u);
        let mut bound = Bound {
            by_steps: vec![zero],
            one_step_stance: None,
            stance: None,
            converged: false,
        };
        // Values of the states "foot f just landed", indexed by its landing.
        let mut left = p.zero_values(Foot::Left);
        let mut right = p.zero_values(Foot::Right);
        for n in 1..=MAX_STEPS {
            let mut best = *bound.by_steps.last().expect("not empty");
            for stance in [Foot::Left, Foot::Right] {
                let values = match stance {
                    Foot::Left => &right,
                    Foot::Right => &left,
                };
                let f = self.force_for(p.first_step(stance, values));
                if f > best + 1e-9 {
                    best = f;
                    bound.stance = Some(stance);
                    if n == 1 {
                        bound.one_step_stance = Some(stance);
                    }
                }
            }
            bound.by_steps.push(best);
            let left_before = left.clone();
            let c1 = p.improve(Foot::Left, &mut left, &right);
            let c2 = p.improve(Foot::Right, &mut right, &left_before);
            if c1.max(c2) <= TOLERANCE_M && n >= 2 {
                bound.converged = true;
                break;
            }
        }
        bound
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn icub() -> RobotConfig {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/robots/icub.toml");
        RobotConfig::load(&path).unwrap()
    }

    fn travel(t_ds: f64) -> StepModel {
        StepModel {
            t_ds,
            timing: SwingTiming::Travel,
            grid: DEFAULT_GRID,
        }
    }

    fn close(got: f64, want: f64, tol: f64, what: &str) {
        assert!(
            (got - want).abs() <= tol,
            "{what}: {got} N, expected {want} N"
        );
    }

    /// `F = ξ0 m ω² / (e^{ωT_p} − 1)`, with the robot's numbers.
    fn force(m: &CaptureModel, xi: f64) -> f64 {
        xi * m.mass_kg * m.omega * m.omega / (m.omega * PUSH_DURATION_S).exp_m1()
    }

    /// The iCub-like robot, forward push: ω = √(9.81/0.53) = 4.302 1/s,
    /// m ω² / (e^{ωT_p} − 1) = 610.8 / 0.5376 = 1136 N/m.
    /// - 0 steps: ξ0 ≤ r = 0.06 m → 68.2 N;
    /// - 1 step: ξ0 ≤ r + l e^{−ωt}, l = 0.23, t = 0.3 s (the 0.23 m travel needs 0.29 s, the
    ///   minimum single support is longer) → 140.1 N; with a 0.1 s double support first,
    ///   t = 0.4 s → 114.9 N;
    /// - any number of steps, the swing foot travelling from behind the stance foot to in
    ///   front of it: 148.0 N and 117.9 N; timing steps by their length alone gives 167 N and
    ///   125 N (the figures).
    #[test]
    fn icub_forward_matches_the_hand_computed_values() {
        let m = CaptureModel::new(&icub());
        let fwd = [1.0, 0.0];
        let unl = m.bound(fwd, travel(0.0));
        let grid = m.bound(fwd, travel(0.1));
        close(unl.zero_step(), 68.2, 0.5, "0 steps");
        close(unl.one_step(), 140.1, 0.5, "1 step, t_ds = 0");
        close(grid.one_step(), 114.9, 0.5, "1 step, t_ds = 0.1");
        close(unl.infinite(), 148.0, 0.5, "∞ steps, t_ds = 0");
        close(grid.infinite(), 117.9, 0.5, "∞ steps, t_ds = 0.1");
        assert!(unl.converged && grid.converged);
        // The closed forms, exactly (the 1-step landing is on the grid).
        close(
            unl.zero_step(),
            force(&m, 0.06),
            1e-9,
            "0 steps, closed form",
        );
        let e = |t: f64| (-m.omega * t).exp();
        close(
            unl.one_step(),
            force(&m, 0.06 + 0.23 * e(0.3)),
            1e-6,
            "1 step",
        );
        close(
            grid.one_step(),
            force(&m, 0.06 + 0.23 * e(0.4)),
            1e-6,
            "1 step, DS",
        );
        let conv = |t_ds| StepModel {
            timing: SwingTiming::StepLength,
            ..travel(t_ds)
        };
        close(m.bound(fwd, conv(0.0)).infinite(), 167.0, 0.5, "convention");
        close(
            m.bound(fwd, conv(0.1)).infinite(),
            125.0,
            0.5,
            "convention, DS",
        );
        // Backwards is the mirror image.
        close(
            m.bound([-1.0, 0.0], travel(0.0)).infinite(),
            148.0,
            0.5,
            "back",
        );
        let by = &unl.by_steps;
        assert!(by.windows(2).all(|w| w[1] >= w[0]), "{by:?}");
    }

    /// A robot with 0.3 m steps (leg span 0.5 m) and a 0.1 m sole, otherwise the iCub's:
    /// r = 0.05 m, 1136 N/m.
    /// - 0 steps: ξ0 ≤ 0.05 → 56.8 N.
    /// - 1 step: a landing at d costs t = max(0.3, d / 0.8); `d e^{−ωt}` grows with d while
    ///   t = 0.3 s, and falls beyond d = 0.8 · 0.3 = 0.24 m (its peak, d = 0.8/ω = 0.19 m, lies
    ///   before), so the best landing is 0.24 m, not the longest step: ξ0 ≤ 0.05 + 0.24
    ///   e^{−1.291} = 0.116 → 131.8 N; with 0.1 s of double support first, 0.05 + 0.24
    ///   e^{−1.721} = 0.0929 → 105.6 N. (The 0.3 m step would give 124.7 N and 101.0 N.)
    #[test]
    fn longer_steps_and_a_shorter_sole() {
        let mut robot = icub();
        robot.foot.length_m = 0.1;
        robot.limits.max_step_length_m = 0.3;
        robot.limits.max_leg_span_m = 0.5;
        let m = CaptureModel::new(&robot);
        let unl = m.bound([1.0, 0.0], travel(0.0));
        let grid = m.bound([1.0, 0.0], travel(0.1));
        close(unl.zero_step(), 56.8, 0.5, "0 steps");
        close(unl.one_step(), 131.8, 0.5, "1 step");
        close(grid.one_step(), 105.6, 0.5, "1 step, DS");
        let e = |t: f64| (-m.omega * t).exp();
        close(
            unl.one_step(),
            force(&m, 0.05 + 0.24 * e(0.3)),
            1e-6,
            "exact",
        );
        close(
            grid.one_step(),
            force(&m, 0.05 + 0.24 * e(0.4)),
            1e-6,
            "exact",
        );
        assert!(unl.infinite() > unl.one_step());
    }

    /// A push to the left: the 0-step bound is `(w/2 + fy) mω²/(e^{ωT_p} − 1)`. On the iCub a
    /// step never helps (lifting the left foot puts the CoP on the right sole, 0.16 m from the
    /// left edge, for at least 0.3 s), so 1 step and ∞ equal 0 steps. A robot that steps in
    /// 0.1 s (swing 2 m/s) can: the left foot steps out (the right foot is the stance) to 0.30 m
    /// from the right one: ξ0 ≤ −0.08 + 0.03 + 0.30 e^{−0.430} = 0.1451 → 164.9 N.
    #[test]
    fn a_push_to_the_left_is_caught_by_the_left_foot() {
        let robot = icub();
        let m = CaptureModel::new(&robot);
        let left = [0.0, 1.0];
        let b = m.bound(left, travel(0.0));
        close(b.zero_step(), force(&m, 0.08 + 0.03), 1e-9, "0 steps");
        close(b.infinite(), b.zero_step(), 1e-9, "no step helps the iCub");
        assert_eq!(b.stance, None);
        let mut quick = robot.clone();
        quick.limits.min_single_support_s = 0.1;
        quick.limits.max_swing_velocity_mps = 2.0;
        let m = CaptureModel::new(&quick);
        let b = m.bound(left, travel(0.0));
        let e = (-m.omega * 0.1).exp();
        close(
            b.one_step(),
            force(&m, -0.08 + 0.03 + 0.30 * e),
            1e-6,
            "1 step",
        );
        close(b.one_step(), 164.9, 0.5, "1 step");
        assert_eq!(b.one_step_stance, Some(Foot::Right), "the left foot steps");
        let right = m.bound([0.0, -1.0], travel(0.0));
        assert_eq!(right.one_step_stance, Some(Foot::Left), "the mirror image");
        close(right.one_step(), b.one_step(), 1e-9, "symmetric");
    }

    #[test]
    fn push_kinematics() {
        let m = CaptureModel::new(&icub());
        // ξ0 of a 60 N push, integrated by hand: F/(mω²) (e^{ωT} − 1).
        let w2 = m.omega * m.omega;
        let xi = 60.0 / (33.0 * w2) * ((m.omega * 0.1).exp() - 1.0);
        assert!((60.0 * m.capture_point_per_newton() - xi).abs() < 1e-12);
        assert!((m.force_for(xi) - 60.0).abs() < 1e-9);
        let diag = std::f64::consts::FRAC_1_SQRT_2;
        assert!((m.sole_extent([diag, diag]) - 0.09 * diag).abs() < 1e-12);
    }
}

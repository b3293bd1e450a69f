//! The walking MIQP of the paper, eq. (14): contact-state variables, CoM preview, every constraint
//! family, and the cost (13).
//!
//! The model owns the variable layout and writes the problem in a local frame centred on the
//! current support (so the matrices are translation invariant). Its matrices `P` and `A` depend
//! only on the configuration and are built once by [`WalkingModel::new`]; a tick only recomputes the
//! row bounds, the variable bounds, `q` and `r` from the robot state and the contact history
//! ([`WalkingModel::update`]), in place, without allocating.
//!
//! ## Variables
//! Binaries live on a grid of `slots` of `ratio` continuous steps each (paper, end of §3.1). Slot
//! `s` begins with the continuous step `j_s = s·ratio + 1`, where its events happen; its contact
//! state holds from `t_k + j_s·T` until the next slot. With the stability condition, two slacks
//! `σ_x, σ_y ≥ 0` once per problem (`terminal`). Per slot: the support box `a, b ∈ R²`
//! (continuous), with collision avoidance the swing-foot memory `m ∈ [0, 1]` (1: the last foot
//! to lift off was the left one), and the binaries γ (double support), α₀, α₁, β₀, β₁ (events of
//! a and b in x and y) and δ (foot configuration). Per continuous step: the input `u ∈ R²`, the
//! CoM jerk (the paper) or, with `horizon.input = "cop"`, the CoP held over that step. The CoM
//! state `ĥ = (h, ḣ, ḧ)` is condensed out (eq. 9): it is affine in the inputs.
//!
//! ## Forms used
//! With `e_s = α₀ + β₀` (an event occurs; by (18)–(19) it is 0 or 1) the lift-off and touchdown
//! indicators are linear: `L_s = (e_s + γ_{s−1} − γ_s)/2`, `D_s = (e_s − γ_{s−1} + γ_s)/2`.
//! Micro-steps are made *costly*, not infeasible: every contact change pays `weights.step`, which
//! a millimetre re-placement can never win back in tip-over cost.
//!
//! ## Files
//! `layout` (where each variable lives), `preview` (the CoM preview), `terms` (the contact-state
//! quantities the rows are written in), one file per group of constraint families (`contact`:
//! shape, admissibility, leg span; `collision`; `timing`: minimum durations, swing velocity),
//! `cost` (CoP rows and the cost), `cuts` (the CoP of a double support off its box's empty
//! corners), `terminal` (the stability condition on the DCM at the end
//! of the preview, ours), `reach` (the CoM within the legs' reach of its support, ours), `bounds` (the tick's variable bounds), `hints` (what the
//! branch-and-bound is told beyond the data), `problem` (the generic problem and point checks),
//! `expr` (expressions and the emitters: set-up and tick), `record` (a tick's parameters as a
//! line of text). The whole formulation is in docs/formulation.md.

mod bounds;
mod collision;
mod contact;
mod cost;
mod cuts;
mod expr;
mod hints;
mod layout;
mod preview;
mod problem;
mod reach;
mod record;
mod terminal;
mod terms;
mod timing;

pub use expr::{Dropped, Expr, Family, Kept, Structure, Terms};
pub use layout::{Bin, Layout, BINS_PER_SLOT};

use expr::{Emit, Setup, Tick};

use crate::config::{ControllerConfig, RobotConfig};

/// What a tick knows about the robot, in the model's local frame (origin at the centre of the
/// current support box).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickParams {
    /// CoM state per axis: position, velocity, acceleration (local frame).
    pub com: [[f64; 3]; 2],
    /// Current upper bound `a` of the feet in contact.
    pub a0: [f64; 2],
    /// Current lower bound `b`.
    pub b0: [f64; 2],
    /// Currently in double support.
    pub double_support: bool,
    /// Current δ (meaningful in double support).
    pub delta: bool,
    /// CoM velocity reference.
    pub vel_ref: [f64; 2],
    /// CoM position reference now (local frame): where the velocity reference, integrated since
    /// it was first given, has led (held within a lead of the CoM by the controller).
    pub pos_ref: [f64; 2],
    /// Control periods since the last contact change (0: it happened at this sample's instant);
    /// `u32::MAX` when unknown or long ago.
    pub phase_steps: u32,
    /// Which bounds changed at the last contact change (α₀, α₁, β₀, β₁) when `phase_steps == 0`.
    pub last_event: [bool; 4],
    /// `a + b` just before the lift-off that started the current single support (local frame).
    pub swing_origin_sum: [f64; 2],
    /// The last foot that lifted off: Some(true) = left, Some(false) = right, None = unknown.
    pub last_swing_left: Option<bool>,
}

impl Default for TickParams {
    fn default() -> Self {
        TickParams {
            com: [[0.0; 3]; 2],
            a0: [0.0, 0.08],
            b0: [0.0, -0.08],
            double_support: true,
            delta: true,
            vel_ref: [0.0; 2],
            pos_ref: [0.0; 2],
            phase_steps: u32::MAX,
            last_event: [false; 4],
            swing_origin_sum: [0.0; 2],
            last_swing_left: None,
        }
    }
}

/// Constants of the model derived from the configuration.
#[derive(Clone, Copy, Debug)]
struct Consts {
    period: f64,
    omega2: f64,
    foot_half: [f64; 2],
    /// Largest `a_i − b_i` (and largest change of a bound at one event) per axis.
    span: [f64; 2],
    leg_span: f64,
    separation: f64,
    swing_vel: f64,
    /// Shortest phases, in continuous steps.
    min_ss: usize,
    min_ds: usize,
    /// Longest single support, in continuous steps, when bounded.
    max_ss: Option<usize>,
    collision: bool,
    alternate: bool,
    /// `ω = sqrt(g / z_c)`.
    omega: f64,
    /// The terminal DCM condition's margin (m) and slack weight.
    terminal_margin: f64,
    terminal_centre: bool,
    w_slack: f64,
    w_balance: f64,
    w_track: f64,
    s_pos: [f64; 2],
    s_vel: [f64; 2],
    s_acc: [f64; 2],
    s_mean: [f64; 2],
    w_jerk: f64,
    /// The preview's input is the CoP (else the jerk), and its rate regulariser.
    cop_input: bool,
    w_cop_rate: f64,
    /// The CoP of a double support off its box's empty corners (`cuts`).
    support_cuts: bool,
    /// The CoM's largest offset from its support, when bounded (`reach`).
    com_reach: Option<f64>,
    w_ss: f64,
    w_step: f64,
}

/// The walking MIQP: structure built once, numbers updated per tick.
#[derive(Debug, Clone)]
pub struct WalkingModel {
    layout: Layout,
    k: Consts,
    /// `A^j` for j = 0..=N (CoM state transition), row-major 3×3.
    phi: Vec<[[f64; 3]; 3]>,
    /// `A^(j−l) B` for 1 ≤ l ≤ j ≤ N, at `(j−1)·N + (l−1)`.
    gam: Vec<[f64; 3]>,
    structure: Structure,
    /// Current row bounds, variable bounds, linear cost and constant.
    lower: Vec<f64>,
    upper: Vec<f64>,
    var_lower: Vec<f64>,
    var_upper: Vec<f64>,
    q: Vec<f64>,
    r: f64,
    /// The part of `r` from the linear terms, and whether the cost has the shape
    /// [`WalkingModel::objective_floor`] needs.
    r_linear: f64,
    floor_valid: bool,
}

impl WalkingModel {
    /// Builds the model for a robot and a controller configuration (both already validated).
    pub fn new(robot: &RobotConfig, cfg: &ControllerConfig) -> Self {
        let t = cfg.horizon.period_s;
        let steps = cfg.horizon.steps;
        let ratio = cfg.binary_ratio();
        let collision = cfg.constraints.collision_avoidance;
        let terminal = cfg.constraints.terminal_dcm;
        let layout = Layout::new(steps, ratio, collision, terminal);
        let l = &robot.limits;
        let w = &cfg.weights;
        let steps_of = |d: f64| ((d / t) - 1e-9).ceil().max(1.0) as usize;
        let k = Consts {
            period: t,
            omega2: robot.gravity_mps2 / robot.com_height_m,
            foot_half: robot.foot_half(),
            span: [l.max_step_length_m, l.max_step_width_m],
            leg_span: l.max_leg_span_m,
            separation: l.min_lateral_separation_m,
            swing_vel: l.max_swing_velocity_mps,
            min_ss: steps_of(l.min_single_support_s),
            min_ds: steps_of(l.min_double_support_s),
            max_ss: l
                .max_single_support_s
                .map(|m| ((m / t) + 1e-9).floor().max(1.0) as usize),
            collision,
            alternate: cfg.constraints.alternate_feet,
            omega: robot.omega(),
            terminal_margin: cfg.constraints.terminal_dcm_margin_m,
            terminal_centre: cfg.constraints.terminal_dcm_region
                == crate::config::TerminalRegion::Centre,
            w_slack: w.terminal_dcm_slack,
            w_balance: w.balance,
            w_track: w.tracking,
            s_pos: w.track_position,
            s_vel: w.track_velocity,
            s_acc: w.track_acceleration,
            s_mean: w.track_mean_velocity,
            w_jerk: w.jerk,
            cop_input: cfg.horizon.input == crate::config::PreviewInput::Cop,
            w_cop_rate: w.cop_rate,
            support_cuts: cfg.constraints.support_cuts,
            com_reach: l.max_com_offset_m,
            w_ss: w.single_support,
            w_step: w.step,
        };
        // Triple integrator, eq. (6), or the pendulum driven by its CoP.
        let cop_input = cfg.horizon.input == crate::config::PreviewInput::Cop;
        let (phi, gam) = if cop_input {
            preview::transition_cop(t, steps, robot.omega())
        } else {
            preview::transition(t, steps)
        };
        let mut model = WalkingModel {
            layout,
            k,
            phi,
            gam,
            structure: Structure {
                q: vec![0.0; layout.n],
                ..Structure::default()
            },
            lower: Vec::new(),
            upper: Vec::new(),
            var_lower: vec![f64::NEG_INFINITY; layout.n],
            var_upper: vec![f64::INFINITY; layout.n],
            q: vec![0.0; layout.n],
            r: 0.0,
            r_linear: 0.0,
            floor_valid: false,
        };
        let params = TickParams::default();
        let mut s = std::mem::take(&mut model.structure);
        model.emit(&params, &mut Setup(&mut s));
        let binary = |v: usize| layout.binaries().contains(&v);
        // The slacks' linear terms are ≥ 0 (σ ≥ 0, positive weight): the floor may leave them out.
        let slack = |v: usize| terminal && (v == layout.slack(0) || v == layout.slack(1));
        model.floor_valid = !s.negative_square
            && s.linear_vars.iter().all(|&v| binary(v) || slack(v))
            && s.p.iter().all(|&(i, j, _)| !binary(i) && !binary(j));
        model.structure = s;
        model.lower = model.structure.lower.clone();
        model.upper = model.structure.upper.clone();
        model.update(&params);
        model
    }

    /// Where each variable (jerks, support bounds, swing memory, binaries) sits in `x`.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Number of constraint rows.
    pub fn rows(&self) -> usize {
        self.lower.len()
    }

    /// The structure recorded at set-up (matrix triplets, row families).
    pub fn structure(&self) -> &Structure {
        &self.structure
    }

    /// Current row bounds.
    pub fn row_bounds(&self) -> (&[f64], &[f64]) {
        (&self.lower, &self.upper)
    }

    /// Current variable bounds.
    pub fn var_bounds(&self) -> (&[f64], &[f64]) {
        (&self.var_lower, &self.var_upper)
    }

    /// Mutable variable bounds (tests fix binaries or footholds through these).
    pub fn var_bounds_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        (&mut self.var_lower, &mut self.var_upper)
    }

    /// Current linear cost and constant.
    pub fn cost(&self) -> (&[f64], f64) {
        (&self.q, self.r)
    }

    /// Recomputes every number that depends on the robot state: row bounds, variable bounds, `q`,
    /// `r`. Does not allocate.
    pub fn update(&mut self, params: &TickParams) {
        let mut lower = std::mem::take(&mut self.lower);
        let mut upper = std::mem::take(&mut self.upper);
        let mut q = std::mem::take(&mut self.q);
        q.iter_mut().for_each(|v| *v = 0.0);
        let s = &self.structure;
        let mut em = Tick {
            lower: &mut lower,
            upper: &mut upper,
            q: &mut q,
            r: 0.0,
            r_linear: 0.0,
            cost_terms: &s.cost_terms,
            cost_ends: &s.cost_ends,
            row: 0,
            cost: 0,
        };
        self.emit(params, &mut em);
        debug_assert_eq!(
            em.row,
            s.lower.len(),
            "tick emitted a different number of rows"
        );
        debug_assert_eq!(em.cost, s.cost_ends.len(), "tick emitted a different cost");
        (self.r, self.r_linear) = (em.r, em.r_linear);
        self.lower = lower;
        self.upper = upper;
        self.q = q;
        self.update_var_bounds(params);
    }

    /// Writes every row and cost term. The sequence and the coefficients must not depend on
    /// `p` (only constants may): the tick path relies on it.
    fn emit<E: Emit>(&self, p: &TickParams, em: &mut E) {
        let lay = self.layout;
        let k = self.k;
        for s in 0..lay.slots {
            self.emit_shape(p, s, em);
            self.emit_admissibility(p, s, em);
            self.emit_leg_span(s, em);
            if k.collision {
                self.emit_collision(p, s, em);
            }
        }
        self.emit_min_durations(p, em);
        self.emit_max_single_support(p, em);
        self.emit_swing_velocity(p, em);
        for j in 1..=lay.steps {
            self.emit_cop(p, j, em);
        }
        if lay.terminal {
            self.emit_terminal_dcm(p, em);
        }
        self.emit_com_reach(p, em);
        self.emit_cost(p, em);
    }
}

#[cfg(test)]
mod tests;

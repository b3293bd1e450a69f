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
//! state holds from `t_k + j_s·T` until the next slot. Per slot: the support box `a, b ∈ R²`
//! (continuous), with collision avoidance the swing-foot memory `m ∈ [0, 1]` (1: the last foot
//! to lift off was the left one), and the binaries γ (double support), α₀, α₁, β₀, β₁ (events of
//! a and b in x and y) and δ (foot configuration). Per continuous step: the CoM jerk `u ∈ R²`.
//! The CoM state `ĥ = (h, ḣ, ḧ)` is condensed out (eq. 9): it is affine in the jerks.
//!
//! ## Forms used
//! With `e_s = α₀ + β₀` (an event occurs; by (18)–(19) it is 0 or 1) the lift-off and touchdown
//! indicators are linear: `L_s = (e_s + γ_{s−1} − γ_s)/2`, `D_s = (e_s − γ_{s−1} + γ_s)/2`.
//! Micro-steps are made *costly*, not infeasible: every contact change pays `weights.step`, which
//! a millimetre re-placement can never win back in tip-over cost.

mod expr;

pub use expr::{Expr, Family, Structure};

use expr::Emitter;

use crate::config::{ControllerConfig, RobotConfig};

/// Index of each variable of the MIQP.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    /// Continuous preview steps N.
    pub steps: usize,
    /// Continuous steps per binary slot.
    pub ratio: usize,
    /// Binary slots N / ratio.
    pub slots: usize,
    /// Whether the swing-foot memory `m` exists (collision avoidance).
    pub memory: bool,
    /// Number of variables.
    pub n: usize,
    cont_base: usize,
    cont_stride: usize,
    bin_base: usize,
}

/// Position of each binary inside a slot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bin {
    /// γ: 1 = double support.
    Gamma = 0,
    /// α₀: event of `a_x`.
    AlphaX = 1,
    /// α₁: event of `a_y`.
    AlphaY = 2,
    /// β₀: event of `b_x`.
    BetaX = 3,
    /// β₁: event of `b_y`.
    BetaY = 4,
    /// δ: foot configuration.
    Delta = 5,
}

/// Binaries per slot.
pub const BINS_PER_SLOT: usize = 6;

impl Layout {
    fn new(steps: usize, ratio: usize, memory: bool) -> Self {
        let slots = steps / ratio;
        let cont_base = 2 * steps;
        let cont_stride = if memory { 5 } else { 4 };
        // With memory, one extra variable holds m before the preview (the last swing foot).
        let bin_base = cont_base + cont_stride * slots + usize::from(memory);
        Layout {
            steps,
            ratio,
            slots,
            memory,
            n: bin_base + BINS_PER_SLOT * slots,
            cont_base,
            cont_stride,
            bin_base,
        }
    }

    /// Jerk of axis `axis` over the interval ending at continuous step `j` (1-based).
    pub fn u(&self, j: usize, axis: usize) -> usize {
        debug_assert!((1..=self.steps).contains(&j) && axis < 2);
        2 * (j - 1) + axis
    }

    /// Upper bound `a` of slot `s`, axis `axis`.
    pub fn a(&self, s: usize, axis: usize) -> usize {
        self.cont_base + self.cont_stride * s + axis
    }

    /// Lower bound `b` of slot `s`, axis `axis`.
    pub fn b(&self, s: usize, axis: usize) -> usize {
        self.cont_base + self.cont_stride * s + 2 + axis
    }

    /// Swing-foot memory of slot `s` (with collision avoidance).
    pub fn m(&self, s: usize) -> usize {
        debug_assert!(self.memory);
        self.cont_base + self.cont_stride * s + 4
    }

    /// Swing-foot memory before the preview (with collision avoidance).
    pub fn m_init(&self) -> usize {
        debug_assert!(self.memory);
        self.cont_base + self.cont_stride * self.slots
    }

    /// Binary `which` of slot `s`.
    pub fn bin(&self, s: usize, which: Bin) -> usize {
        self.bin_base + BINS_PER_SLOT * s + which as usize
    }

    /// Indices of all binaries, in time order.
    pub fn binaries(&self) -> std::ops::Range<usize> {
        self.bin_base..self.n
    }

    /// First continuous step of slot `s` (1-based), where its events happen.
    pub fn slot_start(&self, s: usize) -> usize {
        s * self.ratio + 1
    }

    /// Slot holding continuous step `j` (1-based).
    pub fn slot_of(&self, j: usize) -> usize {
        (j - 1) / self.ratio
    }
}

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
    collision: bool,
    alternate: bool,
    w_balance: f64,
    w_track: f64,
    s_pos: [f64; 2],
    s_vel: [f64; 2],
    s_acc: [f64; 2],
    w_jerk: f64,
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
        let layout = Layout::new(steps, ratio, collision);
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
            collision,
            alternate: cfg.constraints.alternate_feet,
            w_balance: w.balance,
            w_track: w.tracking,
            s_pos: w.track_position,
            s_vel: w.track_velocity,
            s_acc: w.track_acceleration,
            w_jerk: w.jerk,
            w_ss: w.single_support,
            w_step: w.step,
        };
        // Triple integrator, eq. (6).
        let a_h = [[1.0, t, t * t / 2.0], [0.0, 1.0, t], [0.0, 0.0, 1.0]];
        let b_h = [t * t * t / 6.0, t * t / 2.0, t];
        let mut phi = vec![[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]];
        for j in 1..=steps {
            phi.push(mat_mul(&a_h, &phi[j - 1]));
        }
        let mut gam = vec![[0.0; 3]; steps * steps];
        for j in 1..=steps {
            for l in 1..=j {
                gam[(j - 1) * steps + (l - 1)] = mat_vec(&phi[j - l], &b_h);
            }
        }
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
        model.emit(&params, &mut Emitter::Setup(&mut s));
        let binary = |v: usize| layout.binaries().contains(&v);
        model.floor_valid = !s.negative_square
            && s.linear_vars.iter().all(|&v| binary(v))
            && s.p.iter().all(|&(i, j, _)| !binary(i) && !binary(j));
        model.structure = s;
        model.lower = model.structure.lower.clone();
        model.upper = model.structure.upper.clone();
        model.update(&params);
        model
    }

    /// The variable layout.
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
        let mut r = 0.0;
        let mut r_linear = 0.0;
        {
            let mut em = Emitter::Tick {
                lower: &mut lower,
                upper: &mut upper,
                q: &mut q,
                r: &mut r,
                r_linear: &mut r_linear,
                row: 0,
            };
            self.emit(params, &mut em);
            if let Emitter::Tick { row, .. } = em {
                debug_assert_eq!(row, lower.len(), "tick emitted a different number of rows");
            }
        }
        self.lower = lower;
        self.upper = upper;
        self.q = q;
        self.r = r;
        self.r_linear = r_linear;
        self.update_var_bounds(params);
    }

    /// The support widths `a − b` of every slot and axis lie in `[0, span]`: (17) gives `b ≤ a`,
    /// (20) `a − b ≤ span·γ`. For the node solver's certified bound
    /// ([`miqp::BranchAndBound::set_difference_boxes`]).
    pub fn difference_boxes(&self) -> Vec<miqp::DifferenceBox> {
        let lay = self.layout;
        let mut out = Vec::with_capacity(2 * lay.slots);
        for s in 0..lay.slots {
            for axis in 0..2 {
                out.push(miqp::DifferenceBox {
                    i: lay.a(s, axis),
                    j: lay.b(s, axis),
                    lower: 0.0,
                    upper: self.k.span[axis],
                });
            }
        }
        out
    }

    /// The foot-configuration binaries δ of every slot, for the branch-and-bound to branch on
    /// only once the contact binaries (γ, α, β) are integral
    /// ([`miqp::BranchAndBound::set_branch_last`]). The relaxation leaves δ fractional
    /// early in the preview while the timing is still open; branching on it there splits the
    /// tree into halves of nearly the same bound, whereas with the timing fixed δ is mostly
    /// integral already. Measured cold on the ticks that set the benchmark's p99 and max
    /// (bench/README.md): push_forward_080N tick 11 617 → 83 nodes, tick 12 225 → 39,
    /// walk_forward tick 30 215 → 59 (SCIP: 121, 7 and 43).
    pub fn branch_last(&self) -> Vec<usize> {
        (0..self.layout.slots)
            .map(|s| self.layout.bin(s, Bin::Delta))
            .collect()
    }

    /// How this tick's variables and rows reappear one control period later, for the
    /// branch-and-bound's tree reuse ([`miqp::BranchAndBound::shift_tree`]); `None`
    /// unless the binaries live on the control grid (`ratio == 1`: only then does the next tick
    /// see the same slots, one earlier).
    ///
    /// Variables: the jerk of step `j ≥ 2` becomes that of step `j − 1`; the support bounds,
    /// swing-foot memory and binaries of slot `s ≥ 1` those of slot `s − 1`; the memory of slot
    /// 0 becomes the memory before the preview; step 1 and slot 0 leave. Rows: a row maps to the
    /// row of the same family whose coefficients on the shifted variables are the same (the
    /// condensed CoM makes the CoP rows time-invariant in the jerks), when that row is unique;
    /// terms on leaving variables become constants of the new row. The map is a hint (see
    /// [`miqp::Shift`]): a row without a match simply carries no multiplier over.
    pub fn tick_shift(&self) -> Option<miqp::Shift> {
        use miqp::Shift;
        use std::collections::HashMap;
        let lay = self.layout;
        if lay.ratio != 1 {
            return None;
        }
        let mut var = vec![Shift::NONE; lay.n];
        for j in 2..=lay.steps {
            for axis in 0..2 {
                var[lay.u(j, axis)] = lay.u(j - 1, axis);
            }
        }
        for s in 1..lay.slots {
            for axis in 0..2 {
                var[lay.a(s, axis)] = lay.a(s - 1, axis);
                var[lay.b(s, axis)] = lay.b(s - 1, axis);
            }
            if lay.memory {
                var[lay.m(s)] = lay.m(s - 1);
            }
            for k in 0..BINS_PER_SLOT {
                var[lay.bin_base + BINS_PER_SLOT * s + k] =
                    lay.bin_base + BINS_PER_SLOT * (s - 1) + k;
            }
        }
        if lay.memory && lay.slots > 0 {
            var[lay.m(0)] = lay.m_init();
        }
        let mut has_source = vec![false; lay.n];
        for &t in var.iter().filter(|&&t| t != Shift::NONE) {
            has_source[t] = true;
        }
        // Row signatures: family and the quantised coefficients on the variables both ticks
        // share (old rows in new indices).
        let rows = self.rows();
        let mut terms: Vec<Vec<(usize, i64)>> = vec![Vec::new(); rows];
        let mut old_terms: Vec<Vec<(usize, i64)>> = vec![Vec::new(); rows];
        let quantise = |c: f64| (c * 1e12).round().clamp(-9e18, 9e18) as i64;
        for &(r, v, c) in &self.structure.a {
            if c == 0.0 {
                continue;
            }
            if has_source[v] {
                terms[r].push((v, quantise(c)));
            }
            if var[v] != Shift::NONE {
                old_terms[r].push((var[v], quantise(c)));
            }
        }
        let mut by_key: HashMap<(u8, Vec<(usize, i64)>), usize> = HashMap::new();
        for (r, mut t) in terms.into_iter().enumerate() {
            t.sort_unstable();
            if t.is_empty() {
                continue;
            }
            let key = (self.structure.family[r] as u8, t);
            // Ambiguous signatures map nowhere.
            by_key
                .entry(key)
                .and_modify(|e| *e = Shift::NONE)
                .or_insert(r);
        }
        let mut row = vec![Shift::NONE; rows];
        let mut taken = vec![false; rows];
        for (r, mut t) in old_terms.into_iter().enumerate() {
            t.sort_unstable();
            if t.is_empty() {
                continue;
            }
            if let Some(&to) = by_key.get(&(self.structure.family[r] as u8, t)) {
                if to != Shift::NONE && !std::mem::replace(&mut taken[to], true) {
                    row[r] = to;
                }
            }
        }
        Some(Shift {
            var,
            row,
            dropped: BINS_PER_SLOT,
        })
    }

    /// A constant `c₀` with `f(x) ≥ c₀ + Σ_j q_j x_j` over the binaries `j`, for every `x`: the
    /// cost is a sum of weighted squares (≥ 0) free of binaries plus terms linear in the
    /// binaries, so `c₀` is the constant of those linear terms. `-∞` if the cost is not of that
    /// shape (checked at set-up: no negative weight, no binary in a square, nothing but binaries
    /// in a linear term). The branch-and-bound prunes nodes with it before any QP
    /// ([`miqp::BranchAndBound::update_objective_floor`]).
    pub fn objective_floor(&self) -> f64 {
        if self.floor_valid {
            self.r_linear
        } else {
            f64::NEG_INFINITY
        }
    }

    /// Rows of `x` that are violated by more than `tol`, with their family.
    pub fn violations(&self, x: &[f64], tol: f64) -> Vec<(usize, Family, f64)> {
        let mut act = vec![0.0; self.rows()];
        for &(r, c, v) in &self.structure.a {
            act[r] += v * x[c];
        }
        let mut out = Vec::new();
        for (r, &v) in act.iter().enumerate() {
            let viol = (self.lower[r] - v).max(v - self.upper[r]);
            if viol > tol {
                out.push((r, self.structure.family[r], viol));
            }
        }
        for (i, &xi) in x.iter().enumerate() {
            let viol = (self.var_lower[i] - xi).max(xi - self.var_upper[i]);
            if viol > tol {
                out.push((usize::MAX - i, Family::MinDuration, viol));
            }
        }
        out
    }

    /// Objective `½xᵀPx + qᵀx + r` at `x`.
    pub fn objective(&self, x: &[f64]) -> f64 {
        let mut v = self.r;
        for (i, &qi) in self.q.iter().enumerate() {
            v += qi * x[i];
        }
        for &(r, c, p) in &self.structure.p {
            v += if r == c {
                0.5 * p * x[r] * x[r]
            } else {
                p * x[r] * x[c]
            };
        }
        v
    }

    // ----- CoM preview (eq. 9) ---------------------------------------------------------------

    /// Component `c` (0 position, 1 velocity, 2 acceleration) of the CoM state of axis `axis` at
    /// continuous step `j` (0 = now).
    pub fn com_expr(&self, params: &TickParams, j: usize, axis: usize, c: usize) -> Expr {
        let x0 = &params.com[axis];
        let phi = &self.phi[j];
        let mut e = Expr::konst(phi[c][0] * x0[0] + phi[c][1] * x0[1] + phi[c][2] * x0[2]);
        let n = self.layout.steps;
        for l in 1..=j {
            e.add(self.layout.u(l, axis), self.gam[(j - 1) * n + (l - 1)][c]);
        }
        e
    }

    /// CoP `p = h − ḧ/ω²` of axis `axis` at continuous step `j`.
    pub fn cop_expr(&self, params: &TickParams, j: usize, axis: usize) -> Expr {
        let mut e = self.com_expr(params, j, axis, 0);
        e.add_expr(&self.com_expr(params, j, axis, 2), -1.0 / self.k.omega2);
        e
    }

    // ----- contact-state expressions -------------------------------------------------------

    /// `a` of slot `s` on `axis` (slot −1, i.e. `s == None`, is the current state).
    fn a_at(&self, p: &TickParams, s: Option<usize>, axis: usize) -> Expr {
        match s {
            Some(s) => Expr::var(self.layout.a(s, axis), 1.0),
            None => Expr::konst(p.a0[axis]),
        }
    }

    fn b_at(&self, p: &TickParams, s: Option<usize>, axis: usize) -> Expr {
        match s {
            Some(s) => Expr::var(self.layout.b(s, axis), 1.0),
            None => Expr::konst(p.b0[axis]),
        }
    }

    fn bin_at(&self, s: usize, which: Bin) -> Expr {
        Expr::var(self.layout.bin(s, which), 1.0)
    }

    /// γ of slot `s`, or the current γ for `None`.
    fn gamma_at(&self, p: &TickParams, s: Option<usize>) -> Expr {
        match s {
            Some(s) => self.bin_at(s, Bin::Gamma),
            None => Expr::konst(f64::from(u8::from(p.double_support))),
        }
    }

    fn delta_at(&self, p: &TickParams, s: Option<usize>) -> Expr {
        match s {
            Some(s) => self.bin_at(s, Bin::Delta),
            None => Expr::konst(f64::from(u8::from(p.delta))),
        }
    }

    /// `e_s = α₀ + β₀`: an event occurs at slot `s`.
    fn event(&self, s: usize) -> Expr {
        self.bin_at(s, Bin::AlphaX)
            .plus(&self.bin_at(s, Bin::BetaX), 1.0)
    }

    /// Lift-off indicator `L_s = (e_s + γ_{s−1} − γ_s)/2`.
    fn liftoff(&self, p: &TickParams, s: usize) -> Expr {
        let mut e = Expr::new();
        e.add_expr(&self.event(s), 0.5);
        e.add_expr(&self.gamma_at(p, prev(s)), 0.5);
        e.add_expr(&self.gamma_at(p, Some(s)), -0.5);
        e
    }

    /// Touchdown indicator `D_s = (e_s − γ_{s−1} + γ_s)/2`.
    fn touchdown(&self, p: &TickParams, s: usize) -> Expr {
        let mut e = Expr::new();
        e.add_expr(&self.event(s), 0.5);
        e.add_expr(&self.gamma_at(p, prev(s)), -0.5);
        e.add_expr(&self.gamma_at(p, Some(s)), 0.5);
        e
    }

    fn memory_at(&self, s: Option<usize>) -> Expr {
        match s {
            Some(s) => Expr::var(self.layout.m(s), 1.0),
            None => Expr::var(self.layout.m_init(), 1.0),
        }
    }

    /// `a + b` of slot `s` (or now) on `axis`.
    fn sum_at(&self, p: &TickParams, s: Option<usize>, axis: usize) -> Expr {
        self.a_at(p, s, axis).plus(&self.b_at(p, s, axis), 1.0)
    }

    // ----- the problem, in one fixed order ------------------------------------------------

    /// Writes every row and cost term. The sequence and the coefficients must not depend on
    /// `p` (only constants may): the tick path relies on it.
    fn emit(&self, p: &TickParams, em: &mut Emitter<'_>) {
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
        self.emit_swing_velocity(p, em);
        for j in 1..=lay.steps {
            self.emit_cop(p, j, em);
        }
        self.emit_cost(p, em);
    }

    /// Shape constraints (15)–(19).
    fn emit_shape(&self, p: &TickParams, s: usize, em: &mut Emitter<'_>) {
        let lay = self.layout;
        for axis in 0..2 {
            let (alpha, beta) = if axis == 0 {
                (Bin::AlphaX, Bin::BetaX)
            } else {
                (Bin::AlphaY, Bin::BetaY)
            };
            // (15) a changes only at its event: |a_s − a_{s−1}| ≤ M α_s; the largest change of a
            // bound at one event is the largest distance between the feet on that axis.
            let m = self.k.span[axis];
            let da = self
                .a_at(p, Some(s), axis)
                .plus(&self.a_at(p, prev(s), axis), -1.0);
            em.abs_le(Family::ShapeEvent, &da, &Expr::var(lay.bin(s, alpha), m));
            let db = self
                .b_at(p, Some(s), axis)
                .plus(&self.b_at(p, prev(s), axis), -1.0);
            em.abs_le(Family::ShapeEvent, &db, &Expr::var(lay.bin(s, beta), m));
            // (15) events are isolated: no event of the same bound at two adjacent instants.
            if s + 1 < lay.slots && lay.ratio == 1 {
                em.le(
                    Family::ShapeEvent,
                    &self.bin_at(s, alpha).plus(&self.bin_at(s + 1, alpha), 1.0),
                    1.0,
                );
                em.le(
                    Family::ShapeEvent,
                    &self.bin_at(s, beta).plus(&self.bin_at(s + 1, beta), 1.0),
                    1.0,
                );
            }
            // (17) b ≤ a.
            em.ge(
                Family::ShapeOrder,
                &self
                    .a_at(p, Some(s), axis)
                    .plus(&self.b_at(p, Some(s), axis), -1.0),
                0.0,
            );
            // (18) only one of a_i, b_i changes at a time.
            em.le(
                Family::ShapeExclusive,
                &self.bin_at(s, alpha).plus(&self.bin_at(s, beta), 1.0),
                1.0,
            );
        }
        // (19) α₀ + β₀ = α₁ + β₁.
        let mut e = self.event(s);
        e.add_expr(&self.bin_at(s, Bin::AlphaY), -1.0);
        e.add_expr(&self.bin_at(s, Bin::BetaY), -1.0);
        em.eq(Family::ShapeBothDirections, &e, 0.0);
    }

    /// Admissibility constraints (20)–(24).
    fn emit_admissibility(&self, p: &TickParams, s: usize, em: &mut Emitter<'_>) {
        let g = self.gamma_at(p, Some(s));
        let g_prev = self.gamma_at(p, prev(s));
        // (20) single support ⇒ a = b: a_i − b_i ≤ M_i γ.
        for axis in 0..2 {
            let mut e = self
                .a_at(p, Some(s), axis)
                .plus(&self.b_at(p, Some(s), axis), -1.0);
            e.add_expr(&g, -self.k.span[axis]);
            em.le(Family::SingleSupport, &e, 0.0);
        }
        // (21)–(22) γ_s = γ_{s−1} XOR e_s.
        let ev = self.event(s);
        em.le(
            Family::Alternation,
            &g.plus(&g_prev, -1.0).plus(&ev, -1.0),
            0.0,
        );
        em.ge(
            Family::Alternation,
            &g.plus(&g_prev, -1.0).plus(&ev, 1.0),
            0.0,
        );
        em.ge(
            Family::Alternation,
            &g.plus(&g_prev, 1.0).plus(&ev, -1.0),
            0.0,
        );
        em.le(
            Family::Alternation,
            &g.plus(&g_prev, 1.0).plus(&ev, 1.0),
            2.0,
        );
        // (23) γ_{s−1} = 1 ⇒ δ_s = δ_{s−1}: |δ_s − δ_{s−1}| ≤ 1 − γ_{s−1}.
        let dd = self
            .delta_at(p, Some(s))
            .plus(&self.delta_at(p, prev(s)), -1.0);
        let slack = Expr::konst(1.0).plus(&g_prev, -1.0);
        em.abs_le(Family::DeltaHold, &dd, &slack);
        // (24) δ = 1 ⇒ α₀ = α₁, β₀ = β₁; δ = 0 ⇒ α₀ = β₁, β₀ = α₁.
        let d = self.delta_at(p, Some(s));
        let not_d = Expr::konst(1.0).plus(&d, -1.0);
        let pairs_same = [(Bin::AlphaX, Bin::AlphaY), (Bin::BetaX, Bin::BetaY)];
        let pairs_cross = [(Bin::AlphaX, Bin::BetaY), (Bin::BetaX, Bin::AlphaY)];
        for (x, y) in pairs_same {
            let diff = self.bin_at(s, x).plus(&self.bin_at(s, y), -1.0);
            em.abs_le(Family::DeltaCoupling, &diff, &not_d);
        }
        for (x, y) in pairs_cross {
            let diff = self.bin_at(s, x).plus(&self.bin_at(s, y), -1.0);
            em.abs_le(Family::DeltaCoupling, &diff, &d);
        }
    }

    /// Leg span (4): `(a_x − b_x) + (a_y − b_y) ≤ span·γ` (the per-axis limits are in (20)).
    fn emit_leg_span(&self, s: usize, em: &mut Emitter<'_>) {
        let lay = self.layout;
        let mut e = Expr::new();
        for axis in 0..2 {
            e.add(lay.a(s, axis), 1.0).add(lay.b(s, axis), -1.0);
        }
        e.add(lay.bin(s, Bin::Gamma), -self.k.leg_span);
        em.le(Family::LegSpan, &e, 0.0);
    }

    /// Collision avoidance: separation in double support, no crossing, alternation.
    fn emit_collision(&self, p: &TickParams, s: usize, em: &mut Emitter<'_>) {
        let lay = self.layout;
        // a_y − b_y ≥ sep·γ.
        let mut e = Expr::new();
        e.add(lay.a(s, 1), 1.0)
            .add(lay.b(s, 1), -1.0)
            .add(lay.bin(s, Bin::Gamma), -self.k.separation);
        em.ge(Family::Separation, &e, 0.0);
        let m = self.memory_at(Some(s));
        let m_prev = self.memory_at(prev(s));
        let lift = self.liftoff(p, s);
        let touch = self.touchdown(p, s);
        let one = Expr::konst(1.0);
        // m changes only at a lift-off: |m_s − m_{s−1}| ≤ L_s.
        em.abs_le(Family::NoCrossing, &m.plus(&m_prev, -1.0), &lift);
        // At a lift-off, m records the side that lifted: the left foot holds a_y, so lifting it
        // changes a_y (α₁ = 1). |m_s − α₁| ≤ 1 − L_s.
        let ay = self.bin_at(s, Bin::AlphaY);
        em.abs_le(
            Family::NoCrossing,
            &m.plus(&ay, -1.0),
            &one.plus(&lift, -1.0),
        );
        // At a touchdown the foot in the air lands on its own side: left ⇒ a_y rises (α₁ = 1).
        em.abs_le(
            Family::NoCrossing,
            &m.plus(&ay, -1.0),
            &one.plus(&touch, -1.0),
        );
        if self.k.alternate {
            // At a lift-off the other foot than last time lifts: |m_s + m_{s−1} − 1| ≤ 1 − L_s.
            let e = m.plus(&m_prev, 1.0).plus(&one, -1.0);
            em.abs_le(Family::AlternateFeet, &e, &one.plus(&lift, -1.0));
        }
    }

    /// Minimum single and double support durations (4), inside the preview, in the aggregated
    /// form of minimum up/down times in unit commitment: for every slot `s2`, the lift-offs of the
    /// slots `s` whose single support would still hold at `s2` (`(s2 − s)·ratio < min_ss`) are at
    /// most one, and then `γ_{s2} = 0`: `Σ_s L_s + γ_{s2} ≤ 1` (likewise `Σ_s D_s ≤ γ_{s2}` for
    /// the touchdowns and double support). Two lift-offs in such a window would need a double
    /// support between them inside the first one's single support, so the rows hold for every
    /// gait. They imply the pairwise form `L_s + γ_{s2} ≤ 1` (every `L_s ≥ 0` by (21)–(22)) and
    /// cut off the relaxation's half-steps that it lets through (measured on the benchmark: 0.83×
    /// the nodes warm, 0.85× cold; README "Performance"); the pairwise rows stay for the
    /// propagation. Windows reaching into the history become variable bounds (see
    /// `update_var_bounds`).
    fn emit_min_durations(&self, p: &TickParams, em: &mut Emitter<'_>) {
        let lay = self.layout;
        for s2 in 0..lay.slots {
            let g2 = self.gamma_at(p, Some(s2));
            // The slots before s2 whose phase (single: min_ss, double: min_ds) covers s2.
            let first = |min: usize| (0..s2).find(|&s| (s2 - s) * lay.ratio < min);
            if let Some(first) = first(self.k.min_ss) {
                let mut e = g2.clone();
                for s in first..=s2 {
                    e.add_expr(&self.liftoff(p, s), 1.0);
                }
                em.le(Family::MinDuration, &e, 1.0);
            }
            if let Some(first) = first(self.k.min_ds) {
                let mut e = Expr::new().plus(&g2, -1.0);
                for s in first..=s2 {
                    e.add_expr(&self.touchdown(p, s), 1.0);
                }
                em.le(Family::MinDuration, &e, 0.0);
            }
        }
        // The pairwise form too, `L_s + γ_{s2} ≤ 1` and `D_s ≤ γ_{s2}`: implied by the rows above
        // in the relaxation, but the propagation (activity bounds, row by row) fixes γ_{s2} from
        // a known lift-off only with it, since in the aggregated row the γ's telescope away
        // (measured: without it, standing ticks solve 21 node QPs instead of 13).
        for s in 0..lay.slots {
            for s2 in s + 1..lay.slots {
                let gap = (s2 - s) * lay.ratio;
                let g2 = self.gamma_at(p, Some(s2));
                if gap < self.k.min_ss {
                    em.le(Family::MinDuration, &self.liftoff(p, s).plus(&g2, 1.0), 1.0);
                }
                if gap < self.k.min_ds {
                    em.le(
                        Family::MinDuration,
                        &self.touchdown(p, s).plus(&g2, -1.0),
                        0.0,
                    );
                }
            }
        }
    }

    /// Swing-foot velocity (4)–(5): the swing foot moves `(a + b)` by its displacement between
    /// the last double support before a lift-off and the touchdown; it must not exceed
    /// `v̄ × single-support time`. Pairs (lift-off, touchdown) inside the preview, and the current
    /// single support (lift-off in the history) against each touchdown in the preview.
    fn emit_swing_velocity(&self, p: &TickParams, em: &mut Emitter<'_>) {
        let lay = self.layout;
        let k = self.k;
        for axis in 0..2 {
            let m_axis = k.span[axis];
            let max_disp = 2.0 * m_axis;
            // Inside the preview: lift-off at s1, touchdown at s2, no touchdown in between.
            for s1 in 0..lay.slots {
                for s2 in s1 + 1..lay.slots {
                    let d = (s2 - s1) * lay.ratio;
                    let allowed = k.swing_vel * d as f64 * k.period;
                    if d < k.min_ss || allowed >= max_disp {
                        continue;
                    }
                    // |Δ(a+b)| over slots s1−1..s2 is at most (s2 − s1 + 1) events × m_axis.
                    let big_m = (s2 - s1 + 1) as f64 * m_axis;
                    let disp = self
                        .sum_at(p, Some(s2), axis)
                        .plus(&self.sum_at(p, prev(s1), axis), -1.0);
                    // allowed + big_m·(2 − L_{s1} − D_{s2} + Σ D between).
                    let mut rhs = Expr::konst(allowed + 2.0 * big_m);
                    rhs.add_expr(&self.liftoff(p, s1), -big_m);
                    rhs.add_expr(&self.touchdown(p, s2), -big_m);
                    for s3 in s1 + 1..s2 {
                        rhs.add_expr(&self.touchdown(p, s3), big_m);
                    }
                    em.abs_le(Family::SwingVelocity, &disp, &rhs);
                }
            }
            // Current single support (lift-off `phase_steps` ago) against each touchdown.
            for s in 0..lay.slots {
                let big_m = (s + 2) as f64 * m_axis;
                let in_ss = !p.double_support && p.phase_steps != u32::MAX;
                let elapsed = if in_ss {
                    (p.phase_steps as usize + lay.slot_start(s)) as f64 * k.period
                } else {
                    f64::INFINITY
                };
                let allowed = (k.swing_vel * elapsed).min(2.0 * big_m);
                // Outside single support the origin is meaningless: keep it out of the row.
                let origin = if in_ss { p.swing_origin_sum[axis] } else { 0.0 };
                let disp = self
                    .sum_at(p, Some(s), axis)
                    .plus(&Expr::konst(origin), -1.0);
                let mut rhs = Expr::konst(allowed + big_m);
                rhs.add_expr(&self.touchdown(p, s), -big_m);
                for s3 in 0..s {
                    rhs.add_expr(&self.touchdown(p, s3), big_m);
                }
                em.abs_le(Family::SwingVelocity, &disp, &rhs);
            }
        }
    }

    /// CoP (2) at continuous step `j`: inside the box of the support that holds on the interval
    /// it closes and on the one it opens, so the support never changes under a CoP outside it.
    fn emit_cop(&self, p: &TickParams, j: usize, em: &mut Emitter<'_>) {
        let lay = self.layout;
        let s = lay.slot_of(j);
        let before = if j == lay.slot_start(s) {
            prev(s)
        } else {
            Some(s)
        };
        for axis in 0..2 {
            let cop = self.cop_expr(p, j, axis);
            let fh = self.k.foot_half[axis];
            let mut boxes = [Some(Some(s)), None];
            if before != Some(s) {
                boxes[1] = Some(before);
            }
            for slot in boxes.into_iter().flatten() {
                em.le(Family::Cop, &cop.plus(&self.a_at(p, slot, axis), -1.0), fh);
                em.ge(Family::Cop, &cop.plus(&self.b_at(p, slot, axis), -1.0), -fh);
            }
        }
    }

    /// Cost (13): `ω_b J_b + ω_w J_w + q`.
    fn emit_cost(&self, p: &TickParams, em: &mut Emitter<'_>) {
        let lay = self.layout;
        let k = self.k;
        for j in 1..=lay.steps {
            let s = lay.slot_of(j);
            for axis in 0..2 {
                // J_b (11): CoP to the centre (a + b)/2 of the support.
                let mut e = self.cop_expr(p, j, axis);
                e.add(lay.a(s, axis), -0.5).add(lay.b(s, axis), -0.5);
                em.square(k.w_balance, &e);
                // J_w (12): S(ĥ − ĥ_ref); the position reference moves with the velocity one.
                let t = j as f64 * k.period;
                let refs = [p.com[axis][0] + p.vel_ref[axis] * t, p.vel_ref[axis], 0.0];
                let weights = [k.s_pos[axis], k.s_vel[axis], k.s_acc[axis]];
                for c in 0..3 {
                    if weights[c] > 0.0 {
                        let e = self
                            .com_expr(p, j, axis, c)
                            .plus(&Expr::konst(refs[c]), -1.0);
                        em.square(k.w_track * weights[c], &e);
                    }
                }
                // q: jerk regulariser.
                em.square(k.w_jerk, &Expr::var(lay.u(j, axis), 1.0));
            }
            // q: preference for double support, per step in single support.
            em.linear(&Expr::konst(k.w_ss).plus(&self.gamma_at(p, Some(s)), -k.w_ss));
        }
        // q: a cost per contact change (no micro-steps).
        for s in 0..lay.slots {
            em.linear(&Expr::new().plus(&self.event(s), k.w_step));
        }
    }

    /// Variable bounds: binaries in [0, 1], tightened by the history (minimum durations that
    /// started before the preview, isolated events, δ held through the current double support);
    /// the memory before the preview fixed to the last swing foot when known.
    fn update_var_bounds(&mut self, p: &TickParams) {
        let lay = self.layout;
        self.var_lower
            .iter_mut()
            .for_each(|v| *v = f64::NEG_INFINITY);
        self.var_upper.iter_mut().for_each(|v| *v = f64::INFINITY);
        for i in lay.binaries() {
            self.var_lower[i] = 0.0;
            self.var_upper[i] = 1.0;
        }
        // The bounds a, b move by at most `span` per event (15), and with one slot per step the
        // events of a bound are isolated (15), so slots 0..=s hold at most ⌈(s + 1)/2⌉ of them
        // (else s + 1). These boxes are implied by the rows (the feasible set is the same); they
        // make every variable without curvature bounded, which the node solver's certified
        // bound needs, and the narrower they are the tighter that bound (`miqp::dual`).
        for s in 0..lay.slots {
            let events = if lay.ratio == 1 { s / 2 + 1 } else { s + 1 };
            for axis in 0..2 {
                let reach = events as f64 * self.k.span[axis];
                let (a, b) = (lay.a(s, axis), lay.b(s, axis));
                self.var_lower[a] = p.a0[axis] - reach;
                self.var_upper[a] = p.a0[axis] + reach;
                self.var_lower[b] = p.b0[axis] - reach;
                self.var_upper[b] = p.b0[axis] + reach;
            }
        }
        if lay.memory {
            for s in 0..lay.slots {
                self.var_lower[lay.m(s)] = 0.0;
                self.var_upper[lay.m(s)] = 1.0;
            }
            let (lo, hi) = match p.last_swing_left {
                Some(true) => (1.0, 1.0),
                Some(false) => (0.0, 0.0),
                None => (0.0, 1.0),
            };
            self.var_lower[lay.m_init()] = lo;
            self.var_upper[lay.m_init()] = hi;
        }
        if p.phase_steps != u32::MAX {
            let n = p.phase_steps as usize;
            for s in 0..lay.slots {
                // The current phase would end at slot s after n + j_s steps.
                let len = n + lay.slot_start(s);
                let g = lay.bin(s, Bin::Gamma);
                if !p.double_support && len < self.k.min_ss {
                    self.var_upper[g] = 0.0;
                }
                if p.double_support && len < self.k.min_ds {
                    self.var_lower[g] = 1.0;
                }
            }
            // Slot 0's events happen one step after this instant, whatever the slot length.
            if n == 0 {
                let bins = [Bin::AlphaX, Bin::AlphaY, Bin::BetaX, Bin::BetaY];
                for (i, b) in bins.into_iter().enumerate() {
                    if p.last_event[i] {
                        self.var_upper[lay.bin(0, b)] = 0.0;
                    }
                }
            }
        }
    }
}

fn prev(s: usize) -> Option<usize> {
    s.checked_sub(1)
}

fn mat_mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

fn mat_vec(a: &[[f64; 3]; 3], v: &[f64; 3]) -> [f64; 3] {
    let mut out = [0.0; 3];
    for i in 0..3 {
        out[i] = (0..3).map(|k| a[i][k] * v[k]).sum();
    }
    out
}

impl WalkingModel {
    /// The MIQP with the current numbers, in the solver's generic form (allocates: set-up and
    /// `--dump-miqp` only).
    pub fn problem(&self) -> miqp::Problem {
        use miqp::SparseMatrix;
        let n = self.layout.n;
        let m = self.rows();
        let split = |t: &[(usize, usize, f64)]| {
            let rows: Vec<usize> = t.iter().map(|e| e.0).collect();
            let cols: Vec<usize> = t.iter().map(|e| e.1).collect();
            let vals: Vec<f64> = t.iter().map(|e| e.2).collect();
            (rows, cols, vals)
        };
        let (pr, pc, pv) = split(&self.structure.p);
        let (ar, ac, av) = split(&self.structure.a);
        miqp::Problem {
            n,
            p: SparseMatrix::upper_triangular_from_triplets(n, &pr, &pc, &pv)
                .expect("model Hessian is upper triangular"),
            q: self.q.clone(),
            r: self.r,
            a: SparseMatrix::from_triplets(m, n, &ar, &ac, &av).expect("model rows are in range"),
            lower: self.lower.clone(),
            upper: self.upper.clone(),
            var_lower: self.var_lower.clone(),
            var_upper: self.var_upper.clone(),
            binary: self.layout.binaries().collect(),
        }
    }
}
#[cfg(test)]
mod tests;

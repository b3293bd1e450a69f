//! Affine expressions over the MIQP variables and the emitter that turns rows and cost terms into
//! problem data.
//!
//! The model writes every row and cost term through one function, [`super::WalkingModel::emit`], in
//! a fixed order. At set-up the [`Emitter`] records the structure (matrix coefficients, which
//! never depend on the robot state); at every tick it only recomputes the numbers that do (row
//! bounds, linear cost, constant), in place, without allocating.

use heapless::Vec as HVec;

/// Most terms an expression can hold. The longest rows are the swing-velocity ones: four
/// bounds and up to four binaries per slot of the preview; a CoP sample needs N jerks plus four
/// bounds.
pub const MAX_TERMS: usize = 4 * shared_types::MAX_PREVIEW + 32;

/// `Σ coef·x[var] + constant`.
#[derive(Clone, Debug, Default)]
pub struct Expr {
    /// The variable terms `(index, coefficient)`; an index may appear more than once.
    pub terms: HVec<(usize, f64), MAX_TERMS>,
    /// The constant part.
    pub constant: f64,
}

impl Expr {
    /// The zero expression.
    pub fn new() -> Self {
        Expr::default()
    }

    /// A constant.
    pub fn konst(c: f64) -> Self {
        Expr {
            terms: HVec::new(),
            constant: c,
        }
    }

    /// `coef · x[var]`.
    pub fn var(var: usize, coef: f64) -> Self {
        let mut e = Expr::new();
        e.add(var, coef);
        e
    }

    /// Adds `coef · x[var]` (kept even when `coef` is zero, so the structure never depends on data).
    pub fn add(&mut self, var: usize, coef: f64) -> &mut Self {
        self.terms
            .push((var, coef))
            .expect("model expression exceeds MAX_TERMS");
        self
    }

    /// Adds a constant.
    pub fn add_const(&mut self, c: f64) -> &mut Self {
        self.constant += c;
        self
    }

    /// Adds `scale · other`.
    pub fn add_expr(&mut self, other: &Expr, scale: f64) -> &mut Self {
        for &(v, c) in other.terms.iter() {
            self.add(v, c * scale);
        }
        self.constant += scale * other.constant;
        self
    }

    /// `self + scale · other` as a new expression.
    pub fn plus(&self, other: &Expr, scale: f64) -> Expr {
        let mut e = self.clone();
        e.add_expr(other, scale);
        e
    }

    /// Value at `x`.
    pub fn eval(&self, x: &[f64]) -> f64 {
        self.constant + self.terms.iter().map(|&(v, c)| c * x[v]).sum::<f64>()
    }
}

/// Which constraint family of the paper (or of ours) a row belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Family {
    /// (15): a bound changes only at its event; events are isolated.
    ShapeEvent,
    /// (17): `b ≤ a`.
    ShapeOrder,
    /// (18): one of `a_i`, `b_i` changes at a time.
    ShapeExclusive,
    /// (19): a change in one direction goes with a change in the other.
    ShapeBothDirections,
    /// (20): single support ⇒ `a = b`.
    SingleSupport,
    /// (21)–(22): γ toggles iff an event occurs.
    Alternation,
    /// (23): δ is held through double support.
    DeltaHold,
    /// (24): δ couples which bounds change.
    DeltaCoupling,
    /// (2): CoP inside the support bounding box.
    Cop,
    /// (4): leg span.
    LegSpan,
    /// (4): minimum single/double support durations.
    MinDuration,
    /// (4)–(5): swing-foot velocity (step size ≤ v̄ × single-support time).
    SwingVelocity,
    /// Ours: lateral separation of the feet in double support.
    Separation,
    /// Ours: the feet never cross (memory of the swing foot).
    NoCrossing,
    /// Ours: the swing foot alternates.
    AlternateFeet,
    /// Ours: the DCM at the end of the preview lies inside the last support box (softened).
    TerminalDcm,
}

/// Where the emitted data goes.
pub enum Emitter<'a> {
    /// Set-up: record everything.
    Setup(&'a mut Structure),
    /// A tick: recompute bounds, linear cost and constant in place.
    Tick {
        /// Row lower bounds.
        lower: &'a mut [f64],
        /// Row upper bounds.
        upper: &'a mut [f64],
        /// Linear cost.
        q: &'a mut [f64],
        /// Constant cost.
        r: &'a mut f64,
        /// The part of `r` from linear terms ([`Emitter::linear`]).
        r_linear: &'a mut f64,
        /// Next row to write.
        row: usize,
    },
}

/// The problem structure recorded at set-up (allocates; only used once).
#[derive(Default, Debug, Clone)]
pub struct Structure {
    /// Constraint matrix triplets `(row, col, value)`.
    pub a: Vec<(usize, usize, f64)>,
    /// Row lower bounds at set-up.
    pub lower: Vec<f64>,
    /// Row upper bounds at set-up.
    pub upper: Vec<f64>,
    /// Family of each row.
    pub family: Vec<Family>,
    /// Upper-triangular Hessian triplets (objective ½xᵀPx + qᵀx + r), duplicates summed later.
    pub p: Vec<(usize, usize, f64)>,
    /// Linear cost at set-up.
    pub q: Vec<f64>,
    /// Constant cost at set-up.
    pub r: f64,
    /// The part of `r` from linear terms at set-up.
    pub r_linear: f64,
    /// Every variable of a linear term (with repeats).
    pub linear_vars: Vec<usize>,
    /// Whether some square has a negative weight (then the cost is not a sum of squares).
    pub negative_square: bool,
}

impl Emitter<'_> {
    /// Emits `lo ≤ e ≤ hi` (either side may be infinite; which ones are must not depend on data).
    pub fn row(&mut self, family: Family, e: &Expr, lo: f64, hi: f64) {
        let (lo, hi) = (lo - e.constant, hi - e.constant);
        match self {
            Emitter::Setup(s) => {
                let r = s.lower.len();
                for &(v, c) in e.terms.iter() {
                    s.a.push((r, v, c));
                }
                s.lower.push(lo);
                s.upper.push(hi);
                s.family.push(family);
            }
            Emitter::Tick {
                lower, upper, row, ..
            } => {
                lower[*row] = lo;
                upper[*row] = hi;
                *row += 1;
            }
        }
    }

    /// Emits `e ≤ hi`.
    pub fn le(&mut self, family: Family, e: &Expr, hi: f64) {
        self.row(family, e, f64::NEG_INFINITY, hi);
    }

    /// Emits `e ≥ lo`.
    pub fn ge(&mut self, family: Family, e: &Expr, lo: f64) {
        self.row(family, e, lo, f64::INFINITY);
    }

    /// Emits `e = v`.
    pub fn eq(&mut self, family: Family, e: &Expr, v: f64) {
        self.row(family, e, v, v);
    }

    /// Emits `|e| ≤ hi` as two rows (`-hi ≤ e ≤ hi` would be one row, but `hi` usually carries
    /// variables: callers pass `e − hi_expr ≤ 0` and `e + hi_expr ≥ 0`).
    pub fn abs_le(&mut self, family: Family, e: &Expr, bound: &Expr) {
        self.le(family, &e.plus(bound, -1.0), 0.0);
        self.ge(family, &e.plus(bound, 1.0), 0.0);
    }

    /// Adds `w · e²` to the objective.
    pub fn square(&mut self, w: f64, e: &Expr) {
        match self {
            Emitter::Setup(s) => {
                s.negative_square |= w < 0.0;
                // ½xᵀPx = w·(Σ c_t x_t)²: the full P has 2w·Σ c_t c_u over the ordered term pairs
                // (t, u) landing on (v_t, v_u); keep the pairs with v_t ≤ v_u for the upper triangle.
                for &(vi, ci) in e.terms.iter() {
                    for &(vj, cj) in e.terms.iter() {
                        if vi <= vj {
                            s.p.push((vi, vj, 2.0 * w * ci * cj));
                        }
                    }
                }
                for &(v, c) in e.terms.iter() {
                    s.q[v] += 2.0 * w * e.constant * c;
                }
                s.r += w * e.constant * e.constant;
            }
            Emitter::Tick { q, r, .. } => {
                for &(v, c) in e.terms.iter() {
                    q[v] += 2.0 * w * e.constant * c;
                }
                **r += w * e.constant * e.constant;
            }
        }
    }

    /// Adds `e` (linear) to the objective.
    pub fn linear(&mut self, e: &Expr) {
        match self {
            Emitter::Setup(s) => {
                for &(v, c) in e.terms.iter() {
                    s.q[v] += c;
                    s.linear_vars.push(v);
                }
                s.r += e.constant;
                s.r_linear += e.constant;
            }
            Emitter::Tick { q, r, r_linear, .. } => {
                for &(v, c) in e.terms.iter() {
                    q[v] += c;
                }
                **r += e.constant;
                **r_linear += e.constant;
            }
        }
    }
}

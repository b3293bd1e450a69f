//! Affine expressions over the MIQP variables and the emitters that turn rows and cost terms into
//! problem data.
//!
//! The model writes every row and cost term through one function, [`super::WalkingModel::emit`], in
//! a fixed order, generic over an [`Emit`]. At set-up the [`Setup`] emitter records the structure
//! (matrix coefficients and the cost terms' coefficients, which never depend on the robot state)
//! from expressions that keep their terms ([`Kept`]). At every tick the [`Tick`] emitter only
//! recomputes the numbers that do (row bounds, linear cost, constant), in place, without
//! allocating, from expressions that drop their terms ([`Dropped`]: an expression is then its
//! constant alone, and the compiler strips the term work); the cost terms' coefficients come from
//! the set-up's record. Both paths compute every constant with the same operations in the same
//! order, so the tick's numbers are those the full expressions would give, bit for bit.

use std::fmt::Debug;

/// The variable terms `(index, coefficient)` of an expression, or none.
pub trait Terms: Clone + Debug + Default {
    /// Whether the terms are kept (else every term operation is a no-op).
    const KEPT: bool;
    /// Appends `coef · x[var]`.
    fn push(&mut self, var: usize, coef: f64);
    /// The terms (empty when dropped).
    fn as_slice(&self) -> &[(usize, f64)];
}

/// Terms kept (set-up and inspection; allocates).
pub type Kept = Vec<(usize, f64)>;

impl Terms for Kept {
    const KEPT: bool = true;
    fn push(&mut self, var: usize, coef: f64) {
        Vec::push(self, (var, coef));
    }
    fn as_slice(&self) -> &[(usize, f64)] {
        self
    }
}

/// Terms dropped: a tick needs the constants only.
#[derive(Clone, Copy, Debug, Default)]
pub struct Dropped;

impl Terms for Dropped {
    const KEPT: bool = false;
    #[inline(always)]
    fn push(&mut self, _var: usize, _coef: f64) {}
    #[inline(always)]
    fn as_slice(&self) -> &[(usize, f64)] {
        &[]
    }
}

/// `Σ coef·x[var] + constant`.
#[derive(Clone, Debug, Default)]
pub struct Expr<T: Terms = Kept> {
    /// The variable terms `(index, coefficient)`; an index may appear more than once.
    pub terms: T,
    /// The constant part.
    pub constant: f64,
}

impl<T: Terms> Expr<T> {
    /// The zero expression.
    pub fn new() -> Self {
        Expr::default()
    }

    /// A constant.
    pub fn konst(c: f64) -> Self {
        Expr {
            terms: T::default(),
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
    #[inline]
    pub fn add(&mut self, var: usize, coef: f64) -> &mut Self {
        self.terms.push(var, coef);
        self
    }

    /// Adds a constant.
    pub fn add_const(&mut self, c: f64) -> &mut Self {
        self.constant += c;
        self
    }

    /// Adds `scale · other`.
    #[inline]
    pub fn add_expr(&mut self, other: &Expr<T>, scale: f64) -> &mut Self {
        for &(v, c) in other.terms.as_slice() {
            self.add(v, c * scale);
        }
        self.constant += scale * other.constant;
        self
    }

    /// `self + scale · other` as a new expression.
    #[inline]
    pub fn plus(&self, other: &Expr<T>, scale: f64) -> Expr<T> {
        let mut e = self.clone();
        e.add_expr(other, scale);
        e
    }

    /// Value at `x`.
    pub fn eval(&self, x: &[f64]) -> f64 {
        self.constant
            + self
                .terms
                .as_slice()
                .iter()
                .map(|&(v, c)| c * x[v])
                .sum::<f64>()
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
    /// Ours: the CoP of a double support off the bounding box's two empty corners.
    SupportCut,
    /// (4): leg span.
    LegSpan,
    /// (4): minimum single/double support durations.
    MinDuration,
    /// Ours: the longest single support.
    MaxSingleSupport,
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
    /// Ours: every CoM of the preview within the legs' reach of its support (softened).
    ComReach,
}

/// Where the emitted data goes: [`Setup`] or [`Tick`]. Each emitter says which expressions it
/// takes ([`Emit::Terms`]); the rows' helpers (`le`, `ge`, `eq`, `abs_le`) are written once here.
pub trait Emit {
    /// The expressions' terms: kept at set-up, dropped at a tick.
    type Terms: Terms;

    /// Emits `lo ≤ e ≤ hi` (either side may be infinite; which ones are must not depend on data).
    fn row(&mut self, family: Family, e: &Expr<Self::Terms>, lo: f64, hi: f64);

    /// Adds `w · e²` to the objective.
    fn square(&mut self, w: f64, e: &Expr<Self::Terms>);

    /// Adds `e` (linear) to the objective.
    fn linear(&mut self, e: &Expr<Self::Terms>);

    /// Emits `e ≤ hi`.
    fn le(&mut self, family: Family, e: &Expr<Self::Terms>, hi: f64) {
        self.row(family, e, f64::NEG_INFINITY, hi);
    }

    /// Emits `e ≥ lo`.
    fn ge(&mut self, family: Family, e: &Expr<Self::Terms>, lo: f64) {
        self.row(family, e, lo, f64::INFINITY);
    }

    /// Emits `e = v`.
    fn eq(&mut self, family: Family, e: &Expr<Self::Terms>, v: f64) {
        self.row(family, e, v, v);
    }

    /// Emits `|e| ≤ hi` as two rows (`-hi ≤ e ≤ hi` would be one row, but `hi` usually carries
    /// variables: callers pass `e − hi_expr ≤ 0` and `e + hi_expr ≥ 0`).
    fn abs_le(&mut self, family: Family, e: &Expr<Self::Terms>, bound: &Expr<Self::Terms>) {
        self.le(family, &e.plus(bound, -1.0), 0.0);
        self.ge(family, &e.plus(bound, 1.0), 0.0);
    }
}

/// Set-up: records everything into a [`Structure`].
pub struct Setup<'a>(pub &'a mut Structure);

impl Emit for Setup<'_> {
    type Terms = Kept;

    fn row(&mut self, family: Family, e: &Expr, lo: f64, hi: f64) {
        let s = &mut *self.0;
        let r = s.lower.len();
        for &(v, c) in &e.terms {
            s.a.push((r, v, c));
        }
        s.lower.push(lo - e.constant);
        s.upper.push(hi - e.constant);
        s.family.push(family);
    }

    fn square(&mut self, w: f64, e: &Expr) {
        let s = &mut *self.0;
        s.negative_square |= w < 0.0;
        // ½xᵀPx = w·(Σ c_t x_t)²: the full P has 2w·Σ c_t c_u over the ordered term pairs
        // (t, u) landing on (v_t, v_u); keep the pairs with v_t ≤ v_u for the upper triangle.
        for &(vi, ci) in &e.terms {
            for &(vj, cj) in &e.terms {
                if vi <= vj {
                    s.p.push((vi, vj, 2.0 * w * ci * cj));
                }
            }
        }
        for &(v, c) in &e.terms {
            s.q[v] += 2.0 * w * e.constant * c;
        }
        s.r += w * e.constant * e.constant;
        s.cost_terms.extend_from_slice(&e.terms);
        s.cost_ends.push(s.cost_terms.len());
    }

    fn linear(&mut self, e: &Expr) {
        let s = &mut *self.0;
        for &(v, c) in &e.terms {
            s.q[v] += c;
            s.linear_vars.push(v);
        }
        s.r += e.constant;
        s.r_linear += e.constant;
        s.cost_terms.extend_from_slice(&e.terms);
        s.cost_ends.push(s.cost_terms.len());
    }
}

/// A tick: recomputes bounds, linear cost and constant in place, from the expressions' constants
/// and the cost terms recorded at set-up.
pub struct Tick<'a> {
    /// Row lower bounds.
    pub lower: &'a mut [f64],
    /// Row upper bounds.
    pub upper: &'a mut [f64],
    /// Linear cost (zero on entry).
    pub q: &'a mut [f64],
    /// Constant cost.
    pub r: f64,
    /// The part of `r` from linear terms ([`Emit::linear`]).
    pub r_linear: f64,
    /// The cost terms' coefficients recorded at set-up ([`Structure::cost_terms`], `cost_ends`).
    pub cost_terms: &'a [(usize, f64)],
    /// Where each cost term's coefficients end in `cost_terms`.
    pub cost_ends: &'a [usize],
    /// Next row to write.
    pub row: usize,
    /// Next cost term.
    pub cost: usize,
}

impl<'a> Tick<'a> {
    /// The coefficients of the next cost term (the same, in the same order, as at set-up).
    fn next_cost_terms(&mut self) -> &'a [(usize, f64)] {
        let start = if self.cost == 0 {
            0
        } else {
            self.cost_ends[self.cost - 1]
        };
        let end = self.cost_ends[self.cost];
        self.cost += 1;
        let all: &'a [(usize, f64)] = self.cost_terms;
        &all[start..end]
    }
}

impl Emit for Tick<'_> {
    type Terms = Dropped;

    #[inline]
    fn row(&mut self, _family: Family, e: &Expr<Dropped>, lo: f64, hi: f64) {
        self.lower[self.row] = lo - e.constant;
        self.upper[self.row] = hi - e.constant;
        self.row += 1;
    }

    fn square(&mut self, w: f64, e: &Expr<Dropped>) {
        let terms = self.next_cost_terms();
        let q = &mut *self.q;
        for &(v, c) in terms {
            q[v] += 2.0 * w * e.constant * c;
        }
        self.r += w * e.constant * e.constant;
    }

    fn linear(&mut self, e: &Expr<Dropped>) {
        let terms = self.next_cost_terms();
        let q = &mut *self.q;
        for &(v, c) in terms {
            q[v] += c;
        }
        self.r += e.constant;
        self.r_linear += e.constant;
    }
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
    /// The coefficients of every cost term (squares and linear terms) in emission order: what
    /// a tick's emitter multiplies the terms' constants with.
    pub cost_terms: Vec<(usize, f64)>,
    /// Where each cost term's coefficients end in `cost_terms`.
    pub cost_ends: Vec<usize>,
}

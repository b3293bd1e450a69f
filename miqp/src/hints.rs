//! What a caller may know about its problem beyond the data: implied bounds on differences of
//! variables ([`DifferenceBox`]) and how the variables of successive solves map onto each other
//! ([`Shift`]).

/// An implied bound on the difference of two continuous variables, `lower ≤ x_i − x_j ≤ upper`
/// on the whole feasible set ([`BranchAndBound::set_difference_boxes`](crate::BranchAndBound::set_difference_boxes)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DifferenceBox {
    /// The first variable.
    pub i: usize,
    /// The second variable.
    pub j: usize,
    /// Lower bound of `x_i − x_j`.
    pub lower: f64,
    /// Upper bound of `x_i − x_j`.
    pub upper: f64,
}

/// How the variables and rows of one problem reappear in the next one of a sequence of
/// successive solves (in model predictive control: one control period later, the preview moved
/// by one step) ([`BranchAndBound::set_shift`](crate::BranchAndBound::set_shift)): the map the previous search's tree is carried
/// over by ([`BranchAndBound::shift_tree`](crate::BranchAndBound::shift_tree)). The map only decides how good the carried bounds and warm
/// starts are, never whether a solve is correct: every carried bound is re-evaluated on the new
/// data, and the carried regions partition the binaries whatever the map.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Shift {
    /// Per variable of the old problem: its index in the new one, or [`Shift::NONE`].
    pub var: Vec<usize>,
    /// Per constraint row of the old problem: its row in the new one, or [`Shift::NONE`].
    pub row: Vec<usize>,
    /// Binaries (in ascending variable order) of the old problem that have no counterpart in
    /// the new one (they leave the preview): binary `k ≥ dropped` of the old problem becomes
    /// binary `k − dropped` of the new one.
    pub dropped: usize,
}

impl Shift {
    /// No counterpart in the new problem.
    pub const NONE: usize = usize::MAX;
}

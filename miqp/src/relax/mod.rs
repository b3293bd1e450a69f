//! The solvers of the node QP relaxations: the dense dual active-set solver of our own
//! ([`dual`], warm-started from the parent node, its bounds proofs) and the clarabel wrapper
//! ([`clarabel`], its fallback and reference).

pub(crate) mod clarabel;
pub(crate) mod dual;

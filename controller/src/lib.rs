//! The MIQP walking controller of Ibanez, Bidaud and Padois, "Automatic optimal biped walking as a
//! Mixed-Integer Quadratic Program".
//!
//! - [`config`]: robot and controller files.
//! - [`miqp`]: a generic branch-and-bound MIQP solver over clarabel QP relaxations.
//! - [`model`]: the walking MIQP of the paper (contact-state variables, CoM preview, constraints, costs).
//! - [`mpc`]: one control tick: state in, warm-started solve, plan out.

#![deny(missing_docs)]
// Per-axis loops over `[f64; 2]` arrays read best with an index.
#![allow(clippy::needless_range_loop)]

pub mod config;
pub mod miqp;
pub mod model;
pub mod mpc;

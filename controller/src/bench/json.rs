//! The records of a bench run and its `--json` file ([`BenchReport`], format
//! [`FORMAT`](super::FORMAT)): the run's [`Meta`], every solve of every tick, the summary rows.

use std::path::Path;

use serde::{Deserialize, Serialize};

use miqp::{Report, Status};

use super::meta::Meta;
use super::BenchError;

/// How an instance is solved: from scratch, or given the warm start its dump recorded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// No candidate incumbents.
    Cold,
    /// The instance's `warm_start` candidates.
    Warm,
}

impl Mode {
    /// The mode's name in the JSON and the tables: `cold` or `warm`.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Cold => "cold",
            Mode::Warm => "warm",
        }
    }
}

/// The solver settings used.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolverSettings {
    /// Relative gap.
    pub rel_gap: f64,
    /// Absolute gap.
    pub abs_gap: f64,
    /// Node limit per solve.
    pub max_nodes: u32,
    /// The node QP solver (`dual_active_set` or `clarabel`; empty in files from before it was
    /// recorded, which all used clarabel).
    #[serde(default)]
    pub node_solver: String,
    /// Threads per solve ([`miqp::Settings::threads`]; 1 in files from before it was
    /// recorded).
    #[serde(default = "one")]
    pub threads: usize,
}

fn one() -> usize {
    1
}

/// One solve of one instance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolveRecord {
    /// `optimal`, `feasible`, `infeasible`, `time_limit`, `node_limit` or `error`.
    pub status: String,
    /// Objective of the incumbent, `null` without one.
    pub objective: Option<f64>,
    /// Best proven lower bound, `null` when not finite.
    pub bound: Option<f64>,
    /// Relative gap as the solver reports it ([`Report::gap`]), `null` without an incumbent.
    pub gap: Option<f64>,
    /// Branch-and-bound nodes.
    pub nodes: u32,
    /// QP relaxations solved (candidates included).
    pub qp_solves: u32,
    /// Of those, solved by clarabel (the dense node solver's fallbacks, or all with
    /// `node_solver = "clarabel"`; absent in files from before it was recorded).
    #[serde(default)]
    pub clarabel_solves: u32,
    /// Nodes closed by the objective floor without a QP (absent in older files).
    #[serde(default)]
    pub floor_prunes: u32,
    /// Regions of the previous tick's tree the search started from (absent in older files).
    #[serde(default)]
    pub reused_leaves: u32,
    /// Of those, closed by their carried Lagrangian bound without a QP (absent in older files).
    #[serde(default)]
    pub reuse_prunes: u32,
    /// Dense node solves that gave up, so that clarabel answered the node (absent in older
    /// files).
    #[serde(default)]
    pub dual_failures: u32,
    /// Dense node solves repeated from an empty working set after the warm-started one gave up
    /// or reported infeasibility (absent in older files).
    #[serde(default)]
    pub dual_retries: u32,
    /// Nodes the dense solver reported infeasible, re-solved by clarabel (absent in older
    /// files).
    #[serde(default)]
    pub dual_infeasible: u32,
    /// Dense node solves cut short once their bound proved the node pruned (absent in older
    /// files).
    #[serde(default)]
    pub dual_cuts: u32,
    /// Binaries fixed at nodes because neither value matters (absent in older files).
    #[serde(default)]
    pub indifferent_fixings: u32,
    /// Integral nodes clarabel solved again because the dense solve stopped short of the
    /// optimum (absent in older files).
    #[serde(default)]
    pub inexact_leaves: u32,
    /// Proximal iterations of the dense node solver (absent in older files).
    #[serde(default)]
    pub prox_iterations: u32,
    /// Iterations of the node QPs: the dense solver's active-set iterations plus clarabel's
    /// interior-point ones (nearly all are the former; absent in older files).
    #[serde(default)]
    pub qp_iterations: u32,
    /// Candidates that became an incumbent.
    pub candidates_accepted: u32,
    /// Nodes the helper threads explored (absent in older files).
    #[serde(default)]
    pub helper_nodes: u32,
    /// Solve time (ms).
    pub time_ms: f64,
}

fn status_name(s: Status) -> &'static str {
    match s {
        Status::Optimal => "optimal",
        Status::Feasible => "feasible",
        Status::Infeasible => "infeasible",
        Status::TimeLimit => "time_limit",
        Status::NodeLimit => "node_limit",
        Status::Error => "error",
    }
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

impl SolveRecord {
    /// The record of a solver report.
    pub fn new(r: &Report) -> Self {
        let has = r.status.has_solution();
        SolveRecord {
            status: status_name(r.status).to_string(),
            objective: if has { finite(r.objective) } else { None },
            bound: finite(r.bound),
            gap: if has { finite(r.gap) } else { None },
            nodes: r.nodes,
            qp_solves: r.qp_solves,
            clarabel_solves: r.clarabel_solves,
            floor_prunes: r.floor_prunes,
            reused_leaves: r.reused_leaves,
            reuse_prunes: r.reuse_prunes,
            dual_failures: r.dual_failures,
            dual_retries: r.dual_retries,
            dual_infeasible: r.dual_infeasible,
            dual_cuts: r.dual_cuts,
            indifferent_fixings: r.indifferent_fixings,
            inexact_leaves: r.inexact_leaves,
            prox_iterations: r.prox_iterations,
            qp_iterations: r.qp_iterations,
            candidates_accepted: r.candidates_accepted,
            helper_nodes: r.helper_nodes,
            time_ms: r.solve_time.as_secs_f64() * 1e3,
        }
    }

    /// Certified optimal.
    pub fn optimal(&self) -> bool {
        self.status == "optimal"
    }
}

/// Both solves of one tick.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TickRecord {
    /// The instance file's name.
    pub file: String,
    /// Candidates in the file's `warm_start`.
    pub candidates: usize,
    /// The cold solve.
    pub cold: SolveRecord,
    /// The warm solve.
    pub warm: SolveRecord,
    /// Cold and warm agree ([`agree`](super::stats::agree)).
    pub agree: bool,
}

impl TickRecord {
    /// The solve of `mode`.
    pub fn solve(&self, mode: Mode) -> &SolveRecord {
        match mode {
            Mode::Cold => &self.cold,
            Mode::Warm => &self.warm,
        }
    }
}

/// The ticks of one scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScenarioRecord {
    /// The scenario (the dump directory's file name; the directory itself is not recorded, so
    /// that the file holds no machine path).
    pub name: String,
    /// Every tick, in file-name order.
    pub ticks: Vec<TickRecord>,
}

/// Solve times of a summary row (ms).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimeStats {
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

/// Node counts of a summary row.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeStats {
    /// Median.
    pub p50: u32,
    /// 90th percentile.
    pub p90: u32,
    /// Largest.
    pub max: u32,
    /// Mean.
    pub mean: f64,
}

/// QP solve counts of a summary row.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct QpStats {
    /// Mean.
    pub mean: f64,
    /// Largest.
    pub max: u32,
    /// [`SolveRecord::qp_iterations`] per QP solve, over all solves of the row (absent in older
    /// files).
    #[serde(default)]
    pub iterations_per_qp: f64,
}

/// One row of the table: a scenario (or [`ALL`](super::ALL)) in one mode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SummaryRow {
    /// The scenario, or [`ALL`](super::ALL).
    pub scenario: String,
    /// Whether the row summarises the cold or the warm solves.
    pub mode: Mode,
    /// Instances solved.
    pub ticks: usize,
    /// Solves certified optimal.
    pub optimal: usize,
    /// Solve time (ms).
    pub time_ms: TimeStats,
    /// Branch-and-bound nodes.
    pub nodes: NodeStats,
    /// QP relaxations.
    pub qp_solves: QpStats,
    /// Largest [`certified_gap`](super::stats::certified_gap), `null` when some solve has no incumbent or no finite bound.
    pub max_gap: Option<f64>,
}

/// Mean warm nodes / mean cold nodes of one scenario (or [`ALL`](super::ALL)).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeRatio {
    /// The scenario, or [`ALL`](super::ALL).
    pub scenario: String,
    /// The ratio, `null` when the cold solves took no node.
    pub ratio: Option<f64>,
}

/// Everything one `controller bench` measured (the `--json` output).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    /// [`FORMAT`](super::FORMAT).
    pub format: String,
    /// Where and on what the run was made.
    pub meta: Meta,
    /// The controller file used: the path as given when relative, else its file name.
    pub config: String,
    /// The solver settings from it.
    pub settings: SolverSettings,
    /// Every scenario with every tick.
    pub scenarios: Vec<ScenarioRecord>,
    /// The table: per scenario cold then warm, then [`ALL`](super::ALL) cold and warm.
    pub summary: Vec<SummaryRow>,
    /// Mean warm nodes / mean cold nodes, per scenario, then [`ALL`](super::ALL).
    pub warm_cold_node_ratio: Vec<NodeRatio>,
    /// Instances solved (each cold and warm).
    pub instances: usize,
    /// Instances on which cold and warm disagree.
    pub disagreements: usize,
}

/// Writes the report as pretty JSON.
pub fn write_json(path: &Path, r: &BenchReport) -> Result<(), BenchError> {
    let err = |message: String| BenchError::Write {
        file: path.to_path_buf(),
        message,
    };
    let mut text = serde_json::to_string_pretty(r).map_err(|e| err(e.to_string()))?;
    text.push('\n');
    std::fs::write(path, text).map_err(|e| err(e.to_string()))
}

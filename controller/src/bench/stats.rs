//! The numbers of a bench run: percentiles (`shared_types::stats`), whether cold and warm agree, the
//! certified gap, and the summary rows ([`report`]).

use super::json::{
    BenchReport, Mode, NodeRatio, NodeStats, QpStats, ScenarioRecord, SolveRecord, SolverSettings,
    SummaryRow, TickRecord, TimeStats,
};
use super::meta::Meta;
use super::{ALL, FORMAT};
use shared_types::stats::percentile;

/// Whether the cold and the warm solve of one instance agree: both without a solution and with
/// the same status, or both with objectives within `2 · max(abs_gap, rel_gap · |objective|)`.
pub fn agree(cold: &SolveRecord, warm: &SolveRecord, s: &SolverSettings) -> bool {
    match (cold.objective, warm.objective) {
        (Some(c), Some(w)) => {
            let tol = 2.0 * s.abs_gap.max(s.rel_gap * c.abs().max(w.abs()));
            (c - w).abs() <= tol
        }
        (None, None) => cold.status == warm.status,
        _ => false,
    }
}

/// The gap of a solve on the scale of its certificate: `(objective − bound) / max(|objective|,
/// abs_gap / rel_gap)`, which is at most `rel_gap` exactly when the solve met
/// `objective − bound ≤ max(abs_gap, rel_gap · |objective|)`. Unlike
/// [`Report::gap`](miqp::Report::gap) it stays small on a tick whose optimum is 0
/// (standing still), certified by `abs_gap` alone. With `rel_gap = 0` it is that gap. `None`
/// without an incumbent or a finite bound.
pub fn certified_gap(s: &SolveRecord, settings: &SolverSettings) -> Option<f64> {
    let (objective, bound) = (s.objective?, s.bound?);
    let floor = if settings.rel_gap > 0.0 {
        settings.abs_gap / settings.rel_gap
    } else {
        1e-10
    };
    Some(((objective - bound) / objective.abs().max(floor)).max(0.0))
}

/// The summary row of `solves` (one scenario, or all, in one mode).
pub fn summarize(
    scenario: &str,
    mode: Mode,
    solves: &[&SolveRecord],
    settings: &SolverSettings,
) -> SummaryRow {
    let mut times: Vec<f64> = solves.iter().map(|s| s.time_ms).collect();
    times.sort_by(f64::total_cmp);
    let mut nodes: Vec<u32> = solves.iter().map(|s| s.nodes).collect();
    nodes.sort_unstable();
    let n = solves.len().max(1) as f64;
    let pt = |p| percentile(&times, p).unwrap_or(0.0);
    let pn = |p| percentile(&nodes, p).unwrap_or(0);
    let max_gap = solves
        .iter()
        .try_fold(0.0f64, |m, s| certified_gap(s, settings).map(|g| m.max(g)));
    SummaryRow {
        scenario: scenario.to_string(),
        mode,
        ticks: solves.len(),
        optimal: solves.iter().filter(|s| s.optimal()).count(),
        time_ms: TimeStats {
            p50: pt(50.0),
            p90: pt(90.0),
            p99: pt(99.0),
            max: pt(100.0),
        },
        nodes: NodeStats {
            p50: pn(50.0),
            p90: pn(90.0),
            max: pn(100.0),
            mean: solves.iter().map(|s| f64::from(s.nodes)).sum::<f64>() / n,
        },
        qp_solves: QpStats {
            mean: solves.iter().map(|s| f64::from(s.qp_solves)).sum::<f64>() / n,
            max: solves.iter().map(|s| s.qp_solves).max().unwrap_or(0),
            iterations_per_qp: {
                let qps: f64 = solves.iter().map(|s| f64::from(s.qp_solves)).sum();
                let its: f64 = solves.iter().map(|s| f64::from(s.qp_iterations)).sum();
                if qps > 0.0 {
                    its / qps
                } else {
                    0.0
                }
            },
        },
        max_gap,
    }
}

/// Mean warm nodes / mean cold nodes of `ticks`.
pub fn node_ratio(scenario: &str, ticks: &[&TickRecord]) -> NodeRatio {
    let sum = |m: Mode| {
        ticks
            .iter()
            .map(|t| f64::from(t.solve(m).nodes))
            .sum::<f64>()
    };
    let (cold, warm) = (sum(Mode::Cold), sum(Mode::Warm));
    NodeRatio {
        scenario: scenario.to_string(),
        // Same tick count in both modes: the ratio of the sums is the ratio of the means.
        ratio: (cold > 0.0).then(|| warm / cold),
    }
}

/// The report of measured scenarios: `meta` and `config` as recorded, the summary rows and the
/// warm/cold node ratios computed.
pub fn report(
    meta: Meta,
    config: String,
    settings: SolverSettings,
    scenarios: Vec<ScenarioRecord>,
) -> BenchReport {
    let mut summary = Vec::new();
    let mut ratios = Vec::new();
    let all: Vec<&TickRecord> = scenarios.iter().flat_map(|s| &s.ticks).collect();
    let groups = scenarios
        .iter()
        .map(|s| (s.name.as_str(), s.ticks.iter().collect::<Vec<_>>()))
        .chain(std::iter::once((ALL, all.clone())));
    for (name, ticks) in groups {
        for mode in [Mode::Cold, Mode::Warm] {
            let solves: Vec<&SolveRecord> = ticks.iter().map(|t| t.solve(mode)).collect();
            summary.push(summarize(name, mode, &solves, &settings));
        }
        ratios.push(node_ratio(name, &ticks));
    }
    BenchReport {
        format: FORMAT.to_string(),
        meta,
        config,
        settings,
        instances: all.len(),
        disagreements: all.iter().filter(|t| !t.agree).count(),
        scenarios,
        summary,
        warm_cold_node_ratio: ratios,
    }
}

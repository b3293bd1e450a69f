//! The table `controller bench` prints (see the [bench module docs](super)): a header with the
//! solver settings and the run's metadata, one row per scenario and mode, the warm/cold node
//! ratios and the disagreements.

use std::fmt::Write as _;

use super::compare;
use super::json::{BenchReport, SolveRecord, SummaryRow};
use super::ALL;

fn gap_text(g: Option<f64>) -> String {
    match g {
        Some(g) => format!("{g:.1e}"),
        None => "inf".to_string(),
    }
}

/// The solver settings and where the run was made.
fn header(out: &mut String, r: &BenchReport) {
    let s = &r.settings;
    let _ = writeln!(
        out,
        "solver: rel_gap {:e}, abs_gap {:e}, max_nodes {}, node_solver {}, {} thread{}, no \
         deadline ({})",
        s.rel_gap,
        s.abs_gap,
        s.max_nodes,
        if s.node_solver.is_empty() {
            "clarabel"
        } else {
            &s.node_solver
        },
        s.threads,
        if s.threads == 1 { "" } else { "s" },
        r.config
    );
    let m = &r.meta;
    let _ = writeln!(
        out,
        "run: commit {}{}, {}, {}, {} CPUs",
        m.commit,
        if m.dirty {
            " (uncommitted changes)"
        } else {
            ""
        },
        m.date,
        m.cpu_model,
        m.cpus
    );
}

/// The two heading lines of the rows; `w` is the scenario column's width.
fn column_heads(out: &mut String, w: usize, with_baseline: bool) {
    // Column groups: 4 times of 8 characters, nodes 3 × 6 + 8, QP solves 7 + 6 + 7.
    let _ = writeln!(
        out,
        "{:w$}  {:4}  {:>5}  {:>7}  {:^38}  {:^32}  {:^24}",
        "", "", "", "", "solve time (ms)", "branch-and-bound nodes", "QP solves"
    );
    let _ = write!(
        out,
        "{:w$}  {:4}  {:>5}  {:>7}  {:>8}  {:>8}  {:>8}  {:>8}  {:>6}  {:>6}  {:>6}  {:>8}  \
         {:>7}  {:>6}  {:>7}  {:>7}",
        "scenario",
        "mode",
        "ticks",
        "optimal",
        "p50",
        "p90",
        "p99",
        "max",
        "p50",
        "p90",
        "max",
        "mean",
        "mean",
        "max",
        "it/QP",
        "max gap",
    );
    if with_baseline {
        let _ = write!(out, "  vs baseline: time p50 / p99 / max, mean nodes");
    }
    out.push('\n');
}

/// One summary row (without its line end).
fn row(out: &mut String, w: usize, s: &SummaryRow) {
    let _ = write!(
        out,
        "{:w$}  {:4}  {:>5}  {:>7}  {:>8.2}  {:>8.2}  {:>8.2}  {:>8.2}  {:>6}  {:>6}  {:>6}  \
         {:>8.1}  {:>7.1}  {:>6}  {:>7.1}  {:>7}",
        s.scenario,
        s.mode.name(),
        s.ticks,
        s.optimal,
        s.time_ms.p50,
        s.time_ms.p90,
        s.time_ms.p99,
        s.time_ms.max,
        s.nodes.p50,
        s.nodes.p90,
        s.nodes.max,
        s.nodes.mean,
        s.qp_solves.mean,
        s.qp_solves.max,
        s.qp_solves.iterations_per_qp,
        gap_text(s.max_gap),
    );
}

/// The lines below the rows: node ratios, instances without warm start, disagreements.
fn footer(out: &mut String, w: usize, r: &BenchReport) {
    out.push_str("\nmean warm nodes / mean cold nodes:\n");
    for nr in &r.warm_cold_node_ratio {
        let v = nr.ratio.map_or("n/a".to_string(), |v| format!("{v:.3}"));
        let _ = writeln!(out, "  {:w$}  {v}", nr.scenario);
    }
    let without: usize = r
        .scenarios
        .iter()
        .flat_map(|s| &s.ticks)
        .filter(|t| t.candidates == 0)
        .count();
    if without > 0 {
        let _ = writeln!(
            out,
            "\n{without} instance(s) carry no warm_start: their warm solve is a cold one"
        );
    }
    let _ = writeln!(
        out,
        "\ncold/warm disagreements: {} of {} instances (objectives more than \
         2·max(abs_gap, rel_gap·|objective|) apart, or a solution in one mode only)",
        r.disagreements, r.instances
    );
    for sc in &r.scenarios {
        for t in sc.ticks.iter().filter(|t| !t.agree) {
            let obj = |s: &SolveRecord| s.objective.map_or("-".to_string(), |o| format!("{o:.9e}"));
            let _ = writeln!(
                out,
                "  {}/{}: cold {} {}, warm {} {}",
                sc.name,
                t.file,
                t.cold.status,
                obj(&t.cold),
                t.warm.status,
                obj(&t.warm)
            );
        }
    }
}

/// The printed table (see the [bench module docs](super)); with `baseline`, each row also shows
/// the ratios of p50, p99 and max time and of mean nodes against the baseline row of the same
/// scenario and mode.
pub fn table(r: &BenchReport, baseline: Option<&[SummaryRow]>) -> String {
    let mut out = String::new();
    let w = r
        .summary
        .iter()
        .map(|s| s.scenario.len())
        .max()
        .unwrap_or(0)
        .max("scenario".len());
    header(&mut out, r);
    column_heads(&mut out, w, baseline.is_some());
    for (i, s) in r.summary.iter().enumerate() {
        if s.scenario == ALL && i > 0 && r.summary[i - 1].scenario != ALL {
            out.push('\n');
        }
        row(&mut out, w, s);
        if let Some(base) = baseline {
            out.push_str(&compare::columns(s, base));
        }
        out.push('\n');
    }
    if let Some(note) = baseline.and_then(|base| compare::scenario_note(&r.summary, base)) {
        let _ = writeln!(out, "{note}");
    }
    footer(&mut out, w, r);
    out
}

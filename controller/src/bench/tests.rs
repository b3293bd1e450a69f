//! Unit tests of the bench: options, percentiles, agreement, gaps, the summary rows, the table and
//! the JSON round trip.

use std::path::Path;

use super::compare::read_baseline;
use super::json::{
    write_json, Mode, ScenarioRecord, SolveRecord, SolverSettings, TickRecord, TimeStats,
};
use super::meta::Meta;
use super::run::config_label;
use super::stats::{agree, certified_gap, report};
use super::table::table;
use super::*;

fn solve(status: &str, objective: Option<f64>, nodes: u32, time_ms: f64) -> SolveRecord {
    SolveRecord {
        status: status.into(),
        objective,
        bound: objective,
        gap: objective.map(|_| 0.0),
        nodes,
        qp_solves: nodes + 1,
        clarabel_solves: 0,
        floor_prunes: 0,
        reused_leaves: 0,
        reuse_prunes: 0,
        dual_failures: 0,
        dual_retries: 0,
        dual_infeasible: 0,
        dual_cuts: 0,
        indifferent_fixings: 0,
        inexact_leaves: 0,
        prox_iterations: 0,
        qp_iterations: 0,
        candidates_accepted: 0,
        helper_nodes: 0,
        time_ms,
    }
}

fn meta() -> Meta {
    Meta {
        commit: "abc1234".into(),
        dirty: true,
        date: "2026-01-31T12:00:00Z".into(),
        cpu_model: "Test CPU".into(),
        cpus: 2,
        threads: 1,
    }
}

const SETTINGS: SolverSettings = SolverSettings {
    rel_gap: 1e-4,
    abs_gap: 1e-6,
    max_nodes: 100,
    node_solver: String::new(),
    threads: 1,
};

#[test]
fn agreement_within_twice_the_gap() {
    let c = solve("optimal", Some(100.0), 3, 1.0);
    assert!(agree(
        &c,
        &solve("optimal", Some(100.019), 1, 1.0),
        &SETTINGS
    ));
    assert!(!agree(
        &c,
        &solve("optimal", Some(100.03), 1, 1.0),
        &SETTINGS
    ));
    // Near zero the absolute gap counts.
    let z = solve("optimal", Some(0.0), 3, 1.0);
    assert!(agree(
        &z,
        &solve("optimal", Some(1.5e-6), 1, 1.0),
        &SETTINGS
    ));
    assert!(!agree(&z, &solve("optimal", Some(3e-6), 1, 1.0), &SETTINGS));
    let inf = solve("infeasible", None, 1, 1.0);
    assert!(agree(&inf, &inf.clone(), &SETTINGS));
    assert!(!agree(&inf, &c, &SETTINGS));
    assert!(!agree(
        &inf,
        &solve("node_limit", None, 100, 1.0),
        &SETTINGS
    ));
}

#[test]
fn certified_gap_is_on_the_certificate_scale() {
    let mut s = solve("optimal", Some(1e-17), 1, 1.0);
    s.bound = Some(-1.5e-9); // certified by abs_gap = 1e-6
    let g = certified_gap(&s, &SETTINGS).unwrap();
    assert!((g - 1.5e-7).abs() < 1e-12, "{g}");
    s.objective = Some(100.0);
    s.bound = Some(99.995); // certified by rel_gap = 1e-4
    let g = certified_gap(&s, &SETTINGS).unwrap();
    assert!((g - 5e-5).abs() < 1e-9 && g <= SETTINGS.rel_gap, "{g}");
    s.bound = None;
    assert_eq!(certified_gap(&s, &SETTINGS), None);
}

#[test]
fn summary_rows_and_ratios() {
    let ticks = |n: u32| -> Vec<TickRecord> {
        (0..n)
            .map(|i| TickRecord {
                file: format!("tick_{i:05}.json"),
                candidates: 1,
                cold: solve("optimal", Some(1.0), 2 * (i + 1), f64::from(i + 1)),
                warm: solve("optimal", Some(1.0), i + 1, 0.5),
                agree: true,
            })
            .collect()
    };
    let sc = |name: &str, n| ScenarioRecord {
        name: name.into(),
        ticks: ticks(n),
    };
    let r = report(
        meta(),
        "c.toml".into(),
        SETTINGS,
        vec![sc("a", 10), sc("b", 4)],
    );
    assert_eq!(r.instances, 14);
    assert_eq!(r.disagreements, 0);
    let names: Vec<(&str, Mode)> = r
        .summary
        .iter()
        .map(|s| (s.scenario.as_str(), s.mode))
        .collect();
    assert_eq!(
        names,
        [
            ("a", Mode::Cold),
            ("a", Mode::Warm),
            ("b", Mode::Cold),
            ("b", Mode::Warm),
            (ALL, Mode::Cold),
            (ALL, Mode::Warm)
        ]
    );
    let a = &r.summary[0];
    assert_eq!((a.ticks, a.optimal), (10, 10));
    assert_eq!(
        a.time_ms,
        TimeStats {
            p50: 5.0,
            p90: 9.0,
            p99: 10.0,
            max: 10.0
        }
    );
    assert_eq!((a.nodes.p50, a.nodes.p90, a.nodes.max), (10, 18, 20));
    assert_eq!(a.nodes.mean, 11.0);
    assert_eq!((a.qp_solves.mean, a.qp_solves.max), (12.0, 21));
    assert_eq!(a.max_gap, Some(0.0));
    assert_eq!(r.warm_cold_node_ratio[0].ratio, Some(0.5));
    assert_eq!(r.warm_cold_node_ratio[2].scenario, ALL);
    let text = table(&r, Some(&r.summary));
    assert!(text.contains("1.00x / 1.00x / 1.00x, 1.00x"), "{text}");
    assert!(text.contains("disagreements: 0 of 14"), "{text}");
    assert!(
        text.contains(
            "run: commit abc1234 (uncommitted changes), 2026-01-31T12:00:00Z, Test CPU, 2 CPUs"
        ),
        "{text}"
    );
    // The JSON reads back as a baseline.
    let path = std::env::temp_dir().join(format!("bench-unit-{}.json", std::process::id()));
    write_json(&path, &r).unwrap();
    assert_eq!(read_baseline(&path).unwrap(), r.summary);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(v["format"], FORMAT);
    assert_eq!(v["meta"]["commit"], "abc1234");
    // A file of the previous format is still a baseline.
    let mut v1 = v.clone();
    v1["format"] = FORMAT_V1.into();
    std::fs::write(&path, v1.to_string()).unwrap();
    assert_eq!(read_baseline(&path).unwrap(), r.summary);
    std::fs::write(&path, "{\"format\": \"other\", \"summary\": []}").unwrap();
    let e = read_baseline(&path).unwrap_err().to_string();
    assert!(
        e.contains(&path.display().to_string()) && e.contains("format"),
        "{e}"
    );
    let _ = std::fs::remove_file(&path);
}

#[test]
fn config_is_recorded_without_machine_paths() {
    assert_eq!(
        config_label(Path::new("config/controller.toml")),
        "config/controller.toml"
    );
    assert_eq!(config_label(Path::new("../c.toml")), "../c.toml");
    assert_eq!(
        config_label(Path::new("/home/x/repo/config/controller.toml")),
        "controller.toml"
    );
}

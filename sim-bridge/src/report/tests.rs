//! The summary and the files of a synthetic run whose statistics are known by construction.

use super::*;
use crate::runner::{ControllerReport, LogRow, RealtimeLog, TickRecord};
use crate::simulator::{Touchdown, DT_S};
use shared_types::{Foot, PlanStatus, Telemetry};

fn row(t: f64, vx: f64, feet: [[f64; 2]; 2], contact: [bool; 2]) -> LogRow {
    LogRow {
        t,
        com_pos: [0.0; 2],
        com_vel: [vx, 0.0],
        cop: [0.0; 2],
        cop_cmd: [0.0; 2],
        cop_plan: None,
        feet,
        contact,
        force: [0.0; 2],
        vel_ref: [0.2, 0.0],
        plan_seq: 0,
        plan_status: PlanStatus::Optimal,
    }
}

/// 3 s: 1 s at vx = 0, then 2 s at vx = 0.3; the left foot lifts at 1.5 s, lands crossed. 30
/// ticks of known statuses, solve times, nodes and round trips; a realtime log with one late step.
fn synthetic_log() -> RunLog {
    let mut rows = Vec::new();
    for k in 0..3000 {
        let t = k as f64 * DT_S;
        let vx = if k < 1000 { 0.0 } else { 0.3 };
        let (feet, contact) = if k < 1500 {
            ([[0.0, 0.08], [0.0, -0.08]], [true, true])
        } else if k < 2000 {
            ([[0.1, 0.08], [0.0, -0.08]], [false, true])
        } else if k < 2500 {
            ([[0.2, 0.05], [0.0, -0.08]], [true, true])
        } else {
            ([[0.2, -0.1], [0.0, -0.08]], [true, true])
        };
        rows.push(row(t, vx, feet, contact));
    }
    let ticks = (0..30)
        .map(|k| TickRecord {
            t: k as f64 * 0.1,
            state_seq: k,
            plan_seq: k,
            status: match k % 10 {
                0 => PlanStatus::Fallback,
                1 | 2 => PlanStatus::Feasible,
                _ => PlanStatus::Optimal,
            },
            solve_time_us: 1000 * (k + 1),
            nodes: k as u32,
            qp_solves: 2 * k as u32,
            gap: 0.0,
            // Ticks 20 and 21 needed the terminal slack.
            terminal_slack: match k {
                20 => 0.02,
                21 => 0.001,
                _ => 0.0,
            },
            // Plan 7 arrives with the next state, the others halfway through their tick.
            received_t: k as f64 * 0.1 + if k == 7 { 0.1 } else { 0.05 },
            // 100 µs of IPC per unit of k on top of the solve.
            round_trip_us: Some((1000 * (k + 1) + 100 * (k + 1)) as f64),
            // Legs of 10, 20, 30 and 40 µs per unit of k (plan 0 has none).
            legs: (k > 0).then_some(crate::runner::Legs {
                to_controller_us: 10.0 * k as f64,
                before_solve_us: 20.0 * k as f64,
                after_solve_us: 30.0 * k as f64,
                to_bridge_us: 40.0 * k as f64,
            }),
        })
        .collect();
    let mut step_late_us = vec![10.0; 3000];
    step_late_us[5] = 1500.0;
    step_late_us[6] = 500.0;
    RunLog {
        planned_footsteps: Vec::new(),
        rows,
        ticks,
        touchdowns: vec![Touchdown {
            t: 2.0,
            foot: Foot::Left,
            pos: [0.2, 0.05],
        }],
        initial_feet: [[0.0, 0.08], [0.0, -0.08]],
        foot_half: [0.06, 0.03],
        fall_time_s: None,
        refused_liftoffs: 2,
        control_period_s: 0.1,
        deadline_s: 0.01,
        clock: crate::scenario::Clock::Realtime,
        interrupted: true,
        stand_steps: 4,
        controller: Some(ControllerReport {
            last: Telemetry {
                ticks: 31,
                // The controller's count is the one reported in co-process mode.
                deadline_misses: 20,
                fallbacks: 3,
                allocations_max_tick: 3,
                ..Telemetry::default()
            },
            samples: 32,
            allocations: Some((3, 1.5)),
        }),
        realtime: Some(RealtimeLog {
            step_late_us,
            states_published: 31,
            plan_gaps_s: vec![0.25, 0.4],
        }),
    }
}

#[test]
fn summary_of_a_synthetic_run() {
    let log = synthetic_log();
    let s = summarize("synthetic", &log);
    assert_eq!(s.scenario, "synthetic");
    assert!(!s.fell && s.fall_time_s.is_none());
    assert!((s.simulated_s - 3.0).abs() < 1e-9);
    assert_eq!(s.steps, 1);
    assert_eq!(
        s.footsteps,
        vec![FootstepRecord {
            t: 2.0,
            foot: "left".into(),
            x: 0.2,
            y: 0.05
        }]
    );
    // The last 2 s are exactly the vx = 0.3 part.
    assert!(
        (s.com_velocity_mean[0] - 0.3).abs() < 1e-12,
        "{:?}",
        s.com_velocity_mean
    );
    assert_eq!(s.com_velocity_mean[1], 0.0);
    // Error 0.2 for 1 s and 0.1 for 2 s: sqrt((0.04 + 2·0.01)/3).
    assert!((s.velocity_rms_error - (0.06f64 / 3.0).sqrt()).abs() < 1e-12);
    assert_eq!(s.ticks, 30);
    assert_eq!(
        s.solve_us,
        SolveStats {
            p50: 15000,
            p90: 27000,
            p99: 30000,
            max: 30000
        }
    );
    assert_eq!((s.nodes.p50, s.nodes.max), (14, 29));
    assert!((s.nodes.mean - 14.5).abs() < 1e-12);
    assert_eq!(
        s.qp_solves,
        MeanMax {
            mean: 29.0,
            max: 58
        }
    );
    assert_eq!(s.deadline_misses, 20);
    assert_eq!((s.fallbacks, s.feasible_ticks, s.optimal_ticks), (3, 6, 21));
    assert_eq!(s.unavoidable_fall_ticks, 2);
    assert_eq!(s.terminal_slack_max_m, Some(0.02));
    assert_eq!(
        s.allocations_per_tick,
        Some(AllocStats { max: 3, mean: 1.5 })
    );
    assert_eq!(s.clock, "realtime");
    assert!(s.interrupted);
    assert_eq!(s.stand_steps, 4);
    assert_eq!(
        s.ipc_us,
        Some(LatencyStats {
            p50: 1600.0,
            p99: 3000.0,
            max: 3000.0
        })
    );
    assert_eq!(s.round_trip_us.unwrap().max, 33000.0);
    let legs = s.ipc_legs_us.unwrap();
    assert_eq!(
        (legs.to_controller.max, legs.to_bridge.max),
        (290.0, 1160.0)
    );
    assert_eq!(legs.total.max, 2900.0);
    let c = s.controller.unwrap();
    assert_eq!(
        (c.last.ticks, c.last.fallbacks, c.telemetry_samples),
        (31, 3, 32)
    );
    let rt = s.realtime.unwrap();
    assert_eq!((rt.steps, rt.late_steps), (3000, 1));
    assert_eq!(rt.step_late_us.max, 1500.0);
    assert_eq!(rt.step_late_us.p50, 10.0);
    assert_eq!((rt.states_published, rt.states_unanswered), (31, 1));
    assert_eq!((rt.controller_silences, rt.longest_silence_s), (2, 0.4));
    assert_eq!(rt.plans_after_next_state, 1);
    assert!((s.min_lateral_separation_m.unwrap() - 0.02).abs() < 1e-12);
    assert!(s.feet_crossed);
    assert_eq!(s.refused_liftoffs, 2);
}

/// `write_all` writes every output of the synthetic run: `summary.json` with every contract
/// field and read back to the same summary, `log.csv` and `plans.csv` with their columns, and
/// both plots (none without the `plots` feature).
#[test]
fn files_of_a_synthetic_run() {
    let mut log = synthetic_log();
    // A planned CoP from the 100th step on (none before: the robot stood with no plan).
    for r in log.rows.iter_mut().skip(100) {
        r.cop_plan = Some([r.t * 0.01, -0.02]);
    }
    let s = summarize("synthetic", &log);
    let dir = std::env::temp_dir().join(format!("sim-bridge-report-{}", std::process::id()));
    write_all(&dir, &log, &s).unwrap();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    for key in [
        "scenario",
        "fell",
        "fall_time_s",
        "steps",
        "footsteps",
        "com_velocity_mean",
        "velocity_rms_error",
        "ticks",
        "solve_us",
        "nodes",
        "qp_solves",
        "deadline_misses",
        "fallbacks",
        "optimal_ticks",
        "allocations_per_tick",
        "min_lateral_separation_m",
        "feet_crossed",
        "clock",
        "mode",
        "interrupted",
        "ipc_us",
        "round_trip_us",
        "ipc_legs_us",
        "stand_steps",
        "controller",
        "realtime",
        "controller_exit",
    ] {
        assert!(json.get(key).is_some(), "summary.json lacks {key}");
    }
    assert!(json["fall_time_s"].is_null());
    assert_eq!(json["allocations_per_tick"]["max"], 3);
    assert_eq!(json["ipc_us"]["p50"], 1600.0);
    assert_eq!(json["solve_us"]["p99"], 30000);
    let back: Summary = serde_json::from_value(json).unwrap();
    assert_eq!(back, s);
    let csv = std::fs::read_to_string(dir.join("log.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 3001);
    // The columns of before the planned CoP, in their order, then the new ones at the end.
    assert!(lines[0].starts_with(
        "t,com_x,com_y,com_vx,com_vy,cop_x,cop_y,cop_cmd_x,cop_cmd_y,left_x,left_y,\
         left_contact,right_x,right_y,right_contact,force_x,force_y,vel_ref_x,vel_ref_y,\
         plan_seq,plan_status,"
    ));
    assert!(lines[0].ends_with(",plan_status,cop_plan_x,cop_plan_y"));
    assert_eq!(lines[0].split(',').count(), 23);
    assert!(lines.iter().all(|l| l.split(',').count() == 23));
    assert_eq!(lines[1600].split(',').nth(11), Some("0"));
    assert!(lines[1601].ends_with(",0,optimal,0.0160000,-0.0200000"));
    assert!(lines[100].ends_with(",0,optimal,,"), "{}", lines[100]);
    assert!(lines[101].ends_with(",0,optimal,0.0010000,-0.0200000"));
    let plans = std::fs::read_to_string(dir.join("plans.csv")).unwrap();
    let lines: Vec<&str> = plans.lines().collect();
    assert_eq!(lines.len(), 31);
    assert_eq!(lines[0].split(',').count(), 16);
    assert!(lines[2].ends_with(",10.0,20.0,30.0,40.0"), "{}", lines[2]);
    assert!(
        lines[1].starts_with("0,0.000,0,fallback,1000,"),
        "{}",
        lines[1]
    );
    assert!(lines[1].ends_with(",1100.0,100.0,,,,"), "{}", lines[1]);
    for png in ["top_view.png", "timeseries.png"] {
        let written = std::fs::metadata(dir.join(png)).map(|m| m.len());
        if PLOTS {
            assert!(written.unwrap() > 10_000, "{png}");
        } else {
            assert!(written.is_err(), "{png} written without the plots feature");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The footprints of the top view: the touchdowns numbered from 1 in order, then the planned
/// footsteps the run did not reach numbered on; the contact bars carry the same numbers.
#[cfg(feature = "plots")]
#[test]
fn footprints_are_numbered_in_order_and_bars_carry_the_numbers() {
    use super::plots::{bar_numbers, footprints, Footprint};
    use shared_types::Footstep;
    let mut log = synthetic_log();
    log.planned_footsteps = vec![
        Footstep {
            t: 3.5,
            foot: Foot::Right,
            pos: [0.4, -0.08],
        },
        Footstep {
            t: 3.9,
            foot: Foot::Left,
            pos: [0.6, 0.08],
        },
    ];
    let f = footprints(&log);
    let want = [
        (1, Foot::Left, [0.2, 0.05], true),
        (2, Foot::Right, [0.4, -0.08], false),
        (3, Foot::Left, [0.6, 0.08], false),
    ]
    .map(|(number, foot, pos, executed)| Footprint {
        number,
        foot,
        pos,
        executed,
    });
    assert_eq!(f, want);
    // The left foot is in contact until 1.5 s, lifted, and down again from its touchdown at 2 s
    // to the end (3 s): the second bar is touchdown 1's. The right foot never landed.
    let bars = super::plots::contact_bars(&log.rows, Foot::Left);
    assert_eq!(bars.len(), 2);
    let numbered = bar_numbers(&log, Foot::Left, &bars);
    assert_eq!(numbered.len(), 1);
    let (n, t, len) = numbered[0];
    assert_eq!(n, 1);
    assert!(
        (t - 2.0).abs() < 1e-9 && (len - 1.0).abs() < 1e-9,
        "{t} {len}"
    );
    let right = super::plots::contact_bars(&log.rows, Foot::Right);
    assert!(bar_numbers(&log, Foot::Right, &right).is_empty());
}

/// Footprint numbers never overlap: labels at the same spot are stacked, distant ones stay put.
#[cfg(feature = "plots")]
#[test]
fn footprint_numbers_are_moved_apart_only_when_they_would_overlap() {
    use super::plots::spread_labels;
    let h = 28;
    let anchors = [(100, 100), (100, 100), (105, 95), (400, 100), (100, 100)];
    let widths = [23, 23, 38, 23, 38];
    let side = [60, 60, 67, 60, 67];
    let off = spread_labels(&anchors, &widths, &side, h);
    assert_eq!(off[0], (0, 0));
    assert_eq!(off[1], (60, 0), "the second goes right of its sole");
    assert_eq!(off[3], (0, 0), "a label far away stays at its anchor");
    let boxes: Vec<(i32, i32, i32)> = anchors
        .iter()
        .zip(&off)
        .zip(&widths)
        .map(|((a, o), &w)| (a.0 + o.0, a.1 + o.1, w))
        .collect();
    for (i, a) in boxes.iter().enumerate() {
        for b in &boxes[i + 1..] {
            let apart = (a.0 - b.0).abs() * 2 >= a.2 + b.2 || (a.1 - b.1).abs() >= h;
            assert!(apart, "{a:?} overlaps {b:?}");
        }
    }
}

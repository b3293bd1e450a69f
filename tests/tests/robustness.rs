//! The robustness scenarios end to end (`config/scenarios/walk_sideways.toml`, `walk_diagonal`,
//! `walk_reverse`, `push_two_steps`): the real controller in process, in lockstep, on one search
//! thread (`controller.solver.threads = 1`: a deterministic search), against the simulator,
//! judged on what the robot did. And the effect of the stability condition
//! (`constraints.terminal_dcm`, docs/formulation.md): without it the sideways walk fails, with it
//! it does not.

use std::path::PathBuf;

use controller::config::Override;
use shared_types::{Plan, RobotState};
use sim_bridge::in_process::InProcess;
use sim_bridge::runner::RunLog;
use sim_bridge::{run_scenario, PlanSource, PlanSourceError, Scenario, Summary};
use test_support::{scenario_file, scratch, Csv};

/// The window at the end of a walk whose mean velocity is judged (s).
const WINDOW_S: f64 = 2.0;

/// Loads a shipped scenario with `controller.solver.threads=1` and the `extra` overrides.
fn load(file: &str, extra: &[&str]) -> Scenario {
    let overrides: Vec<Override> = ["controller.solver.threads=1"]
        .iter()
        .chain(extra)
        .map(|s| s.parse().unwrap())
        .collect();
    Scenario::load_with(&scenario_file(file), &overrides).unwrap()
}

/// The end of a plan: its terminal DCM and its last support box, as the controller planned them.
struct PlanEnd {
    /// Time of the state the plan answers (s).
    t: f64,
    /// `ξ_N = h_N + ḣ_N/ω` per axis (m).
    xi: [f64; 2],
    /// The support box of the last sample, enlarged by half a sole: `[b − f, a + f]` per axis.
    lo: [f64; 2],
    hi: [f64; 2],
}

impl PlanEnd {
    /// How far `ξ_N` lies outside the shipped condition's region (m), 0 inside: the sole-sized
    /// rectangle at the centre of the box, `margin` inside its edges.
    fn outside_centre(&self, foot_half: [f64; 2], margin: f64) -> f64 {
        (0..2)
            .map(|i| {
                let c = 0.5 * (self.lo[i] + self.hi[i]);
                ((self.xi[i] - c).abs() - (foot_half[i] - margin)).max(0.0)
            })
            .fold(0.0, f64::max)
    }

    /// How far `ξ_N` lies outside the box (m), 0 inside.
    fn outside(&self) -> f64 {
        (0..2)
            .map(|i| {
                (self.lo[i] - self.xi[i])
                    .max(self.xi[i] - self.hi[i])
                    .max(0.0)
            })
            .fold(0.0, f64::max)
    }
}

/// The in-process controller, recording the end of every plan it answers with.
struct Recorder {
    inner: InProcess,
    omega: f64,
    foot_half: [f64; 2],
    ends: Vec<PlanEnd>,
}

impl PlanSource for Recorder {
    fn plan(&mut self, state: &RobotState, plan: &mut Plan) -> Result<(), PlanSourceError> {
        self.inner.plan(state, plan)?;
        if let Some(last) = plan.samples().last() {
            let f = self.foot_half;
            self.ends.push(PlanEnd {
                t: state.t,
                xi: [0, 1].map(|i| last.com_pos[i] + last.com_vel[i] / self.omega),
                lo: [0, 1].map(|i| last.lower[i] - f[i]),
                hi: [0, 1].map(|i| last.upper[i] + f[i]),
            });
        }
        Ok(())
    }

    fn finish(&mut self, log: &mut RunLog) {
        self.inner.finish(log);
    }
}

/// A run: its summary, the CoM velocity of every 1 ms step of `log.csv`, the end of every plan.
struct Run {
    summary: Summary,
    /// `(t, [vx, vy])` per 1 ms step.
    com_v: Vec<(f64, [f64; 2])>,
    ends: Vec<PlanEnd>,
    dir: PathBuf,
}

fn run(sc: &Scenario, name: &str) -> Run {
    let mut source = Recorder {
        inner: InProcess::new(&sc.robot, &sc.controller, None).unwrap(),
        omega: sc.robot.omega(),
        foot_half: sc.robot.foot_half(),
        ends: Vec::new(),
    };
    let dir = scratch(name);
    let summary = run_scenario(sc, &mut source, &dir).unwrap();
    let com_v = Csv::read(&dir.join("log.csv"))
        .rows()
        .map(|r| (r.get("t"), [r.get("com_vx"), r.get("com_vy")]))
        .collect();
    Run {
        summary,
        com_v,
        ends: source.ends,
        dir,
    }
}

impl Run {
    /// The mean CoM velocity over whole gait cycles of the last 2 s of a run that ends at `end`:
    /// from the first touchdown at or after `end − 2 s` to the last touchdown of the same foot;
    /// over the whole last 2 s if there are fewer than 3 touchdowns there. Whole cycles leave out
    /// the sway of the gait, which a window cut at arbitrary phases would count. Returns the
    /// velocity and the window.
    fn cycle_velocity(&self, end: f64) -> ([f64; 2], f64, f64) {
        let start = end - WINDOW_S;
        let late: Vec<_> = self
            .summary
            .footsteps
            .iter()
            .filter(|f| f.t >= start - 1e-9)
            .collect();
        let mut window = (start, end);
        if late.len() >= 3 {
            let last_same = late.iter().rev().find(|f| f.foot == late[0].foot);
            if let Some(last) = last_same.filter(|f| f.t > late[0].t) {
                window = (late[0].t, last.t);
            }
        }
        let rows: Vec<[f64; 2]> = self
            .com_v
            .iter()
            .filter(|(t, _)| *t >= window.0 - 1e-9 && *t < window.1 - 1e-9)
            .map(|(_, v)| *v)
            .collect();
        assert!(!rows.is_empty(), "no log rows in {window:?}");
        let n = rows.len() as f64;
        let mean = [0, 1].map(|i| rows.iter().map(|v| v[i]).sum::<f64>() / n);
        (mean, window.0, window.1)
    }

    /// Asserts no fall, the mean velocity over whole gait cycles ([`Run::cycle_velocity`])
    /// within 10 % of the command `cmd` along it, and the drift across it within 10 % of its
    /// speed.
    fn assert_walks_at(&self, cmd: [f64; 2], end: f64) {
        let s = &self.summary;
        assert!(!s.fell, "fell at {:?}", s.fall_time_s);
        let (v, t0, t1) = self.cycle_velocity(end);
        let speed = cmd[0].hypot(cmd[1]);
        let u = [cmd[0] / speed, cmd[1] / speed];
        let along = v[0] * u[0] + v[1] * u[1];
        let across = v[1] * u[0] - v[0] * u[1];
        let ctx = format!(
            "mean CoM velocity {v:?} over [{t0}, {t1}] s, command {cmd:?}; footsteps {:?}",
            s.footsteps
        );
        assert!(
            (along - speed).abs() <= 0.1 * speed,
            "{along} m/s along the command: {ctx}"
        );
        assert!(
            across.abs() <= 0.1 * speed,
            "{across} m/s across the command: {ctx}"
        );
    }

    fn clean_up(self) {
        let _ = std::fs::remove_dir_all(self.dir);
    }
}

/// 0.1 m/s to the left from standstill, stepping left, right, left…
#[test]
fn walks_sideways_at_the_commanded_velocity() {
    let sc = load("walk_sideways.toml", &[]);
    let r = run(&sc, "sideways");
    r.assert_walks_at(sc.vel_ref_at(sc.duration_s), sc.duration_s);
    let s = &r.summary;
    for w in s.footsteps.windows(2) {
        assert_ne!(w[0].foot, w[1].foot, "same foot twice: {:?}", s.footsteps);
    }
    assert!(!s.feet_crossed);
    r.clean_up();
}

/// 0.1 m/s at 45° forward-left from standstill.
#[test]
fn walks_diagonally_at_the_commanded_velocity() {
    let sc = load("walk_diagonal.toml", &[]);
    let cmd = sc.vel_ref_at(sc.duration_s);
    assert!(
        (cmd[0] - cmd[1]).abs() < 1e-12 && cmd[0] > 0.0,
        "45° forward-left: {cmd:?}"
    );
    let r = run(&sc, "diagonal");
    r.assert_walks_at(cmd, sc.duration_s);
    assert!(
        r.summary.steps >= 4,
        "too few steps: {:?}",
        r.summary.footsteps
    );
    r.clean_up();
}

/// 0.1 m/s forward, then 0.1 m/s backward from t = 4 s: settles to the backward velocity.
#[test]
fn reverses_to_the_commanded_velocity() {
    let sc = load("walk_reverse.toml", &[]);
    assert_eq!(sc.vel_ref_at(1.0), [0.1, 0.0]);
    let cmd = sc.vel_ref_at(sc.duration_s);
    assert_eq!(cmd, [-0.1, 0.0]);
    let r = run(&sc, "reverse");
    r.assert_walks_at(cmd, sc.duration_s);
    // It did walk forward first: the CoM was ahead of the start when the command reversed.
    let forward = r
        .com_v
        .iter()
        .filter(|(t, _)| *t < 4.0)
        .map(|(_, v)| v[0] * 1e-3)
        .sum::<f64>();
    assert!(
        forward > 0.2,
        "only {forward} m forward before the reversal"
    );
    r.clean_up();
}

/// The push of `push_two_steps.toml` is caught with two steps or more, and the robot comes to
/// rest.
#[test]
fn a_push_is_recovered_with_two_steps() {
    let sc = load("push_two_steps.toml", &[]);
    let r = run(&sc, "push-two-steps");
    let s = &r.summary;
    assert!(!s.fell, "fell at {:?}", s.fall_time_s);
    assert!(
        s.steps >= 2,
        "recovered with {} step(s): {:?}",
        s.steps,
        s.footsteps
    );
    let end = sc.duration_s;
    for (t, v) in r.com_v.iter().filter(|(t, _)| *t >= end - 1.0) {
        let speed = v[0].hypot(v[1]);
        assert!(
            speed < 0.05,
            "CoM speed {speed} m/s at t = {t}: not at rest"
        );
    }
    r.clean_up();
}

/// The stability condition is what keeps the sideways walk up. With `constraints.terminal_dcm
/// = false` (the shipped tracking weights otherwise) the robot falls, or a plan ends with its
/// capture point `ξ_N` outside its last support box (computed here from every plan); with the
/// condition on neither happens: no fall, every `ξ_N` inside its box, and no tick needed the
/// condition's slack (`unavoidable_fall_ticks == 0`).
#[test]
fn the_terminal_dcm_condition_keeps_the_sideways_walk_up() {
    let outside = |r: &Run| {
        r.ends
            .iter()
            .map(|e| (e.outside(), e.t))
            .fold((0.0, f64::NAN), |a, b| if b.0 > a.0 { b } else { a })
    };

    let off = run(
        &load(
            "walk_sideways.toml",
            &["controller.constraints.terminal_dcm=false"],
        ),
        "sideways-off",
    );
    let (worst, at) = outside(&off);
    assert!(
        off.summary.fell || worst > 1e-3,
        "without the condition the sideways walk neither fell nor ended a plan with its DCM \
         outside the support (worst {worst} m at t = {at})"
    );

    let on = run(&load("walk_sideways.toml", &[]), "sideways-on");
    let s = &on.summary;
    assert!(!s.fell, "with the condition it fell at {:?}", s.fall_time_s);
    assert_eq!(
        s.unavoidable_fall_ticks, 0,
        "slack up to {:?} m",
        s.terminal_slack_max_m
    );
    let (worst, at) = outside(&on);
    assert!(
        worst <= 1e-6,
        "a plan ended with its DCM {worst} m outside its support at t = {at}"
    );
    // And inside the region the condition states: the centre rectangle, its margin inside.
    let sc = load("walk_sideways.toml", &[]);
    let (f, margin) = (
        sc.robot.foot_half(),
        sc.controller.constraints.terminal_dcm_margin_m,
    );
    let worst = on
        .ends
        .iter()
        .map(|e| e.outside_centre(f, margin))
        .fold(0.0, f64::max);
    assert!(
        worst <= 1e-6,
        "a plan ended with its DCM {worst} m outside the centre rectangle"
    );
    off.clean_up();
    on.clean_up();
}

//! `controller replay FILE.mcap`: re-runs a recorded run's states through an in-process
//! [`Mpc`] and compares its plans with the recorded ones, tick by tick.
//!
//! The MPC is built from the configs recorded in the file (metadata `configs`; `--robot` and
//! `--config` replace them) with `solver.threads = 1` and no deadline, and the debug delays off.
//! The states go through it in the order they were written:
//! - a state that started a session (recorded, or a new session number in a bridge's file)
//!   resets the MPC first ([`Mpc::reset`]), as `controller run` does;
//! - a state rejected before the MPC (`not_admitted`: its sequence number, session 0) is
//!   answered by [`Mpc::fallback`] without touching the MPC;
//! - a state whose recorded plan is a fallback after a tick (a missed deadline or a failed
//!   solve) goes through [`Mpc::tick_failed`]: the tick's effects on the history, the warm start
//!   and the tick count, without repeating the solve whose outcome depended on time;
//! - a state whose recorded plan is feasible but not certified (its solve stopped at the deadline
//!   or the node limit) is solved with the search stopped after the recorded number of nodes
//!   ([`Mpc::tick_node_limited`]): with one solver thread that reproduces the stop, unless the
//!   deadline interrupted a node's QP half-way;
//! - a plan refused to another session is skipped; every other state is ticked
//!   ([`Mpc::tick_until`] without a deadline), a state the MPC's check rejects included.
//!
//! A tick matches when the largest absolute difference over the samples' CoM, CoP and support
//! bounds, the planned feet and the footsteps is at most [`TOLERANCE`] and the status, the
//! number of samples and footsteps and the contact sequence (double support, δ, feet in contact,
//! which foot lands) are equal.

use std::io::Write;
use std::path::{Path, PathBuf};

use shared_types::{Plan, PlanStatus};

use crate::config::{ControllerConfig, Document, RobotConfig};
use crate::mcap_log::read::{self, Recording};
use crate::mcap_log::Outcome;
use crate::mpc::{Mpc, MpcError};

/// Largest absolute difference of a matching plan (m, m/s, s).
pub const TOLERANCE: f64 = 1e-9;

/// What `controller replay` was asked to do.
#[derive(Clone, Debug, Default)]
pub struct ReplayOptions {
    /// The MCAP file.
    pub file: PathBuf,
    /// A controller file instead of the recorded one.
    pub controller: Option<PathBuf>,
    /// A robot file instead of the recorded one.
    pub robot: Option<PathBuf>,
    /// Print only the ticks that do not match (and the summary).
    pub mismatches_only: bool,
}

/// Why the replay could not run.
#[derive(Debug)]
pub struct ReplayError(pub String);

impl std::fmt::Display for ReplayError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ReplayError {}

fn rerr(e: impl std::fmt::Display) -> ReplayError {
    ReplayError(e.to_string())
}

/// The counts of a replay.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReplaySummary {
    /// States in the file.
    pub states: usize,
    /// Plans compared.
    pub compared: usize,
    /// Of those, matching.
    pub matched: usize,
    /// States without a recorded plan (ticked, not compared).
    pub without_plan: usize,
    /// Refused states (skipped).
    pub refused: usize,
    /// Recorded fallbacks after a tick, answered by [`Mpc::tick_failed`].
    pub replayed_fallbacks: usize,
    /// Recorded uncertified plans, solved with the recorded node count as the limit
    /// ([`Mpc::tick_node_limited`]).
    pub replayed_node_limits: usize,
    /// Sessions started (MPC resets).
    pub sessions: usize,
    /// Largest difference over every compared tick.
    pub max_diff: f64,
    /// The first tick (index in the file) that did not match.
    pub first_mismatch: Option<usize>,
    /// `solver.threads` of the recorded controller config.
    pub recorded_threads: usize,
    /// Records the controller dropped (metadata `recorder`).
    pub dropped: u64,
}

impl ReplaySummary {
    /// Every compared plan matched (and there was one at least).
    pub fn all_match(&self) -> bool {
        self.compared > 0 && self.matched == self.compared
    }
}

/// How one replayed plan compares with the recorded one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Comparison {
    /// Largest absolute difference (see the module docs).
    pub max_diff: f64,
    /// Status, lengths and contact sequence equal.
    pub same_contacts: bool,
}

impl Comparison {
    /// Within [`TOLERANCE`] with the same contacts.
    pub fn matches(&self) -> bool {
        self.same_contacts && self.max_diff <= TOLERANCE
    }
}

/// Compares the fields `controller replay` checks (see the module docs).
pub fn compare(recorded: &Plan, replayed: &Plan) -> Comparison {
    let mut d = 0.0f64;
    let mut diff2 = |a: [f64; 2], b: [f64; 2]| {
        for i in 0..2 {
            let x = (a[i] - b[i]).abs();
            // NaN on one side only is a difference.
            d = d.max(if x.is_nan() && a[i].is_nan() != b[i].is_nan() {
                f64::INFINITY
            } else if x.is_nan() {
                0.0
            } else {
                x
            });
        }
    };
    let mut same = recorded.status == replayed.status
        && recorded.len == replayed.len
        && recorded.footstep_count == replayed.footstep_count;
    if same {
        for (a, b) in recorded.samples().iter().zip(replayed.samples()) {
            diff2(a.com_pos, b.com_pos);
            diff2(a.com_vel, b.com_vel);
            diff2(a.com_acc, b.com_acc);
            diff2(a.cop, b.cop);
            diff2(a.upper, b.upper);
            diff2(a.lower, b.lower);
            for f in 0..2 {
                diff2(a.feet[f].pos, b.feet[f].pos);
                same &= a.feet[f].in_contact == b.feet[f].in_contact;
            }
            same &= a.double_support == b.double_support && a.delta == b.delta;
        }
        for (a, b) in recorded.footsteps().iter().zip(replayed.footsteps()) {
            diff2(a.pos, b.pos);
            diff2([a.t, 0.0], [b.t, 0.0]);
            same &= a.foot == b.foot;
        }
    }
    Comparison {
        max_diff: if same { d } else { f64::INFINITY },
        same_contacts: same,
    }
}

/// The configs recorded in the file, or the files given instead.
fn configs(
    rec: &Recording,
    opts: &ReplayOptions,
) -> Result<(RobotConfig, ControllerConfig), ReplayError> {
    let recorded = |key: &str| -> Result<Document, ReplayError> {
        let text = rec.meta("configs", key).ok_or_else(|| {
            ReplayError(format!(
                "{}: no `{key}` in the metadata `configs`: give the file with --{}",
                opts.file.display(),
                if key == "robot.toml" {
                    "robot"
                } else {
                    "config"
                }
            ))
        })?;
        let name = format!("{} (recorded {key})", opts.file.display());
        Document::parse(Path::new(&name), text).map_err(rerr)
    };
    let (robot, robot_name) = match &opts.robot {
        Some(p) => (RobotConfig::load(p).map_err(rerr)?, p.clone()),
        None => {
            let doc = recorded("robot.toml")?;
            let r: RobotConfig = doc.deserialize().map_err(rerr)?;
            r.check(&doc.checker()).map_err(rerr)?;
            (r, doc.path().to_path_buf())
        }
    };
    let doc = match &opts.controller {
        Some(p) => Document::load(p).map_err(rerr)?,
        None => recorded("controller.toml")?,
    };
    let cfg: ControllerConfig = doc.deserialize().map_err(rerr)?;
    let c = doc.checker();
    cfg.check(&c).map_err(rerr)?;
    cfg.check_for_robot(&robot, &robot_name, &c).map_err(rerr)?;
    Ok((robot, cfg))
}

/// Runs the replay, writing one line per tick (or per mismatch) and the summary to `out`.
pub fn replay(opts: &ReplayOptions, out: &mut dyn Write) -> Result<ReplaySummary, ReplayError> {
    let rec = read::open(&opts.file).map_err(rerr)?;
    if rec.ticks.is_empty() {
        return Err(ReplayError(format!(
            "{}: no /state messages to replay",
            opts.file.display()
        )));
    }
    let (robot, mut cfg) = configs(&rec, opts)?;
    let mut s = ReplaySummary {
        states: rec.ticks.len(),
        recorded_threads: cfg.solver.threads,
        dropped: rec
            .meta("recorder", "dropped")
            .and_then(|v| v.parse().ok())
            .unwrap_or(0),
        ..ReplaySummary::default()
    };
    cfg.solver.threads = 1;
    cfg.runtime.debug_delay_every = 0;
    let mut mpc = Mpc::new(&robot, &cfg).map_err(rerr)?;
    let mut plan = Box::new(Plan::default());
    let mut session = None;
    let w = |out: &mut dyn Write, line: String| writeln!(out, "{line}").map_err(rerr);
    for (i, tick) in rec.ticks.iter().enumerate() {
        let st = &tick.state;
        let recorded = tick.plan.as_deref();
        if recorded.is_some_and(|p| p.status == PlanStatus::Refused) {
            s.refused += 1;
            continue;
        }
        let outcome = tick.outcome.map(|(o, _)| o);
        let starts = match tick.outcome {
            Some((_, start)) => start,
            None => session != Some(st.session),
        };
        if starts {
            mpc.reset();
            s.sessions += 1;
        }
        session = Some(st.session);
        let fallback_after_tick = recorded.is_some_and(|p| p.status == PlanStatus::Fallback)
            && matches!(outcome, None | Some(Outcome::Ticked));
        // An uncertified plan: its solve stopped at the deadline (or the node limit) after the
        // recorded number of nodes.
        let cut_short = recorded.is_some_and(|p| p.status == PlanStatus::Feasible)
            && matches!(outcome, None | Some(Outcome::Ticked));
        let answered = match outcome {
            Some(Outcome::NotAdmitted) => Err(None),
            _ if fallback_after_tick => {
                s.replayed_fallbacks += 1;
                mpc.tick_failed(st, &mut plan).map_err(Some)
            }
            _ if cut_short => {
                s.replayed_node_limits += 1;
                let nodes = recorded.map_or(1, |p| p.nodes);
                mpc.tick_node_limited(st, &mut plan, nodes).map_err(Some)
            }
            _ => mpc.tick_until(st, &mut plan, None).map_err(Some),
        };
        if let Err(e) = answered {
            if !matches!(
                e,
                None | Some(MpcError::BadState(_)) | Some(MpcError::Update(_))
            ) {
                return Err(ReplayError(format!(
                    "tick {i}: {}",
                    e.map_or_else(String::new, |e| e.to_string())
                )));
            }
            mpc.fallback(st, &mut plan);
        }
        let Some(recorded) = recorded else {
            s.without_plan += 1;
            if !opts.mismatches_only {
                w(
                    out,
                    format!(
                        "tick {i} t={:.3} seq {}: no recorded plan (ticked, not compared)",
                        st.t, st.seq
                    ),
                )?;
            }
            continue;
        };
        let c = compare(recorded, &plan);
        s.compared += 1;
        if c.matches() {
            s.matched += 1;
            s.max_diff = s.max_diff.max(c.max_diff);
        } else {
            s.first_mismatch.get_or_insert(i);
        }
        if !c.matches() || !opts.mismatches_only {
            w(
                out,
                format!(
                    "tick {i} t={:.3} session {:#x} seq {}: recorded {} replayed {}, max |diff| \
                     {:.3e}{}",
                    st.t,
                    st.session,
                    st.seq,
                    recorded.status.name(),
                    plan.status.name(),
                    c.max_diff,
                    match (c.matches(), c.same_contacts) {
                        (true, _) => " match",
                        (false, true) => " MISMATCH (values)",
                        (false, false) => " MISMATCH (status, lengths or contacts)",
                    }
                ),
            )?;
        }
    }
    write_summary(out, &s)?;
    Ok(s)
}

fn write_summary(out: &mut dyn Write, s: &ReplaySummary) -> Result<(), ReplayError> {
    let mut lines = vec![format!(
        "replay: {} states, {} plans compared, {} match (max |diff| {:.3e} over the matching \
         ones, tolerance {TOLERANCE:e}), {} mismatch{}; {} fallbacks replayed as recorded, {} \
         uncertified solves replayed to their recorded node count, {} sessions, {} refused, {} \
         without a recorded plan",
        s.states,
        s.compared,
        s.matched,
        s.max_diff,
        s.compared - s.matched,
        s.first_mismatch
            .map(|i| format!(" (first at tick {i})"))
            .unwrap_or_default(),
        s.replayed_fallbacks,
        s.replayed_node_limits,
        s.sessions,
        s.refused,
        s.without_plan
    )];
    if s.recorded_threads != 1 {
        lines.push(format!(
            "note: recorded with solver.threads = {}, replayed with 1: a search on several \
             threads visits nodes in an order that depends on timing, so where optima tie (or \
             the gap lets a different incumbent certify) the plans can differ",
            s.recorded_threads
        ));
    }
    if s.dropped > 0 {
        lines.push(format!(
            "note: the recorder dropped {} records (ring full): the states after a gap were \
             ticked without the ones in it, plans can differ from there on",
            s.dropped
        ));
    }
    for l in lines {
        writeln!(out, "{l}").map_err(rerr)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::{Footstep, PlanSample};

    fn plan() -> Plan {
        let mut p = Plan {
            status: PlanStatus::Optimal,
            len: 3,
            footstep_count: 1,
            ..Plan::default()
        };
        for (j, s) in p.samples.iter_mut().take(3).enumerate() {
            *s = PlanSample {
                com_pos: [0.1 * j as f64, 0.0],
                cop: [0.05 * j as f64, 0.01],
                double_support: 1,
                ..PlanSample::default()
            };
        }
        p.footsteps[0] = Footstep {
            t: 0.3,
            foot: shared_types::Foot::Left,
            pos: [0.2, 0.1],
        };
        p
    }

    #[test]
    fn plans_match_within_the_tolerance_and_only_with_the_same_contacts() {
        let a = plan();
        assert_eq!(compare(&a, &a).max_diff, 0.0);
        let mut b = a;
        b.samples[2].cop[1] += 0.5e-9;
        assert!(compare(&a, &b).matches());
        b.footsteps[0].pos[0] += 2e-9;
        let c = compare(&a, &b);
        assert!(!c.matches() && c.same_contacts && c.max_diff > TOLERANCE);
        let mut b = a;
        b.samples[1].double_support = 0;
        assert!(!compare(&a, &b).same_contacts);
        let mut b = a;
        b.footsteps[0].foot = shared_types::Foot::Right;
        assert!(!compare(&a, &b).matches());
        let mut b = a;
        b.status = PlanStatus::Feasible;
        assert!(!compare(&a, &b).matches());
        // Past `len` nothing counts.
        let mut b = a;
        b.samples[5].com_pos[0] = 9.0;
        assert!(compare(&a, &b).matches());
    }
}

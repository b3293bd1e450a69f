//! The JSON of the MCAP channels (message encoding `json`) and their JSON Schemas (schema
//! encoding `jsonschema`, which Foxglove reads), and the way back for `controller replay`.
//!
//! Floats are written in their shortest round-trip form (serde_json, with its `float_roundtrip`
//! feature for reading them back bit for bit); a value that is not finite (a NaN state sample,
//! a fallback plan's `terminal_slack`) is written as `null` and read back as NaN.

use serde_json::{json, Map, Value};
use shared_types::{
    Footstep, Plan, PlanSample, PlanStatus, RobotState, VelocityCommand, VelocitySource,
    MAX_FOOTSTEPS, MAX_PREVIEW,
};

use super::{Outcome, TickRecord};

/// Why a message could not be read back.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodeError(pub String);

impl std::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for DecodeError {}

fn derr(m: impl Into<String>) -> DecodeError {
    DecodeError(m.into())
}

/// A JSON value of a `Serialize` message (the shared types' serde derive).
fn value<T: serde::Serialize + ?Sized>(v: &T) -> Value {
    serde_json::to_value(v).unwrap_or(Value::Null)
}

/// `/state`: the state sample as received.
pub fn state(s: &RobotState) -> Value {
    value(s)
}

/// `/plan`: the plan's header and its valid samples and footsteps.
pub fn plan(p: &Plan) -> Value {
    let len = (p.len as usize).min(MAX_PREVIEW + 1);
    let steps = (p.footstep_count as usize).min(MAX_FOOTSTEPS);
    json!({
        "seq": p.seq,
        "session": p.session,
        "state_seq": p.state_seq,
        "live_session": p.live_session,
        "timing": value(&p.timing),
        "t_start": p.t_start,
        "period": p.period,
        "com_height": p.com_height,
        "input": value(&p.input),
        "len": p.len,
        "footstep_count": p.footstep_count,
        "status": value(&p.status),
        "solve_time_us": p.solve_time_us,
        "gap": p.gap,
        "objective": p.objective,
        "nodes": p.nodes,
        "qp_solves": p.qp_solves,
        "clarabel_solves": p.clarabel_solves,
        "terminal_slack": p.terminal_slack,
        "samples": value(&p.samples[..len]),
        "footsteps": value(&p.footsteps[..steps]),
    })
}

/// `/solver`: one tick's solver statistics and what the control thread did with the state.
pub fn solver(r: &TickRecord) -> Value {
    let mut m = Map::new();
    m.insert("t".into(), json!(r.state.t));
    m.insert("session".into(), json!(r.state.session));
    m.insert("state_seq".into(), json!(r.state.seq));
    if let Some(o) = r.outcome {
        // The controller's own record: what it did with the state.
        m.insert("outcome".into(), json!(o.name()));
        m.insert("session_start".into(), json!(r.session_start));
    }
    m.insert("rejection".into(), json!(r.rejection));
    m.insert("status".into(), value(&r.plan.status));
    m.insert("published".into(), json!(r.published.map(PlanStatus::name)));
    m.insert("late".into(), json!(r.late));
    m.insert("solve_time_us".into(), json!(r.plan.solve_time_us));
    m.insert("nodes".into(), json!(r.plan.nodes));
    m.insert("qp_solves".into(), json!(r.plan.qp_solves));
    m.insert("clarabel_solves".into(), json!(r.plan.clarabel_solves));
    m.insert("gap".into(), json!(r.plan.gap));
    m.insert("objective".into(), json!(r.plan.objective));
    m.insert("terminal_slack".into(), json!(r.plan.terminal_slack));
    if let Some(rep) = &r.report {
        m.insert(
            "solver_status".into(),
            json!(format!("{:?}", rep.solver_status)),
        );
        m.insert("deadline_missed".into(), json!(rep.deadline_missed));
        m.insert("warm_start_dropped".into(), json!(rep.warm_start_dropped));
        m.insert("velocity_clamped".into(), json!(rep.velocity_clamped));
        m.insert("time_jump".into(), json!(rep.time_jump));
    }
    Value::Object(m)
}

/// `/velocity_reference`: the reference the state asked for and the one the MPC tracked
/// (clamped to the robot's `limits.max_velocity_mps`, `used` = `clamp(requested)`).
pub fn velocity_reference(s: &RobotState, used: [f64; 2], source: VelocitySource) -> Value {
    json!({
        "t": s.t,
        "session": s.session,
        "state_seq": s.seq,
        "requested": s.vel_ref,
        "used": used,
        "clamped": used != s.vel_ref,
        "source": source.name(),
    })
}

/// `/velocity_command`: the newest live command (`controller cmd`, a joystick node) drained
/// before the tick at robot time `t` (a stop drained alone is written with kind `stop` or
/// `stop now`, sequence number 0 and a zero velocity).
pub fn velocity_command(t: f64, c: &VelocityCommand) -> Value {
    json!({
        "t": t,
        "seq": c.seq,
        "sent_ns": c.sent_ns,
        "kind": c.kind.name(),
        "vel": c.vel,
    })
}

fn num() -> Value {
    json!({ "type": ["number", "null"] })
}
fn int() -> Value {
    json!({ "type": "integer" })
}
fn boolean() -> Value {
    json!({ "type": "boolean" })
}
fn text() -> Value {
    json!({ "type": ["string", "null"] })
}
fn vec2() -> Value {
    json!({ "type": "array", "items": num(), "minItems": 2, "maxItems": 2 })
}
fn object(title: &str, props: &[(&str, Value)]) -> Value {
    let mut p = Map::new();
    for (k, v) in props {
        p.insert((*k).to_string(), v.clone());
    }
    json!({ "title": title, "type": "object", "properties": Value::Object(p) })
}
fn feet() -> Value {
    let foot = object("FootState", &[("pos", vec2()), ("in_contact", int())]);
    json!({ "type": "array", "items": foot, "minItems": 2, "maxItems": 2 })
}

/// The JSON Schema of `/state`.
pub fn state_schema() -> Value {
    object(
        "RobotState",
        &[
            ("session", int()),
            ("seq", int()),
            ("sent_ns", int()),
            ("t", num()),
            ("com_pos", vec2()),
            ("com_vel", vec2()),
            ("cop", vec2()),
            ("com_height", num()),
            ("feet", feet()),
            ("vel_ref", vec2()),
        ],
    )
}

/// The JSON Schema of `/plan`.
pub fn plan_schema() -> Value {
    let sample = object(
        "PlanSample",
        &[
            ("com_pos", vec2()),
            ("com_vel", vec2()),
            ("com_acc", vec2()),
            ("jerk", vec2()),
            ("cop", vec2()),
            ("upper", vec2()),
            ("lower", vec2()),
            ("double_support", int()),
            ("delta", int()),
            ("feet", feet()),
        ],
    );
    let step = object(
        "Footstep",
        &[("t", num()), ("foot", text()), ("pos", vec2())],
    );
    let timing = object(
        "PlanTiming",
        &[
            ("state_sent_ns", int()),
            ("received_ns", int()),
            ("solve_start_ns", int()),
            ("solve_end_ns", int()),
            ("published_ns", int()),
        ],
    );
    object(
        "Plan",
        &[
            ("seq", int()),
            ("session", int()),
            ("state_seq", int()),
            ("live_session", int()),
            ("timing", timing),
            ("t_start", num()),
            ("period", num()),
            ("com_height", num()),
            ("input", text()),
            ("len", int()),
            ("footstep_count", int()),
            ("status", text()),
            ("solve_time_us", int()),
            ("gap", num()),
            ("objective", num()),
            ("nodes", int()),
            ("qp_solves", int()),
            ("clarabel_solves", int()),
            ("terminal_slack", num()),
            ("samples", json!({ "type": "array", "items": sample })),
            ("footsteps", json!({ "type": "array", "items": step })),
        ],
    )
}

/// The JSON Schema of `/telemetry` (the counters; `rejections` per kind).
pub fn telemetry_schema() -> Value {
    let mut props: Vec<(&str, Value)> = TELEMETRY_COUNTERS.iter().map(|k| (*k, int())).collect();
    let kinds: Vec<(&str, Value)> = REJECTION_KINDS.iter().map(|k| (*k, int())).collect();
    props.push(("rejections", object("StateRejections", &kinds)));
    object("Telemetry", &props)
}

const TELEMETRY_COUNTERS: [&str; 16] = [
    "plan_seq",
    "states_received",
    "states_rejected",
    "session",
    "sessions_started",
    "sessions_ended",
    "sessions_refused",
    "ticks",
    "deadline_misses",
    "fallbacks",
    "watchdog_fallbacks",
    "optimal_ticks",
    "allocations_last_tick",
    "allocations_max_tick",
    "allocations_total",
    "last_solve_us",
];

const REJECTION_KINDS: [&str; 9] = [
    "non_finite",
    "out_of_range",
    "time_backwards",
    "seq_not_increasing",
    "contact_inconsistent",
    "no_contact",
    "no_session",
    "seq_gaps",
    "time_jumps",
];

/// The JSON Schema of `/solver`.
pub fn solver_schema() -> Value {
    object(
        "SolverTick",
        &[
            ("t", num()),
            ("session", int()),
            ("state_seq", int()),
            ("outcome", text()),
            ("session_start", boolean()),
            ("rejection", text()),
            ("status", text()),
            ("published", text()),
            ("late", boolean()),
            ("solve_time_us", int()),
            ("nodes", int()),
            ("qp_solves", int()),
            ("clarabel_solves", int()),
            ("gap", num()),
            ("objective", num()),
            ("terminal_slack", num()),
            ("solver_status", text()),
            ("deadline_missed", boolean()),
            ("warm_start_dropped", boolean()),
            ("velocity_clamped", boolean()),
            ("time_jump", boolean()),
        ],
    )
}

/// The JSON Schema of `/velocity_reference`.
pub fn velocity_reference_schema() -> Value {
    object(
        "VelocityReference",
        &[
            ("t", num()),
            ("session", int()),
            ("state_seq", int()),
            ("requested", vec2()),
            ("used", vec2()),
            ("clamped", boolean()),
            ("source", text()),
        ],
    )
}

/// The JSON Schema of `/velocity_command`.
pub fn velocity_command_schema() -> Value {
    object(
        "VelocityCommand",
        &[
            ("t", num()),
            ("seq", int()),
            ("sent_ns", int()),
            ("kind", text()),
            ("vel", vec2()),
        ],
    )
}

// ---- the way back (replay) ----

fn field<'a>(v: &'a Value, k: &str) -> Result<&'a Value, DecodeError> {
    v.get(k).ok_or_else(|| derr(format!("no field `{k}`")))
}

/// A float; `null` is NaN (how a value that is not finite was written).
fn f(v: &Value, k: &str) -> Result<f64, DecodeError> {
    let x = field(v, k)?;
    if x.is_null() {
        return Ok(f64::NAN);
    }
    x.as_f64()
        .ok_or_else(|| derr(format!("`{k}` is not a number: {x}")))
}

fn u(v: &Value, k: &str) -> Result<u64, DecodeError> {
    let x = field(v, k)?;
    x.as_u64()
        .ok_or_else(|| derr(format!("`{k}` is not an unsigned integer: {x}")))
}

fn f2(v: &Value, k: &str) -> Result<[f64; 2], DecodeError> {
    let x = field(v, k)?;
    let a = x
        .as_array()
        .filter(|a| a.len() == 2)
        .ok_or_else(|| derr(format!("`{k}` is not a pair: {x}")))?;
    let one = |e: &Value| {
        if e.is_null() {
            Ok(f64::NAN)
        } else {
            e.as_f64()
                .ok_or_else(|| derr(format!("`{k}` holds a non-number: {e}")))
        }
    };
    Ok([one(&a[0])?, one(&a[1])?])
}

/// A `/state` message back into the state sample.
pub fn decode_state(v: &Value) -> Result<RobotState, DecodeError> {
    let feet = field(v, "feet")?
        .as_array()
        .filter(|a| a.len() == 2)
        .ok_or_else(|| derr("`feet` is not a pair"))?;
    let foot = |x: &Value| -> Result<shared_types::FootState, DecodeError> {
        Ok(shared_types::FootState {
            pos: f2(x, "pos")?,
            in_contact: u8::try_from(u(x, "in_contact")?)
                .map_err(|_| derr("`in_contact` is not a byte"))?,
        })
    };
    Ok(RobotState {
        session: u(v, "session")?,
        seq: u(v, "seq")?,
        sent_ns: u(v, "sent_ns")?,
        t: f(v, "t")?,
        com_pos: f2(v, "com_pos")?,
        com_vel: f2(v, "com_vel")?,
        cop: f2(v, "cop")?,
        com_height: f(v, "com_height")?,
        feet: [foot(&feet[0])?, foot(&feet[1])?],
        vel_ref: f2(v, "vel_ref")?,
    })
}

/// A `/plan` message back into a plan (what `controller replay` compares: the header, the
/// samples and the footsteps; the timing is left at zero).
pub fn decode_plan(v: &Value) -> Result<Plan, DecodeError> {
    let mut p = Plan {
        seq: u(v, "seq")?,
        session: u(v, "session")?,
        state_seq: u(v, "state_seq")?,
        live_session: u(v, "live_session")?,
        t_start: f(v, "t_start")?,
        period: f(v, "period")?,
        com_height: f(v, "com_height")?,
        input: serde_json::from_value(field(v, "input")?.clone())
            .map_err(|e| derr(format!("`input`: {e}")))?,
        status: serde_json::from_value(field(v, "status")?.clone())
            .map_err(|e| derr(format!("`status`: {e}")))?,
        solve_time_us: u(v, "solve_time_us")?,
        gap: f(v, "gap")?,
        objective: f(v, "objective")?,
        nodes: u(v, "nodes")? as u32,
        qp_solves: u(v, "qp_solves")? as u32,
        clarabel_solves: u(v, "clarabel_solves")? as u32,
        terminal_slack: f(v, "terminal_slack")?,
        ..Plan::default()
    };
    let samples: Vec<PlanSample> = serde_json::from_value(field(v, "samples")?.clone())
        .map_err(|e| derr(format!("`samples`: {e}")))?;
    let steps: Vec<Footstep> = serde_json::from_value(field(v, "footsteps")?.clone())
        .map_err(|e| derr(format!("`footsteps`: {e}")))?;
    if samples.len() > MAX_PREVIEW + 1 || steps.len() > MAX_FOOTSTEPS {
        return Err(derr(format!(
            "{} samples and {} footsteps: at most {} and {MAX_FOOTSTEPS}",
            samples.len(),
            steps.len(),
            MAX_PREVIEW + 1
        )));
    }
    p.len = samples.len() as u32;
    p.footstep_count = steps.len() as u32;
    p.samples[..samples.len()].copy_from_slice(&samples);
    p.footsteps[..steps.len()].copy_from_slice(&steps);
    Ok(p)
}

/// The `outcome` of a `/solver` message, if it has one (the bridge's files do not).
pub fn decode_outcome(v: &Value) -> Result<Option<(Outcome, bool)>, DecodeError> {
    let Some(name) = v.get("outcome").and_then(Value::as_str) else {
        return Ok(None);
    };
    let outcome =
        Outcome::from_name(name).ok_or_else(|| derr(format!("unknown outcome `{name}`")))?;
    let start = v
        .get("session_start")
        .and_then(Value::as_bool)
        .unwrap_or(false);
    Ok(Some((outcome, start)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::FootState;

    #[test]
    fn states_and_plans_read_back_bit_for_bit_and_nan_as_nan() {
        let s = RobotState {
            session: 7,
            seq: 3,
            sent_ns: 123,
            t: 0.1 + 0.2,
            com_pos: [1.0 / 3.0, -2e-17],
            com_vel: [f64::NAN, 5e-324],
            cop: [0.1, 0.7],
            com_height: 0.53,
            feet: [
                FootState::planted([0.0, 0.07]),
                FootState {
                    pos: [0.1, -0.07],
                    in_contact: 0,
                },
            ],
            vel_ref: [0.2, 0.0],
        };
        let text = serde_json::to_string(&state(&s)).unwrap();
        let back = decode_state(&serde_json::from_str(&text).unwrap()).unwrap();
        assert!(back.com_vel[0].is_nan());
        assert_eq!(back.com_vel[1].to_bits(), s.com_vel[1].to_bits());
        assert_eq!(back.t.to_bits(), s.t.to_bits());
        assert_eq!(back.com_pos, s.com_pos);
        assert_eq!(
            (back.session, back.seq, back.feet),
            (s.session, s.seq, s.feet)
        );

        let mut p = Plan {
            len: 2,
            footstep_count: 1,
            status: PlanStatus::Feasible,
            ..Plan::default()
        };
        p.samples[1].com_pos = [0.1 + 0.2 + 0.3, 1e-300];
        p.footsteps[0].pos = [0.3, -0.1];
        let text = serde_json::to_string(&plan(&p)).unwrap();
        let back = decode_plan(&serde_json::from_str(&text).unwrap()).unwrap();
        assert_eq!(back.samples(), p.samples());
        assert_eq!(back.footsteps(), p.footsteps());
        assert_eq!(back.status, p.status);
        assert!(back.terminal_slack.is_nan());
        assert!(decode_state(&serde_json::json!({"seq": 1})).is_err());
    }
}

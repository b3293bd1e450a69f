//! Reading a file written by [`super::start`] back: its metadata, its channels and the recorded
//! ticks (each state with the plan and the controller's account that answered it), for
//! `controller replay` and the tests.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use serde_json::Value;
use shared_types::{Plan, RobotState};

use super::json::{self, DecodeError};
use super::Outcome;

/// Why a file could not be read.
#[derive(Debug)]
pub struct ReadError(pub String);

impl std::fmt::Display for ReadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ReadError {}

/// One channel of the file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Its topic.
    pub topic: String,
    /// The message encoding (`json`).
    pub message_encoding: String,
    /// The schema's name and encoding (`jsonschema`).
    pub schema: Option<(String, String)>,
    /// Messages on it.
    pub messages: u64,
}

/// A state as recorded, with what answered it.
#[derive(Clone, Debug)]
pub struct RecordedTick {
    /// Log time (ns).
    pub log_ns: u64,
    /// The state.
    pub state: RobotState,
    /// The plan recorded for it (none: not received, or its record was dropped).
    pub plan: Option<Box<Plan>>,
    /// The controller's outcome and whether the state started a session (controller files).
    pub outcome: Option<(Outcome, bool)>,
}

/// A whole file.
#[derive(Clone, Debug, Default)]
pub struct Recording {
    /// The metadata records by name (`configs`, `build`, `run`, `recorder`).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// The channels by topic.
    pub channels: BTreeMap<String, ChannelInfo>,
    /// The states in the order they were written.
    pub ticks: Vec<RecordedTick>,
}

impl Recording {
    /// A metadata value.
    pub fn meta(&self, record: &str, key: &str) -> Option<&str> {
        self.metadata.get(record)?.get(key).map(String::as_str)
    }
}

/// Reads `path`.
pub fn open(path: &Path) -> Result<Recording, ReadError> {
    let at = |m: String| ReadError(format!("{}: {m}", path.display()));
    let buf = std::fs::read(path).map_err(|e| at(e.to_string()))?;
    let summary = mcap::Summary::read(&buf)
        .map_err(|e| at(format!("not a readable MCAP file: {e}")))?
        .ok_or_else(|| {
            at("the file has no summary (a run that did not end cleanly?)".to_string())
        })?;
    let mut rec = Recording::default();
    for idx in &summary.metadata_indexes {
        let m = mcap::read::metadata(&buf, idx).map_err(|e| at(format!("metadata: {e}")))?;
        rec.metadata.insert(m.name, m.metadata);
    }
    for c in summary.channels.values() {
        rec.channels.insert(
            c.topic.clone(),
            ChannelInfo {
                topic: c.topic.clone(),
                message_encoding: c.message_encoding.clone(),
                schema: c
                    .schema
                    .as_ref()
                    .map(|s| (s.name.clone(), s.encoding.clone())),
                messages: 0,
            },
        );
    }
    let stream = mcap::MessageStream::new(&buf).map_err(|e| at(e.to_string()))?;
    let mut pairing = Pairing::default();
    for (n, m) in stream.enumerate() {
        let m = m.map_err(|e| at(format!("message {n}: {e}")))?;
        let topic = m.channel.topic.as_str();
        if let Some(c) = rec.channels.get_mut(topic) {
            c.messages += 1;
        }
        let decode = |d: &[u8]| -> Result<Value, ReadError> {
            serde_json::from_slice(d).map_err(|e| at(format!("message {n} on {topic}: {e}")))
        };
        let bad = |e: DecodeError| at(format!("message {n} on {topic}: {e}"));
        match topic {
            "/state" => {
                let state = json::decode_state(&decode(&m.data)?).map_err(bad)?;
                pairing.state(&mut rec.ticks, state, m.log_time);
            }
            "/plan" => {
                let plan = json::decode_plan(&decode(&m.data)?).map_err(bad)?;
                pairing.plan(&mut rec.ticks, plan);
            }
            "/solver" => {
                if let Some(o) = json::decode_outcome(&decode(&m.data)?).map_err(bad)? {
                    pairing.outcome(&mut rec.ticks, o);
                }
            }
            _ => {}
        }
    }
    unknown_sessions(&mut rec.ticks);
    Ok(rec)
}

/// A bridge's state that no plan answered keeps session 0 (its link stamps the session when
/// sending): it takes the session of the state before it (or of the first known one).
fn unknown_sessions(ticks: &mut [RecordedTick]) {
    let mut known = ticks.iter().map(|t| t.state.session).find(|&s| s != 0);
    for t in ticks.iter_mut() {
        // A controller's record (with an outcome) has the session as received.
        if t.state.session == 0 && t.outcome.is_none() {
            if let Some(s) = known {
                t.state.session = s;
            }
        } else {
            known = Some(t.state.session);
        }
    }
}

/// Pairs plans with the states they answer: the latest state of the same session and sequence
/// number (a controller's record writes the state, its plan and `/solver` in this order; a
/// realtime bridge receives a plan some states later).
#[derive(Default)]
struct Pairing {
    latest: HashMap<(u64, u64), usize>,
    last_plan: Option<usize>,
}

impl Pairing {
    fn state(&mut self, ticks: &mut Vec<RecordedTick>, state: RobotState, log_ns: u64) {
        self.latest.insert((state.session, state.seq), ticks.len());
        ticks.push(RecordedTick {
            log_ns,
            state,
            plan: None,
            outcome: None,
        });
    }

    /// A bridge records its states before its link stamps them with the session (0): such a
    /// state takes the session of the plan that answers it.
    fn plan(&mut self, ticks: &mut [RecordedTick], plan: Plan) {
        let key = (plan.session, plan.state_seq);
        self.last_plan = self.latest.get(&key).copied().or_else(|| {
            let i = self.latest.remove(&(0, plan.state_seq))?;
            ticks[i].state.session = plan.session;
            self.latest.insert(key, i);
            Some(i)
        });
        if let Some(i) = self.last_plan {
            ticks[i].plan = Some(Box::new(plan));
        }
    }

    fn outcome(&mut self, ticks: &mut [RecordedTick], o: (Outcome, bool)) {
        if let Some(i) = self.last_plan {
            ticks[i].outcome = Some(o);
        }
    }
}

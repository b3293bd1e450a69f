//! The MCAP writer thread: schemas, channels and metadata at start, then the ring's records as
//! messages, then the `recorder` metadata and the summary at the end.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use mcap::records::{MessageHeader, Metadata};
use serde_json::Value;
use shared_types::monotonic_ns;

use super::{json, ring, Recorder, RunMetadata, TickRecord, WhenFull};

/// How long the writer sleeps when the ring is empty.
const POLL: Duration = Duration::from_millis(2);

/// The channels, in the order of [`Channels`]'s fields: topic, schema name, schema.
fn channel_list() -> [(&'static str, &'static str, Value); 6] {
    [
        ("/state", "miqp_walk.RobotState", json::state_schema()),
        ("/plan", "miqp_walk.Plan", json::plan_schema()),
        (
            "/telemetry",
            "miqp_walk.Telemetry",
            json::telemetry_schema(),
        ),
        ("/solver", "miqp_walk.SolverTick", json::solver_schema()),
        (
            "/velocity_reference",
            "miqp_walk.VelocityReference",
            json::velocity_reference_schema(),
        ),
        (
            "/velocity_command",
            "miqp_walk.VelocityCommand",
            json::velocity_command_schema(),
        ),
    ]
}

/// Why the file could not be written.
#[derive(Debug)]
pub struct McapError(pub String);

impl std::fmt::Display for McapError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for McapError {}

/// What the recorder did, at the end of the run.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RecorderReport {
    /// The file.
    pub path: PathBuf,
    /// Records written.
    pub records: u64,
    /// Records dropped because the ring was full.
    pub dropped: u64,
    /// Messages written.
    pub messages: u64,
    /// The first write error (the records after it were not written).
    pub error: Option<String>,
    /// Allocations of the writer thread.
    pub writer_allocations: u64,
    /// Of those, the ones the real-time pool served (0: the thread opted out of it).
    pub writer_pool_allocations: u64,
}

/// The writer thread, for [`WriterHandle::finish`].
pub struct WriterHandle {
    thread: JoinHandle<RecorderReport>,
}

impl WriterHandle {
    /// Closes the ring (dropping `recorder`), lets the writer write what is left, the
    /// `recorder` metadata and the summary, and returns its report.
    pub fn finish(self, recorder: Recorder) -> RecorderReport {
        drop(recorder);
        self.thread.join().unwrap_or_else(|_| RecorderReport {
            error: Some("the MCAP writer thread panicked".into()),
            ..RecorderReport::default()
        })
    }
}

struct Channels {
    ids: [u16; 6],
    seq: [u32; 6],
}

struct FileWriter {
    mcap: mcap::Writer<BufWriter<File>>,
    ch: Channels,
    max_velocity: [f64; 2],
    buf: Vec<u8>,
    report: RecorderReport,
}

/// Creates `path`, writes the schemas, the channels and the metadata `configs`, `build` and
/// `run` (in the calling thread: at start-up), and starts the writer thread with a ring of
/// `capacity` records. `max_velocity` is the robot's per-axis bound on velocity references
/// (`/velocity_reference`'s `used`).
pub fn start(
    path: &Path,
    meta: &RunMetadata,
    capacity: usize,
    when_full: WhenFull,
    max_velocity: [f64; 2],
) -> Result<(Recorder, WriterHandle), McapError> {
    let e = |what: &str, err: &dyn std::fmt::Display| {
        McapError(format!("--mcap {}: {what}: {err}", path.display()))
    };
    let file = File::create(path).map_err(|err| e("cannot create the file", &err))?;
    let mut mcap = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile(super::PROFILE)
        .library(concat!("miqp-walk ", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .map_err(|err| e("cannot start the file", &err))?;
    let mut ids = [0u16; 6];
    for (i, (topic, name, schema)) in channel_list().into_iter().enumerate() {
        let text = serde_json::to_vec(&schema).map_err(|err| e("schema", &err))?;
        let schema_id = mcap
            .add_schema(name, "jsonschema", &text)
            .map_err(|err| e("schema", &err))?;
        ids[i] = mcap
            .add_channel(schema_id, topic, "json", &BTreeMap::new())
            .map_err(|err| e("channel", &err))?;
    }
    for m in metadata_records(meta) {
        mcap.write_metadata(&m).map_err(|err| e("metadata", &err))?;
    }
    let (producer, consumer) = ring::channel(capacity, TickRecord::default());
    let gone = Arc::new(AtomicBool::new(false));
    let w = FileWriter {
        mcap,
        ch: Channels { ids, seq: [0; 6] },
        max_velocity,
        buf: Vec::with_capacity(16 * 1024),
        report: RecorderReport {
            path: path.to_path_buf(),
            ..RecorderReport::default()
        },
    };
    let gone_w = Arc::clone(&gone);
    let thread = std::thread::Builder::new()
        .name("mcap-writer".into())
        // `mlockall` makes the whole stack resident: JSON and zstd need little of it.
        .stack_size(512 * 1024)
        .spawn(move || {
            crate::alloc::use_system_allocator();
            w.drain(consumer, &gone_w)
        })
        .map_err(|err| e("cannot start the writer thread", &err))?;
    let recorder = Recorder {
        ring: producer,
        when_full,
        staged: None,
        writer_gone: gone,
    };
    Ok((recorder, WriterHandle { thread }))
}

impl FileWriter {
    fn drain(mut self, mut c: ring::Consumer<TickRecord>, gone: &AtomicBool) -> RecorderReport {
        let mut rec = Box::<TickRecord>::default();
        loop {
            let closed = c.closed();
            let mut any = false;
            while c.pop(&mut rec) {
                any = true;
                if self.report.error.is_none() {
                    if let Err(err) = self.write(&rec) {
                        self.report.error = Some(err.to_string());
                        gone.store(true, Ordering::Release);
                    }
                }
                self.report.records += 1;
            }
            if closed {
                break;
            }
            if !any {
                std::thread::sleep(POLL);
            }
        }
        gone.store(true, Ordering::Release);
        self.report.dropped = c.dropped();
        let mut report = self.close();
        let t = crate::alloc::thread_counts();
        report.writer_allocations = t.allocations;
        report.writer_pool_allocations = t.allocations - t.system_allocations;
        report
    }

    fn message(&mut self, k: usize, log: u64, publish: u64, v: &Value) -> mcap::McapResult<()> {
        self.buf.clear();
        // Writing JSON into a Vec cannot fail for these values.
        let _ = serde_json::to_writer(&mut self.buf, v);
        self.ch.seq[k] = self.ch.seq[k].wrapping_add(1);
        let header = MessageHeader {
            channel_id: self.ch.ids[k],
            sequence: self.ch.seq[k],
            log_time: log,
            publish_time: if publish == 0 { log } else { publish },
        };
        self.report.messages += 1;
        self.mcap.write_to_known_channel(&header, &self.buf)
    }

    fn write(&mut self, r: &TickRecord) -> mcap::McapResult<()> {
        let log = r.log_ns;
        if r.has_state {
            self.message(0, log, r.state.sent_ns, &json::state(&r.state))?;
            let m = self.max_velocity;
            let used = [0, 1].map(|i| r.state.vel_ref[i].clamp(-m[i], m[i]));
            self.message(
                4,
                log,
                r.state.sent_ns,
                &json::velocity_reference(&r.state, used, r.vel_source),
            )?;
        }
        if r.has_plan {
            self.message(1, log, r.plan.timing.published_ns, &json::plan(&r.plan))?;
            self.message(3, log, r.plan.timing.published_ns, &json::solver(r))?;
        }
        if let Some(t) = &r.telemetry {
            self.message(2, log, 0, &serde_json::to_value(t).unwrap_or(Value::Null))?;
        }
        if let Some(c) = &r.velocity_command {
            self.message(5, log, c.sent_ns, &json::velocity_command(r.state.t, c))?;
        }
        Ok(())
    }

    /// The `recorder` metadata and the summary; closes the file.
    fn close(mut self) -> RecorderReport {
        let mut m = BTreeMap::new();
        m.insert("records".into(), self.report.records.to_string());
        m.insert("dropped".into(), self.report.dropped.to_string());
        m.insert("messages".into(), self.report.messages.to_string());
        if let Some(err) = &self.report.error {
            m.insert("error".into(), err.clone());
        }
        let end = Metadata {
            name: "recorder".into(),
            metadata: m,
        };
        let done = self
            .mcap
            .write_metadata(&end)
            .and_then(|()| self.mcap.finish().map(|_| ()));
        if let Err(err) = done {
            self.report.error.get_or_insert(err.to_string());
        }
        self.report
    }
}

fn metadata_records(meta: &RunMetadata) -> Vec<Metadata> {
    let record = |name: &str, kv: Vec<(&str, String)>| Metadata {
        name: name.into(),
        metadata: kv.into_iter().map(|(k, v)| (k.to_string(), v)).collect(),
    };
    let list = |v: &[String]| serde_json::to_string(v).unwrap_or_default();
    let unix_ns = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let mut run = vec![
        ("command_line", list(&meta.command_line)),
        ("date_utc", utc_date(unix_ns / 1_000_000_000)),
        ("start_unix_ns", unix_ns.to_string()),
        ("start_monotonic_ns", monotonic_ns().to_string()),
        ("log_time", "CLOCK_MONOTONIC ns".to_string()),
    ];
    run.extend(meta.extra.iter().map(|(k, v)| (k.as_str(), v.clone())));
    vec![
        record(
            "configs",
            vec![
                ("robot_file", meta.robot_file.display().to_string()),
                (
                    "controller_file",
                    meta.controller_file.display().to_string(),
                ),
                ("robot.toml", meta.robot_toml.clone()),
                ("controller.toml", meta.controller_toml.clone()),
                ("overrides", list(&meta.overrides)),
            ],
        ),
        record(
            "build",
            vec![
                ("writer", meta.writer.clone()),
                ("version", env!("CARGO_PKG_VERSION").to_string()),
                ("git_commit", env!("MIQP_GIT_COMMIT").to_string()),
            ],
        ),
        record("run", run),
    ]
}

/// `YYYY-MM-DDTHH:MM:SSZ` of a Unix time (s).
fn utc_date(secs: u64) -> String {
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Days since 1970-01-01 to a civil date (the proleptic Gregorian calendar).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::utc_date;

    #[test]
    fn dates_are_civil() {
        assert_eq!(utc_date(0), "1970-01-01T00:00:00Z");
        assert_eq!(utc_date(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(utc_date(1_798_761_599), "2026-12-31T23:59:59Z");
    }
}

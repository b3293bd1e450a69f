//! `--baseline`: reading a previous `--json` file and the ratios this run / baseline that the
//! table prints next to each summary row.

use std::path::Path;

use serde::Deserialize;

use super::json::SummaryRow;
use super::{BenchError, ALL, FORMAT, FORMAT_V1};

/// The part of a bench report a baseline needs (the same in both formats).
#[derive(Deserialize)]
struct BaselineFile {
    format: String,
    summary: Vec<SummaryRow>,
}

/// Reads a `--json` file ([`FORMAT`] or [`FORMAT_V1`]) as a baseline: its summary rows.
pub fn read_baseline(path: &Path) -> Result<Vec<SummaryRow>, BenchError> {
    let err = |message: String| BenchError::Baseline {
        file: path.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    let b: BaselineFile =
        serde_json::from_str(&text).map_err(|e| err(format!("invalid bench JSON: {e}")))?;
    if b.format != FORMAT && b.format != FORMAT_V1 {
        return Err(err(format!(
            "field `format` is {:?}, expected {FORMAT:?} or {FORMAT_V1:?}",
            b.format
        )));
    }
    Ok(b.summary)
}

/// `new / base` as `1.23x`; `n/a` when the baseline value is 0 and the new one is not.
pub fn ratio(new: f64, base: f64) -> String {
    if base > 0.0 && new.is_finite() {
        format!("{:.2}x", new / base)
    } else if new == base {
        "1.00x".to_string()
    } else {
        "n/a".to_string()
    }
}

/// The baseline columns of summary row `s`: ratios of time p50 / p99 / max and mean nodes
/// against the baseline row of the same scenario and mode, or a note that there is none.
pub fn columns(s: &SummaryRow, base: &[SummaryRow]) -> String {
    match base
        .iter()
        .find(|b| b.scenario == s.scenario && b.mode == s.mode)
    {
        Some(b) => format!(
            "  {} / {} / {}, {}",
            ratio(s.time_ms.p50, b.time_ms.p50),
            ratio(s.time_ms.p99, b.time_ms.p99),
            ratio(s.time_ms.max, b.time_ms.max),
            ratio(s.nodes.mean, b.nodes.mean),
        ),
        None => "  (not in the baseline)".to_string(),
    }
}

/// A note when the run and the baseline have different scenarios (their [`ALL`] rows then
/// compare different sets), else `None`.
pub fn scenario_note(ours: &[SummaryRow], base: &[SummaryRow]) -> Option<String> {
    let names = |rows: &[SummaryRow]| {
        let mut v: Vec<String> = rows
            .iter()
            .filter(|s| s.scenario != ALL)
            .map(|s| s.scenario.clone())
            .collect();
        v.sort();
        v.dedup();
        v
    };
    let (ours, theirs) = (names(ours), names(base));
    (ours != theirs).then(|| {
        format!(
            "note: the baseline has the scenarios [{}], this run [{}]: the {ALL} rows compare \
             different sets",
            theirs.join(", "),
            ours.join(", ")
        )
    })
}

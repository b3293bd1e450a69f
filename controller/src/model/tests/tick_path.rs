//! The tick's numbers, pinned: [`WalkingModel::update`] on the recorded ticks of the shipped
//! scenarios (`data/ticks.txt`, written by `system-tests::model_ticks::record_tick_params`) must
//! give bit for bit the row bounds, variable bounds, `q`, `r` and `r_linear` recorded in
//! `data/tick_hashes.txt` (written by this test with `MODEL_TICK_HASHES_RECORD=1`), for several
//! model variants.

use super::*;
use crate::config::{PreviewInput, TerminalRegion};

/// The recorded ticks: `(scenario, params)`.
pub(super) fn recorded_ticks() -> Vec<(String, TickParams)> {
    include_str!("data/ticks.txt")
        .lines()
        .map(|line| {
            let (name, rest) = line
                .split_once(' ')
                .expect("scenario name, then the params");
            let p = TickParams::from_record(rest).expect("a TickParams record");
            (name.to_string(), p)
        })
        .collect()
}

/// The model variants the numbers are pinned for: the shipped one, the faster one, coarse binary
/// slots without alternation and with the terminal box, and the paper's model.
pub(super) fn variants() -> Vec<(&'static str, WalkingModel)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config");
    let (robot, cfg) = configs();
    let fast = ControllerConfig::load(&dir.join("controller_fast.toml")).expect("fast config");
    let mut coarse = cfg.clone();
    coarse.horizon.binary_period_s = 2.0 * coarse.horizon.period_s;
    coarse.constraints.alternate_feet = false;
    coarse.constraints.terminal_dcm_region = TerminalRegion::Box;
    let mut paper = cfg.clone();
    paper.horizon.input = PreviewInput::Jerk;
    paper.constraints.collision_avoidance = false;
    paper.constraints.alternate_feet = false;
    paper.constraints.terminal_dcm = false;
    [
        ("shipped", &cfg),
        ("fast", &fast),
        ("coarse", &coarse),
        ("paper", &paper),
    ]
    .into_iter()
    .map(|(name, c)| (name, WalkingModel::new(&robot, c)))
    .collect()
}

/// FNV-1a over the bits of every number a tick writes.
pub(super) fn tick_hash(m: &WalkingModel) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let all = [&m.lower, &m.upper, &m.q, &m.var_lower, &m.var_upper];
    let scalars = [m.r, m.r_linear];
    for v in all.into_iter().flatten().chain(scalars.iter()) {
        for byte in v.to_bits().to_le_bytes() {
            h = (h ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

#[test]
fn the_tick_writes_the_recorded_numbers() {
    let ticks = recorded_ticks();
    assert!(ticks.len() > 100, "only {} recorded ticks", ticks.len());
    let mut lines = Vec::new();
    for (variant, mut model) in variants() {
        for (i, (scenario, p)) in ticks.iter().enumerate() {
            model.update(p);
            lines.push(format!(
                "{variant} {scenario} {i} {:016x}",
                tick_hash(&model)
            ));
        }
    }
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src/model/tests/data/tick_hashes.txt");
    if std::env::var_os("MODEL_TICK_HASHES_RECORD").is_some() {
        std::fs::write(&path, lines.join("\n") + "\n").expect("hashes written");
        return;
    }
    let expected: Vec<&str> = include_str!("data/tick_hashes.txt").lines().collect();
    assert_eq!(expected.len(), lines.len(), "number of pinned ticks");
    let differ: Vec<_> = lines
        .iter()
        .zip(&expected)
        .filter(|(got, want)| got != want)
        .map(|(got, _)| got.as_str())
        .collect();
    assert!(
        differ.is_empty(),
        "{} of {} ticks differ, the first: {:?}",
        differ.len(),
        lines.len(),
        &differ[..differ.len().min(5)]
    );
}

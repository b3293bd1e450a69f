//! The tick's numbers, pinned: [`WalkingModel::update`] on the recorded ticks of the shipped
//! scenarios (`data/ticks.txt`, written by `system-tests::model_ticks::record_tick_params`) must
//! give bit for bit the row bounds, variable bounds, `q`, `r` and `r_linear` recorded in
//! `data/tick_hashes.txt` (written by this test with `MODEL_TICK_HASHES_RECORD=1`), for several
//! model variants; and for any parameters, the tick (expressions without their terms) must give
//! the numbers of the full expressions of the set-up path.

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
    let mut coarse = cfg;
    coarse.horizon.binary_period_s = 2.0 * coarse.horizon.period_s;
    coarse.constraints.alternate_feet = false;
    coarse.constraints.terminal_dcm_region = TerminalRegion::Box;
    let mut paper = cfg;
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

/// The numbers the full expressions give at `p` (terms kept, as at set-up).
fn full_path(m: &WalkingModel, p: &TickParams) -> Structure {
    let mut s = Structure {
        q: vec![0.0; m.layout.n],
        ..Structure::default()
    };
    m.emit(p, &mut super::expr::Setup(&mut s));
    s
}

/// The recorded ticks and, from every seventh, variations of the contact history (phase,
/// last event, support, swing foot) that the scenarios may not reach.
fn varied_ticks() -> Vec<TickParams> {
    let mut out: Vec<TickParams> = recorded_ticks().into_iter().map(|(_, p)| p).collect();
    for (i, base) in out.clone().into_iter().enumerate().step_by(7) {
        for k in 0..6u32 {
            let mut p = base;
            p.double_support = (i as u32 + k).is_multiple_of(2);
            p.delta = k.is_multiple_of(3);
            p.phase_steps = [0, 1, 2, 5, 40, u32::MAX][k as usize];
            p.last_event = [k & 1 != 0, k & 2 != 0, k & 4 != 0, k == 3];
            p.last_swing_left = [None, Some(true), Some(false)][k as usize % 3];
            out.push(p);
        }
    }
    out
}

#[test]
fn the_tick_gives_the_numbers_of_the_full_expressions() {
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for (variant, mut model) in variants() {
        for (i, p) in varied_ticks().iter().enumerate() {
            model.update(p);
            let full = full_path(&model, p);
            let at = format!("{variant}, tick {i}");
            assert_eq!(bits(&model.lower), bits(&full.lower), "lower, {at}");
            assert_eq!(bits(&model.upper), bits(&full.upper), "upper, {at}");
            assert_eq!(bits(&model.q), bits(&full.q), "q, {at}");
            assert_eq!(model.r.to_bits(), full.r.to_bits(), "r, {at}");
            assert_eq!(
                model.r_linear.to_bits(),
                full.r_linear.to_bits(),
                "r_linear, {at}"
            );
        }
    }
}

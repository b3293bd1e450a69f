//! Property test of the scenario loader (docs/testing.md): the shipped scenario files mutated
//! ([`test_support::mutate`]: keys deleted, duplicated or renamed, values replaced by NaN,
//! infinities, negative, zero, huge numbers or values of the wrong type, numbers scaled, headers
//! renamed, bytes inserted, the text cut short) into [`Scenario::parse`] (which also loads the
//! robot and controller files the scenario names). Never a panic. Either the scenario loads —
//! then its documented ranges hold — or the error names a file (the scenario, a file it extends
//! or names) and the field, or the line of text that is no TOML; for a value of the wrong type
//! or an unknown key, that key.
//!
//! The number of cases is `PROPTEST_CASES` (default [`CASES`], the CI budget).

use std::path::PathBuf;

use controller::config::ConfigError;
use proptest::prelude::*;
use proptest::sample::select;
use sim_bridge::scenario::MAX_DURATION_S;
use sim_bridge::Scenario;
use test_support::mutate::{apply_all, mutations};
use test_support::{config_dir, scenario_file};

/// Cases per run unless `PROPTEST_CASES` says otherwise (a few seconds in CI).
const CASES: u32 = 2500;

/// `PROPTEST_CASES` if set (the long local runs), else [`CASES`].
fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(CASES)
}

fn scenarios() -> Vec<PathBuf> {
    let dir = config_dir().join("scenarios");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

/// The files a scenario error may name: the shipped configuration files (the scenario, a
/// scenario it extends, the robot and controller files).
fn known(e: &ConfigError) -> bool {
    let shipped = [
        config_dir().join("robots/icub.toml"),
        config_dir().join("robots/booster_t1.toml"),
        config_dir().join("controller.toml"),
        config_dir().join("controller_realtime.toml"),
    ];
    shipped.contains(&e.file) || scenarios().contains(&e.file)
}

fn check_ok(s: &Scenario) -> Result<(), TestCaseError> {
    prop_assert!(!s.name.trim().is_empty());
    prop_assert!(s.duration_s.is_finite() && s.duration_s > 0.0 && s.duration_s <= MAX_DURATION_S);
    prop_assert!(s.dcm_gain.is_finite() && s.dcm_gain >= 0.0);
    prop_assert!(s.fall_distance_m.is_finite() && s.fall_distance_m > 0.0);
    for w in s.velocity.windows(2) {
        prop_assert!(w[0].start_s < w[1].start_s);
    }
    for v in &s.velocity {
        prop_assert!(v.start_s >= 0.0 && v.start_s < s.duration_s);
        prop_assert!(v.vel_mps.iter().all(|x| x.is_finite()));
    }
    for p in &s.pushes {
        prop_assert!(p.start_s >= 0.0 && p.start_s < s.duration_s);
        prop_assert!(p.duration_s.is_finite() && p.duration_s > 0.0);
        prop_assert!(p.force_n.iter().all(|x| x.is_finite()));
    }
    let i = &s.initial;
    for v in [i.com_pos, i.com_vel, i.feet[0], i.feet[1]] {
        prop_assert!(v.iter().all(|x| x.is_finite()), "{i:?}");
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    #[test]
    fn mutated_scenarios_load_valid_or_name_the_field(
        file in select(scenarios()),
        muts in mutations(3),
    ) {
        let text = std::fs::read_to_string(&file).unwrap();
        let single = (muts.len() == 1).then(|| &muts[0]);
        match Scenario::parse(&file, &apply_all(&text, &muts)) {
            Ok(s) => check_ok(&s)?,
            Err(e) => {
                let shown = e.to_string();
                prop_assert!(known(&e), "names another file: {shown}");
                prop_assert!(shown.starts_with(&e.file.display().to_string()), "{shown}");
                if e.field.is_empty() {
                    prop_assert!(e.message.contains("line"), "no field and no line: {shown}");
                } else {
                    prop_assert!(shown.contains(&format!("field `{}`", e.field)), "{shown}");
                }
                if let Some(field) = single.and_then(|m| m.expected_field(&text)) {
                    prop_assert_eq!(&e.field, &field, "{}", shown);
                }
            }
        }
    }
}

/// The shipped scenarios load: the property above starts from valid files.
#[test]
fn the_shipped_scenarios_load() {
    for f in scenarios() {
        Scenario::load(&f).unwrap_or_else(|e| panic!("{e}"));
    }
    assert!(scenarios().contains(&scenario_file("push_recovery.toml")));
}

//! Property test of the controller and robot file loaders (docs/testing.md): the shipped files
//! mutated ([`test_support::mutate`]: keys deleted, duplicated or renamed, values replaced by NaN,
//! infinities, negative, zero, huge numbers or values of the wrong type, numbers scaled, headers
//! renamed, bytes inserted, the text cut short) into the loaders' path (`Document::parse`, then
//! deserialise, then check). Never a panic. Either the file loads — then the documented ranges
//! hold (checked here independently of `config.rs`) and, when it also passes the checks of the
//! robot and controller files together, a controller builds from it — or the error names the file and the field (or the line, for text that is no TOML),
//! and for a value of the wrong type or an unknown key, that key.
//!
//! The number of cases is `PROPTEST_CASES` (default [`CASES`], the CI budget).

use std::path::{Path, PathBuf};

use controller::config::{
    Checker, ConfigError, ControllerConfig, Document, RobotConfig, MAX_DURATION_MS,
};
use controller::mpc::{Mpc, MpcError};
use proptest::prelude::*;
use proptest::sample::select;
use shared_types::MAX_PREVIEW;
use test_support::mutate::{apply_all, mutations, Mutation};
use test_support::{config_dir, configs};

/// Cases per run of the loading properties unless `PROPTEST_CASES` says otherwise (each: a
/// second or two in CI).
const CASES: u32 = 2500;

/// Cases of the building property (each builds a controller, a few ms): about 3 s in CI.
const BUILD_CASES: u32 = 400;

/// `PROPTEST_CASES` if set (the long local runs), else `default`.
fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap()
}

fn load_controller(path: &Path, text: &str) -> Result<ControllerConfig, ConfigError> {
    let doc = Document::parse(path, text)?;
    let cfg: ControllerConfig = doc.deserialize()?;
    cfg.check(&doc.checker())?;
    Ok(cfg)
}

fn load_robot(path: &Path, text: &str) -> Result<RobotConfig, ConfigError> {
    let doc = Document::parse(path, text)?;
    let cfg: RobotConfig = doc.deserialize()?;
    cfg.check(&doc.checker())?;
    Ok(cfg)
}

/// The error names one of `files` (the mutated file or a file it extends) and the field — or
/// the line of text that is no TOML, or the `extends` chain — and, for a mutation with one
/// definite field, that field.
fn check_error(
    e: &ConfigError,
    files: &[PathBuf],
    single: Option<&Mutation>,
    text: &str,
) -> Result<(), TestCaseError> {
    let shown = e.to_string();
    prop_assert!(files.contains(&e.file), "names another file: {shown}");
    prop_assert!(shown.starts_with(&e.file.display().to_string()), "{shown}");
    if e.field.is_empty() {
        prop_assert!(
            e.message.contains("line") || e.message.contains("merge"),
            "no field and no line: {shown}"
        );
    } else {
        prop_assert!(shown.contains(&format!("field `{}`", e.field)), "{shown}");
    }
    if let Some(field) = single.and_then(|m| m.expected_field(text)) {
        prop_assert_eq!(&e.field, &field, "{}", shown);
    }
    Ok(())
}

fn finite_non_negative(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite() && *x >= 0.0)
}

fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

/// The ranges `config.rs` documents, restated.
fn controller_invariants(c: &ControllerConfig) -> Result<(), TestCaseError> {
    let h = &c.horizon;
    prop_assert!(positive(h.period_s) && h.period_s <= 1.0, "{h:?}");
    prop_assert!((1..=MAX_PREVIEW).contains(&h.steps), "{h:?}");
    let ratio = h.binary_period_s / h.period_s;
    prop_assert!(positive(h.binary_period_s) && (ratio - ratio.round()).abs() < 1e-9);
    prop_assert!(
        ratio.round() >= 1.0 && h.steps.is_multiple_of(ratio.round() as usize),
        "{h:?}"
    );
    let w = &c.weights;
    prop_assert!(finite_non_negative(&[
        w.balance,
        w.tracking,
        w.single_support,
        w.step
    ]));
    for v in [
        w.track_position,
        w.track_velocity,
        w.track_acceleration,
        w.track_mean_velocity,
        w.position_lead_m,
    ] {
        prop_assert!(finite_non_negative(&v), "{w:?}");
    }
    prop_assert!(positive(w.jerk) && positive(w.cop_rate) && positive(w.terminal_dcm_slack));
    prop_assert!(finite_non_negative(&[c.constraints.terminal_dcm_margin_m]));
    prop_assert!(!c.constraints.alternate_feet || c.constraints.collision_avoidance);
    let s = &c.solver;
    prop_assert!(finite_non_negative(&[s.rel_gap, s.abs_gap, s.deadline_ms]));
    prop_assert!(s.deadline_ms <= MAX_DURATION_MS && s.max_nodes >= 1);
    prop_assert!((1..=miqp::MAX_THREADS).contains(&s.threads));
    let r = &c.runtime;
    prop_assert!((0..=98).contains(&r.sched_fifo_priority));
    prop_assert!(r
        .cpu_affinity
        .as_slice()
        .iter()
        .all(|&x| (0..1024).contains(&x)));
    for ms in [r.hard_deadline_ms, r.debug_delay_ms] {
        prop_assert!(finite_non_negative(&[ms]) && ms <= MAX_DURATION_MS, "{r:?}");
    }
    prop_assert!(
        r.hard_deadline_ms == 0.0 || s.deadline_ms == 0.0 || r.hard_deadline_ms > s.deadline_ms
    );
    prop_assert!(r.reset_warm_start_after >= 1);
    prop_assert!(positive(r.wait_timeout_ms) && r.wait_timeout_ms <= 500.0);
    Ok(())
}

fn robot_invariants(r: &RobotConfig) -> Result<(), TestCaseError> {
    let l = &r.limits;
    for v in [
        r.mass_kg,
        r.com_height_m,
        r.gravity_mps2,
        r.nominal_foot_width_m,
        r.foot.length_m,
        r.foot.width_m,
        l.max_step_length_m,
        l.max_step_width_m,
        l.max_leg_span_m,
        l.max_swing_velocity_mps,
        l.min_single_support_s,
        l.min_double_support_s,
    ] {
        prop_assert!(positive(v), "{r:?}");
    }
    prop_assert!(!r.name.trim().is_empty());
    prop_assert!(finite_non_negative(&[l.min_lateral_separation_m]));
    prop_assert!(l.min_lateral_separation_m < l.max_step_width_m);
    prop_assert!(r.nominal_foot_width_m <= l.max_step_width_m);
    prop_assert!(r.nominal_foot_width_m >= l.min_lateral_separation_m);
    prop_assert!(r.nominal_foot_width_m <= l.max_leg_span_m);
    let limit = l.gait_velocity_limit();
    if let Some(v) = l.max_velocity_mps {
        prop_assert!(
            finite_non_negative(&v) && v[0] <= limit[0] + 1e-12 && v[1] <= limit[1] + 1e-12
        );
    }
    if let Some(reach) = l.max_com_offset_m {
        prop_assert!(positive(reach) && reach <= 10.0);
    }
    if let Some(m) = l.max_single_support_s {
        prop_assert!(positive(m) && m <= 60.0 && m > l.min_single_support_s);
    }
    Ok(())
}

/// Building a controller for a pair of files that loads and passes the checks of the two
/// together (`check_for_robot`) never panics and never fails on the configuration: what the
/// files' checks let through, `Mpc::new` accepts as a configuration. (Its solver may still
/// refuse the model: with `gravity_mps2 = 99`, in range, the node solver's certified bound
/// finds the Hessian not convex enough for its difference boxes, `MpcError::Update`: a
/// numerical limit of the solver, reported, not a configuration error.)
fn builds(robot: &RobotConfig, cfg: &ControllerConfig) -> Result<(), TestCaseError> {
    let robot_file = config_dir().join("robots/icub.toml");
    if cfg
        .check_for_robot(robot, &robot_file, &Checker::new(&robot_file))
        .is_err()
    {
        return Ok(());
    }
    let mut cfg = *cfg;
    // The solver's helper threads are not what is tested; one keeps the cases cheap.
    cfg.solver.threads = 1;
    if let Err(e @ MpcError::Config(_)) = Mpc::new(robot, &cfg) {
        prop_assert!(false, "validated files, but no controller: {e}");
    }
    Ok(())
}

fn controller_files() -> Vec<PathBuf> {
    [
        "controller.toml",
        "controller_fast.toml",
        "controller_realtime.toml",
    ]
    .map(|f| config_dir().join(f))
    .to_vec()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases(CASES)))]

    #[test]
    fn mutated_controller_files_load_valid_or_name_the_field(
        file in select(controller_files()),
        muts in mutations(3),
    ) {
        let text = read(&file);
        let single = (muts.len() == 1).then(|| &muts[0]);
        match load_controller(&file, &apply_all(&text, &muts)) {
            Ok(cfg) => controller_invariants(&cfg)?,
            Err(e) => {
                let files = [file.clone(), config_dir().join("controller.toml")];
                check_error(&e, &files, single, &text)?;
            }
        }
    }

    #[test]
    fn mutated_robot_files_load_valid_or_name_the_field(muts in mutations(3)) {
        let file = config_dir().join("robots/icub.toml");
        let text = read(&file);
        let single = (muts.len() == 1).then(|| &muts[0]);
        match load_robot(&file, &apply_all(&text, &muts)) {
            Ok(robot) => robot_invariants(&robot)?,
            Err(e) => check_error(&e, std::slice::from_ref(&file), single, &text)?,
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases(BUILD_CASES)))]

    /// Either file mutated, the other as shipped.
    #[test]
    fn mutated_files_that_load_build_a_controller(
        file in select(controller_files()),
        robot_muts in mutations(2),
        controller_muts in mutations(2),
        which in 0..3usize,
    ) {
        let (robot, cfg) = configs();
        let robot_file = config_dir().join("robots/icub.toml");
        let robot = match which {
            0 => match load_robot(&robot_file, &apply_all(&read(&robot_file), &robot_muts)) {
                Ok(r) => r,
                Err(_) => return Ok(()),
            },
            _ => robot,
        };
        let cfg = match which {
            0 => cfg,
            _ => match load_controller(&file, &apply_all(&read(&file), &controller_muts)) {
                Ok(c) => c,
                Err(_) => return Ok(()),
            },
        };
        builds(&robot, &cfg)?;
    }
}

//! Tests of the robot and controller files: the shipped files, unknown keys, wrong types and
//! bad values named, overlays and `--set`.

use super::*;

fn robot_text() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/robots/icub.toml"
    ))
    .unwrap()
}

#[test]
fn shipped_files_parse() {
    let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../config"));
    RobotConfig::load(&dir.join("robots/icub.toml")).unwrap();
    ControllerConfig::load(&dir.join("controller.toml")).unwrap();
}

#[test]
fn unknown_key_names_the_key() {
    let text = robot_text().replace("mass_kg", "mass_kgs");
    let err = parse_toml::<RobotConfig>(Path::new("r.toml"), &text).unwrap_err();
    assert!(err.to_string().contains("mass_kgs"), "{err}");
    assert!(err.to_string().contains("r.toml"), "{err}");
}

#[test]
fn bad_value_names_the_field() {
    let text = robot_text().replace("com_height_m = 0.53", "com_height_m = -0.53");
    let cfg: RobotConfig = parse_toml(Path::new("r.toml"), &text).unwrap();
    let err = cfg.validate(Path::new("r.toml")).unwrap_err();
    assert_eq!(err.field, "com_height_m");
    assert!(err.to_string().contains("r.toml"));
}

#[test]
fn wrong_type_is_reported() {
    let text = robot_text().replace("mass_kg = 33.0", "mass_kg = \"heavy\"");
    let err = parse_toml::<RobotConfig>(Path::new("r.toml"), &text).unwrap_err();
    assert!(err.message.contains("line"), "{err}");
}

#[test]
fn gait_velocity_limit_matches_hand_computed_values() {
    let cfg: RobotConfig = parse_toml(Path::new("r.toml"), &robot_text()).unwrap();
    // Forward: 0.23 m per step, the swing foot travels 0.46 m at 0.8 m/s (0.575 s > 0.3 s),
    // then 0.1 s of double support: 0.23 / 0.675. Lateral: the feet open and close by
    // 0.30 − 0.14 = 0.16 m, each step max(0.16 / 0.8, 0.3) + 0.1 = 0.4 s: 0.16 / 0.8.
    let v = cfg.limits.gait_velocity_limit();
    assert!((v[0] - 0.23 / 0.675).abs() < 1e-12, "{v:?}");
    assert!((v[1] - 0.2).abs() < 1e-12, "{v:?}");
    let mut l = cfg.limits;
    l.max_velocity_mps = Some([0.25, 0.1]);
    assert_eq!(l.clamp_velocity([0.4, -0.3]), [0.25, -0.1]);
    assert_eq!(l.clamp_velocity([-0.1, 0.05]), [-0.1, 0.05]);
}

#[test]
fn max_velocity_above_the_gait_limit_is_refused() {
    let text = robot_text().replace(
        "max_velocity_mps = [0.3, 0.15]",
        "max_velocity_mps = [0.5, 0.1]",
    );
    assert!(
        text.contains("[0.5, 0.1]"),
        "the shipped file states max_velocity_mps"
    );
    let cfg: RobotConfig = parse_toml(Path::new("r.toml"), &text).unwrap();
    let err = cfg.validate(Path::new("r.toml")).unwrap_err();
    assert_eq!(err.field, "limits.max_velocity_mps");
    assert!(err.message.contains("forward 0.5"), "{err}");
}

fn controller_text() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/controller.toml"
    ))
    .unwrap()
}

fn runtime_section(fields: &str) -> String {
    let text = controller_text();
    let start = text.find("[runtime]").unwrap_or(text.len());
    format!("{}\n[runtime]\n{fields}\n", &text[..start])
}

#[test]
fn runtime_section_is_optional() {
    let text = runtime_section("");
    let no_section = &text[..text.find("[runtime]").unwrap()];
    let cfg: ControllerConfig = parse_toml(Path::new("c.toml"), no_section).unwrap();
    assert_eq!(cfg.runtime, RuntimeConfig::default());
    cfg.validate(Path::new("c.toml")).unwrap();
}

#[test]
fn runtime_fields_parse() {
    let text = runtime_section(
        "mlockall = false\nsched_fifo_priority = 40\ncpu_affinity = [1, 0]\n\
         hard_deadline_ms = 25.0\nreset_warm_start_after = 5\ndebug_delay_every = 2\n\
         debug_delay_ms = 20.0",
    );
    let cfg: ControllerConfig = parse_toml(Path::new("c.toml"), &text).unwrap();
    cfg.validate(Path::new("c.toml")).unwrap();
    let r = cfg.runtime;
    assert!(!r.mlockall);
    assert_eq!(r.sched_fifo_priority, 40);
    assert_eq!(r.cpu_affinity.as_slice(), &[1, 0]);
    assert_eq!(r.reset_warm_start_after, 5);
    assert_eq!((r.debug_delay_every, r.debug_delay_ms), (2, 20.0));
    assert_eq!(r.wait_timeout_ms, RuntimeConfig::default().wait_timeout_ms);
    assert_eq!(r.spin_wait_us, RuntimeConfig::default().spin_wait_us);
    let text = runtime_section("spin_wait_us = 0.0");
    let cfg: ControllerConfig = parse_toml(Path::new("c.toml"), &text).unwrap();
    cfg.validate(Path::new("c.toml")).unwrap();
    assert_eq!(cfg.runtime.spin_wait_us, 0.0);
}

#[test]
fn solver_threads_are_checked_and_default_to_one() {
    let text = controller_text();
    let cfg: ControllerConfig = parse_toml(Path::new("c.toml"), &text).unwrap();
    assert_eq!(cfg.solver.settings().threads, cfg.solver.threads);
    let without = text
        .lines()
        .filter(|l| !l.starts_with("threads"))
        .collect::<Vec<_>>()
        .join("\n");
    let cfg: ControllerConfig = parse_toml(Path::new("c.toml"), &without).unwrap();
    assert_eq!(cfg.solver.threads, 1);
    for bad in [0, 9] {
        let text = without.replace("[solver]", &format!("[solver]\nthreads = {bad}"));
        let cfg: ControllerConfig = parse_toml(Path::new("c.toml"), &text).unwrap();
        let err = cfg.validate(Path::new("c.toml")).unwrap_err();
        assert_eq!(err.field, "solver.threads", "{err}");
        assert!(err.to_string().contains(&format!("got {bad}")), "{err}");
    }
}

#[test]
fn bad_runtime_values_name_the_field() {
    let cases = [
        ("sched_fifo_priority = 99", "runtime.sched_fifo_priority"),
        ("sched_fifo_priority = -1", "runtime.sched_fifo_priority"),
        ("cpu_affinity = [-1]", "runtime.cpu_affinity"),
        ("cpu_affinity = [4096]", "runtime.cpu_affinity"),
        (
            "cpu_affinity = [0,1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16]",
            "runtime.cpu_affinity",
        ),
        ("hard_deadline_ms = -1.0", "runtime.hard_deadline_ms"),
        (
            "reset_warm_start_after = 0",
            "runtime.reset_warm_start_after",
        ),
        ("wait_timeout_ms = 0.0", "runtime.wait_timeout_ms"),
        ("wait_timeout_ms = 2000.0", "runtime.wait_timeout_ms"),
        ("spin_wait_us = -1.0", "runtime.spin_wait_us"),
        ("spin_wait_us = 20000.0", "runtime.spin_wait_us"),
        ("spin_wait_us = nan", "runtime.spin_wait_us"),
        ("alloc_pool_kib = 1", "runtime.alloc_pool_kib"),
        ("debug_delay_ms = nan", "runtime.debug_delay_ms"),
        ("command_timeout_ms = 0.0", "runtime.command_timeout_ms"),
        ("command_timeout_ms = 1e9", "runtime.command_timeout_ms"),
        ("command_timeout_ms = nan", "runtime.command_timeout_ms"),
        ("stop_timeout_s = -1.0", "runtime.stop_timeout_s"),
        ("stop_timeout_s = 1e6", "runtime.stop_timeout_s"),
        ("stop_timeout_s = inf", "runtime.stop_timeout_s"),
    ];
    for (line, field) in cases {
        let text = runtime_section(line);
        let cfg: ControllerConfig = parse_toml(Path::new("c.toml"), &text).unwrap();
        let err = cfg.validate(Path::new("c.toml")).unwrap_err();
        assert_eq!(err.field, field, "{line}: {err}");
        assert!(err.to_string().contains("c.toml"), "{err}");
    }
    // The hard deadline must exceed the solve budget.
    let text = runtime_section("hard_deadline_ms = 5.0")
        .replace("deadline_ms = 0.0", "deadline_ms = 10.0");
    let cfg: ControllerConfig = parse_toml(Path::new("c.toml"), &text).unwrap();
    let err = cfg.validate(Path::new("c.toml")).unwrap_err();
    assert_eq!(err.field, "runtime.hard_deadline_ms", "{err}");
    // Unknown keys and wrong types are parse errors naming the file.
    for line in ["mlock_all = true", "cpu_affinity = 3"] {
        let err = parse_toml::<ControllerConfig>(Path::new("c.toml"), &runtime_section(line))
            .unwrap_err();
        assert!(err.to_string().contains("c.toml"), "{err}");
    }
}

fn config_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../config")
}

fn sets(v: &[&str]) -> Vec<Override> {
    v.iter().map(|s| s.parse().unwrap()).collect()
}

#[test]
fn the_realtime_config_is_the_base_with_its_overrides() {
    let base = ControllerConfig::load(&config_dir().join("controller.toml")).unwrap();
    let rt = ControllerConfig::load(&config_dir().join("controller_realtime.toml")).unwrap();
    let mut expected = base;
    expected.solver.deadline_ms = 60.0;
    expected.runtime.hard_deadline_ms = 90.0;
    assert_eq!(rt, expected);
}

#[test]
fn set_overrides_the_controller_and_robot_files() {
    let dir = config_dir();
    let s = sets(&[
        "controller.solver.threads=1",
        "controller.runtime.cpu_affinity=[0, 1]",
        "robot.limits.max_step_length_m=0.25",
    ]);
    let c = ControllerConfig::load_with(&dir.join("controller.toml"), &s).unwrap();
    assert_eq!(c.solver.threads, 1);
    assert_eq!(c.runtime.cpu_affinity.as_slice(), &[0, 1]);
    let r = RobotConfig::load_with(&dir.join("robots/icub.toml"), &s).unwrap();
    assert_eq!(r.limits.max_step_length_m, 0.25);
    assert_eq!(r.mass_kg, 33.0, "the other values stay");
}

#[test]
fn bad_sets_are_named() {
    let path = config_dir().join("controller.toml");
    let cases = [
        (
            "controller.solver.thread=1",
            "solver.thread",
            "unknown field",
        ),
        (
            "controller.solver.threads=\"two\"",
            "solver.threads",
            "invalid type",
        ),
        (
            "controller.solver.threads=0",
            "solver.threads",
            "must be 1 to",
        ),
        ("controller.horizon=3", "horizon", "invalid type"),
        (
            "controller.solver.threads.x=1",
            "solver.threads",
            "not a table",
        ),
    ];
    for (set, field, needle) in cases {
        let err = ControllerConfig::load_with(&path, &sets(&[set])).unwrap_err();
        let shown = err.to_string();
        assert_eq!(err.field, field, "{set}: {shown}");
        assert!(
            shown.contains(needle) && shown.contains(set),
            "{set}: {shown}"
        );
        assert!(shown.contains("controller.toml"), "{shown}");
    }
}

#[test]
fn errors_name_the_file_the_value_came_from() {
    let dir = std::env::temp_dir().join(format!("miqp-config-origin-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let base = config_dir().join("controller.toml");
    let over = dir.join("over.toml");
    let write = |body: &str| {
        let text = format!("extends = {:?}\n{body}", base.display().to_string());
        std::fs::write(&over, text).unwrap();
    };
    write("[solver]\nthreads = 0\n");
    let err = ControllerConfig::load(&over).unwrap_err();
    assert_eq!(
        (err.file.as_path(), err.field.as_str()),
        (over.as_path(), "solver.threads")
    );
    write("[solver]\nthread = 1\n");
    let err = ControllerConfig::load(&over).unwrap_err();
    assert_eq!(
        (err.file.as_path(), err.field.as_str()),
        (over.as_path(), "solver.thread")
    );
    // A check across two values names the field it reports.
    write("[runtime]\nhard_deadline_ms = 5.0\n");
    let s = sets(&["controller.solver.deadline_ms=10.0"]);
    let err = ControllerConfig::load_with(&over, &s).unwrap_err();
    assert_eq!(
        (err.file.as_path(), err.field.as_str()),
        (over.as_path(), "runtime.hard_deadline_ms")
    );
    write("[solver]\nthreads = \"two\"\n");
    let err = ControllerConfig::load(&over).unwrap_err();
    assert_eq!(
        (err.file.as_path(), err.field.as_str()),
        (over.as_path(), "solver.threads")
    );
    // A bad value of a base is the base's, even when read through a file extending it.
    let bad_base = dir.join("bad_base.toml");
    let text = format!(
        "extends = {:?}\n[weights]\njerk = 0.0\n",
        base.display().to_string()
    );
    std::fs::write(&bad_base, text).unwrap();
    let top = dir.join("top.toml");
    std::fs::write(&top, "extends = \"bad_base.toml\"\n[solver]\nthreads = 1\n").unwrap();
    let err = ControllerConfig::load(&top).unwrap_err();
    assert_eq!(
        (err.file.as_path(), err.field.as_str()),
        (bad_base.as_path(), "weights.jerk")
    );
    write("[solver]\nrel_gap = -1.0\n");
    let err = ControllerConfig::load(&over).unwrap_err();
    assert_eq!(err.file, over);
    write("");
    let err =
        ControllerConfig::load_with(&over, &sets(&["controller.weights.jerk=0.0"])).unwrap_err();
    assert_eq!(err.file, over, "a --set value names the file it was set in");
    assert!(
        err.to_string()
            .contains("--set controller.weights.jerk=0.0"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn binary_period_must_divide_horizon() {
    let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../config"));
    let mut cfg = ControllerConfig::load(&dir.join("controller.toml")).unwrap();
    cfg.horizon.binary_period_s = 0.3;
    let err = cfg.validate(Path::new("c.toml")).unwrap_err();
    assert_eq!(err.field, "horizon.binary_period_s");
    cfg.horizon.binary_period_s = 0.15;
    assert!(cfg.validate(Path::new("c.toml")).is_err());
    cfg.horizon.binary_period_s = 0.2;
    cfg.validate(Path::new("c.toml")).unwrap();
}

/// Found by `tests/fuzz_config.rs`: a value of the wrong type in a file read alone was reported
/// under the value toml quotes (field `NaN`), not its key; weights and time settings had no
/// upper bound (a weight of 1e308 made the model's Hessian infinite and panicked `Mpc::new`, a
/// deadline of 1e300 ms panicked the conversion to a `Duration`).
#[test]
fn fuzz_findings_are_named_errors() {
    let path = config_dir().join("controller.toml");
    let text = controller_text();
    let load = |t: &str| -> Result<ControllerConfig, ConfigError> {
        let doc = Document::parse(&path, t)?;
        let cfg: ControllerConfig = doc.deserialize()?;
        cfg.check(&doc.checker())?;
        Ok(cfg)
    };
    let err =
        load(&text.replace("collision_avoidance = true", "collision_avoidance = nan")).unwrap_err();
    assert_eq!(err.field, "constraints.collision_avoidance", "{err}");
    assert!(err.message.contains("line"), "{err}");
    for (from, to, field, range) in [
        (
            "balance = 1.0",
            "balance = 1e308",
            "weights.balance",
            "between 0 and 1e9, got 1e308",
        ),
        (
            "jerk = 1e-6",
            "jerk = 1e10",
            "weights.jerk",
            "at most 1e9, got 1e10",
        ),
        (
            "deadline_ms = 0.0",
            "deadline_ms = 1e300",
            "solver.deadline_ms",
            "between 0 and 3.6e6, got 1e300",
        ),
        (
            "period_s = 0.1\n",
            "period_s = 2.0\n",
            "horizon.period_s",
            "at most 1, got 2",
        ),
    ] {
        assert!(text.contains(from), "{from}");
        let err = load(&text.replacen(from, to, 1)).unwrap_err();
        assert_eq!(err.field, field, "{err}");
        assert!(err.to_string().contains(range), "{err}");
    }
    let robot = robot_text();
    let load_robot = |t: &str| {
        let cfg: RobotConfig = parse_toml(Path::new("r.toml"), t).unwrap();
        cfg.validate(Path::new("r.toml"))
    };
    for (from, to, field) in [
        (
            "com_height_m = 0.53",
            "com_height_m = 0.001",
            "com_height_m",
        ),
        ("gravity_mps2 = 9.81", "gravity_mps2 = 1e9", "gravity_mps2"),
        ("name = \"icub\"", "name = \" \"", "name"),
    ] {
        assert!(robot.contains(from), "{from}");
        let t = robot.replacen(from, to, 1);
        let err = load_robot(&t).unwrap_err();
        assert_eq!(err.field, field, "{err}");
    }
}

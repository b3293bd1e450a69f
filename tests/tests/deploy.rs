//! `deploy/install.sh` (docs/deploying.md), run for real into scratch directories: staged with
//! `--destdir`, every file lands in its FHS place with its mode, the templates are filled in,
//! the installed configuration loads and agrees with the units' limits, a file the site changed
//! is kept; `--dry-run` changes nothing; bad options exit 2; and the installed units pass
//! `systemd-analyze verify` where systemd's tools are installed.

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::Command;

use controller::config::{ControllerConfig, RobotConfig};
use test_support::{output, repo_root, scratch, workspace_bin};

/// Runs the install script with `args` (and the workspace's build as `--bin-dir`).
fn install(args: &[&str]) -> (Option<i32>, String, String) {
    let bin_dir = workspace_bin("controller").parent().unwrap().to_path_buf();
    let mut cmd = Command::new("bash");
    cmd.arg(repo_root().join("deploy/install.sh"))
        .arg("--bin-dir")
        .arg(&bin_dir)
        .args(args)
        .env_remove("DESTDIR");
    output(&mut cmd)
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn mode(path: &Path) -> u32 {
    std::fs::metadata(path).unwrap().permissions().mode() & 0o777
}

/// The value of `Key=` in a unit file (the last one).
fn unit_value(unit: &str, key: &str) -> String {
    unit.lines()
        .rev()
        .find_map(|l| l.strip_prefix(key)?.strip_prefix('='))
        .unwrap_or_else(|| panic!("no {key}= in\n{unit}"))
        .to_string()
}

fn cpus(text: &str) -> Vec<i64> {
    text.split_whitespace()
        .map(|c| c.parse().unwrap())
        .collect()
}

#[test]
fn install_stages_every_file_in_its_place_and_the_configuration_agrees_with_the_units() {
    let dest = scratch("deploy-destdir");
    let d = dest.to_str().unwrap();
    let (code, out, err) = install(&[
        "--destdir",
        d,
        "--priority",
        "70",
        "--control-cpus",
        "1,3",
        "--bridge-cpus",
        "2",
    ]);
    assert_eq!(code, Some(0), "{out}\n{err}");
    assert!(
        out.contains("useradd --system"),
        "says how to create the user: {out}"
    );
    let at = |p: &str| dest.join(p.trim_start_matches('/'));
    for (file, m) in [
        ("usr/local/bin/controller", 0o755),
        ("usr/local/bin/sim-bridge", 0o755),
        ("etc/miqp-walk/controller.toml", 0o644),
        ("etc/miqp-walk/controller_realtime.toml", 0o644),
        ("etc/miqp-walk/controller_robot.toml", 0o644),
        ("etc/miqp-walk/robots/icub.toml", 0o644),
        ("etc/miqp-walk/scenarios/walk_forward.toml", 0o644),
        ("etc/miqp-walk/miqp-walk.env", 0o644),
        ("etc/systemd/system/miqp-walk-controller.service", 0o644),
        ("etc/systemd/system/miqp-walk-bridge.service", 0o644),
        ("etc/tmpfiles.d/miqp-walk.conf", 0o644),
        ("usr/local/share/doc/miqp-walk/deploying.md", 0o644),
    ] {
        assert_eq!(mode(&at(file)), m, "{file}");
    }
    assert!(
        !at("etc/systemd/logind.conf.d").exists(),
        "a system user needs no logind drop-in"
    );
    let controller_unit = read(&at("etc/systemd/system/miqp-walk-controller.service"));
    let bridge_unit = read(&at("etc/systemd/system/miqp-walk-bridge.service"));
    let env = read(&at("etc/miqp-walk/miqp-walk.env"));
    let robot_toml = read(&at("etc/miqp-walk/controller_robot.toml"));
    for text in [&controller_unit, &bridge_unit, &env, &robot_toml] {
        assert!(!text.contains('@'), "a placeholder left:\n{text}");
    }
    // The paths the units and the environment name are installed.
    let exec = unit_value(&controller_unit, "ExecStart");
    assert!(exec.starts_with("/usr/local/bin/controller run "), "{exec}");
    assert!(unit_value(&bridge_unit, "ExecStart").starts_with("/usr/local/bin/sim-bridge --attach"));
    let env_path = |key: &str| {
        env.lines()
            .find_map(|l| l.strip_prefix(key)?.strip_prefix('='))
            .unwrap_or_else(|| panic!("no {key} in\n{env}"))
            .to_string()
    };
    let (config, robot) = (
        at(&env_path("MIQP_CONTROLLER")),
        at(&env_path("MIQP_ROBOT")),
    );
    assert!(at(&env_path("MIQP_SCENARIO")).is_file(), "{env}");
    // The installed configuration loads (its `extends` resolve in /etc/miqp-walk) and asks what
    // the options said, within the limits the controller's unit grants.
    let robot_cfg = RobotConfig::load(&robot).unwrap();
    let cfg = ControllerConfig::load_for_robot(&config, &[], &robot_cfg, &robot).unwrap();
    assert_eq!(cfg.runtime.sched_fifo_priority, 70);
    assert_eq!(cfg.runtime.cpu_affinity.as_slice(), [1, 3]);
    assert!(
        cfg.runtime.mlockall && cfg.runtime.hard_deadline_ms > 0.0,
        "extends the realtime file"
    );
    let rtprio: i32 = unit_value(&controller_unit, "LimitRTPRIO").parse().unwrap();
    assert_eq!(rtprio, 71, "the watchdog's priority");
    assert_eq!(unit_value(&controller_unit, "LimitMEMLOCK"), "infinity");
    // systemd waits longer than the controlled stop may take before it kills the controller.
    let stop_s: f64 = unit_value(&controller_unit, "TimeoutStopSec")
        .trim_end_matches('s')
        .parse()
        .unwrap();
    assert!(
        stop_s >= cfg.runtime.stop_timeout_s + 2.0 * cfg.runtime.wait_timeout_ms * 1e-3,
        "TimeoutStopSec={stop_s}s, runtime.stop_timeout_s = {}",
        cfg.runtime.stop_timeout_s
    );
    for unit in [&controller_unit, &bridge_unit] {
        let pinned = cpus(&unit_value(unit, "CPUAffinity"));
        assert!(
            !pinned.iter().any(|c| [1, 3].contains(c)),
            "{pinned:?} takes a control CPU"
        );
        assert_eq!(unit_value(unit, "CPUSchedulingPolicy"), "other");
        assert_eq!(
            unit_value(unit, "PrivateTmp"),
            "no",
            "iceoryx2 shares /tmp/iceoryx2"
        );
    }
    // The installed binary takes the installed files (0: granted, 1: not on this machine).
    let (code, out, err) = output(
        Command::new(at("usr/local/bin/controller"))
            .args(["check-rt", "--config"])
            .arg(&config)
            .arg("--robot")
            .arg(&robot),
    );
    assert!(matches!(code, Some(0 | 1)), "{out}\n{err}");
    assert!(out.contains("summary: "), "{out}");

    let _ = std::fs::remove_dir_all(dest);
}

#[test]
fn a_file_the_site_changed_is_kept_and_the_new_one_goes_next_to_it() {
    let dest = scratch("deploy-site-file");
    let d = dest.to_str().unwrap();
    let (code, out, err) = install(&["--destdir", d]);
    assert_eq!(code, Some(0), "{out}\n{err}");
    let env_file = dest.join("etc/miqp-walk/miqp-walk.env");
    let env = read(&env_file);
    std::fs::write(&env_file, format!("{env}RUST_LOG=debug\n")).unwrap();
    let (code, out, err) = install(&["--destdir", d]);
    assert_eq!(code, Some(0), "{out}\n{err}");
    assert!(
        out.contains("unchanged: /etc/miqp-walk/robots/icub.toml"),
        "{out}"
    );
    assert!(
        out.contains("keeping the changed /etc/miqp-walk/miqp-walk.env"),
        "{out}"
    );
    assert!(read(&env_file).ends_with("RUST_LOG=debug\n"));
    assert_eq!(
        read(&PathBuf::from(format!("{}.dist", env_file.display()))),
        env
    );
    let _ = std::fs::remove_dir_all(dest);
}

#[test]
fn a_dry_run_changes_nothing_and_says_what_it_would_do() {
    let dest = scratch("deploy-dry-run");
    let (code, out, err) = install(&["--dry-run", "--destdir", dest.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{out}\n{err}");
    assert!(
        std::fs::read_dir(&dest).unwrap().next().is_none(),
        "the dry run wrote into {}",
        dest.display()
    );
    for target in [
        "/usr/local/bin/controller",
        "/etc/miqp-walk/controller_robot.toml",
        "/etc/systemd/system/miqp-walk-controller.service",
        "/etc/systemd/system/miqp-walk-bridge.service",
        "/etc/tmpfiles.d/miqp-walk.conf",
    ] {
        let line = format!("{}{target}", dest.display());
        assert!(
            out.lines()
                .any(|l| l.starts_with("would: install") && l.ends_with(&line)),
            "{target} not announced:\n{out}"
        );
    }
    assert!(out.contains("dry run: nothing changed"), "{out}");
    let _ = std::fs::remove_dir_all(dest);
}

#[test]
fn install_usage_errors_exit_2_and_name_the_option() {
    let cases: &[(&[&str], &str)] = &[
        (&["--frobnicate"], "--frobnicate"),
        (&["--prefix"], "--prefix needs a value"),
        (&["--control-cpus", "2-3"], "--control-cpus `2-3`"),
        (
            &["--control-cpus", "0,2", "--housekeeping-cpus", "0"],
            "share CPU(s) 0",
        ),
        (&["--bridge-cpus", "3"], "--bridge-cpus share CPU(s) 3"),
        (&["--priority", "99"], "--priority `99`"),
        (&["--bridge-priority", "x"], "--bridge-priority `x`"),
        (&["--prefix", "usr/local"], "absolute paths"),
        (&["--user", "Bad User"], "--user"),
    ];
    for (args, needle) in cases {
        let (code, out, err) = install(args);
        assert_eq!(code, Some(2), "{args:?}: {out}\n{err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    let dest = scratch("deploy-no-bins");
    let (code, _, err) = install(&[
        "--destdir",
        dest.to_str().unwrap(),
        "--bin-dir",
        "/nonexistent",
    ]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("/nonexistent/controller is missing"), "{err}");
    let _ = std::fs::remove_dir_all(dest);
}

#[test]
fn the_installed_units_pass_systemd_analyze_verify() {
    if Command::new("systemd-analyze")
        .arg("--version")
        .output()
        .is_err()
    {
        eprintln!("systemd-analyze is not installed: the units are not verified here");
        return;
    }
    // Installed with absolute paths inside the scratch directory, so that verify finds the
    // executables the units name; the user is not created.
    let root = scratch("deploy-verify");
    let (usr, etc) = (root.join("usr"), root.join("etc"));
    let (code, out, err) = install(&[
        "--prefix",
        usr.to_str().unwrap(),
        "--sysconfdir",
        etc.to_str().unwrap(),
        "--no-user",
    ]);
    assert_eq!(code, Some(0), "{out}\n{err}");
    let units = etc.join("systemd/system");
    let (code, out, err) = output(
        Command::new("systemd-analyze")
            .arg("verify")
            .arg(units.join("miqp-walk-controller.service"))
            .arg(units.join("miqp-walk-bridge.service")),
    );
    assert_eq!(code, Some(0), "{out}\n{err}");
    // verify exits 0 on settings it ignores, but names them.
    assert!(
        out.trim().is_empty() && err.trim().is_empty(),
        "{out}\n{err}"
    );
    let _ = std::fs::remove_dir_all(root);
}

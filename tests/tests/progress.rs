//! The progress line of a `sim-bridge` run: drawn on a terminal (a pseudo-terminal here), and
//! nothing at all on a piped stderr (CI logs).

use std::fs::File;
use std::io::Read;
use std::os::fd::{FromRawFd, OwnedFd};
use std::process::{Command, Stdio};

use test_support::{output, scenario_file, scratch, workspace_bin};

/// A 2 s in-process run of walk_forward writing into `out`.
fn run_args(out: &std::path::Path) -> Vec<String> {
    vec![
        "--scenario".into(),
        scenario_file("walk_forward.toml").display().to_string(),
        "--out".into(),
        out.display().to_string(),
        "--in-process".into(),
        "--set".into(),
        "scenario.duration_s=2".into(),
    ]
}

#[test]
fn a_piped_stderr_gets_no_progress_line() {
    let dir = scratch("progress_piped");
    let (code, stdout, stderr) = output(
        Command::new(workspace_bin("sim-bridge"))
            .env_remove("RUST_LOG")
            .args(run_args(&dir)),
    );
    assert_eq!(code, Some(0), "{stdout}\n{stderr}");
    assert!(stdout.contains("walk_forward: did not fall"), "{stdout}");
    assert_eq!(stderr, "", "nothing on a piped stderr");
}

/// A pseudo-terminal of 120 columns: `(controller side, terminal side)`.
fn pty() -> (OwnedFd, OwnedFd) {
    let (mut master, mut slave) = (-1, -1);
    let size = libc::winsize {
        ws_row: 40,
        ws_col: 120,
        ws_xpixel: 0,
        ws_ypixel: 0,
    };
    // SAFETY: valid out-pointers for the two descriptors and a valid winsize; no name buffer or
    // termios asked for.
    let r = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            std::ptr::null(),
            &size,
        )
    };
    assert_eq!(r, 0, "openpty: {}", std::io::Error::last_os_error());
    // SAFETY: openpty returned two open descriptors that nothing else owns.
    unsafe { (OwnedFd::from_raw_fd(master), OwnedFd::from_raw_fd(slave)) }
}

#[test]
fn a_terminal_gets_a_progress_line_that_leaves_stdout_alone() {
    let dir = scratch("progress_tty");
    let (master, slave) = pty();
    let child = Command::new(workspace_bin("sim-bridge"))
        .env_remove("RUST_LOG")
        .env("TERM", "xterm")
        .args(run_args(&dir))
        .stdout(Stdio::piped())
        .stderr(Stdio::from(slave))
        .spawn()
        .unwrap();
    let reader = std::thread::spawn(move || {
        let mut term = File::from(master);
        let mut seen = Vec::new();
        let mut buf = [0u8; 4096];
        // EIO once the child (the last holder of the terminal side) has exited.
        while let Ok(n) = term.read(&mut buf) {
            if n == 0 {
                break;
            }
            seen.extend_from_slice(&buf[..n]);
        }
        String::from_utf8_lossy(&seen).into_owned()
    });
    let out = child.wait_with_output().unwrap();
    let term = reader.join().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{term}");
    assert!(stdout.contains("walk_forward: did not fall"), "{stdout}");
    assert!(
        !stdout.contains('\r'),
        "the bar stays off stdout: {stdout:?}"
    );
    // The bar names the run and counts simulated time against the duration, the steps, the
    // solves over budget and the fallbacks; redrawn in place.
    assert!(term.contains("walk_forward "), "{term:?}");
    assert!(
        term.contains("/2.0 s, ") && term.contains(" steps, ") && term.contains(" misses, "),
        "{term:?}"
    );
    assert!(term.contains('\r'), "{term:?}");
}

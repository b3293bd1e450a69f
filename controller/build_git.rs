// The body of both build scripts (`controller/build.rs`, `sim-bridge/build.rs` include it): sets
// `MIQP_GIT_COMMIT` to `git rev-parse --short HEAD`, or to `unknown` when git or the repository is
// absent (a source archive). Plain comments here: an included file cannot carry inner doc comments.

use std::path::Path;
use std::process::Command;

fn git(dir: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .args(args)
        .current_dir(dir)
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let s = String::from_utf8(out.stdout).ok()?.trim().to_string();
    (!s.is_empty()).then_some(s)
}

fn main() {
    let dir = std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR");
    let dir = Path::new(&dir);
    let commit = git(dir, &["rev-parse", "--short", "HEAD"]).unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=MIQP_GIT_COMMIT={commit}");
    // Run again when HEAD moves: a checkout changes HEAD, a commit the branch's ref (files that
    // do not exist are not watched: cargo would run the script on every build).
    let mut watched = vec!["HEAD".to_string(), "packed-refs".to_string()];
    watched.extend(git(dir, &["symbolic-ref", "-q", "HEAD"]));
    for what in &watched {
        if let Some(p) = git(dir, &["rev-parse", "--git-path", what]) {
            let p = dir.join(p);
            if p.exists() {
                println!("cargo:rerun-if-changed={}", p.display());
            }
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
}

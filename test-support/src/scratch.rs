//! Scratch directories: one per test, under the temp dir.

use std::path::{Path, PathBuf};

/// An empty directory for the files of the test `name`:
/// `<temp>/miqp-test-<test binary>-<pid>-<name>`, removed first if an earlier run left it. The
/// binary and the process id keep concurrent test processes apart; `name` must be unique among
/// the tests of one binary. The test removes it at its end (a failed test leaves it to look at).
pub fn scratch(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable");
    let stem = exe.file_stem().and_then(|s| s.to_str()).unwrap_or("test");
    // `cargo` names test executables `<name>-<hash>`.
    let binary = stem.rsplit_once('-').map_or(stem, |(b, _)| b);
    let dir =
        std::env::temp_dir().join(format!("miqp-test-{binary}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)
        .unwrap_or_else(|e| panic!("cannot create {}: {e}", Path::display(&dir)));
    dir
}

#[cfg(test)]
mod tests {
    #[test]
    fn scratch_directories_are_fresh_and_named_by_test() {
        let a = super::scratch("a");
        std::fs::write(a.join("f"), "x").unwrap();
        let again = super::scratch("a");
        assert_eq!(a, again);
        assert!(
            std::fs::read_dir(&again).unwrap().next().is_none(),
            "emptied"
        );
        let b = super::scratch("b");
        assert_ne!(a, b);
        let name = a.file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.starts_with("miqp-test-test_support-"), "{name}");
        let _ = std::fs::remove_dir_all(a);
        let _ = std::fs::remove_dir_all(b);
    }
}

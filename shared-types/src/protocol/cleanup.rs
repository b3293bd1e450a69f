//! [`cleanup`]: what `controller cleanup --ipc-prefix P` does — removes what the runs of one
//! prefix left behind after a crash (kill -9, power loss), and refuses while a process of the
//! prefix is still running.

use std::path::{Path, PathBuf};

use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;

use super::{leftovers, remove_domain_if_empty, Endpoint, Ipc, ProtocolError};

/// Where iceoryx2 keeps its files by default: shared memory and its directory in `/tmp`.
pub const IPC_DIRS: [&str; 2] = ["/dev/shm", "/tmp/iceoryx2"];

/// A node of the prefix that is still running.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LiveNode {
    /// The node's name (`miqp_controller`, `sim-bridge`, …), if iceoryx2 could read it.
    pub name: String,
    /// The process id, if known.
    pub pid: Option<i32>,
}

/// What [`cleanup`] did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Dead nodes whose resources were removed.
    pub dead_nodes_removed: usize,
    /// Dead nodes whose resources could not be removed (e.g. permissions).
    pub dead_nodes_failed: usize,
    /// Nodes still running: while there is one, nothing but dead nodes' resources is removed.
    pub live_nodes: Vec<LiveNode>,
    /// Files of the prefix removed after iceoryx2's own clean-up (left by a crash).
    pub files_removed: Vec<PathBuf>,
    /// Files of the prefix still there afterwards.
    pub left: Vec<PathBuf>,
}

/// Removes the stale resources of the dead nodes of `endpoint`'s prefix; then, if no node of
/// the prefix is alive, its management segment and any file of the prefix still under
/// [`IPC_DIRS`]. Only for an explicit prefix (the default domain is shared with other
/// applications: [`ProtocolError::NoPrefix`] for `None`).
pub fn cleanup(endpoint: &Endpoint) -> Result<CleanupReport, ProtocolError> {
    cleanup_in(endpoint, &IPC_DIRS.map(Path::new))
}

/// [`cleanup`] with the directories to sweep given.
pub fn cleanup_in(endpoint: &Endpoint, dirs: &[&Path]) -> Result<CleanupReport, ProtocolError> {
    let Some(prefix) = endpoint.prefix.clone() else {
        return Err(ProtocolError::NoPrefix);
    };
    let config = endpoint.config()?;
    let mut report = CleanupReport::default();
    let mut dead = Vec::new();
    Node::<Ipc>::list(&config, |state| {
        match state {
            NodeState::Alive(view) => report.live_nodes.push(LiveNode {
                name: view
                    .details()
                    .as_ref()
                    .map_or_else(|| "?".to_string(), |d| d.name().to_string()),
                pid: view.id().pid::<Ipc>().ok().map(|p| p.value()),
            }),
            NodeState::Dead(view) => dead.push(view),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => report.dead_nodes_failed += 1,
        }
        CallbackProgression::Continue
    })
    .map_err(ProtocolError::ListNodes)?;
    for view in dead {
        match view.try_remove_stale_resources() {
            Ok(()) => report.dead_nodes_removed += 1,
            Err(_) => report.dead_nodes_failed += 1,
        }
    }
    if report.live_nodes.is_empty() {
        remove_domain_if_empty(endpoint)?;
        for dir in dirs {
            for path in leftovers(dir, &prefix) {
                let removed = if path.is_dir() {
                    std::fs::remove_dir_all(&path)
                } else {
                    std::fs::remove_file(&path)
                };
                if removed.is_ok() {
                    report.files_removed.push(path);
                }
            }
        }
    }
    report.left = dirs.iter().flat_map(|d| leftovers(d, &prefix)).collect();
    Ok(report)
}

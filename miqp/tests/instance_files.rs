//! Instance files end to end: a hand-written `miqp-instance/1` file is loaded, solved, and compared
//! with its known optimum; the same solve path is checked to allocate only clarabel's one
//! allocation per QP (docs/design.md).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use miqp::instance::{self, result_json};
use miqp::{BranchAndBound, NodeSolver, Settings, Status};

/// Counts the allocations of the current thread (tests run on several threads).
struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: every call is forwarded unchanged to the system allocator, which upholds the
// `GlobalAlloc` contract; counting touches only a thread-local and never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: the caller's `alloc` contract (non-zero layout) is passed on as is.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from this allocator, i.e. from `System`, with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: `ptr` came from `System` with `layout`; the caller's `realloc` contract holds.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(|c| c.get())
}

/// Variables b0, b1, b2 (binary) and y: pick exactly one level (b0 + b1 + b2 = 1), y is the
/// chosen level 1, 2 or 3 (y − b0 − 2 b1 − 3 b2 = 0), cost (y − 2.4)² + 0.1 b1, and a redundant
/// one-sided row b0 + y ≤ 10 with a `null` lower bound.
/// Levels cost 1.96, 0.16 + 0.1 = 0.26 and 0.36: the optimum is b1 = 1, y = 2, objective 0.26.
const INSTANCE: &str = r#"{
  "format": "miqp-instance/1",
  "name": "pick-a-level",
  "n": 4,
  "m": 3,
  "P": {"rows": [3], "cols": [3], "vals": [2.0]},
  "q": [0.0, 0.1, 0.0, -4.8],
  "r": 5.76,
  "A": {"rows": [0, 0, 0, 1, 1, 1, 1, 2, 2],
        "cols": [0, 1, 2, 3, 0, 1, 2, 0, 3],
        "vals": [1, 1, 1, 1, -1, -2, -3, 1, 1]},
  "lower": [1, 0, null],
  "upper": [1, 0, 10],
  "var_lower": [0, 0, 0, null],
  "var_upper": [1, 1, 1, null],
  "binary": [0, 1, 2],
  "optimum": {"objective": 0.26, "x": [0, 1, 0, 2], "solver": "by hand"}
}"#;

fn write_instance(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("miqp-instance-files-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, INSTANCE).unwrap();
    path
}

#[test]
fn hand_written_instance_solves_to_its_known_optimum() {
    let path = write_instance("pick_a_level.json");
    let inst = instance::read(&path).unwrap();
    assert_eq!(inst.name, "pick-a-level");
    let reference = inst.optimum.clone().expect("the file has an optimum");
    assert_eq!(reference.solver.as_deref(), Some("by hand"));
    let problem = inst.problem;
    assert_eq!(problem.var_lower[3], f64::NEG_INFINITY);
    assert_eq!(problem.lower[2], f64::NEG_INFINITY);

    let mut bnb = BranchAndBound::new(&problem, Settings::default()).unwrap();
    let report = bnb.solve(&[], None);
    assert_eq!(report.status, Status::Optimal);
    assert!(
        (report.objective - reference.objective).abs() < 1e-6,
        "{report:?}"
    );
    let x = bnb.solution();
    let expected = reference.x.unwrap();
    for (a, b) in x.iter().zip(&expected) {
        assert!((a - b).abs() < 1e-6, "{x:?} vs {expected:?}");
    }
    let json = result_json(&report, x);
    assert_eq!(json["status"], "optimal");
    assert!((json["objective"].as_f64().unwrap() - 0.26).abs() < 1e-6);
    assert_eq!(json["nodes"].as_u64().unwrap(), u64::from(report.nodes));

    // Saved again by our writer, the file loads back to the same problem.
    let again = path.with_file_name("pick_a_level_saved.json");
    instance::save(&again, "pick-a-level", &problem, None).unwrap();
    assert_eq!(instance::load(&again).unwrap(), (problem, None));
}

#[test]
fn solving_allocates_only_once_per_clarabel_qp() {
    for node_solver in [NodeSolver::Clarabel, NodeSolver::DualActiveSet] {
        allocations_per_tick(node_solver);
    }
}

fn allocations_per_tick(node_solver: NodeSolver) {
    let path = write_instance("alloc.json");
    let (problem, _) = instance::load(&path).unwrap();
    let settings = Settings::default().node_solver(node_solver);
    let mut bnb = BranchAndBound::new(&problem, settings).unwrap();
    let candidate = [1.0, 0.0, 0.0, 1.0];
    let mut q = problem.q.clone();
    let _ = bnb.solve(&[&candidate], None); // warm-up
    for tick in 0..20 {
        // A tick: new q and bounds, then a warm-started solve.
        q[1] = 0.1 + 0.01 * f64::from(tick);
        let before = allocations();
        bnb.update_q(&q).unwrap();
        bnb.update_row_bounds(&problem.lower, &problem.upper)
            .unwrap();
        bnb.update_var_bounds(&problem.var_lower, &problem.var_upper)
            .unwrap();
        let report = bnb.solve(&[&candidate], None);
        let used = allocations() - before;
        assert_eq!(report.status, Status::Optimal);
        assert_eq!(
            used,
            u64::from(report.clarabel_solves),
            "{node_solver:?}, tick {tick}: {used} allocations for {} clarabel solves",
            report.clarabel_solves
        );
        if node_solver == NodeSolver::Clarabel {
            assert_eq!(report.clarabel_solves, report.qp_solves);
        }
    }
}

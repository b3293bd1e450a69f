//! Round trips, malformed files and the result JSON.

use serde_json::{json, Value};

use super::*;
use crate::{BranchAndBound, Settings, SparseMatrix};

fn sample() -> Problem {
    Problem {
        n: 3,
        p: SparseMatrix::upper_triangular_from_triplets(
            3,
            &[0, 0, 1, 2],
            &[0, 1, 1, 2],
            &[2.0, 0.5, 1.0, 3.0],
        )
        .unwrap(),
        q: vec![-1.0, 0.25, -2.0],
        r: 1.5,
        a: SparseMatrix::from_triplets(2, 3, &[0, 0, 1, 1], &[0, 2, 1, 2], &[1.0, 1.0, 1.0, -1.0])
            .unwrap(),
        lower: vec![1.0, f64::NEG_INFINITY],
        upper: vec![1.0, 0.5],
        var_lower: vec![0.0, f64::NEG_INFINITY, -2.0],
        var_upper: vec![1.0, f64::INFINITY, f64::INFINITY],
        binary: vec![0],
    }
}

fn tmp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("miqp-instance-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn save_then_load_round_trips() {
    let p = sample();
    let reference = Reference {
        objective: 1.25,
        x: Some(vec![1.0, 0.0, 0.0]),
        solver: Some("hand".into()),
    };
    let path = tmp("round_trip.json");
    save(&path, "round trip", &p, Some(&reference)).unwrap();
    let inst = read(&path).unwrap();
    assert_eq!(inst.name, "round trip");
    assert_eq!(inst.problem, p);
    assert_eq!(inst.optimum, Some(reference));
    let (p2, opt) = load(&path).unwrap();
    assert_eq!(p2, p);
    assert!(opt.is_some());
    save(&path, "no optimum", &p, None).unwrap();
    assert_eq!(load(&path).unwrap().1, None);
}

#[test]
fn warm_start_round_trips_and_is_optional() {
    let inst = Instance {
        name: "warm".into(),
        problem: sample(),
        optimum: None,
        warm_start: vec![vec![1.0, 0.5, -0.25], vec![0.0, 0.0, 0.0]],
        objective_floor: Some(-0.5),
        difference_boxes: vec![DifferenceBox {
            i: 1,
            j: 2,
            lower: 0.0,
            upper: 0.5,
        }],
        branch_last: vec![0],
        shift: Some(Shift {
            var: vec![Shift::NONE, 0, 1],
            row: (0..sample().m()).rev().collect(),
            dropped: 1,
        }),
    };
    let path = tmp("warm_start.json");
    inst.save(&path).unwrap();
    assert_eq!(read(&path).unwrap(), inst);
    // Without candidates the field is not written, and a file without it loads with none.
    let cold = Instance {
        warm_start: Vec::new(),
        ..inst.clone()
    };
    assert!(cold.to_json().get("warm_start").is_none());
    cold.save(&path).unwrap();
    assert_eq!(read(&path).unwrap().warm_start, Vec::<Vec<f64>>::new());
    let mut v = inst.to_json();
    v["warm_start"] = Value::Null;
    assert!(parse(&v.to_string(), "null.json")
        .unwrap()
        .warm_start
        .is_empty());
}

fn broken(edit: impl FnOnce(&mut Value)) -> String {
    let mut v = to_json("broken", &sample(), None);
    edit(&mut v);
    let path = tmp("instance.json");
    std::fs::write(&path, v.to_string()).unwrap();
    let e = load(&path).unwrap_err();
    let msg = e.to_string();
    assert!(msg.starts_with(&path.display().to_string()), "{msg}");
    msg
}

#[test]
fn malformed_files_name_the_field() {
    let msg = broken(|v| v["A"]["rows"][2] = json!(40));
    assert!(
        msg.ends_with("field `A.rows`[2] = 40 is out of range (m = 2)"),
        "{msg}"
    );
    let msg = broken(|v| v["P"]["cols"][1] = json!(7));
    assert!(
        msg.contains("`P.cols`[1] = 7 is out of range (n = 3)"),
        "{msg}"
    );
    let msg = broken(|v| v["lower"][0] = json!("x"));
    assert!(
        msg.contains("field `lower`[0] must be a number or null"),
        "{msg}"
    );
    let msg = broken(|v| v["var_upper"] = json!([1.0]));
    assert!(
        msg.contains("field `var_upper` has 1 entries, expected 3"),
        "{msg}"
    );
    let msg = broken(|v| {
        v.as_object_mut().unwrap().remove("q");
    });
    assert!(msg.contains("field `q` is missing"), "{msg}");
    let msg = broken(|v| v["format"] = json!("miqp-instance/0"));
    assert!(msg.contains("field `format`"), "{msg}");
    let msg = broken(|v| {
        v["P"]["rows"][1] = json!(1);
        v["P"]["cols"][1] = json!(0);
    });
    assert!(msg.contains("below the diagonal"), "{msg}");
    let msg = broken(|v| v["binary"][0] = json!(5));
    assert!(
        msg.contains("field `binary`[0] = 5 is out of range (n = 3)"),
        "{msg}"
    );
    let msg = broken(|v| v["warm_start"] = json!([[1.0, 0.0, 0.0], [1.0, 0.0]]));
    assert!(
        msg.ends_with("field `warm_start[1]` has 2 entries, expected 3"),
        "{msg}"
    );
    let msg = broken(|v| v["warm_start"] = json!([[1.0, "a", 0.0]]));
    assert!(
        msg.ends_with("field `warm_start[0]`[1] must be a number"),
        "{msg}"
    );
    let msg = broken(|v| v["warm_start"] = json!([1.0, 0.0, 0.0]));
    assert!(
        msg.ends_with("field `warm_start[0]` must be an array"),
        "{msg}"
    );
    let msg = broken(|v| v["warm_start"] = json!({"x": 1}));
    assert!(
        msg.ends_with("field `warm_start` must be an array"),
        "{msg}"
    );
    let msg = broken(|v| v["optimum"] = json!({"objective": 1.0, "x": [1.0, 0.0]}));
    assert!(
        msg.ends_with("field `optimum.x` has 2 entries, expected 3"),
        "{msg}"
    );
    let msg = broken(|v| v["difference_boxes"] = json!([[0, 3, 0.0, 1.0]]));
    assert!(
        msg.ends_with(
            "field `difference_boxes[0]` must be [i, j, lower, upper] with variable indices \
             below n"
        ),
        "{msg}"
    );
    let msg = broken(|v| v["branch_last"] = json!([1]));
    assert!(
        msg.ends_with("field `branch_last`[0] = 1 must be an index in `binary`"),
        "{msg}"
    );
    let msg = broken(|v| v["branch_last"] = json!([0, -1]));
    assert!(msg.contains("field `branch_last`[1]"), "{msg}");
    let msg = broken(|v| v["objective_floor"] = json!("low"));
    assert!(
        msg.ends_with("field `objective_floor` must be a number"),
        "{msg}"
    );
    let msg = broken(|v| v["binary"][0] = json!(2)); // var_lower[2] = -2
    assert!(
        msg.contains("binary variable 2 has bounds [-2, inf]"),
        "{msg}"
    );
}

/// Found by `tests/fuzz_instance.rs`: a huge `n` or `m` was used to size the sparse matrices
/// before any array was checked against it (`n = 2^64 − 1` overflowed `n + 1` and panicked on an
/// index, `n = 2^53` aborted the process on a failed allocation of 2^56 bytes). The arrays of
/// those lengths are checked first now.
#[test]
fn huge_sizes_are_length_errors() {
    for n in [u64::MAX, 1u64 << 53, 1_000_000_000] {
        let msg = broken(|v| v["n"] = json!(n));
        assert!(
            msg.ends_with(&format!("field `q` has 3 entries, expected {n}")),
            "{msg}"
        );
        let msg = broken(|v| v["m"] = json!(n));
        assert!(
            msg.ends_with(&format!("field `lower` has 2 entries, expected {n}")),
            "{msg}"
        );
    }
}

#[test]
fn result_json_has_the_contract_fields() {
    let p = sample();
    let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
    let report = bnb.solve(&[], None);
    let v = result_json(&report, bnb.solution());
    for k in [
        "status",
        "objective",
        "x",
        "nodes",
        "qp_solves",
        "solve_time_us",
        "gap",
    ] {
        assert!(v.get(k).is_some(), "missing {k}");
    }
    assert_eq!(v["status"], "optimal");
    assert_eq!(v["x"].as_array().unwrap().len(), 3);
}

//! Solves one `miqp-instance/1` file and prints how the solve ended.
//!
//! ```text
//! cargo run --release -p miqp --example solve_instance -- FILE.json [--warm] [--threads N]
//! ```
//!
//! The file's hints (objective floor, difference boxes, branch-last binaries) are given to the
//! solver; `--warm` also offers its `warm_start` candidates, as the solve that wrote the file
//! did. Prints status, objective, bound, gap, nodes and QP solves; exits with 1 when the file
//! cannot be read or the solver refuses it, 2 on a bad command line.

use std::process::ExitCode;

use miqp::instance;
use miqp::{BranchAndBound, Settings, MAX_THREADS};

const USAGE: &str = "usage: solve_instance FILE.json [--warm] [--threads N]";

/// The command line.
struct Args {
    file: String,
    warm: bool,
    threads: usize,
}

fn parse_args() -> Result<Args, String> {
    let mut file = None;
    let mut warm = false;
    let mut threads = 1;
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        match a.as_str() {
            "--warm" => warm = true,
            "--threads" => {
                let v = it.next().ok_or("--threads needs a value")?;
                threads = v
                    .parse()
                    .ok()
                    .filter(|t| (1..=MAX_THREADS).contains(t))
                    .ok_or(format!("--threads: `{v}` is not in 1..={MAX_THREADS}"))?;
            }
            "-h" | "--help" => return Err(String::new()),
            s if s.starts_with('-') => return Err(format!("unknown option `{s}`")),
            s => {
                if file.replace(s.to_string()).is_some() {
                    return Err("give exactly one instance file".to_string());
                }
            }
        }
    }
    let file = file.ok_or("missing instance file")?;
    Ok(Args {
        file,
        warm,
        threads,
    })
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) if e.is_empty() => {
            println!("{USAGE}");
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            eprintln!("solve_instance: {e}\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    let inst = match instance::read(&args.file) {
        Ok(i) => i,
        Err(e) => {
            eprintln!("solve_instance: {e}");
            return ExitCode::from(1);
        }
    };
    let settings = Settings::default().threads(args.threads);
    let mut solver = match BranchAndBound::new(&inst.problem, settings) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("solve_instance: {}: {e}", args.file);
            return ExitCode::from(1);
        }
    };
    if let Err(e) = inst.apply_hints(&mut solver) {
        eprintln!("solve_instance: {}: {e}", args.file);
        return ExitCode::from(1);
    }
    let candidates: Vec<&[f64]> = if args.warm {
        inst.warm_start.iter().map(Vec::as_slice).collect()
    } else {
        Vec::new()
    };
    let r = solver.solve(&candidates, None);
    println!("instance   {}", args.file);
    println!(
        "size       {} variables, {} rows, {} binaries",
        inst.problem.n,
        inst.problem.m(),
        inst.problem.binary.len()
    );
    println!("status     {}", instance::status_name(r.status));
    println!("objective  {}", r.objective);
    println!("bound      {}", r.bound);
    println!("gap        {:.3e}", r.gap);
    println!("nodes      {}", r.nodes);
    println!(
        "QP solves  {} ({} by clarabel)",
        r.qp_solves, r.clarabel_solves
    );
    println!("time       {:.3} ms", r.solve_time.as_secs_f64() * 1e3);
    if let Some(o) = &inst.optimum {
        println!("reference  {} (stored in the file)", o.objective);
    }
    ExitCode::SUCCESS
}

//! The CSV logs of a run: `log.csv` (one row per 1 ms simulation step) and `plans.csv` (one row
//! per plan received).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use super::{io_err, ipc_us};
use crate::runner::{RunError, RunLog};

/// Writes `log.csv` (one row per 1 ms step). New columns go at the end (scripts read older
/// files by column name); `cop_plan_*` are empty when no planned state covers the step.
pub fn write_csv(path: &Path, log: &RunLog) -> Result<(), RunError> {
    let mut w = BufWriter::new(File::create(path).map_err(io_err(path))?);
    let mut write = || -> std::io::Result<()> {
        writeln!(
            w,
            "t,com_x,com_y,com_vx,com_vy,cop_x,cop_y,cop_cmd_x,cop_cmd_y,left_x,left_y,\
             left_contact,right_x,right_y,right_contact,force_x,force_y,vel_ref_x,vel_ref_y,\
             plan_seq,plan_status,cop_plan_x,cop_plan_y"
        )?;
        let mut plan_cop = String::with_capacity(32);
        for r in &log.rows {
            plan_cop.clear();
            if let Some(p) = r.cop_plan {
                use std::fmt::Write as _;
                let _ = write!(plan_cop, "{:.7},{:.7}", p[0], p[1]);
            } else {
                plan_cop.push(',');
            }
            writeln!(
                w,
                "{:.3},{:.7},{:.7},{:.7},{:.7},{:.7},{:.7},{:.7},{:.7},{:.7},{:.7},{},{:.7},{:.7},\
                 {},{:.4},{:.4},{:.4},{:.4},{},{},{}",
                r.t,
                r.com_pos[0],
                r.com_pos[1],
                r.com_vel[0],
                r.com_vel[1],
                r.cop[0],
                r.cop[1],
                r.cop_cmd[0],
                r.cop_cmd[1],
                r.feet[0][0],
                r.feet[0][1],
                r.contact[0] as u8,
                r.feet[1][0],
                r.feet[1][1],
                r.contact[1] as u8,
                r.force[0],
                r.force[1],
                r.vel_ref[0],
                r.vel_ref[1],
                r.plan_seq,
                r.plan_status.name(),
                plan_cop
            )?;
        }
        w.flush()
    };
    write().map_err(io_err(path))
}

/// Writes `plans.csv` (one row per plan received).
pub fn write_plans_csv(path: &Path, log: &RunLog) -> Result<(), RunError> {
    let mut w = BufWriter::new(File::create(path).map_err(io_err(path))?);
    let mut write = || -> std::io::Result<()> {
        writeln!(
            w,
            "state_seq,t_state,plan_seq,status,solve_us,nodes,qp_solves,gap,terminal_slack_m,\
             received_t,round_trip_us,ipc_us,to_controller_us,before_solve_us,after_solve_us,\
             to_bridge_us"
        )?;
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.1}"));
        for t in &log.ticks {
            writeln!(
                w,
                "{},{:.3},{},{},{},{},{},{:e},{:.6},{:.3},{},{},{},{},{},{}",
                t.state_seq,
                t.t,
                t.plan_seq,
                t.status.name(),
                t.solve_time_us,
                t.nodes,
                t.qp_solves,
                t.gap,
                t.terminal_slack,
                t.received_t,
                opt(t.round_trip_us),
                opt(ipc_us(t)),
                opt(t.legs.map(|l| l.to_controller_us)),
                opt(t.legs.map(|l| l.before_solve_us)),
                opt(t.legs.map(|l| l.after_solve_us)),
                opt(t.legs.map(|l| l.to_bridge_us)),
            )?;
        }
        w.flush()
    };
    write().map_err(io_err(path))
}

//! The controller in the same process as the simulator (`--in-process`): deterministic, for
//! tests and analysis. The co-process mode talks to the same `controller::mpc::Mpc` over iceoryx2.

use std::path::Path;

use controller::config::{ControllerConfig, RobotConfig};
use controller::mpc::{Mpc, MpcError};
use shared_types::{Plan, RobotState};

use crate::runner::{PlanSource, PlanSourceError};

/// A [`PlanSource`] that calls the MPC directly.
pub struct InProcess {
    mpc: Mpc,
}

impl InProcess {
    /// Builds the controller; `dump_dir` makes it write every tick's MIQP there.
    pub fn new(
        robot: &RobotConfig,
        cfg: &ControllerConfig,
        dump_dir: Option<&Path>,
    ) -> Result<Self, String> {
        let mut mpc = Mpc::new(robot, cfg).map_err(|e| e.to_string())?;
        mpc.set_dump_dir(dump_dir).map_err(|e| e.to_string())?;
        Ok(InProcess { mpc })
    }

    /// Makes `token` stop the controller's solves (see [`Mpc::set_cancel_token`]).
    pub fn set_cancel_token(&mut self, token: miqp::CancelToken) {
        self.mpc.set_cancel_token(token);
    }
}

impl PlanSource for InProcess {
    fn plan(&mut self, state: &RobotState, plan: &mut Plan) -> Result<(), PlanSourceError> {
        match self.mpc.tick(state, plan) {
            Ok(_) => Ok(()),
            // As the co-process controller does: a state that fails validation is answered
            // with the last valid plan, and the run goes on.
            Err(MpcError::BadState(_)) => {
                self.mpc.fallback(state, plan);
                Ok(())
            }
            Err(e) => Err(PlanSourceError::NoPlan(e.to_string())),
        }
    }
}

/// The in-process controller as a boxed [`PlanSource`].
pub fn controller_source(
    robot: &RobotConfig,
    cfg: &ControllerConfig,
    dump_dir: Option<&Path>,
) -> Result<Box<dyn PlanSource>, String> {
    Ok(Box::new(InProcess::new(robot, cfg, dump_dir)?))
}

//! The stabiliser between the plan and the kinematic CoM task (see the crate documentation).

/// The commanded horizontal CoM of a position-controlled robot: the planned CoM shifted against
/// the error of the measured divergent component of motion (DCM, `ξ = c + ċ/ω`),
/// `c_cmd = c_plan + k (ξ_plan − ξ_meas)`.
///
/// A robot ahead of its plan (pushed, or leaning) is commanded behind it: the position servos
/// pull the body back through the ankles, which moves the CoP forward, the direction that stops
/// the DCM's divergence. `k` is dimensionless (`k = 0`: the plan alone); the `1/ω` it gives the
/// velocity error makes the correction damp the body's sway as well as its offset.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ComTracker {
    gain: f64,
    omega: f64,
}

impl ComTracker {
    /// A tracker of DCM gain `gain` for a pendulum of natural frequency `omega` (1/s).
    pub fn new(gain: f64, omega: f64) -> Self {
        ComTracker { gain, omega }
    }

    /// The commanded CoM given the planned and the measured CoM position and velocity (m, m/s).
    pub fn command(
        &self,
        plan_pos: [f64; 2],
        plan_vel: [f64; 2],
        com_meas: [f64; 2],
        vel_meas: [f64; 2],
    ) -> [f64; 2] {
        let mut c = plan_pos;
        for i in 0..2 {
            let xi_plan = plan_pos[i] + plan_vel[i] / self.omega;
            let xi_meas = com_meas[i] + vel_meas[i] / self.omega;
            c[i] += self.gain * (xi_plan - xi_meas);
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_body_ahead_of_its_plan_is_commanded_behind_it() {
        let tr = ComTracker::new(1.5, 4.0);
        // On the plan: the plan itself.
        assert_eq!(
            tr.command([0.1, 0.0], [0.2, 0.0], [0.1, 0.0], [0.2, 0.0]),
            [0.1, 0.0]
        );
        // 1 cm ahead and 0.04 m/s faster: ξ error 0.02 m, command 3 cm behind the plan.
        let c = tr.command([0.1, 0.0], [0.2, 0.0], [0.11, 0.0], [0.24, 0.0]);
        assert!((c[0] - (0.1 - 1.5 * 0.02)).abs() < 1e-12, "{c:?}");
        assert_eq!(c[1], 0.0);
        assert_eq!(
            ComTracker::new(0.0, 4.0).command([0.1; 2], [0.0; 2], [0.3; 2], [1.0; 2]),
            [0.1; 2]
        );
    }
}

//! Swing-foot trajectory: lift, travel, touch down.

/// A swing from a lift-off position to a landing target on the ground in a given time.
///
/// Horizontally the foot blends from start to target with a smoothstep `3s² − 2s³` (zero
/// velocity at both ends); vertically it rises to `height` at mid-swing along `16 h s²(1 − s)²`
/// (zero vertical velocity at lift-off and at touch-down), with `s` the elapsed fraction. The
/// target and the landing time may change while the foot is in the air (a new plan): the
/// trajectory is then re-evaluated from the same start, so it moves continuously only when the
/// changes are small; the last metres are always flown towards the newest target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SwingTrajectory {
    start: [f64; 3],
    t0: f64,
    /// Sole height above the ground when flat on it (m).
    ground: f64,
    target: [f64; 2],
    t_land: f64,
    height: f64,
}

impl SwingTrajectory {
    /// A swing starting at `start` (sole centre, m) at time `t0` (s), landing at `target` on
    /// the ground (sole centre at height `ground`) at `t_land`, lifting the foot by `height`.
    pub fn new(
        start: [f64; 3],
        t0: f64,
        target: [f64; 2],
        t_land: f64,
        ground: f64,
        height: f64,
    ) -> Self {
        SwingTrajectory {
            start,
            t0,
            ground,
            target,
            t_land,
            height,
        }
    }

    /// Changes the landing target and time.
    pub fn retarget(&mut self, target: [f64; 2], t_land: f64) {
        self.target = target;
        self.t_land = t_land;
    }

    /// The landing target (m).
    pub fn target(&self) -> [f64; 2] {
        self.target
    }

    /// The landing time (s).
    pub fn t_land(&self) -> f64 {
        self.t_land
    }

    /// The sole centre at time `t` (at the target on the ground from `t_land` on) (m).
    pub fn at(&self, t: f64) -> [f64; 3] {
        let dur = self.t_land - self.t0;
        let s = if dur <= 0.0 {
            1.0
        } else {
            ((t - self.t0) / dur).clamp(0.0, 1.0)
        };
        let blend = s * s * (3.0 - 2.0 * s);
        let lift = 16.0 * self.height * s * s * (1.0 - s) * (1.0 - s);
        let z0 = self.start[2] + (self.ground - self.start[2]) * blend;
        [
            self.start[0] + (self.target[0] - self.start[0]) * blend,
            self.start[1] + (self.target[1] - self.start[1]) * blend,
            z0 + lift,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lifts_travels_and_lands_on_the_target() {
        let sw = SwingTrajectory::new([0.0, 0.1, 0.02], 1.0, [0.2, 0.12], 1.4, 0.02, 0.05);
        assert_eq!(sw.at(0.5), [0.0, 0.1, 0.02]);
        let mid = sw.at(1.2);
        assert!(
            (mid[0] - 0.1).abs() < 1e-12 && (mid[2] - 0.07).abs() < 1e-12,
            "{mid:?}"
        );
        let end = sw.at(1.4);
        assert!((end[0] - 0.2).abs() < 1e-12 && (end[1] - 0.12).abs() < 1e-12);
        assert!((end[2] - 0.02).abs() < 1e-12);
        // Zero vertical velocity at both ends (finite differences).
        let h = 1e-6;
        assert!((sw.at(1.0 + h)[2] - 0.02).abs() < 1e-9);
        assert!((sw.at(1.4 - h)[2] - 0.02).abs() < 1e-9);
        // Highest at mid-swing.
        assert!(sw.at(1.1)[2] < mid[2] && sw.at(1.3)[2] < mid[2]);
    }

    #[test]
    fn a_late_retarget_still_lands_on_the_new_target() {
        let mut sw = SwingTrajectory::new([0.0, 0.1, 0.0], 0.0, [0.2, 0.1], 0.4, 0.0, 0.05);
        sw.retarget([0.25, 0.08], 0.5);
        let end = sw.at(0.5);
        assert!((end[0] - 0.25).abs() < 1e-12 && (end[1] - 0.08).abs() < 1e-12);
        assert_eq!(sw.t_land(), 0.5);
    }
}

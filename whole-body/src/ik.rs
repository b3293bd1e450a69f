//! Differential inverse kinematics by damped least squares (see the crate documentation).

use nalgebra::{DMatrix, DVector};

/// A frame whose pose the whole-body controller sets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Frame {
    /// The left sole (its centre, on the sole's bottom face).
    LeftFoot,
    /// The right sole.
    RightFoot,
    /// The torso (the floating base's body).
    Torso,
}

/// A position and a rotation matrix (row-major: `rot[r][c]`; its columns are the frame's axes
/// in the world).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Position (m).
    pub pos: [f64; 3],
    /// Rotation matrix.
    pub rot: [[f64; 3]; 3],
}

impl Pose {
    /// A pose at `pos` with the world's orientation (a flat foot, an upright torso).
    pub fn flat(pos: [f64; 3]) -> Pose {
        Pose {
            pos,
            rot: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        }
    }
}

/// The robot's kinematics as the IK needs them, at the configuration last given to
/// [`KinematicModel::update`]. Jacobians map the velocity vector (`nv`, floating base first) to
/// world-frame velocities.
pub trait KinematicModel {
    /// Size of the configuration vector.
    fn nq(&self) -> usize;
    /// Size of the velocity vector.
    fn nv(&self) -> usize;
    /// Computes the kinematics at configuration `q`.
    fn update(&mut self, q: &[f64]);
    /// Centre of mass (m).
    fn com(&self) -> [f64; 3];
    /// Writes the 3 × nv CoM Jacobian into `jac`.
    fn com_jacobian(&mut self, jac: &mut DMatrix<f64>);
    /// The pose of `frame`.
    fn pose(&self, frame: Frame) -> Pose;
    /// Writes the 6 × nv Jacobian of `frame` into `jac`: rows 0–2 linear velocity of its origin,
    /// rows 3–5 angular velocity.
    fn frame_jacobian(&mut self, frame: Frame, jac: &mut DMatrix<f64>);
    /// `q ← q ⊕ dq` (the floating base's rotation on its manifold), then clamped to the joint
    /// limits.
    fn integrate(&self, q: &mut [f64], dq: &[f64]);
    /// `out ← to ⊖ from` (nv), the velocity that takes `from` to `to` in unit time.
    fn difference(&self, from: &[f64], to: &[f64], out: &mut [f64]);
    /// The first velocity index of the actuated joints (after the floating base).
    fn first_joint_dof(&self) -> usize;
}

/// Where the tasks want the robot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkTargets {
    /// CoM (m).
    pub com: [f64; 3],
    /// Sole poses, left then right.
    pub feet: [Pose; 2],
    /// Torso orientation.
    pub torso_rot: [[f64; 3]; 3],
}

/// Task weights and the damping of the least squares (errors in m and rad).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkWeights {
    /// CoM task.
    pub com: f64,
    /// Each foot's pose task.
    pub foot: f64,
    /// Torso orientation task.
    pub torso: f64,
    /// Posture: joints towards the nominal configuration.
    pub posture: f64,
    /// Damping of every degree of freedom (Levenberg–Marquardt).
    pub damping: f64,
}

/// Differential IK on an integrated configuration (see the crate documentation).
#[derive(Clone, Debug)]
pub struct Ik {
    q: Vec<f64>,
    nominal: Vec<f64>,
    weights: IkWeights,
    h: DMatrix<f64>,
    g: DVector<f64>,
    jac3: DMatrix<f64>,
    jac6: DMatrix<f64>,
    dq: Vec<f64>,
}

/// `0.5 Σᵢ rᵢ × dᵢ` over the columns: the rotation (rad, world frame, small angles) taking `r`
/// to `d`.
fn rotation_error(r: &[[f64; 3]; 3], d: &[[f64; 3]; 3]) -> [f64; 3] {
    let mut e = [0.0; 3];
    for c in 0..3 {
        let a = [r[0][c], r[1][c], r[2][c]];
        let b = [d[0][c], d[1][c], d[2][c]];
        e[0] += 0.5 * (a[1] * b[2] - a[2] * b[1]);
        e[1] += 0.5 * (a[2] * b[0] - a[0] * b[2]);
        e[2] += 0.5 * (a[0] * b[1] - a[1] * b[0]);
    }
    e
}

impl Ik {
    /// An IK starting at configuration `q0`, pulled towards `nominal` by the posture task.
    ///
    /// # Panics
    /// If `q0` or `nominal` is not of the model's `nq`.
    pub fn new(model: &dyn KinematicModel, q0: &[f64], nominal: &[f64], weights: IkWeights) -> Ik {
        let (nq, nv) = (model.nq(), model.nv());
        assert!(
            q0.len() == nq && nominal.len() == nq,
            "configurations of {nq}"
        );
        Ik {
            q: q0.to_vec(),
            nominal: nominal.to_vec(),
            weights,
            h: DMatrix::zeros(nv, nv),
            g: DVector::zeros(nv),
            jac3: DMatrix::zeros(3, nv),
            jac6: DMatrix::zeros(6, nv),
            dq: vec![0.0; nv],
        }
    }

    /// The configuration the IK has integrated so far.
    pub fn configuration(&self) -> &[f64] {
        &self.q
    }

    /// One damped least-squares step towards `targets`; returns the new configuration. Joints
    /// that their limits stop are locked and the step solved again without them.
    pub fn step(&mut self, model: &mut dyn KinematicModel, targets: &IkTargets) -> &[f64] {
        let w = self.weights;
        model.update(&self.q);
        let nv = model.nv();
        self.h.fill(0.0);
        self.g.fill(0.0);
        model.difference(&self.q, &self.nominal, &mut self.dq);
        for i in 0..nv {
            let post = if i >= model.first_joint_dof() {
                w.posture
            } else {
                0.0
            };
            self.h[(i, i)] = w.damping + post;
            self.g[i] = post * self.dq[i];
        }
        let com = model.com();
        let e = DVector::from_iterator(3, (0..3).map(|i| targets.com[i] - com[i]));
        model.com_jacobian(&mut self.jac3);
        self.h.gemm_tr(w.com, &self.jac3, &self.jac3, 1.0);
        self.g.gemv_tr(w.com, &self.jac3, &e, 1.0);
        for (frame, target) in [(Frame::LeftFoot, 0), (Frame::RightFoot, 1)] {
            let pose = model.pose(frame);
            let d = &targets.feet[target];
            let er = rotation_error(&pose.rot, &d.rot);
            let e = DVector::from_iterator(
                6,
                (0..3)
                    .map(|i| d.pos[i] - pose.pos[i])
                    .chain(er.iter().copied()),
            );
            model.frame_jacobian(frame, &mut self.jac6);
            self.h.gemm_tr(w.foot, &self.jac6, &self.jac6, 1.0);
            self.g.gemv_tr(w.foot, &self.jac6, &e, 1.0);
        }
        let torso = model.pose(Frame::Torso);
        let er = DVector::from_column_slice(&rotation_error(&torso.rot, &targets.torso_rot));
        model.frame_jacobian(Frame::Torso, &mut self.jac6);
        let ang = self.jac6.rows(3, 3).into_owned();
        self.h.gemm_tr(w.torso, &ang, &ang, 1.0);
        self.g.gemv_tr(w.torso, &ang, &er, 1.0);
        let q_old = self.q.clone();
        self.solve_and_integrate(model, nv);
        // Joints the limits stopped: lock them and solve again, so that the other joints take
        // over what they cannot do.
        let mut moved = vec![0.0; nv];
        model.difference(&q_old, &self.q, &mut moved);
        let mut locked = false;
        let first = model.first_joint_dof();
        for (i, (m, d)) in moved.iter().zip(&self.dq).enumerate().skip(first) {
            if (m - d).abs() > 1e-9 {
                self.h[(i, i)] += LOCK;
                locked = true;
            }
        }
        if locked {
            self.q.copy_from_slice(&q_old);
            self.solve_and_integrate(model, nv);
        }
        &self.q
    }

    fn solve_and_integrate(&mut self, model: &dyn KinematicModel, nv: usize) {
        let sol = self
            .h
            .clone()
            .cholesky()
            .map(|c| c.solve(&self.g))
            .unwrap_or_else(|| DVector::zeros(nv));
        self.dq.copy_from_slice(sol.as_slice());
        model.integrate(&mut self.q, &self.dq);
    }
}

/// Damping that locks a joint stopped by its limit for the rest of a step.
const LOCK: f64 = 1e9;

#[cfg(test)]
mod tests {
    use super::*;

    /// A robot whose frames move linearly with the configuration: a base (dofs 0–2, the
    /// "floating base" the posture task leaves alone) and two legs (3–5, 6–8) displacing the
    /// feet from the base; the CoM is the base plus a tenth of each leg's displacement.
    struct Linear {
        q: [f64; 9],
        limit: f64,
    }

    const HIP: [[f64; 3]; 2] = [[0.0, 0.1, -0.5], [0.0, -0.1, -0.5]];

    impl KinematicModel for Linear {
        fn nq(&self) -> usize {
            9
        }
        fn nv(&self) -> usize {
            9
        }
        fn update(&mut self, q: &[f64]) {
            self.q.copy_from_slice(q);
        }
        fn com(&self) -> [f64; 3] {
            let q = &self.q;
            [0, 1, 2].map(|k| q[k] + 0.1 * (q[3 + k] + q[6 + k]))
        }
        fn com_jacobian(&mut self, jac: &mut DMatrix<f64>) {
            jac.fill(0.0);
            for k in 0..3 {
                jac[(k, k)] = 1.0;
                jac[(k, 3 + k)] = 0.1;
                jac[(k, 6 + k)] = 0.1;
            }
        }
        fn pose(&self, frame: Frame) -> Pose {
            let q = &self.q;
            match frame {
                Frame::Torso => Pose::flat([q[0], q[1], q[2]]),
                Frame::LeftFoot | Frame::RightFoot => {
                    let i = (frame == Frame::RightFoot) as usize;
                    Pose::flat([0, 1, 2].map(|k| q[k] + q[3 + 3 * i + k] + HIP[i][k]))
                }
            }
        }
        fn frame_jacobian(&mut self, frame: Frame, jac: &mut DMatrix<f64>) {
            jac.fill(0.0);
            for k in 0..3 {
                jac[(k, k)] = 1.0;
                if let Frame::LeftFoot | Frame::RightFoot = frame {
                    jac[(k, 3 + 3 * (frame == Frame::RightFoot) as usize + k)] = 1.0;
                }
            }
        }
        fn integrate(&self, q: &mut [f64], dq: &[f64]) {
            for (i, (x, d)) in q.iter_mut().zip(dq).enumerate() {
                *x += d;
                if i >= 3 {
                    *x = x.clamp(-self.limit, self.limit);
                }
            }
        }
        fn difference(&self, from: &[f64], to: &[f64], out: &mut [f64]) {
            for ((o, a), b) in out.iter_mut().zip(from).zip(to) {
                *o = b - a;
            }
        }
        fn first_joint_dof(&self) -> usize {
            3
        }
    }

    fn weights() -> IkWeights {
        IkWeights {
            com: 100.0,
            foot: 1000.0,
            torso: 10.0,
            posture: 0.01,
            damping: 1e-4,
        }
    }

    fn targets(com: [f64; 3]) -> IkTargets {
        IkTargets {
            com,
            feet: [Pose::flat([0.0, 0.1, -0.5]), Pose::flat([0.1, -0.1, -0.5])],
            torso_rot: Pose::flat([0.0; 3]).rot,
        }
    }

    #[test]
    fn the_ik_reaches_the_com_with_the_feet_where_they_are_wanted() {
        let mut m = Linear {
            q: [0.0; 9],
            limit: 1.0,
        };
        let q0 = [0.0; 9];
        let mut ik = Ik::new(&m, &q0, &q0, weights());
        let t = targets([0.03, -0.02, -0.05]);
        for _ in 0..200 {
            ik.step(&mut m, &t);
        }
        m.update(ik.configuration());
        let com = m.com();
        for k in 0..3 {
            assert!((com[k] - t.com[k]).abs() < 1e-3, "{com:?}");
        }
        for (f, i) in [(Frame::LeftFoot, 0), (Frame::RightFoot, 1)] {
            let p = m.pose(f).pos;
            for k in 0..3 {
                assert!((p[k] - t.feet[i].pos[k]).abs() < 1e-4, "{f:?} {p:?}");
            }
        }
    }

    #[test]
    fn joint_limits_hold_and_the_feet_win_over_the_com() {
        // Legs limited to 5 cm: the right foot's 0.1 m forward target is out of reach with the
        // base at the CoM target; the feet (weight 1000) pull the base instead of the CoM (100).
        let mut m = Linear {
            q: [0.0; 9],
            limit: 0.05,
        };
        let q0 = [0.0; 9];
        let mut ik = Ik::new(&m, &q0, &q0, weights());
        let t = targets([0.0, 0.0, 0.0]);
        for _ in 0..200 {
            ik.step(&mut m, &t);
        }
        let q = ik.configuration();
        assert!(q[3..].iter().all(|x| x.abs() <= 0.05 + 1e-12), "{q:?}");
        m.update(q);
        let right = m.pose(Frame::RightFoot).pos;
        assert!((right[0] - 0.1).abs() < 0.02, "{right:?}");
        assert!(m.com()[0] > 0.01, "{:?}", m.com());
    }

    #[test]
    fn rotation_error_is_the_small_rotation_between_frames() {
        let a: f64 = 0.01;
        // `d` is `r` rotated by `a` about z.
        let r = Pose::flat([0.0; 3]).rot;
        let d = [
            [a.cos(), -a.sin(), 0.0],
            [a.sin(), a.cos(), 0.0],
            [0.0, 0.0, 1.0],
        ];
        let e = rotation_error(&r, &d);
        assert!(e[0].abs() < 1e-12 && e[1].abs() < 1e-12, "{e:?}");
        assert!((e[2] - a.sin()).abs() < 1e-12, "{e:?}");
    }
}

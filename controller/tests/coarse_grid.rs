//! Binaries on a coarser grid than the continuous variables (paper, end of §3.1), and the paper's
//! configuration without collision avoidance.

use std::path::Path;

use controller::mpc::Mpc;
use shared_types::{Plan, PlanStatus};
use test_support::{configs, pushed};

#[test]
fn events_happen_only_at_the_start_of_a_binary_period() {
    let (robot, mut cfg) = configs();
    cfg.horizon.binary_period_s = 0.2;
    cfg.validate(Path::new("test")).unwrap();
    let mut mpc = Mpc::new(&robot, &cfg).unwrap();
    let lay = *mpc.model().layout();
    assert_eq!((lay.slots, lay.binaries().len()), (5, 30));
    let mut plan = Plan::default();
    let report = mpc.tick(&pushed(0.53), &mut plan).unwrap();
    assert_eq!(report.status, PlanStatus::Optimal);
    let samples = plan.samples();
    assert_eq!(samples.len(), 11);
    let mut changes = 0;
    for j in 1..samples.len() {
        let (a, b) = (&samples[j - 1], &samples[j]);
        let changed = a.double_support != b.double_support
            || a.upper != b.upper
            || a.lower != b.lower
            || a.feet[0].in_contact != b.feet[0].in_contact
            || a.feet[1].in_contact != b.feet[1].in_contact;
        if changed {
            changes += 1;
            // Slots start at continuous steps 1, 3, 5, 7, 9.
            assert_eq!(j % 2, 1, "contact change at step {j}");
        }
    }
    assert!(changes >= 2, "the push should make the robot step");
}

#[test]
fn without_collision_avoidance_the_feet_may_align() {
    let (robot, mut cfg) = configs();
    cfg.constraints.collision_avoidance = false;
    cfg.constraints.alternate_feet = false;
    cfg.validate(Path::new("test")).unwrap();
    let mut with = Mpc::new(&robot, &configs().1).unwrap();
    let mut without = Mpc::new(&robot, &cfg).unwrap();
    // No memory variable without collision avoidance.
    assert!(without.model().layout().n < with.model().layout().n);
    let (mut p1, mut p2) = (Plan::default(), Plan::default());
    with.tick(&pushed(0.53), &mut p1).unwrap();
    without.tick(&pushed(0.53), &mut p2).unwrap();
    assert_eq!(p2.status, PlanStatus::Optimal);
    // Dropping constraints can only lower the optimum.
    assert!(p2.objective <= p1.objective + 1e-6 * p1.objective.abs().max(1e-9));
    for s in p1.samples() {
        if s.double_support == 1 {
            assert!(s.upper[1] - s.lower[1] >= robot.limits.min_lateral_separation_m - 1e-6);
        }
    }
}

use super::*;
use shared_types::FootState;

fn cmd(kind: CommandKind, vel: [f64; 2], sent_ns: u64) -> VelocityCommand {
    VelocityCommand {
        seq: sent_ns,
        sent_ns,
        vel,
        kind,
    }
}

fn drain(cs: &[VelocityCommand]) -> CommandDrain {
    let mut d = CommandDrain::default();
    for c in cs {
        d.add(c);
    }
    d
}

const SCENARIO: [f64; 2] = [0.1, 0.0];

#[test]
fn a_command_overrides_the_robot_side_times_out_to_zero_and_is_released() {
    let t0 = Instant::now();
    let ms = |n: u64| t0 + Duration::from_millis(n);
    let mut c = Commands::new(Duration::from_millis(500), [0.3, 0.15]);
    // No command: the robot side's reference (a scenario schedule).
    assert_eq!(
        c.reference(SCENARIO, t0),
        (SCENARIO, VelocitySource::RobotSide)
    );
    c.take(&drain(&[cmd(CommandKind::Velocity, [0.2, 0.0], 1)]), t0);
    assert_eq!(c.take_events().started, Some([0.2, 0.0]));
    assert_eq!(
        c.reference(SCENARIO, ms(100)),
        ([0.2, 0.0], VelocitySource::Command)
    );
    // Repeated within the timeout: stays live.
    c.take(
        &drain(&[cmd(CommandKind::Velocity, [0.0, 0.1], 2)]),
        ms(450),
    );
    assert_eq!(c.take_events().started, None, "it was live already");
    assert_eq!(
        c.reference(SCENARIO, ms(900)),
        ([0.0, 0.1], VelocitySource::Command)
    );
    // Silent for longer than the timeout: zero, and it stays zero.
    assert_eq!(
        c.reference(SCENARIO, ms(951)),
        ([0.0; 2], VelocitySource::TimedOut)
    );
    assert!(c.take_events().timed_out);
    assert_eq!(
        c.reference(SCENARIO, ms(5000)),
        ([0.0; 2], VelocitySource::TimedOut)
    );
    assert_eq!(c.counts().2, 1, "one time-out");
    // The next command takes over again.
    c.take(
        &drain(&[cmd(CommandKind::Velocity, [0.1, 0.0], 3)]),
        ms(5001),
    );
    assert_eq!(
        c.reference(SCENARIO, ms(5002)),
        ([0.1, 0.0], VelocitySource::Command)
    );
    // A release hands it back to the robot side (also after a time-out).
    c.take(&drain(&[cmd(CommandKind::Release, [0.0; 2], 4)]), ms(5100));
    assert!(c.take_events().released);
    assert_eq!(
        c.reference(SCENARIO, ms(5101)),
        (SCENARIO, VelocitySource::RobotSide)
    );
    assert_eq!(
        c.reference(SCENARIO, ms(9000)),
        (SCENARIO, VelocitySource::RobotSide)
    );
    c.take(
        &drain(&[cmd(CommandKind::Velocity, [0.1, 0.0], 5)]),
        ms(9000),
    );
    assert_eq!(c.reference(SCENARIO, ms(9600)).1, VelocitySource::TimedOut);
    c.take(&drain(&[cmd(CommandKind::Release, [0.0; 2], 6)]), ms(9700));
    assert_eq!(c.reference(SCENARIO, ms(9701)).1, VelocitySource::RobotSide);
    assert_eq!(c.counts().0, 6);
    assert_eq!(c.counts().3, 6, "newest sent_ns");
}

#[test]
fn a_new_session_starts_without_a_live_command() {
    let t0 = Instant::now();
    let mut c = Commands::new(Duration::from_millis(500), [0.3, 0.15]);
    c.take(&drain(&[cmd(CommandKind::Velocity, [0.2, 0.0], 1)]), t0);
    c.new_session();
    assert_eq!(
        c.reference(SCENARIO, t0),
        (SCENARIO, VelocitySource::RobotSide)
    );
    // Nor a timed-out one.
    c.take(&drain(&[cmd(CommandKind::Velocity, [0.2, 0.0], 2)]), t0);
    let later = t0 + Duration::from_secs(1);
    assert_eq!(c.reference(SCENARIO, later).1, VelocitySource::TimedOut);
    c.new_session();
    assert_eq!(c.reference(SCENARIO, later).1, VelocitySource::RobotSide);
}

#[test]
fn commands_are_clamped_counted_and_warned_about_at_most_once_per_second() {
    let t0 = Instant::now();
    let ms = |n: u64| t0 + Duration::from_millis(n);
    let mut c = Commands::new(Duration::from_millis(500), [0.3, 0.15]);
    c.take(&drain(&[cmd(CommandKind::Velocity, [0.5, -0.2], 1)]), t0);
    assert_eq!(
        c.reference([0.0; 2], t0),
        ([0.3, -0.15], VelocitySource::Command)
    );
    assert_eq!(c.commanded(), Some([0.5, -0.2]));
    assert_eq!(c.clamp_warning_due(t0), Some(([0.5, -0.2], [0.3, -0.15])));
    c.take(
        &drain(&[cmd(CommandKind::Velocity, [0.6, 0.0], 2)]),
        ms(100),
    );
    assert_eq!(c.clamp_warning_due(ms(100)), None, "within the second");
    assert_eq!(
        c.clamp_warning_due(ms(1000)),
        Some(([0.6, 0.0], [0.3, 0.0]))
    );
    assert_eq!(c.clamp_warning_due(ms(3000)), None, "nothing new");
    // Within the limits: not clamped.
    c.take(
        &drain(&[cmd(CommandKind::Velocity, [-0.3, 0.1], 3)]),
        ms(3000),
    );
    assert_eq!(c.counts().1, 2);
    // Not a number: a zero command, counted as clamped.
    c.take(
        &drain(&[cmd(CommandKind::Velocity, [f64::NAN, 0.1], 4)]),
        ms(3100),
    );
    assert_eq!(c.reference([0.0; 2], ms(3100)).0, [0.0; 2]);
    assert_eq!(c.counts().1, 3);
    assert_eq!(c.clamped([1.0, -1.0]), [0.3, -0.15]);
}

#[test]
fn the_newest_command_wins_and_no_stop_is_lost() {
    let d = drain(&[
        cmd(CommandKind::Velocity, [0.1, 0.0], 30),
        cmd(CommandKind::Stop, [0.0; 2], 10),
        cmd(CommandKind::Velocity, [0.2, 0.0], 20),
    ]);
    assert_eq!(d.newest.map(|c| c.vel), Some([0.1, 0.0]), "by sent_ns");
    assert_eq!(
        (d.stop, d.received, d.last_sent_ns),
        (StopRequest::Controlled, 3, 30)
    );
    let d = drain(&[
        cmd(CommandKind::StopNow, [0.0; 2], 1),
        cmd(CommandKind::Stop, [0.0; 2], 2),
    ]);
    assert_eq!(d.stop, StopRequest::Now);
    assert_eq!(d.newest, None);
    // Once a stop is asked, the reference is zero whatever comes.
    let t0 = Instant::now();
    let mut c = Commands::new(Duration::from_millis(500), [0.3, 0.15]);
    c.take(
        &drain(&[
            cmd(CommandKind::Stop, [0.0; 2], 1),
            cmd(CommandKind::Velocity, [0.2, 0.0], 2),
        ]),
        t0,
    );
    assert_eq!(c.stop(), StopRequest::Controlled);
    assert_eq!(
        c.reference(SCENARIO, t0),
        ([0.0; 2], VelocitySource::Stopping)
    );
    c.request_stop(StopRequest::None);
    assert_eq!(
        c.stop(),
        StopRequest::Controlled,
        "a request is never withdrawn"
    );
    c.request_stop(StopRequest::Now);
    assert_eq!(c.stop(), StopRequest::Now);
}

#[test]
fn at_rest_needs_double_support_a_slow_com_and_no_planned_step() {
    let mut s = RobotState {
        feet: [
            FootState::planted([0.0, 0.07]),
            FootState::planted([0.0, -0.07]),
        ],
        com_vel: [0.01, 0.01],
        ..RobotState::default()
    };
    assert!(at_rest(&s, 0));
    assert!(!at_rest(&s, 1), "a step planned");
    s.com_vel = [0.03, 0.0];
    assert!(!at_rest(&s, 0), "too fast");
    s.com_vel = [0.0; 2];
    s.feet[1].in_contact = 0;
    assert!(!at_rest(&s, 0), "single support");
}

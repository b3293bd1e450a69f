//! The protocol's version and the hash of the message layouts, checked when a peer opens a
//! service: both sides open every service with the attribute [`ATTRIBUTE_KEY`] =
//! [`protocol_id`], so a bridge built from another version of the messages is refused by iceoryx2
//! (`IncompatibleAttributes`, reported as [`super::ProtocolError::VersionMismatch`]) instead of
//! misreading the shared memory.

use core::mem::{align_of, offset_of, size_of};

use crate::{
    FootState, Footstep, Plan, PlanSample, PlanTiming, RobotState, StateRejections, Telemetry,
    VelocityCommand,
};

/// The protocol's version: bumped by hand when the meaning of a field changes without its
/// layout changing (a layout change alone changes [`LAYOUT_HASH`]).
pub const PROTOCOL_VERSION: u32 = 3;

/// The service attribute that carries [`protocol_id`].
pub const ATTRIBUTE_KEY: &str = "miqp_walk.protocol";

/// FNV-1a over 64-bit words.
const fn mix(mut h: u64, v: u64) -> u64 {
    let bytes = v.to_le_bytes();
    let mut i = 0;
    while i < 8 {
        h ^= bytes[i] as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
        i += 1;
    }
    h
}

/// Hashes a type's size and alignment and the offset of each listed field.
macro_rules! layout {
    ($h:expr, $t:ty; $($f:ident),* $(,)?) => {{
        let mut h = mix(mix($h, size_of::<$t>() as u64), align_of::<$t>() as u64);
        $( h = mix(h, offset_of!($t, $f) as u64); )*
        h
    }};
}

/// A hash of the size, alignment and field offsets of every message, and of the array bounds
/// and [`PROTOCOL_VERSION`]. Two builds with different message layouts differ here.
pub const LAYOUT_HASH: u64 = {
    let h = mix(0xcbf2_9ce4_8422_2325, PROTOCOL_VERSION as u64);
    let h = mix(
        mix(h, crate::MAX_PREVIEW as u64),
        crate::MAX_FOOTSTEPS as u64,
    );
    let h = layout!(h, FootState; pos, in_contact);
    let h = layout!(h, RobotState;
        session, seq, sent_ns, t, com_pos, com_vel, cop, com_height, feet, vel_ref);
    let h = layout!(h, PlanSample;
        com_pos, com_vel, com_acc, jerk, cop, upper, lower, double_support, delta, feet);
    let h = layout!(h, Footstep; t, foot, pos);
    let h = layout!(h, PlanTiming;
        state_sent_ns, received_ns, solve_start_ns, solve_end_ns, published_ns);
    let h = layout!(h, Plan;
        seq, session, state_seq, live_session, timing, t_start, period, com_height, input, len,
        footstep_count, status, solve_time_us, gap, objective, nodes, qp_solves,
        clarabel_solves, terminal_slack, vel_ref, samples, footsteps);
    let h = layout!(h, StateRejections;
        non_finite, out_of_range, time_backwards, seq_not_increasing, contact_inconsistent,
        no_contact, no_session, seq_gaps, time_jumps);
    let h = layout!(h, VelocityCommand; seq, sent_ns, vel, kind);
    layout!(h, Telemetry;
        plan_seq, states_received, states_rejected, rejections, session, sessions_started,
        sessions_ended, sessions_refused, ticks, deadline_misses, fallbacks, watchdog_fallbacks,
        optimal_ticks, allocations_last_tick, allocations_max_tick, allocations_total,
        last_solve_us, vel_ref, vel_source, commands_received, commands_clamped,
        command_timeouts, last_command_sent_ns)
};

/// The value of [`ATTRIBUTE_KEY`]: `v<version>-<layout hash in hex>`.
pub fn protocol_id() -> String {
    format!("v{PROTOCOL_VERSION}-{LAYOUT_HASH:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_id_names_the_version_and_the_layout() {
        let id = protocol_id();
        assert!(id.starts_with(&format!("v{PROTOCOL_VERSION}-")), "{id}");
        assert_eq!(id.len(), 2 + PROTOCOL_VERSION.to_string().len() + 16);
        // A different field offset changes the hash.
        assert_ne!(mix(1, 2), mix(1, 3));
        assert_ne!(LAYOUT_HASH, 0);
    }
}

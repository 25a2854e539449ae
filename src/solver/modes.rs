//! The order in which activation modes are tried (Moe, Antonelli, Teel, Pettersen, Schrimpf 2016,
//! "Set-based tasks within the singularity-robust multiple task-priority inverse kinematics
//! framework", Frontiers in Robotics and AI 3:16).
//!
//! A **mode** is the subset of the k in-band set-based tasks that is inserted into the hierarchy,
//! as a bit mask: bit b is the b-th in-band task in priority order (bit 0 = highest priority).
//!
//! Selection rule (documented here, implemented in [`crate::Solver::step`]):
//! 1. Modes are tried by increasing number of inserted tasks: the fewer constraints, the better
//!    the lower levels (and the operational task) are served — the paper's very goal.
//! 2. Among modes with the same count, the one inserting higher-priority tasks comes first
//!    (lexicographic on priority).
//! 3. The first mode whose solution q̇ moves no *left-out* in-band task outward (eqs. 11–12, see
//!    [`crate::set_based::Thresholds::pushes_outward`]) is accepted.
//! 4. The mode with every in-band task inserted has no left-out task, so it is always acceptable:
//!    the search ends after at most 2^k tries and never leaves a safety threshold unguarded.
//!
//! The search is bounded: at most `max_in_band` tasks take part (the highest-priority ones);
//! any further in-band tasks are inserted unconditionally (the conservative choice: they are
//! guarded, at the price of some freedom). So at most 2^max_in_band modes are tried per step.

/// Largest accepted `max_in_band` (2^8 = 256 compositions per step at worst).
pub const MAX_IN_BAND_LIMIT: usize = 8;

/// Masks of `k` bits in the order of the selection rule.
pub fn ordered_modes(k: usize) -> Vec<u16> {
    let mut modes: Vec<u16> = (0..(1u32 << k) as u16).collect();
    // Key: (popcount ascending, then lexicographic by priority: a mask that includes a
    // higher-priority task sorts first among equal counts).
    let lex_key = |m: u16| -> u32 {
        // Reverse the k bits so that bit 0 (highest priority) becomes the most significant;
        // larger means "includes higher-priority tasks", so negate for ascending sort.
        let mut r = 0u32;
        for b in 0..k {
            if m & (1 << b) != 0 {
                r |= 1 << (k - 1 - b);
            }
        }
        u32::MAX - r
    };
    modes.sort_by_key(|&m| (m.count_ones(), lex_key(m)));
    modes
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_is_count_then_priority() {
        assert_eq!(ordered_modes(0), vec![0]);
        assert_eq!(ordered_modes(1), vec![0, 1]);
        // a = bit 0, b = bit 1, c = bit 2
        assert_eq!(
            ordered_modes(3),
            vec![0b000, 0b001, 0b010, 0b100, 0b011, 0b101, 0b110, 0b111]
        );
        // With four: {a,d} comes before {b,c} (lexicographic by priority).
        let m4 = ordered_modes(4);
        let pos = |m: u16| m4.iter().position(|&x| x == m).unwrap();
        assert!(pos(0b1001) < pos(0b0110));
        assert_eq!(*m4.last().unwrap(), 0b1111);
        assert_eq!(m4.len(), 16);
    }
}

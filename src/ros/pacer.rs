//! The control loop's clock: absolute deadlines t₀ + k·T, the one pacing that the node's loop,
//! `setik sleep-bench` and the CPU floor all share, so that the bare loop they are measured
//! against is the node's own.
//!
//! Absolute deadlines, not `sleep(T)` after each cycle: the work of a cycle does not drift the
//! rate. An overrun (woken more than one period past the next deadline) skips the deadlines
//! already missed instead of bursting to catch up, as ros2_control's controller manager does.
//!
//! k is a u64 and k·T is formed in u128 nanoseconds. `Duration * u32` would wrap after 2³² ticks
//! (49.7 days at 1 kHz): every deadline would then lie in the past, the overrun branch would
//! recompute k and wrap again, and the loop would spin, under SCHED_FIFO where the real-time
//! settings are on. Here a deadline is exact for 584 years of ticks.

use std::time::{Duration, Instant};

/// Deadlines t₀ + k·T. `k` counts the cycles of the current series; a rate change starts a new
/// series at the current deadline.
#[derive(Debug, Clone)]
pub struct Pacer {
    t0: Instant,
    period_ns: u128,
    k: u64,
    overruns: u64,
}

impl Pacer {
    /// A series starting at `t0` (its first deadline) at `rate_hz` (finite, > 0: validated with
    /// the configuration).
    pub fn new(t0: Instant, rate_hz: f64) -> Self {
        Self::at_tick(t0, rate_hz, 0)
    }

    /// A series at tick `k` of one that started at `t0`: for tests near 2³² ticks.
    pub fn at_tick(t0: Instant, rate_hz: f64, k: u64) -> Self {
        Self {
            t0,
            period_ns: period_ns(rate_hz),
            k,
            overruns: 0,
        }
    }

    /// The period T.
    pub fn period(&self) -> Duration {
        nanos(self.period_ns)
    }

    /// The tick k of the current series.
    pub fn tick(&self) -> u64 {
        self.k
    }

    /// How many times deadlines were skipped after an overrun.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// The deadline of tick k: t₀ + k·T.
    pub fn deadline(&self) -> Instant {
        self.deadline_of(self.k)
    }

    fn deadline_of(&self, k: u64) -> Instant {
        let offset = nanos(self.period_ns * u128::from(k));
        // Only an offset of centuries overflows an Instant; a far deadline then stands in.
        self.t0
            .checked_add(offset)
            .unwrap_or(self.t0 + Duration::from_secs(u32::MAX.into()))
    }

    /// Sleep until the current deadline; returns (deadline, the instant woken).
    pub fn wait(&self) -> (Instant, Instant) {
        let deadline = self.deadline();
        let now = Instant::now();
        if deadline > now {
            std::thread::sleep(deadline - now);
        }
        (deadline, Instant::now())
    }

    /// The cycle is done at `now`: move to the next deadline, or, more than one period past it
    /// (an overrun), to the first deadline after `now`.
    pub fn advance(&mut self, now: Instant) {
        self.k += 1;
        let next = self.deadline();
        if now > next + self.period() {
            self.overruns += 1;
            let elapsed = now.saturating_duration_since(self.t0).as_nanos();
            self.k = u64::try_from(elapsed / self.period_ns + 1).unwrap_or(u64::MAX);
        }
    }

    /// A new rate from the current deadline on (tick 0 of a new series there).
    pub fn set_rate(&mut self, rate_hz: f64) {
        self.t0 = self.deadline();
        self.k = 0;
        self.period_ns = period_ns(rate_hz);
    }
}

fn period_ns(rate_hz: f64) -> u128 {
    // At least 1 ns, so that a division by the period never divides by zero.
    ((1e9 / rate_hz).round() as u128).max(1)
}

fn nanos(ns: u128) -> Duration {
    let secs = u64::try_from(ns / 1_000_000_000).unwrap_or(u64::MAX);
    Duration::new(secs, (ns % 1_000_000_000) as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    const WRAP: u64 = 1 << 32;

    #[test]
    fn deadlines_at_1_khz_stay_exact_past_2_pow_32_ticks() {
        let t0 = Instant::now();
        let mut p = Pacer::at_tick(t0, 1000.0, WRAP - 2);
        for k in WRAP - 2..WRAP + 3 {
            assert_eq!(p.tick(), k);
            // 2³² ms is 49.7 days: `Duration * (k as u32)` would give a few ms here.
            assert_eq!(p.deadline().duration_since(t0), Duration::from_millis(k));
            p.advance(t0); // long before the deadline: no overrun
        }
        assert_eq!(p.overruns(), 0);
    }

    #[test]
    fn sleeps_to_each_deadline_across_2_pow_32_ticks() {
        // A 10 ns period puts tick 2³² 43 s after t₀, so t₀ can lie that far in the past and
        // the pacer really sleeps to deadlines on both sides of the boundary.
        let rate = 1e8;
        let span = Duration::from_nanos(10 * (WRAP - 50));
        let t0 = Instant::now()
            .checked_sub(span)
            .expect("the machine has been up for more than 43 s");
        let mut p = Pacer::at_tick(t0, rate, WRAP - 100);
        // Tick 2³² − 100 is 500 ns in the past: the first advance is an overrun that skips
        // to just after now.
        let mut last = p.deadline();
        let mut crossed = false;
        for _ in 0..200 {
            let (deadline, woke) = p.wait();
            assert!(woke >= deadline, "woke before its deadline");
            assert!(deadline >= last, "deadlines go forward");
            assert_eq!(
                deadline.duration_since(t0).as_nanos(),
                10 * u128::from(p.tick())
            );
            crossed |= p.tick() > WRAP;
            last = deadline;
            p.advance(woke);
            // The next deadline is at most one period behind the instant woken (else it skips).
            assert!(p.deadline() + p.period() >= woke);
        }
        assert!(crossed, "the series went past 2³² ticks");
        assert!(
            p.tick() > WRAP && p.tick() < WRAP + 1_000_000_000,
            "tick {} is near 2³², not wrapped",
            p.tick()
        );
    }

    #[test]
    fn an_overrun_skips_to_the_next_deadline_after_now() {
        let t0 = Instant::now();
        let mut p = Pacer::new(t0, 100.0);
        // Woken 55 ms late at tick 0: ticks 1..=5 are missed.
        p.advance(t0 + Duration::from_millis(55));
        assert_eq!((p.tick(), p.overruns()), (6, 1));
        // On time: the next tick.
        p.advance(t0 + Duration::from_millis(60));
        assert_eq!((p.tick(), p.overruns()), (7, 1));
    }

    #[test]
    fn a_rate_change_starts_a_series_at_the_current_deadline() {
        let t0 = Instant::now();
        let mut p = Pacer::at_tick(t0, 100.0, 10);
        p.set_rate(1000.0);
        assert_eq!(p.tick(), 0);
        assert_eq!(p.deadline().duration_since(t0), Duration::from_millis(100));
        p.advance(t0);
        assert_eq!(p.deadline().duration_since(t0), Duration::from_millis(101));
    }
}

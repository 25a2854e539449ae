//! Timing statistics of the node, allocated at setup and recorded without allocating: loop
//! lateness, step time, compute-to-publish and state-to-command latency, with CPU and memory at
//! exit. `setik run` prints them when it stops, and writes them as JSON to `$SETIK_STATS_JSON`
//! if set (launch_scripts/bench_node.sh reads that).

use std::time::Instant;

use super::pacer::Pacer;

/// A histogram of microsecond values, 1 µs buckets up to 100 ms (then an overflow bucket).
#[derive(Debug, Clone)]
pub struct Histogram {
    buckets: Vec<u32>,
    overflow: u32,
    count: u64,
    max_us: f64,
}

const BUCKETS: usize = 100_000;

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl Histogram {
    /// An empty histogram (allocates its buckets once).
    pub fn new() -> Self {
        Self {
            buckets: vec![0; BUCKETS],
            overflow: 0,
            count: 0,
            max_us: 0.0,
        }
    }

    /// Record a value [µs]. Allocation-free.
    pub fn record(&mut self, us: f64) {
        let us = us.max(0.0);
        self.count += 1;
        self.max_us = self.max_us.max(us);
        match self.buckets.get_mut(us as usize) {
            Some(b) => *b += 1,
            None => self.overflow += 1,
        }
    }

    /// Number of values.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The p-quantile (0..1) [µs], to the bucket (1 µs); NaN when empty.
    pub fn percentile(&self, p: f64) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let target = ((self.count as f64) * p).ceil().max(1.0) as u64;
        let mut seen = 0u64;
        for (i, &c) in self.buckets.iter().enumerate() {
            seen += c as u64;
            if seen >= target {
                return i as f64 + 0.5;
            }
        }
        self.max_us
    }

    /// `{"p50":…, "p99":…, "p999":…, "max":…, "count":…}` [µs].
    pub fn json(&self) -> String {
        format!(
            "{{\"p50_us\":{:.1},\"p99_us\":{:.1},\"p999_us\":{:.1},\"max_us\":{:.1},\"count\":{}}}",
            self.percentile(0.5),
            self.percentile(0.99),
            self.percentile(0.999),
            self.max_us,
            self.count
        )
    }
}

/// CPU time of this process [s] (user + system), from /proc/self/stat; NaN elsewhere.
pub fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // Fields after the ")" of the command name: utime is the 12th, stime the 13th.
    let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r) else {
        return f64::NAN;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| {
        f.get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    // CLK_TCK is 100 on Linux for every architecture this runs on.
    (ticks(11) + ticks(12)) / 100.0
}

/// This process's CPU use over a window, in % of one core.
#[derive(Debug, Clone, Copy)]
pub struct CpuMeter {
    cpu0: f64,
    t0: Instant,
}

impl CpuMeter {
    /// Open the window now. Reads /proc (allocates): at setup, not in a cycle.
    pub fn start() -> Self {
        Self {
            cpu0: cpu_seconds(),
            t0: Instant::now(),
        }
    }

    /// CPU [% of a core] since [`Self::start`]; NaN where /proc is not. Reads /proc too.
    pub fn percent(&self) -> f64 {
        (cpu_seconds() - self.cpu0) / self.t0.elapsed().as_secs_f64().max(1e-9) * 100.0
    }
}

/// Resident memory now and at peak [MB], from /proc/self/status; NaN elsewhere.
pub fn rss_mb() -> (f64, f64) {
    let Ok(s) = std::fs::read_to_string("/proc/self/status") else {
        return (f64::NAN, f64::NAN);
    };
    let kb = |key: &str| {
        s.lines()
            .find(|l| l.starts_with(key))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<f64>().ok())
            .map_or(f64::NAN, |k| k / 1024.0)
    };
    (kb("VmRSS:"), kb("VmHWM:"))
}

/// What a paced loop measured: the lateness of its wake-ups and how often it skipped deadlines.
#[derive(Debug, Clone)]
pub struct Paced {
    /// Lateness of each wake-up past its deadline [µs].
    pub lateness: Histogram,
    /// Overruns: cycles that ended more than a period past the next deadline.
    pub overruns: u64,
}

/// A bare loop sleeping to absolute deadlines at `rate_hz` for `seconds`, with the node's own
/// pacer: the reference its loop lateness and overruns are compared with.
pub fn bare_loop(rate_hz: f64, seconds: f64) -> Paced {
    deadline_loop(rate_hz, seconds, || {})
}

/// Sleep to absolute deadlines at `rate_hz` for `seconds` with the node's [`Pacer`], calling
/// `each` after every wake-up.
pub fn deadline_loop(rate_hz: f64, seconds: f64, mut each: impl FnMut()) -> Paced {
    let mut lateness = Histogram::new();
    // Tick 0 is the start, as in the node, whose first wake-up is not recorded either.
    let mut pacer = Pacer::new(Instant::now(), rate_hz);
    pacer.advance(Instant::now());
    for _ in 0..(seconds * rate_hz) as u64 {
        let (deadline, woke) = pacer.wait();
        lateness.record(woke.saturating_duration_since(deadline).as_secs_f64() * 1e6);
        each();
        pacer.advance(Instant::now());
    }
    Paced {
        lateness,
        overruns: pacer.overruns(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_known_distribution() {
        let mut h = Histogram::new();
        for v in 0..1000 {
            h.record(v as f64);
        }
        assert_eq!(h.count(), 1000);
        assert!((h.percentile(0.5) - 499.5).abs() <= 1.0);
        assert!((h.percentile(0.99) - 989.5).abs() <= 1.0);
        h.record(1e9);
        assert!(
            h.percentile(1.0) >= 1e9 - 1.0,
            "overflow reported as the max"
        );
        assert!(Histogram::new().percentile(0.5).is_nan());
    }
}

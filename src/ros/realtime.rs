//! Real-time scheduling of the node, as ros2_control's controller manager offers it
//! (`thread_priority`, `cpu_affinity`, `lock_memory`): SCHED_FIFO for the control and
//! publisher threads, the whole process pinned to chosen CPUs, memory locked.
//!
//! Measured at 1 kHz on this project's 2-core machine with both, priority 50 and the node on
//! one CPU (docs/performance.md, "The node"): loop lateness p50 / p99 from 60 / 98 µs to 16 / 22 µs,
//! compute→publish p99 from 58 µs to 16 µs, CPU from 6.9 % to 5.9 %. One CPU spares the
//! cross-CPU wake-ups between the control, publisher and RustDDS threads of each cycle.

use nix::sched::{sched_getaffinity, sched_setaffinity, CpuSet};
use nix::sys::mman::{mlockall, MlockAllFlags};
use nix::unistd::Pid;
use thread_priority::{
    set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy, ThreadPriority,
    ThreadPriorityValue, ThreadSchedulePolicy,
};

use super::RosError;

/// The CPUs this process may run on now.
fn allowed_cpus() -> Vec<usize> {
    let Ok(set) = sched_getaffinity(Pid::from_raw(0)) else {
        return Vec::new();
    };
    (0..CpuSet::count())
        .filter(|&c| set.is_set(c).unwrap_or(false))
        .collect()
}

/// Pin every thread of this process to `cpus` (nothing if empty). Threads created afterwards
/// inherit it from their creator, so RustDDS's and tokio's threads stay there too.
///
/// # Errors
/// [`RosError::Invalid`] naming `node.cpu_affinity` if a CPU is not one this process may run
/// on, with the ones it may.
pub fn pin_process(cpus: &[usize]) -> Result<(), RosError> {
    if cpus.is_empty() {
        return Ok(());
    }
    let allowed = allowed_cpus();
    let list = |v: &[usize]| {
        v.iter()
            .map(|c| c.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut set = CpuSet::new();
    for &c in cpus {
        if !allowed.contains(&c) || set.set(c).is_err() {
            return Err(RosError::invalid(
                "node.cpu_affinity",
                format!(
                    "CPU {c} is not one this process may run on (it may: {})",
                    list(&allowed)
                ),
            ));
        }
    }
    // sched_setaffinity pins one thread: every thread there is, by its id. A thread started
    // by one not yet pinned may appear after the listing, so list again until nothing is new.
    let mut pinned = std::collections::HashSet::new();
    loop {
        let tasks = std::fs::read_dir("/proc/self/task")
            .map_err(|e| RosError::create("node.cpu_affinity", format!("/proc/self/task: {e}")))?;
        let new: Vec<i32> = tasks
            .flatten()
            .filter_map(|t| t.file_name().to_str()?.parse::<i32>().ok())
            .filter(|tid| !pinned.contains(tid))
            .collect();
        if new.is_empty() {
            return Ok(());
        }
        for tid in new {
            // A thread that ended since the listing is no error.
            match sched_setaffinity(Pid::from_raw(tid), &set) {
                Ok(()) | Err(nix::errno::Errno::ESRCH) => {}
                Err(e) => {
                    return Err(RosError::create(
                        format!("node.cpu_affinity [{}]", list(cpus)),
                        e.to_string(),
                    ))
                }
            }
            pinned.insert(tid);
        }
    }
}

/// A real-time setting the OS refused: the setting, and the OS's reason. Only ever a warning:
/// the node runs on without it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum RealtimeError {
    /// SCHED_FIFO refused (or a priority outside 1–99).
    #[error("thread_priority {priority}: SCHED_FIFO refused ({reason}); running with normal scheduling (allow it with an rtprio limit in /etc/security/limits.conf, or CAP_SYS_NICE)")]
    Fifo {
        /// The priority asked for.
        priority: u8,
        /// The OS's reason.
        reason: String,
    },
    /// mlockall refused.
    #[error("lock_memory: mlockall refused ({reason}); memory stays pageable (raise memlock in /etc/security/limits.conf)")]
    LockMemory {
        /// The OS's reason (usually RLIMIT_MEMLOCK).
        reason: String,
    },
}

/// Run the calling thread under SCHED_FIFO at `priority` (1–99; 0 leaves it alone).
///
/// # Errors
/// [`RealtimeError::Fifo`], for a warning: the thread then keeps its normal scheduling.
pub fn set_fifo(priority: u8) -> Result<(), RealtimeError> {
    if priority == 0 {
        return Ok(());
    }
    let refused = |reason: String| RealtimeError::Fifo { priority, reason };
    let value = ThreadPriorityValue::try_from(priority).map_err(|e| refused(e.to_string()))?;
    set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    )
    .map_err(|e| refused(format!("{e:?}")))
}

/// Lock all of the process's memory, now and to come (mlockall).
///
/// # Errors
/// [`RealtimeError::LockMemory`], for a warning.
pub fn lock_memory() -> Result<(), RealtimeError> {
    mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE).map_err(|e| {
        RealtimeError::LockMemory {
            reason: e.to_string(),
        }
    })
}

/// How often the publisher thread hands the allocator's free pages back to the OS.
pub const RELEASE_FREE_MEMORY_EVERY: std::time::Duration = std::time::Duration::from_secs(30);

/// Hand the allocator's free pages back to the OS (glibc's `malloc_trim(0)`), off the control
/// thread. Why: over a soak at 1 kHz the node's live heap is flat (5.4–6.0 MB over 15 min,
/// heaptrack) while its RSS rose 1.5 MB an hour: the publisher and DDS threads allocate and
/// free messages every cycle in glibc's per-thread arenas, which keep the freed pages. The
/// control thread does not allocate, so it never waits on the arena locks this takes.
/// Elsewhere than glibc it does nothing. The crate's one FFI call, hence its one `unsafe` block
/// outside the benchmark's counting allocator.
#[allow(unsafe_code)]
pub fn release_free_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        extern "C" {
            fn malloc_trim(pad: usize) -> std::os::raw::c_int;
        }
        // SAFETY: malloc_trim has no preconditions: it takes each arena's lock itself and only
        // returns pages no allocation uses.
        unsafe {
            malloc_trim(0);
        }
    }
}

//! Panic safety: a panic in any thread of the node — the control thread, the publisher thread,
//! a tokio task (subscriptions, parameter services) or one of RustDDS's threads — stops the arm.
//!
//! A velocity interface holds the last command it received (ros2_control's
//! forward_command_controller holds it forever), so a node that dies mid-motion leaves the arm
//! moving. Here the process-wide panic hook:
//! 1. halts the normal command output ([`halted`], checked by the publisher thread before each
//!    command), so that nothing non-zero follows;
//! 2. hands the panic to a thread made for this alone, which publishes one zero command through
//!    a command publisher of its own (the configured output adapter, its own DDS writer, so a
//!    panic that took the publisher thread down does not take the zero with it), logs the panic
//!    on stderr and `/rosout`, and exits with status 101 (Rust's status for a panic);
//! 3. holds the panicking thread meanwhile. Should the stop thread not get through (DDS stuck
//!    under a lock the panicking thread held), the hook exits the process itself after 2 s.
//!
//! SIGKILL cannot be caught: what stops the arm then is the command interface (docs/ros-interface.md, "When
//! setik dies").
//!
//! Tests inject a panic with the test-only variable `SETIK_INJECT_FAULT`
//! ([`super::fault`]).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use super::{LogLevel, Logger, RosError};

static HALTED: AtomicBool = AtomicBool::new(false);

/// Status the process exits with after a panic.
pub const PANIC_EXIT: i32 = 101;

/// True once a panic has happened: the normal command output must publish nothing more.
pub fn halted() -> bool {
    HALTED.load(Ordering::Relaxed)
}

/// Install the hook. `zero` publishes one zero command through the node's output adapter, on
/// a publisher that no other thread uses.
///
/// # Errors
/// [`RosError::Create`] if the stop thread cannot be started.
pub fn install(zero: impl FnOnce() + Send + 'static, log: Logger) -> Result<(), RosError> {
    let (tx, rx) = mpsc::channel::<String>();
    let stopper = std::thread::Builder::new()
        .name("setik-panic-stop".into())
        .spawn(move || {
            // Blocks, costing nothing, until a panic (or the end of the process).
            if let Ok(what) = rx.recv() {
                zero();
                log.log(
                    LogLevel::Fatal,
                    &format!("{what}: zero command sent, exiting"),
                );
                // The reliable writer's first send is usually the only one needed; this leaves
                // time for a resend.
                std::thread::sleep(Duration::from_millis(300));
                std::process::exit(PANIC_EXIT);
            }
        })
        .map_err(|e| RosError::create("panic stop thread", e.to_string()))?;
    let stopper = stopper.thread().id();
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        HALTED.store(true, Ordering::SeqCst);
        // The standard report first: the thread, the message, the location.
        default(info);
        let here = std::thread::current();
        if here.id() == stopper {
            std::process::exit(PANIC_EXIT);
        }
        let message = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| (*s).to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "(no message)".into());
        let at = info
            .location()
            .map_or(String::new(), |l| format!(" at {}:{}", l.file(), l.line()));
        let name = here.name().unwrap_or("unnamed");
        let _ = tx.send(format!("panic in thread '{name}'{at}: {message}"));
        std::thread::sleep(Duration::from_secs(2));
        std::process::exit(PANIC_EXIT);
    }));
    Ok(())
}

//! Faults for tests to inject into the real binary: the hidden, test-only variable
//! `SETIK_INJECT_FAULT=<fault>:<seconds>`, read once at start (never per cycle), unset in any
//! real use. `<fault>` is `panic_control`, `panic_publisher` or `panic_tokio` (a panic in that
//! thread after `<seconds>` of running, for [`super::panic_stop`]), or `abort_switch` (every
//! hierarchy switch is aborted at its first cycle, as when the incoming hierarchy fails to
//! step, for the parameter rollback).

use std::time::Duration;

/// A fault a test asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// A panic in the control loop.
    PanicControl,
    /// A panic in the publisher thread.
    PanicPublisher,
    /// A panic in the joint-state subscription's tokio task.
    PanicTokio,
    /// Every hierarchy switch aborted.
    AbortSwitch,
}

/// The fault `SETIK_INJECT_FAULT` asks for, and after how long: `None` when unset or not
/// understood.
pub fn injected() -> Option<(Fault, Duration)> {
    let v = std::env::var("SETIK_INJECT_FAULT").ok()?;
    let (what, secs) = v.split_once(':')?;
    let fault = match what {
        "panic_control" => Fault::PanicControl,
        "panic_publisher" => Fault::PanicPublisher,
        "panic_tokio" => Fault::PanicTokio,
        "abort_switch" => Fault::AbortSwitch,
        _ => return None,
    };
    let secs: f64 = secs
        .parse()
        .ok()
        .filter(|s: &f64| s.is_finite() && *s >= 0.0)?;
    Some((fault, Duration::from_secs_f64(secs)))
}

/// True if `fault` was injected and its time has come.
pub fn due(injected: Option<(Fault, Duration)>, fault: Fault, running: Duration) -> bool {
    injected.is_some_and(|(f, after)| f == fault && running >= after)
}

/// Panic if the panic `here` was injected and its time has come.
pub fn maybe_panic(injected: Option<(Fault, Duration)>, here: Fault, running: Duration) {
    if due(injected, here, running) {
        panic!("injected fault ({here:?}, SETIK_INJECT_FAULT)");
    }
}

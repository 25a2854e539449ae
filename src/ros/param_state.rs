//! What the parameter services show, kept true to what runs.
//!
//! An accepted parameter change is a new configuration, validated whole; its hierarchy is
//! switched in by the control thread, which may still abort the switch (the incoming hierarchy
//! failed to step). The services must then show the configuration that is running again, not the
//! one that was refused at run time. So every accepted configuration gets a generation, and the
//! control thread reports which generation switched in or aborted:
//! - one configuration is the running hierarchy's; those accepted after it are on their way to
//!   the control thread, oldest first;
//! - a switch replaces one still being blended in, so a switched-in or aborted generation also
//!   settles every older one that was not running;
//! - the view is the newest accepted configuration: after an abort with nothing newer on its
//!   way, that is the running one again (a rollback).

use std::collections::VecDeque;

use crate::config::params::Value;
use crate::config::Config;

/// The configurations the parameter services know, by generation.
#[derive(Debug)]
pub struct ParamState {
    /// The running hierarchy's configuration.
    running: (u64, Config),
    /// Accepted after it, on their way to the control thread, oldest first.
    pending: VecDeque<(u64, Config)>,
    next: u64,
}

/// What an aborted switch did to the view.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollback {
    /// The generation that is shown again (the running one).
    pub restored: u64,
    /// Parameters whose value went back, with the value they have again.
    pub changed: Vec<(String, Value)>,
}

impl ParamState {
    /// The running configuration, generation 0.
    pub fn new(running: Config) -> Self {
        Self {
            running: (0, running),
            pending: VecDeque::new(),
            next: 1,
        }
    }

    /// The configuration the services show: the newest accepted.
    pub fn view(&self) -> &Config {
        &self.pending.back().unwrap_or(&self.running).1
    }

    /// A change was accepted: its generation, to be switched in.
    pub fn accept(&mut self, cfg: Config) -> u64 {
        let g = self.next;
        self.next += 1;
        self.pending.push_back((g, cfg));
        g
    }

    /// Generation `g` is now the running hierarchy.
    pub fn switched(&mut self, g: u64) {
        if self.pending.iter().any(|(x, _)| *x == g) {
            self.pending.retain(|(x, _)| *x >= g);
            if let Some(now) = self.pending.pop_front() {
                self.running = now;
            }
        }
    }

    /// The switch to generation `g` was aborted: the running hierarchy stays. Returns the
    /// rollback when the view changed back to the running configuration.
    pub fn aborted(&mut self, g: u64) -> Option<Rollback> {
        if !self.pending.iter().any(|(x, _)| *x == g) {
            return None;
        }
        let before = self.view().parameters();
        // g, and anything older that g replaced while it was blended in, will never run.
        self.pending.retain(|(x, _)| *x > g);
        if !self.pending.is_empty() {
            // A newer change is on its way: it stays the view.
            return None;
        }
        let changed = self
            .view()
            .parameters()
            .into_iter()
            .filter(|p| {
                !before
                    .iter()
                    .any(|b| b.descriptor.name == p.descriptor.name && b.value == p.value)
            })
            .map(|p| (p.descriptor.name, p.value))
            .collect();
        Some(Rollback {
            restored: self.running.0,
            changed,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::params::Phase;

    fn with(cfg: &Config, name: &str, v: f64) -> Config {
        cfg.with_parameters(&[(name.into(), Value::Double(v))], Phase::Running)
            .unwrap()
    }

    fn get(cfg: &Config, name: &str) -> Value {
        cfg.parameters()
            .into_iter()
            .find(|p| p.descriptor.name == name)
            .unwrap()
            .value
    }

    #[test]
    fn an_aborted_switch_shows_the_running_configuration_again() {
        let base = crate::config::load_default().unwrap();
        let mut s = ParamState::new(base.clone());
        let g = s.accept(with(
            &with(&base, "max_linear_speed", 0.02),
            "rate_hz",
            50.0,
        ));
        assert_eq!(get(s.view(), "rate_hz"), Value::Double(50.0));
        let r = s.aborted(g).expect("a rollback");
        assert_eq!(r.restored, 0);
        assert_eq!(get(s.view(), "rate_hz"), Value::Double(100.0));
        assert_eq!(
            get(s.view(), "max_linear_speed"),
            get(&base, "max_linear_speed")
        );
        // The view is the running configuration, and the rollback lists what went back
        // (derived values too: the acceleration bound follows the speed's).
        assert_eq!(s.view().parameters(), base.parameters());
        assert!(r
            .changed
            .contains(&("rate_hz".into(), Value::Double(100.0))));
        assert!(r.changed.iter().any(|(n, _)| n == "max_linear_speed"));
        assert!(r.changed.iter().all(|(n, v)| get(&base, n) == *v));
    }

    #[test]
    fn a_newer_change_on_its_way_stays_the_view() {
        let base = crate::config::load_default().unwrap();
        let mut s = ParamState::new(base.clone());
        let a = s.accept(with(&base, "max_linear_speed", 0.02));
        let b = s.accept(with(&base, "max_linear_speed", 0.03));
        assert_eq!(s.aborted(a), None);
        assert_eq!(get(s.view(), "max_linear_speed"), Value::Double(0.03));
        s.switched(b);
        assert!(s.pending.is_empty() && s.running.0 == b);
        // Aborting the running one, or an unknown one, changes nothing.
        assert_eq!(s.aborted(b), None);
        assert_eq!(s.aborted(17), None);
        assert_eq!(get(s.view(), "max_linear_speed"), Value::Double(0.03));
    }

    #[test]
    fn changes_faster_than_the_blend_do_not_pile_up() {
        // Each change replaces the one being blended in, which the node reports as aborted:
        // the state keeps the running configuration and the newest change, not every one.
        let base = crate::config::load_default().unwrap();
        let mut s = ParamState::new(base.clone());
        let mut last = None;
        for k in 0..100 {
            let g = s.accept(with(&base, "max_linear_speed", 0.02 + 0.0001 * k as f64));
            if let Some(old) = last.replace(g) {
                assert_eq!(s.aborted(old), None, "a newer change is on its way");
            }
            assert!(
                s.pending.len() <= 1,
                "{} pending at change {k}",
                s.pending.len()
            );
        }
        s.switched(last.unwrap());
        assert!(s.pending.is_empty());
        assert_eq!(
            get(s.view(), "max_linear_speed"),
            Value::Double(0.02 + 0.0001 * 99.0)
        );
    }

    #[test]
    fn an_abort_also_settles_the_changes_it_replaced() {
        let base = crate::config::load_default().unwrap();
        let mut s = ParamState::new(base.clone());
        // a is replaced by b while being blended in; b aborts: neither runs.
        let _a = s.accept(with(&base, "max_linear_speed", 0.02));
        let b = s.accept(with(&base, "max_linear_speed", 0.03));
        let r = s.aborted(b).expect("a rollback");
        assert!(r
            .changed
            .contains(&("max_linear_speed".into(), get(&base, "max_linear_speed"))));
        assert_eq!(s.view().parameters(), base.parameters());
        assert!(s.pending.is_empty() && s.running.0 == 0);
    }
}

//! The task hierarchy: an ordered list of levels, index 0 the highest priority, each one task in
//! one role.
//!
//! The paper's recommended shape (§III, its Fig. 2) is: safety tasks as set-based levels on top,
//! the operational task in the middle, and one optimization "twin" per safety task at the bottom.
//!
//! A [`Level`] is valid by construction ([`Level::new`] and its builders check it, its fields
//! are private), so the solver takes it as it is.

use crate::numeric::dls::Damping;
use crate::set_based::Thresholds;
pub use crate::task::MAX_ROWS;
use crate::task::{Target, Task, TaskError};

/// How the hierarchy uses a level's task.
#[derive(Debug, Clone, PartialEq)]
pub enum Role {
    /// CLIK, eq. (4): reference ẋ = σ̇_d + K σ̃, σ̃ = σ_d − σ.
    Equality,
    /// Set-based (§II): out of the hierarchy while σ is between its activation thresholds; in it,
    /// with σ_d the safety threshold (eq. 10), until eqs. (11)–(12) let it go.
    SetBased(Thresholds),
    /// Optimization (§III): an equality task at low priority whose desired value pushes the task
    /// away from its limits. `twin_of` names the set-based level it serves, if any.
    Optimization {
        /// Index of the set-based level this level is the twin of.
        twin_of: Option<usize>,
    },
}

impl Role {
    /// YAML name.
    pub fn name(&self) -> &'static str {
        match self {
            Role::Equality => "equality",
            Role::SetBased(_) => "set_based",
            Role::Optimization { .. } => "optimization",
        }
    }
}

/// A level that cannot be built, or a target it refuses: which level, and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LevelError {
    /// No level has this index.
    #[error("no level {index}")]
    NoLevel {
        /// The index asked for.
        index: usize,
    },
    /// A set-based level cannot be switched off: safety tasks stay.
    #[error("level {index} is set-based: safety tasks cannot be switched off")]
    SetBasedOff {
        /// The level asked for.
        index: usize,
    },
    /// The task refused its target or its rows.
    #[error("level {level:?}: {source}")]
    Task {
        /// The level's name.
        level: String,
        /// Why.
        source: TaskError,
    },
    /// A task of more than one row in the set-based role.
    #[error(
        "level {level:?}: a {task} task ({rows} rows) cannot be set-based; only 1-row tasks can"
    )]
    NotScalar {
        /// The level's name.
        level: String,
        /// The task's YAML name.
        task: &'static str,
        /// Its rows.
        rows: usize,
    },
    /// A set-based level given a target.
    #[error("level {level:?} is set-based: its desired value is its safety threshold (eq. 10)")]
    SetBasedTarget {
        /// The level's name.
        level: String,
    },
    /// A negative or non-finite gain, or the wrong number of gains.
    #[error("level {level:?}: {message}")]
    Gain {
        /// The level's name.
        level: String,
        /// The gains and what is allowed.
        message: String,
    },
    /// A damping parameter negative or not finite.
    #[error("level {level:?}: damping max = {max}, threshold = {threshold}: both must be finite and ≥ 0")]
    Damping {
        /// The level's name.
        level: String,
        /// λ_max.
        max: f64,
        /// ε.
        threshold: f64,
    },
}

/// One level of the hierarchy: a task (with its target) in a role, its gains and its damping.
#[derive(Debug, Clone, PartialEq)]
pub struct Level {
    name: String,
    task: Task,
    role: Role,
    gain: [f64; MAX_ROWS],
    damping: Option<Damping>,
}

impl Level {
    /// A level with gain `gain` on every row and no damping of its own. The task keeps the
    /// target it was built with (none: it holds its current value at the first step).
    ///
    /// # Errors
    /// [`LevelError`] if the task has no row or more than [`MAX_ROWS`], a set-based task has
    /// more than one row or a target, or the gain is negative or not finite.
    pub fn new(
        name: impl Into<String>,
        task: Task,
        role: Role,
        gain: f64,
    ) -> Result<Self, LevelError> {
        let name = name.into();
        let rows = task.dim();
        if rows == 0 || rows > MAX_ROWS {
            return Err(LevelError::Task {
                level: name,
                source: TaskError::Rows {
                    task: task.type_name(),
                    rows,
                },
            });
        }
        if matches!(role, Role::SetBased(_)) {
            if rows != 1 {
                return Err(LevelError::NotScalar {
                    level: name,
                    task: task.type_name(),
                    rows,
                });
            }
            if task.target().is_some() {
                return Err(LevelError::SetBasedTarget { level: name });
            }
        }
        Self {
            name,
            task,
            role,
            gain: [0.0; MAX_ROWS],
            damping: None,
        }
        .with_gains(&[gain])
    }

    /// Builder: per-row gains K [1/s], one per row, or one for every row.
    ///
    /// # Errors
    /// [`LevelError::Gain`] for another count, or a gain negative or not finite.
    pub fn with_gains(mut self, gains: &[f64]) -> Result<Self, LevelError> {
        let m = self.task.dim();
        if gains.len() != 1 && gains.len() != m {
            return Err(LevelError::Gain {
                level: self.name,
                message: format!("{} gains for {m} rows: give 1 or {m}", gains.len()),
            });
        }
        if let Some(g) = gains.iter().find(|g| !(g.is_finite() && **g >= 0.0)) {
            return Err(LevelError::Gain {
                level: self.name,
                message: format!("gain {g} must be finite and ≥ 0"),
            });
        }
        for (r, k) in self.gain.iter_mut().enumerate().take(m) {
            *k = gains[r.min(gains.len() - 1)];
        }
        Ok(self)
    }

    /// Builder: this level's own damping (λ_max, ε), overriding the solver's: a task whose
    /// Jacobian is small by nature (a manipulability gradient of a few 1e-2) needs a smaller ε,
    /// or it is damped, and leaks, all the time.
    ///
    /// # Errors
    /// [`LevelError::Damping`] if either is negative or not finite.
    pub fn with_damping(mut self, damping: Damping) -> Result<Self, LevelError> {
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        if !(ok(damping.max) && ok(damping.threshold)) {
            return Err(LevelError::Damping {
                level: self.name,
                max: damping.max,
                threshold: damping.threshold,
            });
        }
        self.damping = Some(damping);
        Ok(self)
    }

    /// Builder: the task's target, with zero feed-forward.
    ///
    /// # Errors
    /// [`LevelError::SetBasedTarget`] for a set-based level; [`LevelError::Task`] if the task
    /// refuses the target.
    pub fn with_target(mut self, target: Target) -> Result<Self, LevelError> {
        let zero = [0.0; MAX_ROWS];
        let m = self.task.dim();
        self.set_target(target, &zero[..m])?;
        Ok(self)
    }

    /// Set the task's σ_d and σ̇_d (see [`Task::set_target`]). Allocation-free on success.
    ///
    /// # Errors
    /// As [`Level::with_target`]; the target is then unchanged.
    pub fn set_target(&mut self, target: Target, rate: &[f64]) -> Result<(), LevelError> {
        if matches!(self.role, Role::SetBased(_)) {
            return Err(LevelError::SetBasedTarget {
                level: self.name.clone(),
            });
        }
        self.task
            .set_target(target, rate)
            .map_err(|source| LevelError::Task {
                level: self.name.clone(),
                source,
            })
    }

    /// Unique name (the YAML `name`, with `/<joint>` for expanded joint limits and `/twin` for
    /// twins).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// What the task is, with its target.
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// The task, for the solver's evaluation and target updates (its kind and rows are fixed).
    pub(crate) fn task_mut(&mut self) -> &mut Task {
        &mut self.task
    }

    /// How it is used.
    pub fn role(&self) -> &Role {
        &self.role
    }

    /// Diagonal gain K, one per row [1/s].
    pub fn gain(&self) -> &[f64] {
        &self.gain[..self.task.dim()]
    }

    /// This level's own damping, if it has one (else the solver's).
    pub fn damping(&self) -> Option<Damping> {
        self.damping
    }

    /// The task's desired value σ_d; `None` while it holds its current value, and for a
    /// set-based level (whose desired value is its safety threshold, eq. 10).
    pub fn target(&self) -> Option<Target> {
        match self.role {
            Role::SetBased(_) => None,
            _ => self.task.target(),
        }
    }

    /// The set-based thresholds, for set-based levels.
    pub fn thresholds(&self) -> Option<&Thresholds> {
        match &self.role {
            Role::SetBased(t) => Some(t),
            _ => None,
        }
    }
}

/// An ordered list of levels; index 0 is the highest priority.
#[derive(Debug, Clone, Default)]
pub struct Hierarchy {
    /// The levels, highest priority first.
    pub levels: Vec<Level>,
}

impl Hierarchy {
    /// Index of the level named `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.levels.iter().position(|l| l.name == name)
    }

    /// The joint whose limits level `k` keeps: a set-based level of one joint's position.
    pub fn limited_joint(&self, k: usize) -> Option<usize> {
        let l = self.levels.get(k)?;
        matches!(l.role, Role::SetBased(_))
            .then(|| l.task.joint())
            .flatten()
    }

    /// The set-based levels (the safety tasks every command must respect), priority order.
    pub fn safety_levels(&self) -> impl Iterator<Item = usize> + '_ {
        self.levels
            .iter()
            .enumerate()
            .filter(|(_, l)| matches!(l.role, Role::SetBased(_)))
            .map(|(k, _)| k)
    }

    /// The set-based distance levels and their tasks, priority order.
    pub fn distance_levels(&self) -> impl Iterator<Item = (usize, &crate::task::Distance)> + '_ {
        self.safety_levels()
            .filter_map(|k| self.levels[k].task.as_distance().map(|d| (k, d)))
    }

    /// The set-based joint-limit levels with both thresholds: (level, joint, thresholds).
    pub fn joint_limit_levels(&self) -> impl Iterator<Item = (usize, usize, &Thresholds)> + '_ {
        self.safety_levels().filter_map(|k| {
            let t = self.levels[k].thresholds()?;
            (t.lower().is_some() && t.upper().is_some())
                .then_some(())
                .and(self.limited_joint(k).map(|j| (k, j, t)))
        })
    }

    /// The first manipulability level, whatever its role (a passive one measures too).
    pub fn manipulability_level(&self) -> Option<usize> {
        self.levels.iter().position(|l| l.task.is_manipulability())
    }

    /// True if a level counts the live obstacles (`~/obstacles`).
    pub fn takes_live_obstacles(&self) -> bool {
        self.levels.iter().any(|l| l.task.takes_live_obstacles())
    }

    /// Number of set-based levels.
    pub fn set_based_count(&self) -> usize {
        self.levels
            .iter()
            .filter(|l| matches!(l.role, Role::SetBased(_)))
            .count()
    }
}

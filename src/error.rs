//! Errors.
//!
//! Two families, for the reason mini-redis keeps boxed errors off its hot path:
//! - setup errors ([`ModelError`], [`ConfigError`], wrapped by [`Error`]) may allocate and carry
//!   everything a user needs to fix the input: the thing, its value and what is allowed;
//! - [`StepError`] is returned by the allocation-free [`crate::Solver::step`], so it is `Copy` and
//!   holds only numbers.

use std::fmt;

/// Errors building a [`crate::Model`] from a URDF.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The URDF text could not be read or parsed.
    #[error("URDF {source_name}: {message}")]
    Parse {
        /// File path or `<string>`.
        source_name: String,
        /// The parser's message.
        message: String,
    },
    /// A link named in the configuration does not exist.
    #[error("URDF has no link named {name:?} (the {role} link); its links are: {}", .available.join(", "))]
    UnknownLink {
        /// The name asked for.
        name: String,
        /// `base` or `tip`.
        role: &'static str,
        /// Every link of the URDF.
        available: Vec<String>,
    },
    /// A joint named in the configuration is not on the chain.
    #[error("no joint {name:?} on the chain {chain}; its joints are: {}", .joints.join(", "))]
    NoJoint {
        /// The name asked for.
        name: String,
        /// `base -> tip`.
        chain: String,
        /// The chain's joints.
        joints: Vec<String>,
    },
    /// A link named in the configuration is not on the chain.
    #[error("link {name:?} {why} {chain}; its links are: {}", .links.join(", "))]
    NotOnChain {
        /// The name asked for.
        name: String,
        /// "is in the URDF but not on the chain", or "is not a link of the URDF".
        why: &'static str,
        /// `base -> tip`.
        chain: String,
        /// The chain's links.
        links: Vec<String>,
    },
    /// The tip is not a descendant of the base.
    #[error("link {tip:?} is not below link {base:?} in the URDF tree: no serial chain joins them (the tip's ancestors are: {})", .tip_ancestors.join(" <- "))]
    NoChain {
        /// Base link.
        base: String,
        /// Tip link.
        tip: String,
        /// Ancestors of the tip, nearest first.
        tip_ancestors: Vec<String>,
    },
    /// A joint type the velocity IK cannot represent lies on the chain.
    #[error("joint {joint:?} on the chain is {kind}: only revolute, continuous, prismatic and fixed joints are supported")]
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// Its URDF type.
        kind: &'static str,
    },
    /// A joint's data is inconsistent (axis of zero length, lower limit above upper, NaN...).
    #[error("joint {joint:?}: {message}")]
    InvalidJoint {
        /// Joint name.
        joint: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// The URDF tree is malformed (a link with two parents, a cycle).
    #[error("URDF tree: {0}")]
    Tree(String),
    /// The chain has no moving joint.
    #[error("the chain from {base:?} to {tip:?} has no revolute, continuous or prismatic joint")]
    NoJoints {
        /// Base link.
        base: String,
        /// Tip link.
        tip: String,
    },
}

/// A configuration error: where it is (file, line and column of the entry, YAML path), and
/// what is wrong. Displayed as `file:line:column: path: message`, the shape editors link.
#[derive(Debug, thiserror::Error)]
#[error("{}{}{path}: {message}",
    .file.as_deref().map(|f| format!("{f}:")).unwrap_or_default(),
    .line.map(|(l, c)| format!("{l}:{c}: ")).unwrap_or_else(|| if .file.is_some() { " ".into() } else { String::new() }))]
pub struct ConfigError {
    /// The configuration file, when the text came from one.
    pub file: Option<String>,
    /// Line and column (1-based) of the YAML entry the error is in, when known.
    pub line: Option<(u64, u64)>,
    /// YAML path (`hierarchy[2].joints.j2s7s300_joint_9`), or `YAML` for a syntax error.
    pub path: String,
    /// What is wrong: the value and what is allowed.
    pub message: String,
}

impl ConfigError {
    /// A validation error at YAML path `path`.
    pub fn at(path: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            file: None,
            line: None,
            path: path.into(),
            message: message.into(),
        }
    }

    /// Attach the file name.
    pub fn in_file(mut self, file: impl Into<String>) -> Self {
        self.file = Some(file.into());
        self
    }

    /// Attach a line and column, unless a more precise one is already there.
    pub fn at_line(mut self, line: u64, column: u64) -> Self {
        self.line.get_or_insert((line, column));
        self
    }
}

/// Any setup error of the library.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// URDF / model error.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// Configuration error.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A bad argument to a setup-time API (solver construction, target setting...).
    #[error("{0}")]
    Invalid(String),
    /// A file could not be read.
    #[error("cannot read {path}: {message}")]
    Io {
        /// The path.
        path: String,
        /// The OS error.
        message: String,
    },
}

/// A name that is none of those allowed (an output adapter, a goal-failure policy, an idle
/// mode): the name given and the allowed ones.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{given:?}: allowed values are {allowed}")]
pub struct NotAllowed {
    /// The name given.
    pub given: String,
    /// The allowed names, as a person reads them.
    pub allowed: String,
}

/// Result alias for setup code.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Errors of the real-time step. `Copy`, allocation-free; the caller publishes a zero command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum StepError {
    /// The joint position vector has the wrong length.
    InputLen {
        /// The model's number of joints.
        expected: usize,
        /// What was given.
        got: usize,
    },
    /// Joint `joint` (index in the model) is NaN or infinite.
    NonFinite {
        /// Index of the joint in the model.
        joint: usize,
    },
    /// A computed joint velocity was not finite (should not happen; reported rather than used).
    NonFiniteOutput,
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StepError::InputLen { expected, got } => write!(
                f,
                "joint position vector has {got} entries; the model has {expected} joints"
            ),
            StepError::NonFinite { joint } => {
                write!(f, "joint position {joint} is NaN or infinite")
            }
            StepError::NonFiniteOutput => write!(f, "solver produced a non-finite joint velocity"),
        }
    }
}

impl std::error::Error for StepError {}

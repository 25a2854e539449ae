//! Why a URDF does not make a [`crate::Model`]: the thing, its value and what is allowed.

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
    /// A tool's name cannot be used.
    #[error("tool {name:?} {why}")]
    ToolName {
        /// The name asked for.
        name: String,
        /// Why not.
        why: &'static str,
    },
    /// A tool cannot be placed.
    #[error("tool {name:?} {message}")]
    InvalidTool {
        /// The tool's name.
        name: String,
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

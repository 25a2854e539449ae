//! Why a configuration is refused: where (file, line and column, YAML path) and what (the
//! value and what is allowed); and a name that is none of the allowed ones.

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

/// A YAML error of `source` as a [`ConfigError`]: serde-saphyr renders "error: line L column C:
/// <message>" and a source snippet; the message is kept and the location carried in its fields.
pub(crate) fn yaml_error(e: &serde_saphyr::Error, source: &str) -> ConfigError {
    let rendered = e.to_string();
    let first = rendered.lines().next().unwrap_or_default();
    let mut message = first.strip_prefix("error: ").unwrap_or(first);
    if let Some(rest) = message.strip_prefix("line ") {
        if let Some((_, m)) = rest.split_once(": ") {
            message = m;
        }
    }
    let mut err = ConfigError::at("YAML", message).in_file(source);
    if let Some(l) = e.location() {
        err = err.at_line(l.line(), l.column());
    }
    err
}

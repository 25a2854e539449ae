//! Which files a `hierarchy` set while the node runs may open.
//!
//! Any peer on the DDS domain can set a parameter. Were `hierarchy` free, `set_parameters` would
//! make the node open any file it can read and answer with pieces of it (a YAML error quotes
//! the first key of `/etc/shadow`). So while the node runs, a configuration, and the URDF it
//! names, must lie inside the allowed directories:
//! - the directory of the configuration the node started with, and of its URDF;
//! - for the embedded default, the installed `share/setik/config` and `share/setik/urdf` (next
//!   to the binary's `lib/setik/`) and the source checkout's `config/` and `urdf/`;
//! - those listed in the start configuration's `node.hierarchy_dirs` (relative to it), which
//!   nothing changes at run time.
//!
//! A bare name is looked up there. A path is resolved (symlinks and `..`) before the check, and
//! one outside is refused before it is opened, naming the allowed directories. What the operator
//! gives at start (`-p hierarchy:=`, `--params-file`, the configuration argument) is exempt.

use std::path::{Component, Path, PathBuf};

/// A file outside the allowed directories.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{path:?} is outside the directories a configuration may be read from while the node runs ({}); list its directory in node.hierarchy_dirs of the configuration the node starts with", .allowed.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", "))]
pub struct Outside {
    /// The path given.
    pub path: String,
    /// The allowed directories.
    pub allowed: Vec<PathBuf>,
}

/// The allowed directories of the embedded default: the installed `share/setik/{config,urdf}`
/// and the source checkout's `config/` and `urdf/`, those that exist.
pub fn default_dirs() -> Vec<PathBuf> {
    let installed = std::env::current_exe().ok().and_then(|exe| {
        // <prefix>/lib/setik/setik → <prefix>/share/setik
        Some(exe.parent()?.parent()?.parent()?.join("share/setik"))
    });
    let checkout = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    installed
        .into_iter()
        .chain(std::iter::once(checkout))
        .flat_map(|root| [root.join("config"), root.join("urdf")])
        .filter(|d| d.is_dir())
        .collect()
}

/// `path` made absolute and rid of `.` and `..` without touching the file system.
fn lexical(path: &Path) -> PathBuf {
    let absolute = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir().unwrap_or_default().join(path)
    };
    let mut out = PathBuf::new();
    for c in absolute.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            other => out.push(other),
        }
    }
    out
}

/// The file `given` names, if it is inside `allowed` (see the module documentation): a bare
/// name is looked up in the allowed directories, in order; a path is resolved with its
/// symlinks. A path that does not exist is judged by its `..`-free form, and left for the
/// loader to report as missing when that is inside.
///
/// # Errors
/// [`Outside`], naming the path and the allowed directories.
pub fn resolve(given: &str, allowed: &[PathBuf]) -> Result<PathBuf, Outside> {
    let outside = || Outside {
        path: given.to_string(),
        allowed: allowed.to_vec(),
    };
    let dirs: Vec<PathBuf> = allowed
        .iter()
        .map(|d| d.canonicalize().unwrap_or_else(|_| lexical(d)))
        .collect();
    let p = Path::new(given);
    let bare =
        p.components().count() == 1 && matches!(p.components().next(), Some(Component::Normal(_)));
    let candidate = if bare {
        dirs.iter()
            .map(|d| d.join(p))
            .find(|f| f.exists())
            .unwrap_or_else(|| dirs.first().map_or_else(|| p.to_path_buf(), |d| d.join(p)))
    } else {
        p.to_path_buf()
    };
    let real = candidate
        .canonicalize()
        .unwrap_or_else(|_| lexical(&candidate));
    if dirs.iter().any(|d| real.starts_with(d)) {
        Ok(real)
    } else {
        Err(outside())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inside_bare_names_and_symlinks_are_judged_by_where_they_lead() {
        let root = std::env::temp_dir().join(format!("setik-allowed-{}", std::process::id()));
        let allowed = root.join("configs");
        std::fs::create_dir_all(&allowed).unwrap();
        std::fs::write(allowed.join("a.yaml"), "x").unwrap();
        let dirs = vec![allowed.clone()];
        let real_a = allowed.canonicalize().unwrap().join("a.yaml");
        // A bare name is looked up in the allowed directories.
        assert_eq!(resolve("a.yaml", &dirs).unwrap(), real_a);
        // A full path inside.
        assert_eq!(
            resolve(allowed.join("a.yaml").to_str().unwrap(), &dirs).unwrap(),
            real_a
        );
        // Out by `..`, and outright.
        let up = allowed.join("../../../etc/shadow");
        let e = resolve(up.to_str().unwrap(), &dirs).unwrap_err();
        assert!(
            e.to_string().contains("outside the directories")
                && e.to_string().contains("node.hierarchy_dirs"),
            "{e}"
        );
        assert!(resolve("/etc/shadow", &dirs).is_err());
        assert!(resolve("/proc/self/environ", &dirs).is_err());
        // A symlink inside that leads outside is outside.
        #[cfg(unix)]
        {
            let secret = root.join("secret.yaml");
            std::fs::write(&secret, "api_key: 1").unwrap();
            let link = allowed.join("innocent.yaml");
            let _ = std::fs::remove_file(&link);
            std::os::unix::fs::symlink(&secret, &link).unwrap();
            assert!(resolve(link.to_str().unwrap(), &dirs).is_err());
            assert!(resolve("innocent.yaml", &dirs).is_err());
        }
        // A missing file inside is left to the loader (it says "no such file").
        assert!(resolve(allowed.join("missing.yaml").to_str().unwrap(), &dirs).is_ok());
        // Nothing allowed: nothing passes.
        assert!(resolve(allowed.join("a.yaml").to_str().unwrap(), &[]).is_err());
    }
}

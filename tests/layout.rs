//! The shape of `src/` that issue 18 asks to keep (a house a new engineer can move into), read
//! from the source text as a reviewer would:
//! - no import circle: no file imports, directly or through others, a file that imports it;
//! - no function over 150 lines;
//! - no `Task::` variant named outside `src/task/` and the configuration that builds tasks.
//!
//! Imports are every `use` tree and every inline `crate::`/`super::`/`self::` path outside
//! comments and `#[cfg(test)]` modules, resolved to the file that defines what they name: the
//! deepest module on the path, and through a module's `pub use` of the next name, the module
//! it comes from. A folder's `mod.rs` naming its own children (declaring, re-exporting and
//! calling into them) is that module's inside and not counted; a child importing its parent
//! is, so a child and a sibling that import each other through the parent are a circle.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

/// A source file and its module path (`["config", "tasks", "cone"]`).
struct Source {
    path: PathBuf,
    module: Vec<String>,
    /// The text without comments and test modules.
    code: String,
    /// The text without comments (for the function lengths, tests included).
    uncommented: String,
}

/// The library's files, and with `bin` the CLI's too (a crate of its own, so not part of the
/// library's imports).
fn sources(bin: bool) -> Vec<Source> {
    let src = common::repo().join("src");
    let mut files = Vec::new();
    let mut stack = vec![src.clone()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                if bin || !p.ends_with("bin") {
                    stack.push(p);
                }
            } else if p.extension().is_some_and(|x| x == "rs") {
                files.push(p);
            }
        }
    }
    files.sort();
    files
        .into_iter()
        .map(|path| {
            let rel = path.strip_prefix(&src).unwrap().with_extension("");
            let mut module: Vec<String> = rel
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect();
            if module.last().is_some_and(|m| m == "mod" || m == "lib") {
                module.pop();
            }
            let text = std::fs::read_to_string(&path).unwrap();
            let uncommented = strip_comments(&text);
            let code = strip_test_modules(&uncommented);
            Source {
                path,
                module,
                code,
                uncommented,
            }
        })
        .collect()
}

/// The text with `//` comments (doc comments included) blanked, string literals kept.
fn strip_comments(text: &str) -> String {
    text.lines()
        .map(|l| {
            let mut in_str = false;
            let b = l.as_bytes();
            for i in 0..b.len() {
                match b[i] {
                    b'"' if i == 0 || b[i - 1] != b'\\' => in_str = !in_str,
                    b'/' if !in_str && b.get(i + 1) == Some(&b'/') => return &l[..i],
                    _ => {}
                }
            }
            l
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The text with every `#[cfg(test)]` item (a test module) cut out.
fn strip_test_modules(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(i) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..i]);
        rest = &rest[i..];
        // Skip to the end of the item: its block, or its `;`.
        let (mut depth, mut end) = (0usize, rest.len());
        for (j, c) in rest.char_indices() {
            match c {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        end = j + 1;
                        break;
                    }
                }
                ';' if depth == 0 => {
                    end = j + 1;
                    break;
                }
                _ => {}
            }
        }
        rest = &rest[end..];
    }
    out.push_str(rest);
    out
}

/// Every path a file names from the crate: `use` trees expanded, and inline paths.
fn paths(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    // `use` statements, braces expanded.
    let mut rest = code;
    while let Some(i) = rest.find("use ") {
        let before = rest[..i].chars().last();
        rest = &rest[i + 4..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let Some(end) = rest.find(';') else { break };
        expand(&compact(&rest[..end]), "", &mut out);
        rest = &rest[end..];
    }
    // Inline paths.
    for start in ["crate::", "super::", "self::"] {
        let mut rest = code;
        while let Some(i) = rest.find(start) {
            let before = rest[..i].chars().last();
            let tail = &rest[i..];
            let len = tail
                .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
                .unwrap_or(tail.len());
            if !before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                out.push(tail[..len].trim_end_matches(':').to_string());
            }
            rest = &rest[i + start.len()..];
        }
    }
    out
}

/// A `use` tree without whitespace, each `x as y` kept as `x@y`.
fn compact(tree: &str) -> String {
    let one_line = tree.split_whitespace().collect::<Vec<_>>().join(" ");
    one_line.replace(" as ", "@").replace(' ', "")
}

/// The paths of a compacted `use` tree (`a::{b, c::{d, e}}`), each prefixed by `prefix`; an
/// alias (`x as y`) is dropped.
fn expand(tree: &str, prefix: &str, out: &mut Vec<String>) {
    let Some(open) = tree.find('{') else {
        let leaf = tree.split('@').next().unwrap_or(tree);
        out.push(format!("{prefix}{leaf}"));
        return;
    };
    let head = &tree[..open];
    let inner = &tree[open + 1..tree.rfind('}').unwrap_or(tree.len())];
    let mut depth = 0;
    let mut last = 0;
    for (i, c) in inner.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                expand(&inner[last..i], &format!("{prefix}{head}"), out);
                last = i + 1;
            }
            _ => {}
        }
    }
    if last < inner.len() {
        expand(&inner[last..], &format!("{prefix}{head}"), out);
    }
}

/// A module's `pub use` re-exports: item name → the path it comes from, as written there.
fn reexports(code: &str) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    for stmt in code.split(';') {
        let Some(at) = stmt.find("pub use ") else {
            continue;
        };
        let mut leaves = Vec::new();
        expand(&compact(&stmt[at + 8..]), "", &mut leaves);
        for leaf in leaves {
            if let Some(item) = leaf.rsplit("::").next() {
                out.insert(item.to_string(), leaf.clone());
            }
        }
    }
    out
}

/// Module path → its re-exports.
type Reexports = BTreeMap<Vec<String>, BTreeMap<String, String>>;

/// The file (index) a path named in module `from` comes from: the deepest module on it, and
/// through that module's re-export of the next name, the module that defines it.
fn resolve(
    path: &str,
    from: &[String],
    modules: &BTreeMap<Vec<String>, usize>,
    reexports: &Reexports,
    depth: usize,
) -> Option<usize> {
    let mut segs: Vec<&str> = path.split("::").filter(|s| !s.is_empty()).collect();
    let first = *segs.first()?;
    let mut at: Vec<String> = match first {
        "crate" => {
            segs.remove(0);
            Vec::new()
        }
        "super" | "self" => {
            let mut m = from.to_vec();
            while let Some(&s) = segs.first() {
                match s {
                    "super" => {
                        m.pop();
                    }
                    "self" => {}
                    _ => break,
                }
                segs.remove(0);
            }
            m
        }
        // A child module of `from`, named without `self::` (2018 paths).
        _ if modules.contains_key(&[from, &[first.to_string()]].concat()) => from.to_vec(),
        // An external crate or a name in scope.
        _ => return None,
    };
    let mut rest = segs.into_iter();
    for s in rest.by_ref() {
        at.push(s.to_string());
        if modules.contains_key(&at) {
            continue;
        }
        at.pop();
        // `s` is an item of module `at`: where it comes from, if `at` re-exports it.
        if depth < 8 {
            if let Some(origin) = reexports.get(&at).and_then(|r| r.get(s)) {
                if let Some(k) = resolve(origin, &at, modules, reexports, depth + 1) {
                    return Some(k);
                }
            }
        }
        break;
    }
    modules.get(&at).copied()
}

/// The import circles among `files` (module path, code), each as its files in order.
fn circles(files: &[(Vec<String>, String)]) -> Vec<Vec<usize>> {
    let modules: BTreeMap<Vec<String>, usize> = files
        .iter()
        .enumerate()
        .map(|(i, (m, _))| (m.clone(), i))
        .collect();
    let reexports: Reexports = files
        .iter()
        .map(|(m, code)| (m.clone(), self::reexports(code)))
        .collect();
    let edges: Vec<BTreeSet<usize>> = files
        .iter()
        .enumerate()
        .map(|(i, (module, code))| {
            if module.is_empty() {
                // The crate root declares and re-exports; it is no room of its own.
                return BTreeSet::new();
            }
            paths(code)
                .iter()
                .filter_map(|p| resolve(p, module, &modules, &reexports, 0))
                .filter(|&k| k != i && !files[k].0.is_empty())
                // A folder's `mod.rs` naming its own children (declaring, re-exporting and
                // calling them) is that module's inside, not an import between rooms.
                .filter(|&k| !files[k].0.starts_with(module))
                .collect()
        })
        .collect();
    let mut found = Vec::new();
    for start in 0..files.len() {
        let mut seen = BTreeSet::new();
        let mut stack: Vec<(usize, Vec<usize>)> = vec![(start, vec![start])];
        while let Some((at, trail)) = stack.pop() {
            for &next in &edges[at] {
                if next == start {
                    found.push(trail.clone());
                } else if seen.insert(next) {
                    let mut t = trail.clone();
                    t.push(next);
                    stack.push((next, t));
                }
            }
        }
    }
    found
}

#[test]
fn no_file_imports_a_file_that_imports_it() {
    let files = sources(false);
    let parsed: Vec<(Vec<String>, String)> = files
        .iter()
        .map(|f| (f.module.clone(), f.code.clone()))
        .collect();
    let imports: usize = parsed.iter().map(|(_, c)| paths(c).len()).sum();
    assert!(
        imports > 300,
        "the import reader found {imports} paths: it is broken"
    );
    let found: Vec<String> = circles(&parsed)
        .iter()
        .map(|c| {
            c.iter()
                .map(|&k| files[k].path.display().to_string())
                .collect::<Vec<_>>()
                .join(" -> ")
        })
        .collect();
    assert!(found.is_empty(), "import circles:\n{}", found.join("\n"));
}

#[test]
fn the_import_reader_finds_the_circles_it_should() {
    let m = |s: &str| -> Vec<String> {
        s.split('/')
            .filter(|x| !x.is_empty())
            .map(str::to_string)
            .collect()
    };
    let house = |a: &str, b: &str| {
        vec![
            (m(""), "pub mod m;\npub use m::b::Thing;".to_string()),
            (
                m("m"),
                "pub mod a;\npub mod b;\npub use a::X;\nfn f() { b::g(); }".to_string(),
            ),
            (m("m/a"), a.to_string()),
            (m("m/b"), b.to_string()),
        ]
    };
    // Through a use tree and a re-export of the crate root, through super, through an inline
    // path, through the parent's re-export: each a circle of a and b.
    for (a, b) in [
        ("use crate::Thing;", "use crate::m::{a::{self, X}, c};"),
        ("use super::b::Y as Z;", "fn f() { crate::m::a::g(); }"),
        ("use super::b::Y;", "fn g() { let _ = super::X; }"),
    ] {
        assert_eq!(circles(&house(a, b)).len(), 2, "{a} / {b}");
    }
    // One way only, a parent and its child, in comments, or in a test module: none.
    for (a, b) in [
        ("use crate::Thing;", "use std::fmt;"),
        ("use super::b::Y;", "use std::fmt;"),
        ("use crate::Thing;", "// see crate::m::a\nfn f() {}"),
        (
            "use crate::Thing;",
            "#[cfg(test)]\nmod tests {\n    use crate::m::a::X;\n}",
        ),
    ] {
        let b = strip_test_modules(&strip_comments(b));
        assert!(circles(&house(a, &b)).is_empty(), "{a} / {b}");
    }
}

#[test]
fn no_function_in_src_is_over_150_lines() {
    let mut long = Vec::new();
    for f in sources(true) {
        let lines: Vec<&str> = f.uncommented.lines().collect();
        for (i, l) in lines.iter().enumerate() {
            let t = l.trim_start();
            let is_fn = [
                "fn ",
                "pub fn ",
                "pub(crate) fn ",
                "pub(super) fn ",
                "const fn ",
                "pub const fn ",
            ]
            .iter()
            .any(|p| t.starts_with(p));
            if !is_fn || t.ends_with(';') {
                continue;
            }
            let (mut depth, mut opened) = (0i32, false);
            for (j, body) in lines[i..].iter().enumerate() {
                for c in body.chars() {
                    match c {
                        '{' => {
                            depth += 1;
                            opened = true;
                        }
                        '}' => depth -= 1,
                        _ => {}
                    }
                }
                if opened && depth == 0 {
                    if j + 1 > 150 {
                        long.push(format!("{}:{} {} lines", f.path.display(), i + 1, j + 1));
                    }
                    break;
                }
            }
        }
    }
    assert!(
        long.is_empty(),
        "functions over 150 lines:\n{}",
        long.join("\n")
    );
}

#[test]
fn no_task_variant_is_named_outside_the_tasks_and_their_configuration() {
    let repo = common::repo();
    let enum_text = std::fs::read_to_string(repo.join("src/task/mod.rs")).unwrap();
    let body = &enum_text[enum_text.find("pub enum Task {").unwrap()..];
    let body = &body[..body.find("\n}").unwrap()];
    let variants: Vec<String> = strip_comments(body)
        .lines()
        .filter_map(|l| l.trim().split('(').next())
        .filter(|v| !v.is_empty() && v.chars().next().unwrap().is_uppercase())
        .map(str::to_string)
        .collect();
    assert!(variants.len() >= 8, "{variants:?}");
    let allowed = [repo.join("src/task"), repo.join("src/config")];
    let mut named = Vec::new();
    for f in sources(true) {
        if allowed.iter().any(|a| f.path.starts_with(a)) {
            continue;
        }
        for v in &variants {
            if f.code.contains(&format!("Task::{v}(")) {
                named.push(format!("{}: Task::{v}", f.path.display()));
            }
        }
    }
    assert!(named.is_empty(), "{}", named.join("\n"));
}

//! Every command in the documentation is run by a test, or says beside it what it needs.
//!
//! The commands are found in README.md, config/README.md and docs/*.md:
//! - each line of a ```sh, ```bash or ```console block (a line ending in `\`, or with a quote
//!   left open, goes on to the next; a trailing `  # comment` is not part of the command);
//! - an inline code span that is a whole invocation: it starts with a program (`setik`, `cargo`,
//!   `bash`, `python3`, `launch_scripts/…`, `ros2`, `colcon`, `source`, `export`,
//!   `../shared/netns-run`, or environment assignments before one of them), has at least three
//!   words, and no placeholder (`[…]`, `<…>`, `…`, or a word in capitals such as CONFIG).
//!   Shorter spans (`setik run`, `cargo test`) name a command in a sentence.
//!
//! `tests/doc_commands.yaml` says for each how it is checked:
//! - `run`: run here, by `bash -c` from the repository's root, with `$SETIK` (and `SETIK_BIN`,
//!   which the launch scripts take) the built binary and `$OUT` a fresh directory; it must exit
//!   0. What opens DDS sockets relies on the test running inside `../shared/netns-run`, as
//!   `bash tests/run.sh` runs it. `shortened` says how it differs from the
//!   documented command where that one is long.
//! - `test`: `FILE: TEXT`, another test of `bash tests/run.sh` runs it; TEXT marks where in FILE.
//! - `needs`: what it needs that a machine without a ROS install lacks (a ROS install, a real
//!   arm, …); the documentation must say so beside it: TEXT appears in its code block or the
//!   three lines before it, or in the paragraph of an inline command.
//!
//! A command in the documentation without an entry fails here, and so does an entry whose
//! command the documentation no longer has.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    command: String,
    run: Option<String>,
    shortened: Option<String>,
    test: Option<String>,
    needs: Option<String>,
}

/// A command found in the documentation: where, and the text beside it.
#[derive(Debug, Clone)]
struct Found {
    file: String,
    line: usize,
    beside: String,
}

const PROGRAMS: [&str; 10] = [
    "setik ",
    "cargo ",
    "bash ",
    "python3 ",
    "launch_scripts/",
    "ros2 ",
    "colcon ",
    "source ",
    "export ",
    "../shared/netns-run ",
];

fn documentation() -> Vec<String> {
    let root = common::repo();
    let mut files = vec!["README.md".to_string(), "config/README.md".to_string()];
    let mut docs: Vec<String> = std::fs::read_dir(root.join("docs"))
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".md"))
        .map(|n| format!("docs/{n}"))
        .collect();
    docs.sort();
    files.extend(docs);
    files
}

/// Whether an inline span is a whole invocation (module docs).
fn is_invocation(span: &str) -> bool {
    let mut rest = span;
    // Environment assignments first: NAME=value.
    while let Some((word, after)) = rest.split_once(' ') {
        let is_assignment = word.split_once('=').is_some_and(|(name, _)| {
            !name.is_empty() && name.chars().all(|c| c.is_ascii_uppercase() || c == '_')
        });
        if !is_assignment {
            break;
        }
        rest = after;
    }
    // A program by name, or a venv's (`/tmp/venv/bin/python …`).
    let program = PROGRAMS.iter().any(|p| rest.starts_with(p))
        || rest
            .split_whitespace()
            .next()
            .is_some_and(|w| w.contains("/bin/"));
    let placeholder = rest.contains('[')
        || rest.contains('<')
        || rest.contains('…')
        || rest.contains("...")
        || rest
            .split(|c: char| !(c.is_alphanumeric() || c == '_'))
            .any(|w| {
                w.len() >= 2
                    && w.chars().all(|c| c.is_ascii_uppercase() || c == '_')
                    && w.chars().any(|c| c.is_ascii_uppercase())
            });
    program && !placeholder && span.split_whitespace().count() >= 3
}

/// The commands of one file, with where they are and the text beside them.
fn commands_in(file: &str, text: &str) -> Vec<(String, Found)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let fence = lines[i].trim_start();
        if let Some(lang) = fence.strip_prefix("```") {
            let start = i;
            let end = (i + 1..lines.len())
                .find(|&k| lines[k].trim_start().starts_with("```"))
                .unwrap_or(lines.len());
            if matches!(lang.trim(), "sh" | "bash" | "console") {
                let beside = lines[start.saturating_sub(3)..end.min(lines.len())].join("\n");
                let mut k = start + 1;
                while k < end {
                    let first = k;
                    let mut cmd = String::new();
                    loop {
                        let part = lines[k].split("  #").next().unwrap_or("").trim();
                        let cont = part.ends_with('\\');
                        cmd.push_str(part.trim_end_matches('\\').trim());
                        let open = cmd.matches('"').count() % 2 == 1;
                        k += 1;
                        if !(cont || open) || k >= end {
                            break;
                        }
                        cmd.push(' ');
                    }
                    let cmd = cmd.split_whitespace().collect::<Vec<_>>().join(" ");
                    if !cmd.is_empty() && !cmd.starts_with('#') {
                        let found = Found {
                            file: file.to_string(),
                            line: first + 1,
                            beside: beside.clone(),
                        };
                        out.push((cmd, found));
                    }
                }
            }
            i = end + 1;
            continue;
        }
        // Inline spans.
        for (n, span) in lines[i].split('`').enumerate() {
            if n % 2 == 1 && is_invocation(span.trim()) {
                let para_start = (0..=i)
                    .rev()
                    .find(|&k| lines[k].trim().is_empty())
                    .unwrap_or(0);
                let para_end = (i..lines.len())
                    .find(|&k| lines[k].trim().is_empty())
                    .unwrap_or(lines.len());
                let found = Found {
                    file: file.to_string(),
                    line: i + 1,
                    beside: lines[para_start..para_end].join("\n"),
                };
                out.push((span.trim().to_string(), found));
            }
        }
        i += 1;
    }
    out
}

fn documented() -> BTreeMap<String, Vec<Found>> {
    let root = common::repo();
    let mut all: BTreeMap<String, Vec<Found>> = BTreeMap::new();
    for file in documentation() {
        let text = std::fs::read_to_string(root.join(&file)).unwrap();
        for (cmd, found) in commands_in(&file, &text) {
            all.entry(cmd).or_default().push(found);
        }
    }
    all
}

fn manifest() -> Vec<Entry> {
    let path = common::repo().join("tests/doc_commands.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    serde_saphyr::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn every_documented_command_has_an_entry_and_every_entry_a_command() {
    let docs = documented();
    let entries = manifest();
    let mut problems = Vec::new();
    let mut seen = BTreeMap::new();
    for e in &entries {
        if seen.insert(e.command.clone(), ()).is_some() {
            problems.push(format!("{:?}: two entries", e.command));
        }
        let ways = [e.run.is_some(), e.test.is_some(), e.needs.is_some()];
        if ways.iter().filter(|w| **w).count() != 1 {
            problems.push(format!(
                "{:?}: give exactly one of run, test, needs",
                e.command
            ));
        }
        if !docs.contains_key(&e.command) {
            problems.push(format!(
                "{:?}: in tests/doc_commands.yaml, not in the documentation",
                e.command
            ));
        }
    }
    for (cmd, at) in &docs {
        if !seen.contains_key(cmd) {
            problems.push(format!(
                "{}:{}: {cmd:?} has no entry in tests/doc_commands.yaml (run, test or needs)",
                at[0].file, at[0].line
            ));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn commands_run_elsewhere_are_where_their_entries_say() {
    let root = common::repo();
    for e in manifest() {
        let Some(test) = &e.test else { continue };
        let (file, text) = test
            .split_once(": ")
            .unwrap_or_else(|| panic!("{:?}: test is `FILE: TEXT`, got {test:?}", e.command));
        let body = std::fs::read_to_string(root.join(file))
            .unwrap_or_else(|err| panic!("{:?}: cannot read {file}: {err}", e.command));
        assert!(
            body.contains(text),
            "{:?}: {file} does not contain {text:?}",
            e.command
        );
    }
}

#[test]
fn commands_that_need_more_say_so_beside_them() {
    let docs = documented();
    for e in manifest() {
        let Some(needs) = &e.needs else { continue };
        for at in docs.get(&e.command).into_iter().flatten() {
            assert!(
                at.beside.to_lowercase().contains(&needs.to_lowercase()),
                "{}:{}: {:?} needs {needs:?}, and the text beside it does not say so:\n{}",
                at.file,
                at.line,
                e.command,
                at.beside
            );
        }
    }
}

#[test]
fn commands_that_run_here_exit_0() {
    let root = common::repo();
    let bin = env!("CARGO_BIN_EXE_setik");
    let mut failed = Vec::new();
    for e in manifest() {
        let Some(run) = &e.run else { continue };
        let out = tempfile_dir(&e.command);
        let t0 = std::time::Instant::now();
        let mut cmd = Command::new("bash");
        // The variables cargo sets for this test (CARGO_PKG_NAME, CARGO_MANIFEST_DIR, …) would
        // reach a cargo run by the command, whose build scripts (ring's) rerun on them and
        // rebuild the crate: the command gets the environment a user's shell has. The user's
        // own settings stay (CI's CARGO_PROFILE_RELEASE_DEBUG=0: without it the nested build
        // is another profile, built from scratch).
        const SET_BY_CARGO: [&str; 7] = [
            "CARGO_PKG_",
            "CARGO_MANIFEST_",
            "CARGO_CRATE_",
            "CARGO_BIN_",
            "CARGO_PRIMARY_PACKAGE",
            "CARGO_TARGET_TMPDIR",
            "OUT_DIR",
        ];
        for (k, _) in std::env::vars() {
            if SET_BY_CARGO.iter().any(|p| k.starts_with(p)) {
                cmd.env_remove(k);
            }
        }
        let r = cmd
            .args(["-c", run])
            .current_dir(&root)
            .env("SETIK", bin)
            // The launch scripts take it instead of building (a cargo inside cargo test).
            .env("SETIK_BIN", bin)
            .env("OUT", &out)
            .output()
            .unwrap();
        let how = e
            .shortened
            .as_deref()
            .map_or(String::new(), |s| format!(" ({s})"));
        println!("{:5.1} s  {run}{how}", t0.elapsed().as_secs_f64());
        if !r.status.success() {
            failed.push(format!(
                "{:?} (run as {run:?}): {}\nstdout: {}\nstderr: {}",
                e.command,
                r.status,
                tail(&r.stdout),
                tail(&r.stderr)
            ));
        }
        let _ = std::fs::remove_dir_all(&out);
    }
    assert!(failed.is_empty(), "{}", failed.join("\n\n"));
}

fn tempfile_dir(seed: &str) -> std::path::PathBuf {
    let hash = seed.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    });
    let dir = common::repo().join(format!("target/doc_commands/{hash:016x}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn tail(bytes: &[u8]) -> String {
    let s = String::from_utf8_lossy(bytes);
    let lines: Vec<&str> = s.lines().collect();
    lines[lines.len().saturating_sub(15)..].join("\n")
}

#[test]
fn the_finder_reads_blocks_continuations_and_spans_as_a_reader_does() {
    let text = "Intro:\n\n```sh\nsetik check   # prints\nros2 topic pub /t std_msgs/msg/String \\\n  \"{data: \n   hi}\"\n```\n\nRun `setik bench --steps 20 --json` or `setik bench [CONFIG]`, see `setik run`.\n";
    let got: Vec<String> = commands_in("x.md", text).into_iter().map(|c| c.0).collect();
    assert_eq!(
        got,
        [
            "setik check",
            "ros2 topic pub /t std_msgs/msg/String \"{data: hi}\"",
            "setik bench --steps 20 --json",
        ]
    );
    assert!(Path::new(&common::repo().join("tests/doc_commands.yaml")).exists());
}

//! The docs and comments describe the software as it is. No line of the README, of the docs
//! listed in [`DOCS`], of a comment in `src/` or of a test's name speaks of a work session,
//! a sitting, an issue number or a branch (history belongs in the commit messages), and
//! every figure in a table of those docs has the command that produced it beside it: in its
//! row, or in the text between the section's heading and the table.

use std::path::{Path, PathBuf};

/// The docs this check covers; add a doc here once it describes the software as it is.
const DOCS: &[&str] = &[
    "README.md",
    "docs/accuracy.md",
    "docs/architecture.md",
    "docs/pnt.md",
    "docs/tps.md",
];

/// Source files whose comments are being rewritten with the code they describe, left out of
/// the comment check until then. Remove an entry once its file passes.
const SRC_EXEMPT: &[&str] = &["src/tps/sector.rs", "src/tps/sector/"];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The words of `text`, lower-cased: letters, digits and `#` runs.
fn words(text: &str) -> Vec<String> {
    text.to_lowercase()
        .split(|c: char| !(c.is_alphanumeric() || c == '#'))
        .filter(|w| !w.is_empty())
        .map(str::to_owned)
        .collect()
}

fn is_number(w: &str) -> bool {
    !w.is_empty() && w.chars().all(|c| c.is_ascii_digit())
}

/// Words before "session" or "sitting" that make it a work round, not a run or a pose.
const ROUND_WORDS: &[&str] = &[
    "this", "that", "last", "next", "previous", "earlier", "later", "each", "one", "two", "three",
    "another", "same", "work", "first", "second", "third", "every", "per", "whole",
];

/// Why `text` speaks of the project's history, if it does.
fn history(text: &str) -> Option<String> {
    let w = words(text);
    for (i, word) in w.iter().enumerate() {
        let before = i.checked_sub(1).map(|j| w[j].as_str()).unwrap_or("");
        let after = w.get(i + 1).map(String::as_str).unwrap_or("");
        let round = |stem: &str| {
            (word == stem || *word == format!("{stem}s") || *word == format!("{stem}'s"))
                && (is_number(after) || ROUND_WORDS.contains(&before) || is_number(before))
        };
        if round("session") {
            return Some(format!("a work session: \"{before} {word} {after}\""));
        }
        if round("sitting") || word == "sittings" {
            return Some(format!("a sitting: \"{before} {word} {after}\""));
        }
        if (word == "issue" || word == "issues")
            && (is_number(after) || after.starts_with('#') || before == "this")
        {
            return Some(format!("an issue: \"{before} {word} {after}\""));
        }
        if let Some(n) = word.strip_prefix('#') {
            if is_number(n) {
                return Some(format!("an issue number: \"{word}\""));
            }
        }
        if (word == "branch" || word == "branches")
            && (["on", "git", "main", "feature"].contains(&before) || after == "main")
        {
            return Some(format!("a branch: \"{before} {word} {after}\""));
        }
        let hex = |w: &str| w.len() >= 7 && w.chars().all(|c| c.is_ascii_hexdigit());
        if word == "commit" && hex(after) && after.chars().any(|c| c.is_ascii_digit()) {
            return Some(format!("a commit: \"{word} {after}\""));
        }
    }
    // A branch named in code quotes: "branch `load`".
    let lower = text.to_lowercase();
    if lower.contains("branch `") || lower.contains("branch '") {
        return Some("a named branch".into());
    }
    None
}

/// The `//` comment of a line of Rust, if any (not inside a string literal).
fn comment(line: &str) -> Option<&str> {
    let mut in_str = false;
    let mut prev = ' ';
    for (i, c) in line.char_indices() {
        match c {
            '"' if prev != '\\' => in_str = !in_str,
            '/' if !in_str && prev == '/' => return Some(&line[i + 1..]),
            _ => {}
        }
        prev = c;
    }
    None
}

fn rust_files(dir: &Path, into: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut paths: Vec<PathBuf> = entries.map(|e| e.unwrap().path()).collect();
    paths.sort();
    for p in paths {
        if p.is_dir() {
            rust_files(&p, into);
        } else if p.extension().is_some_and(|e| e == "rs") {
            into.push(p);
        }
    }
}

fn relative(p: &Path) -> String {
    p.strip_prefix(root())
        .unwrap_or(p)
        .to_string_lossy()
        .into_owned()
}

fn exempt(rel: &str) -> bool {
    SRC_EXEMPT
        .iter()
        .any(|e| rel == *e || (e.ends_with('/') && rel.starts_with(e)))
}

#[test]
fn no_doc_line_speaks_of_the_projects_history() {
    let mut found = Vec::new();
    for doc in DOCS {
        let text = std::fs::read_to_string(root().join(doc)).unwrap();
        for (n, line) in text.lines().enumerate() {
            if let Some(why) = history(line) {
                found.push(format!("{doc}:{}: {why}", n + 1));
            }
        }
    }
    assert!(found.is_empty(), "{}", found.join("\n"));
}

#[test]
fn no_source_comment_speaks_of_the_projects_history() {
    let mut files = Vec::new();
    rust_files(&root().join("src"), &mut files);
    assert!(files.len() > 50, "{} source files", files.len());
    let mut found = Vec::new();
    for f in &files {
        let rel = relative(f);
        if exempt(&rel) {
            continue;
        }
        for (n, line) in std::fs::read_to_string(f).unwrap().lines().enumerate() {
            if let Some(why) = comment(line).and_then(history) {
                found.push(format!("{rel}:{}: {why}", n + 1));
            }
        }
    }
    assert!(found.is_empty(), "{}", found.join("\n"));
}

/// The names of the `#[test]` functions in `text`.
fn test_names(text: &str) -> Vec<String> {
    let lines: Vec<&str> = text.lines().collect();
    let mut names = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        if !l.trim_start().starts_with("#[test]") {
            continue;
        }
        let f = lines[i + 1..]
            .iter()
            .find(|l| l.contains("fn "))
            .and_then(|l| l.split("fn ").nth(1))
            .and_then(|r| r.split('(').next());
        if let Some(name) = f {
            names.push(name.trim().to_owned());
        }
    }
    names
}

#[test]
fn no_test_name_speaks_of_the_projects_history() {
    let mut files = Vec::new();
    rust_files(&root().join("src"), &mut files);
    rust_files(&root().join("tests"), &mut files);
    let mut found = Vec::new();
    let mut count = 0;
    for f in &files {
        for name in test_names(&std::fs::read_to_string(f).unwrap()) {
            count += 1;
            if let Some(why) = history(&name.replace('_', " ")) {
                found.push(format!("{}: {name}: {why}", relative(f)));
            }
        }
    }
    assert!(count > 100, "{count} tests found");
    assert!(found.is_empty(), "{}", found.join("\n"));
}

/// Whether a table cell holds a measured figure: a number with a fraction, an exponent, a
/// percentage or a ratio (integers alone are counts, codes or sizes).
fn is_figure(cell: &str) -> bool {
    let c = cell.trim().trim_matches('`');
    let starts = c.chars().next().is_some_and(|ch| ch.is_ascii_digit());
    starts
        && c.chars().any(|ch| ch.is_ascii_digit())
        && (c.contains('.') || c.contains('e') || c.contains('%') || c.contains('×'))
}

/// Whether `text` holds a command: in backticks, or a line of a shell block.
fn has_command(text: &str) -> bool {
    [
        "`tps-devs ",
        "`cargo ",
        "`bash ",
        "`python",
        "`benches/",
        "`../shared/",
        "`valgrind ",
    ]
    .iter()
    .any(|c| text.contains(c))
        || text.lines().any(|l| {
            let l = l.trim_start();
            l.starts_with("tps-devs ") || l.starts_with("cargo ") || l.starts_with("bash ")
        })
}

#[test]
fn every_figure_in_a_table_has_its_command_beside_it() {
    let mut found = Vec::new();
    for doc in DOCS {
        let text = std::fs::read_to_string(root().join(doc)).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        let mut i = 0;
        while i < lines.len() {
            if !lines[i].trim_start().starts_with('|') {
                i += 1;
                continue;
            }
            let start = i;
            while i < lines.len() && lines[i].trim_start().starts_with('|') {
                i += 1;
            }
            // The text since the section's heading.
            let heading = lines[..start]
                .iter()
                .rposition(|l| l.starts_with('#'))
                .map_or(0, |h| h + 1);
            let before = lines[heading..start].join("\n");
            for (k, row) in lines[start + 2..i].iter().enumerate() {
                let figures = row.split('|').any(is_figure);
                if figures && !has_command(row) && !has_command(&before) {
                    found.push(format!(
                        "{doc}:{}: figures without their command: {row}",
                        start + 3 + k
                    ));
                }
            }
        }
    }
    assert!(found.is_empty(), "{}", found.join("\n"));
}

#[test]
fn the_history_check_finds_what_it_looks_for() {
    for bad in [
        "Session 11's medians of alternating repeats",
        "measured in two sittings",
        "the fix of the PNT livelock (branch `load`",
        "as issue 24 asks",
        "see #24",
        "in this session the window grew",
        "// figures from the earlier sitting",
        "before commit a551032 moved it",
    ] {
        assert!(history(bad).is_some(), "not caught: {bad}");
    }
    for good in [
        "`Session::drive` takes it to its end",
        "a resumed session commits the same trace",
        "a particle sitting on the wall",
        "the series of issue-free runs",
        "colour #1f77b4",
        "a branch of the if",
        "the neighbour scan takes this branch for nearly every candidate",
        "commit the events before t*",
    ] {
        assert_eq!(history(good), None, "{good}");
    }
    assert!(is_figure(" 1.6e5 ") && is_figure("0.80×") && is_figure("12%"));
    assert!(!is_figure(" 130 ") && !is_figure(" `restitution` "));
}

/// The column list a doc gives for `series.csv`: the backticked list after "`series.csv`:".
fn series_columns(doc: &str) -> Option<Vec<String>> {
    let text = std::fs::read_to_string(root().join(doc)).unwrap();
    let rest = text.split("`series.csv`: `").nth(1)?;
    let list = rest.split('`').next()?;
    Some(list.split(',').map(|c| c.trim().to_owned()).collect())
}

#[test]
fn the_series_columns_the_docs_list_are_the_files() {
    let columns: Vec<String> = tps_devs::pnt::observe::SERIES_COLUMNS
        .iter()
        .map(|c| c.to_string())
        .collect();
    for doc in ["README.md", "docs/pnt.md"] {
        let listed = series_columns(doc).unwrap_or_else(|| panic!("{doc} lists no columns"));
        assert_eq!(listed, columns, "{doc}");
    }
}

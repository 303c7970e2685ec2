//! The README and the book (docs/) are tested as they are read: every `console` block runs
//! through trycmd, each page in an empty folder of its own, and what the commands print must be
//! what the page shows (`[..]` stands for part of a line, `...` for whole lines, used only where
//! a value is a time or depends on the machine). A flag renamed in the code and not in the docs
//! fails here. The pages themselves are checked too: the README stays a front door, the book
//! runs enough commands, and no page, source file, config or script tells the story of past
//! work.

use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// README.md and every page of the book but its table of contents, with their text.
fn pages() -> Vec<(PathBuf, String)> {
    let mut pages = vec![root().join("README.md")];
    let mut stack = vec![root().join("docs")];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "md")
                && path.file_name().unwrap() != "SUMMARY.md"
            {
                pages.push(path);
            }
        }
    }
    pages.sort();
    pages
        .into_iter()
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            (p, text)
        })
        .collect()
}

/// The commands of a page's `console` blocks (the lines after `$ `).
fn commands(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut in_console = false;
    let mut in_other = false;
    for line in text.lines() {
        if let Some(info) = line.strip_prefix("```") {
            if in_console || in_other {
                in_console = false;
                in_other = false;
            } else if info.trim() == "console" {
                in_console = true;
            } else {
                in_other = true;
            }
        } else if in_console && let Some(cmd) = line.strip_prefix("$ ") {
            out.push(cmd.to_string());
        }
    }
    out
}

#[test]
fn every_command_in_the_readme_and_the_book_runs_as_shown() {
    // trycmd runs a page in a fresh temporary folder when a folder named as the page with
    // `.out` exists beside it; the pages are linked into one under target/ with such folders,
    // so nothing is written beside the sources.
    let work = Path::new(env!("CARGO_TARGET_TMPDIR")).join("doc-pages");
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work).unwrap();
    for (page, _) in pages() {
        let rel = page.strip_prefix(root()).unwrap().to_str().unwrap();
        let name = rel.replace('/', "--");
        std::os::unix::fs::symlink(&page, work.join(&name)).unwrap();
        std::fs::create_dir(work.join(name.replace(".md", ".out"))).unwrap();
    }
    trycmd::TestCases::new()
        .register_bin("cartpole", PathBuf::from(env!("CARGO_BIN_EXE_cartpole")))
        .env("NO_COLOR", "1")
        .timeout(std::time::Duration::from_secs(300))
        .case(work.join("*.md"));
}

#[test]
fn the_readme_is_a_front_door_and_the_book_runs_its_examples() {
    let pages = pages();
    let readme = &pages
        .iter()
        .find(|(p, _)| p.ends_with("README.md"))
        .unwrap()
        .1;
    let lines = readme.lines().count();
    assert!(
        lines <= 250,
        "README.md has {lines} lines; keep it under 250 and move the rest into docs/"
    );
    let readme_commands = commands(readme).len();
    let total: usize = pages.iter().map(|(_, t)| commands(t).len()).sum();
    assert!(
        readme_commands >= 8,
        "the README's quick starts run {readme_commands} commands"
    );
    assert!(
        total >= 30,
        "the README and the book run {total} commands; every example should run"
    );
    // Every code block says what it is: a fence with no language is run by trycmd as commands.
    for (page, text) in &pages {
        let mut open = false;
        for (i, line) in text.lines().enumerate() {
            if let Some(info) = line.strip_prefix("```") {
                assert!(
                    open || !info.trim().is_empty(),
                    "{}:{}: a code block without a language (console, sh, toml, python, text)",
                    page.display(),
                    i + 1
                );
                open = !open;
            }
        }
    }
}

#[test]
fn every_page_of_the_book_is_in_its_table_of_contents_and_every_link_resolves() {
    let docs = root().join("docs");
    let summary = std::fs::read_to_string(docs.join("SUMMARY.md")).unwrap();
    for (page, _) in pages() {
        let Ok(rel) = page.strip_prefix(&docs) else {
            continue;
        };
        assert!(
            summary.contains(&format!("]({})", rel.display())),
            "docs/SUMMARY.md does not list {}",
            rel.display()
        );
    }
    // Links to files of the repository and between pages resolve (anchors are mdbook's to check).
    for (page, text) in pages()
        .into_iter()
        .chain([(docs.join("SUMMARY.md"), summary.clone())])
    {
        for target in links(&text) {
            if target.contains("://") || target.starts_with('#') || target.starts_with("mailto:") {
                continue;
            }
            let (file, anchor) = target.split_once('#').unwrap_or((&target, ""));
            let path = if file.is_empty() {
                page.clone()
            } else {
                page.parent().unwrap().join(file)
            };
            assert!(
                path.exists(),
                "{}: the link '{target}' leads nowhere",
                page.display()
            );
            if !anchor.is_empty() {
                let ids = heading_ids(&std::fs::read_to_string(&path).unwrap());
                assert!(
                    ids.iter().any(|id| id == anchor),
                    "{}: the link '{target}' names no heading of {} (it has {ids:?})",
                    page.display(),
                    path.display()
                );
            }
        }
    }
}

/// The ids mdBook gives a page's headings: the text lowercased, spaces as `-`, and everything
/// but letters, digits, `-` and `_` dropped.
fn heading_ids(text: &str) -> Vec<String> {
    let mut ids = Vec::new();
    let mut in_code = false;
    for line in text.lines() {
        if line.starts_with("```") {
            in_code = !in_code;
        } else if !in_code && line.starts_with('#') {
            let title = line.trim_start_matches('#').trim();
            let id: String = title
                .chars()
                .filter_map(|c| match c {
                    ' ' => Some('-'),
                    c if c.is_alphanumeric() || c == '-' || c == '_' => {
                        Some(c.to_lowercase().next().unwrap())
                    }
                    _ => None,
                })
                .collect();
            ids.push(id);
        }
    }
    ids
}

/// The targets of a page's markdown links and images, outside code blocks and code spans.
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut in_code = false;
    for line in text.lines() {
        if line.starts_with("```") {
            in_code = !in_code;
            continue;
        }
        if in_code {
            continue;
        }
        let line: String = line.split('`').step_by(2).collect::<Vec<_>>().join("");
        let mut rest = line.as_str();
        while let Some(i) = rest.find("](") {
            rest = &rest[i + 2..];
            if let Some(end) = rest.find(')') {
                out.push(rest[..end].to_string());
                rest = &rest[end..];
            }
        }
    }
    out
}

#[test]
fn no_page_source_config_or_script_tells_the_story_of_past_work() {
    // Words that date a text: numbered rounds and sessions of work, older builds and defaults,
    // dates of measurements. pytest's `scope="session"` is pytest's word, not ours.
    let patterns = [
        "session",
        "round 1",
        "round 2",
        "round 3",
        "round 4",
        "round 5",
        "round 6",
        "rounds 1",
        "-round",
        "previous default",
        "of the time",
        "older build",
        "earlier build",
        "the build before",
        "build from before",
        "builds before",
        "before populations",
        "until issue",
        "since issue",
        "round 7",
        "round 8",
        "round 9",
        "issue 1",
        "issue 2",
        "2026-",
        // What a change did, as a story: "took it from 46 M to 33 M", "went to the kernel",
        // "written when CartPole was the only task", "once crashed", "shipped until".
        "took it from",
        "went to the",
        " was the only",
        "once crashed",
        "shipped until",
        "was the default",
        "when the search began",
        "the new default",
        "used to be",
    ];
    // "took 9%": a measurement of code that is no longer there.
    let took_a_share = |line: &str| {
        line.match_indices("took ").any(|(i, _)| {
            let rest = &line[i + 5..];
            let digits = rest.chars().take_while(|c| c.is_ascii_digit()).count();
            digits > 0 && rest[digits..].starts_with('%')
        })
    };
    let mut files = vec![root().join("README.md")];
    let mut stack: Vec<PathBuf> = ["docs", "src", "configs", "python", "scripts"]
        .iter()
        .map(|d| root().join(d))
        .collect();
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            if path.is_dir() {
                if !["target", "__pycache__", ".venv"].contains(&name.as_str())
                    && !name.ends_with(".egg-info")
                {
                    stack.push(path);
                }
            } else if ["rs", "md", "toml", "py", "sh", "txt"]
                .iter()
                .any(|e| name.ends_with(&format!(".{e}")))
            {
                files.push(path);
            }
        }
    }
    // The tuning files and the shipped models' notes are read for every pattern too, and the
    // tuning files are named by what they search, not by when.
    let mut stack: Vec<PathBuf> = vec![root().join("experiments"), root().join("models")];
    let mut records = Vec::new();
    let mut found = Vec::new();
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if ["md", "toml", "json"]
                .iter()
                .any(|e| path.extension().is_some_and(|x| x == *e))
            {
                let name = path.file_name().unwrap().to_string_lossy().to_lowercase();
                if name.contains("round") {
                    found.push(format!(
                        "{}: name a tuning file by what it searches",
                        path.display()
                    ));
                }
                records.push(path);
            }
        }
    }
    assert!(
        records.len() >= 20,
        "{} tuning and model files",
        records.len()
    );
    for file in records.into_iter().chain(files) {
        let text = std::fs::read_to_string(&file).unwrap().to_lowercase();
        // The results page is regenerated whole by scripts/results.py and opens with the date of
        // its own measurements, as a results page must; no other page carries a date.
        let generated = file.ends_with("docs/results.md");
        for (i, line) in text.lines().enumerate() {
            // pytest's fixture scope and ONNX Runtime's class are names, not history.
            let line = line
                .replace("scope=\"session\"", "")
                .replace("inferencesession", "")
                .replace("sessionoptions", "");
            for p in patterns {
                if generated && p == "2026-" {
                    continue;
                }
                if line.contains(p) {
                    found.push(format!("{}:{}: '{p}'", file.display(), i + 1));
                }
            }
            // A machine's own paths say where a page was made, not what it shows.
            let page = file.extension().is_some_and(|e| e == "md");
            for machine in ["/root/", "/home/", ".pyenv/"] {
                if page && line.contains(machine) {
                    found.push(format!(
                        "{}:{}: a machine path '{machine}'",
                        file.display(),
                        i + 1
                    ));
                }
            }
            if took_a_share(&line) {
                found.push(format!("{}:{}: 'took N%'", file.display(), i + 1));
            }
        }
    }
    // This file lists the words; it is under tests/, which the search leaves out.
    assert!(
        found.is_empty(),
        "history in the product:\n{}",
        found.join("\n")
    );
}

#[test]
fn help_and_version_describe_the_tool_as_it_is() {
    let run = |arg: &str| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_cartpole"))
            .arg(arg)
            .output()
            .unwrap();
        assert!(out.status.success());
        String::from_utf8(out.stdout).unwrap()
    };
    let version = run("--version");
    assert!(
        version.contains(cartpole_rl::learners::dqn::checkpoint::BURN_VERSION),
        "{version}"
    );
    let help = run("--help");
    for task in cartpole_rl::tasks::Task::all_defaults() {
        assert!(version.contains(task.name()), "{version}");
        assert!(help.contains(task.name()), "{help}");
    }
    // The tasks beyond the references are named too, and every command that trains takes them.
    let physical = cartpole_rl::tasks::Task::named("cartpole-physical").unwrap();
    assert!(version.contains(physical.name()), "{version}");
    assert!(help.contains(physical.name()), "{help}");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_cartpole"))
        .args(["train-dqn", "--help"])
        .output()
        .unwrap();
    let train_help = String::from_utf8(out.stdout).unwrap();
    assert!(train_help.contains(physical.name()), "{train_help}");
}

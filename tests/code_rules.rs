//! Rules of the code that clippy does not keep: the library's errors are types (a caller can
//! match on them and a message is written in one place), and no function takes so many arguments
//! that clippy has to be told to allow it.

use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Every `.rs` file under `dirs`, with its text.
fn sources(dirs: &[&str]) -> Vec<(PathBuf, String)> {
    let mut out = Vec::new();
    let mut stack: Vec<PathBuf> = dirs.iter().map(|d| root().join(d)).collect();
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            if path.is_dir() {
                if !["target", "afl", "corpus", "regressions"].contains(&name.as_str()) {
                    stack.push(path);
                }
            } else if name.ends_with(".rs") {
                let text = std::fs::read_to_string(&path).unwrap();
                out.push((path, text));
            }
        }
    }
    assert!(out.len() > 20, "{} source files", out.len());
    out
}

/// The error types of the `Result<T, E>`s written in `text`: each `E`, for every `Result<`
/// with two type arguments.
fn error_types(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(at) = rest.find("Result<") {
        let args = &rest[at + "Result<".len()..];
        let (mut depth, mut start, mut parts) = (0i32, 0, Vec::new());
        let bytes = args.as_bytes();
        for (i, &b) in bytes.iter().enumerate() {
            match b {
                b'<' | b'(' | b'[' => depth += 1,
                b'>' if i > 0 && bytes[i - 1] == b'-' => {}
                b'>' | b')' | b']' if depth > 0 => depth -= 1,
                b',' if depth == 0 => {
                    parts.push(args[start..i].trim().to_string());
                    start = i + 1;
                }
                b'>' => {
                    parts.push(args[start..i].trim().to_string());
                    break;
                }
                b';' | b'{' => break,
                _ => {}
            }
        }
        if parts.len() == 2 {
            out.push(parts.pop().unwrap());
        }
        rest = &rest[at + "Result<".len()..];
    }
    out
}

#[test]
fn the_error_types_are_found_as_written() {
    let text = "fn f() -> Result<Vec<Result<PathBuf, String>>, GapError> {}
        let g = |m| -> Result<(A, B), String> { 0 };
        fn h() -> io::Result<String>;
        fn k() -> Result<Box<dyn Fn(u8) -> u8>, MyError>;";
    assert_eq!(
        error_types(text),
        ["GapError", "String", "String", "MyError"],
        "{text}"
    );
}

#[test]
fn the_library_returns_typed_errors_outside_the_command_line() {
    let mut found = Vec::new();
    for (path, text) in sources(&["src"]) {
        if path.starts_with(root().join("src/cli")) {
            continue;
        }
        for (i, line) in text.lines().enumerate() {
            if error_types(line)
                .iter()
                .any(|e| e == "String" || e == "&str")
            {
                found.push(format!("{}:{}: {}", path.display(), i + 1, line.trim()));
            }
        }
    }
    assert!(
        found.is_empty(),
        "a library error is a String; give it a type (a thiserror enum naming the problem):\n{}",
        found.join("\n")
    );
}

#[test]
fn no_function_needs_clippy_to_allow_its_many_arguments() {
    let mut found = Vec::new();
    for (path, text) in sources(&["src", "tests", "python/src", "fuzz"]) {
        for (i, line) in text.lines().enumerate() {
            if line.contains("too_many_arguments") && !path.ends_with("tests/code_rules.rs") {
                found.push(format!("{}:{}", path.display(), i + 1));
            }
        }
    }
    assert!(
        found.is_empty(),
        "allowances of clippy::too_many_arguments; group the arguments into a type instead:\n{}",
        found.join("\n")
    );
}

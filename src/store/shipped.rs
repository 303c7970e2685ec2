//! The shipped models (`models/`), compiled into the binary as the configs are, so that
//! `--model models/dqn-cartpole-v1` works in any folder: a model path that names no file or
//! folder on disk but names a shipped model (`models/NAME`, `./models/NAME`, or the bare `NAME`
//! as [`names`] lists it) reads the built-in copy. A file on disk always wins, so a checkout's
//! own `models/` is the one read there.

use std::borrow::Cow;
use std::path::{Component, Path};

/// Every file under `models/` but the READMEs, by its path from the project root; a test keeps
/// them identical to the files.
pub const FILES: &[(&str, &[u8])] = &[
    (
        "models/dqn-acrobot-v1/checkpoint.json",
        include_bytes!("../../models/dqn-acrobot-v1/checkpoint.json"),
    ),
    (
        "models/dqn-acrobot-v1/weights-000012000.safetensors",
        include_bytes!("../../models/dqn-acrobot-v1/weights-000012000.safetensors"),
    ),
    (
        "models/dqn-cartpole-swingup-v0/checkpoint.json",
        include_bytes!("../../models/dqn-cartpole-swingup-v0/checkpoint.json"),
    ),
    (
        "models/dqn-cartpole-swingup-v0/weights-000100000.safetensors",
        include_bytes!("../../models/dqn-cartpole-swingup-v0/weights-000100000.safetensors"),
    ),
    (
        "models/dqn-cartpole-v1/checkpoint.json",
        include_bytes!("../../models/dqn-cartpole-v1/checkpoint.json"),
    ),
    (
        "models/dqn-cartpole-v1/weights-000004000.safetensors",
        include_bytes!("../../models/dqn-cartpole-v1/weights-000004000.safetensors"),
    ),
    (
        "models/dqn-mountain-car-v0/checkpoint.json",
        include_bytes!("../../models/dqn-mountain-car-v0/checkpoint.json"),
    ),
    (
        "models/dqn-mountain-car-v0/weights-000060000.safetensors",
        include_bytes!("../../models/dqn-mountain-car-v0/weights-000060000.safetensors"),
    ),
    (
        "models/energy-pendulum.json",
        include_bytes!("../../models/energy-pendulum.json"),
    ),
    (
        "models/energy-swingup-continuous.json",
        include_bytes!("../../models/energy-swingup-continuous.json"),
    ),
    (
        "models/energy-swingup.json",
        include_bytes!("../../models/energy-swingup.json"),
    ),
    (
        "models/lqr-cartpole.json",
        include_bytes!("../../models/lqr-cartpole.json"),
    ),
    (
        "models/ppo-mountain-car-continuous-v0/checkpoint.json",
        include_bytes!("../../models/ppo-mountain-car-continuous-v0/checkpoint.json"),
    ),
    (
        "models/ppo-mountain-car-continuous-v0/weights-000010240.safetensors",
        include_bytes!("../../models/ppo-mountain-car-continuous-v0/weights-000010240.safetensors"),
    ),
    (
        "models/ppo-pendulum-v1/checkpoint.json",
        include_bytes!("../../models/ppo-pendulum-v1/checkpoint.json"),
    ),
    (
        "models/ppo-pendulum-v1/weights-000065536.safetensors",
        include_bytes!("../../models/ppo-pendulum-v1/weights-000065536.safetensors"),
    ),
    (
        "models/q-table.json",
        include_bytes!("../../models/q-table.json"),
    ),
];

/// The shipped models' names: the folders and files directly under `models/`, in order.
pub fn names() -> Vec<&'static str> {
    let mut names: Vec<&'static str> = FILES
        .iter()
        .filter_map(|(p, _)| p.strip_prefix("models/")?.split('/').next())
        .collect();
    names.dedup();
    names
}

/// The path as `models/...` with `/` between its parts, if it is a relative path under a
/// `models` folder at the top (`./` in front allowed) or under a shipped model's bare name.
fn key(path: &Path) -> Option<String> {
    let mut parts = Vec::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::Normal(p) => parts.push(p.to_str()?),
            _ => return None,
        }
    }
    match parts.first() {
        Some(&"models") => Some(parts.join("/")),
        Some(first) if names().contains(first) => Some(format!("models/{}", parts.join("/"))),
        _ => None,
    }
}

/// The built-in file `path` names, if there is no such file on disk.
fn builtin_file(path: &Path) -> Option<&'static [u8]> {
    if path.symlink_metadata().is_ok() {
        return None;
    }
    let key = key(path)?;
    FILES.iter().find(|(p, _)| *p == key).map(|(_, b)| *b)
}

/// Whether `path` is a folder on disk or, with nothing on disk there, a shipped model's folder.
pub fn is_dir(path: &Path) -> bool {
    if path.symlink_metadata().is_ok() {
        return path.is_dir();
    }
    key(path).is_some_and(|k| {
        let prefix = format!("{}/", k.trim_end_matches('/'));
        FILES.iter().any(|(p, _)| p.starts_with(&prefix))
    })
}

/// Whether `path` is a file on disk or, with nothing on disk there, a shipped file.
pub fn is_file(path: &Path) -> bool {
    path.is_file() || builtin_file(path).is_some()
}

/// The bytes of the file at `path`, or of the shipped file it names when there is nothing on
/// disk there.
pub fn read(path: &Path) -> std::io::Result<Cow<'static, [u8]>> {
    match std::fs::read(path) {
        Ok(bytes) => Ok(bytes.into()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => match builtin_file(path) {
            Some(bytes) => Ok(bytes.into()),
            None => Err(e),
        },
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_model_file_is_built_in_unchanged() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let mut on_disk = Vec::new();
        let mut stack = vec![root.join("models")];
        while let Some(dir) = stack.pop() {
            for entry in std::fs::read_dir(dir).unwrap() {
                let path = entry.unwrap().path();
                if path.is_dir() {
                    stack.push(path);
                } else if path.file_name().unwrap() != "README.md" {
                    let rel = path
                        .strip_prefix(root)
                        .unwrap()
                        .to_str()
                        .unwrap()
                        .to_string();
                    on_disk.push((rel, std::fs::read(&path).unwrap()));
                }
            }
        }
        on_disk.sort();
        let built_in: Vec<(String, Vec<u8>)> = FILES
            .iter()
            .map(|(p, b)| (p.to_string(), b.to_vec()))
            .collect();
        assert_eq!(
            built_in, on_disk,
            "update store::shipped::FILES to match models/"
        );
    }

    #[test]
    fn only_relative_paths_under_a_top_models_folder_name_shipped_files() {
        assert_eq!(
            key(Path::new("./models/q-table.json")).unwrap(),
            "models/q-table.json"
        );
        assert!(key(Path::new("/models/q-table.json")).is_none());
        assert!(key(Path::new("x/models/q-table.json")).is_none());
        assert!(key(Path::new("models/../models/q-table.json")).is_none());
        assert!(!is_dir(Path::new("models/no-such-model")));
        assert!(!is_file(Path::new("models/no-such-model/checkpoint.json")));
    }

    #[test]
    fn a_shipped_model_is_named_by_its_bare_name_too() {
        assert_eq!(
            names(),
            [
                "dqn-acrobot-v1",
                "dqn-cartpole-swingup-v0",
                "dqn-cartpole-v1",
                "dqn-mountain-car-v0",
                "energy-pendulum.json",
                "energy-swingup-continuous.json",
                "energy-swingup.json",
                "lqr-cartpole.json",
                "ppo-mountain-car-continuous-v0",
                "ppo-pendulum-v1",
                "q-table.json"
            ]
        );
        assert_eq!(
            key(Path::new("dqn-cartpole-v1")).unwrap(),
            "models/dqn-cartpole-v1"
        );
        assert_eq!(
            key(Path::new("dqn-cartpole-v1/checkpoint.json")).unwrap(),
            "models/dqn-cartpole-v1/checkpoint.json"
        );
        assert_eq!(
            key(Path::new("./q-table.json")).unwrap(),
            "models/q-table.json"
        );
        assert!(key(Path::new("dqn-cartpole")).is_none());
        assert!(key(Path::new("runs/dqn-cartpole-v1")).is_none());
    }
}

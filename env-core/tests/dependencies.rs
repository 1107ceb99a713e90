//! The core builds without Python, a network stack or a command-line parser (STYLE: the
//! bindings, the server and the CLI are thin layers in their own crates).

#![allow(clippy::unwrap_used)]

use std::collections::{BTreeSet, HashMap};

const FORBIDDEN: [&str; 6] = ["clap", "tokio", "tonic", "pyo3", "numpy", "prost"];

/// The core's normal dependencies and everything they pull in, from its manifest and the
/// workspace's lock file.
fn normal_closure() -> BTreeSet<String> {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let manifest: toml::Table = std::fs::read_to_string(format!("{root}/env-core/Cargo.toml"))
        .unwrap()
        .parse()
        .unwrap();
    let lock: toml::Table = std::fs::read_to_string(format!("{root}/Cargo.lock"))
        .unwrap()
        .parse()
        .unwrap();
    // name -> its dependencies' names (registry packages list their normal ones only).
    let mut deps: HashMap<String, Vec<String>> = HashMap::new();
    for p in lock["package"].as_array().unwrap() {
        let name = p["name"].as_str().unwrap().to_string();
        let d = p
            .get("dependencies")
            .and_then(|d| d.as_array())
            .map_or(Vec::new(), |d| {
                d.iter()
                    .map(|x| x.as_str().unwrap().split(' ').next().unwrap().to_string())
                    .collect()
            });
        deps.entry(name).or_default().extend(d);
    }
    let mut seen = BTreeSet::new();
    let mut todo: Vec<String> = manifest["dependencies"]
        .as_table()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    while let Some(n) = todo.pop() {
        if seen.insert(n.clone()) {
            todo.extend(deps.get(&n).cloned().unwrap_or_default());
        }
    }
    seen
}

#[test]
fn the_core_depends_on_no_cli_network_or_python_crate() {
    let closure = normal_closure();
    assert!(
        closure.contains("nalgebra") && closure.contains("rayon"),
        "{closure:?}"
    );
    let bad: Vec<&str> = FORBIDDEN
        .iter()
        .copied()
        .filter(|f| closure.contains(*f))
        .collect();
    assert!(bad.is_empty(), "quadmanip-core pulls in {bad:?}");
}

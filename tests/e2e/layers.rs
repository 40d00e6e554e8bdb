//! The architecture, checked: every module of `src/` uses only modules of its own layer
//! or the layers below it, and no modules import each other in a circle.
//!
//! A module's references are the `crate::…` and `super::…` paths in its code (comments,
//! doc comments and `#[cfg(test)]` modules left out: unit tests may set up their case
//! with a higher layer's help). Each path is resolved to the longest module it names.
//! Run alone with `cargo test --release --test layers`; it reads the source, it builds
//! nothing.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The layers, bottom up: a module may use its own layer and those before it.
const LAYERS: [(&str, &[&str]); 8] = [
    ("base", &["error", "output", "rng"]),
    ("physics", &["physics"]),
    ("config", &["config"]),
    ("engine", &["engine"]),
    ("run", &["run"]),
    ("log", &["log"]),
    ("analysis", &["analysis"]),
    ("sweep", &["sweep"]),
];

/// The layer of a module path (`physics::collision` → 1).
fn layer(module: &str) -> usize {
    let top = module.split("::").next().unwrap();
    LAYERS
        .iter()
        .position(|(_, tops)| tops.contains(&top))
        .unwrap_or_else(|| panic!("module {module} is in no layer: add it to LAYERS"))
}

/// Every module of the crate, by path (`engine::queue`), and its file.
fn modules(src: &Path) -> BTreeMap<String, PathBuf> {
    let mut out = BTreeMap::new();
    let mut stack = vec![src.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            if p.extension().and_then(|x| x.to_str()) != Some("rs") {
                continue;
            }
            let rel = p.strip_prefix(src).unwrap().with_extension("");
            let mut parts: Vec<String> = rel
                .iter()
                .map(|c| c.to_string_lossy().into_owned())
                .collect();
            if parts.last().map(String::as_str) == Some("mod") {
                parts.pop();
            }
            if parts == ["lib"] {
                continue;
            }
            out.insert(parts.join("::"), p);
        }
    }
    out
}

/// The code of a file without comments and without its `#[cfg(test)]` module.
fn code(text: &str) -> String {
    let text = match text.find("#[cfg(test)]") {
        Some(at) => &text[..at],
        None => text,
    };
    text.lines()
        .map(|l| match l.find("//") {
            Some(at) => &l[..at],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The modules `module` refers to in `text`.
fn references(module: &str, text: &str, all: &BTreeMap<String, PathBuf>) -> BTreeSet<String> {
    let code = code(text);
    let mut found = BTreeSet::new();
    // `use` trees are flattened first: `use crate::physics::{geometry, collision::X}`.
    let mut paths: Vec<String> = Vec::new();
    let bytes: Vec<char> = code.chars().collect();
    let mut k = 0;
    while k < bytes.len() {
        let rest: String = bytes[k..bytes.len().min(k + 7)].iter().collect();
        if rest.starts_with("crate::") || rest.starts_with("super::") {
            let mut end = k;
            let mut depth = 0;
            while end < bytes.len() {
                let c = bytes[end];
                if c == '{' {
                    depth += 1;
                } else if c == '}' {
                    if depth == 0 {
                        break;
                    }
                    depth -= 1;
                } else if depth == 0 && !(c.is_alphanumeric() || c == '_' || c == ':') {
                    break;
                }
                end += 1;
            }
            paths.extend(expand(&bytes[k..end].iter().collect::<String>()));
            k = end;
        } else {
            k += 1;
        }
    }
    for path in paths {
        let absolute = if let Some(rest) = path.strip_prefix("crate::") {
            rest.to_string()
        } else {
            // super:: from `a::b::c` (a file) is `a::b`.
            let mut base: Vec<&str> = module.split("::").collect();
            let mut rest = path.as_str();
            while let Some(r) = rest.strip_prefix("super::") {
                base.pop();
                rest = r;
            }
            if base.is_empty() {
                rest.to_string()
            } else {
                format!("{}::{rest}", base.join("::"))
            }
        };
        // The longest module the path names.
        let segments: Vec<&str> = absolute.split("::").collect();
        for n in (1..=segments.len()).rev() {
            let candidate = segments[..n].join("::");
            if all.contains_key(&candidate) {
                if candidate != module {
                    found.insert(candidate);
                }
                break;
            }
        }
    }
    found
}

/// The paths of a `use` tree: `crate::a::{b, c::{d, e}}` → `crate::a::b`, `crate::a::c::d`, …
fn expand(tree: &str) -> Vec<String> {
    let tree: String = tree.chars().filter(|c| !c.is_whitespace()).collect();
    let Some(open) = tree.find('{') else {
        return vec![tree];
    };
    let prefix = &tree[..open];
    let inner = &tree[open + 1..tree.len() - tree.ends_with('}') as usize];
    let mut parts = Vec::new();
    let (mut depth, mut start) = (0, 0);
    for (i, c) in inner.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(&inner[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&inner[start..]);
    parts
        .into_iter()
        .filter(|p| !p.is_empty())
        .flat_map(|p| expand(&format!("{prefix}{p}")))
        .collect()
}

/// The module graph of `src/`.
fn graph() -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let all = modules(&src);
    all.iter()
        .map(|(m, p)| {
            let text = std::fs::read_to_string(p).unwrap();
            (m.clone(), references(m, &text, &all))
        })
        .collect()
}

/// A circle of modules, if there is one.
fn circle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        New,
        Open,
        Done,
    }
    let mut mark: BTreeMap<&str, Mark> = graph.keys().map(|k| (k.as_str(), Mark::New)).collect();
    fn visit<'a>(
        m: &'a str,
        graph: &'a BTreeMap<String, BTreeSet<String>>,
        mark: &mut BTreeMap<&'a str, Mark>,
        path: &mut Vec<&'a str>,
    ) -> Option<Vec<String>> {
        mark.insert(m, Mark::Open);
        path.push(m);
        for next in &graph[m] {
            match mark[next.as_str()] {
                Mark::Open => {
                    let from = path.iter().position(|p| *p == next).unwrap();
                    let mut c: Vec<String> = path[from..].iter().map(|s| s.to_string()).collect();
                    c.push(next.clone());
                    return Some(c);
                }
                Mark::New => {
                    if let Some(c) = visit(next, graph, mark, path) {
                        return Some(c);
                    }
                }
                Mark::Done => {}
            }
        }
        path.pop();
        mark.insert(m, Mark::Done);
        None
    }
    for m in graph.keys() {
        if mark[m.as_str()] == Mark::New {
            if let Some(c) = visit(m, graph, &mut mark, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

#[test]
fn every_module_uses_only_its_layer_and_the_layers_below() {
    let graph = graph();
    let mut wrong = Vec::new();
    for (m, uses) in &graph {
        for u in uses {
            if layer(u) > layer(m) {
                wrong.push(format!(
                    "{m} ({}) uses {u} ({})",
                    LAYERS[layer(m)].0,
                    LAYERS[layer(u)].0
                ));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "uses of a higher layer:\n{}",
        wrong.join("\n")
    );
}

#[test]
fn no_modules_import_each_other_in_a_circle() {
    let graph = graph();
    if let Some(c) = circle(&graph) {
        panic!("modules import each other in a circle: {}", c.join(" -> "));
    }
}

#[test]
fn the_checker_finds_a_circle_and_resolves_use_trees() {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    g.insert("a".into(), ["b".to_string()].into());
    g.insert("b".into(), ["c".to_string()].into());
    g.insert("c".into(), ["a".to_string()].into());
    assert_eq!(circle(&g).unwrap(), ["a", "b", "c", "a"]);
    g.get_mut("c").unwrap().clear();
    assert_eq!(circle(&g), None);
    assert_eq!(
        expand("crate::x::{y,z::{p,q}}"),
        ["crate::x::y", "crate::x::z::p", "crate::x::z::q"]
    );
}

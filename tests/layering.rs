//! The crate's layer order, kept true: every `crate::` path in `src/` must point
//! down the order declared in `src/lib.rs`, and no two files of one module may
//! import each other in a cycle.
//!
//! What is read: every `src/**/*.rs` except `main.rs`, with comments, string
//! literals and `#[cfg(test)]` items removed (test code may reach any layer, as an
//! integration test can). A path counts wherever it appears in code: `use`
//! declarations (including brace groups) and inline paths alike. `crate::Error`
//! and `crate::Result` belong to `error`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The layers, bottom first. A module may import only modules of lower layers;
/// modules of one layer do not import each other. Keep in step with `src/lib.rs`.
const LAYERS: &[&[&str]] = &[
    &["error"],
    &["geometry", "metrics", "support"],
    &["scene"],
    &["sampling"],
    &["nn"],
    &["visibility"],
    &["accel"],
    &["dataset", "render"],
    &["crosscheck"],
    &["train"],
    &["eval"],
    &["commands"],
    &["cli"],
];

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|layer| layer.contains(&module))
}

/// Remove comments, string and char literals (keeping line structure).
fn strip_comments_and_strings(source: &str) -> String {
    let bytes = source.as_bytes();
    let mut out = String::with_capacity(source.len());
    let mut i = 0;
    while i < bytes.len() {
        let rest = &source[i..];
        if rest.starts_with("//") {
            let end = rest.find('\n').map_or(bytes.len(), |e| i + e);
            i = end;
        } else if rest.starts_with("/*") {
            let end = rest.find("*/").map_or(bytes.len(), |e| i + e + 2);
            out.extend(source[i..end].chars().filter(|&c| c == '\n'));
            i = end;
        } else if let Some(length) = raw_string_length(rest) {
            out.push_str("\"\"");
            i += length;
        } else if bytes[i] == b'"' {
            // A plain string: skip to the unescaped closing quote.
            let mut j = i + 1;
            while j < bytes.len() && bytes[j] != b'"' {
                j += if bytes[j] == b'\\' { 2 } else { 1 };
            }
            out.push_str("\"\"");
            i = j + 1;
        } else if bytes[i] == b'\'' && is_char_literal(rest) {
            let end = rest[1..].find('\'').map_or(bytes.len(), |e| i + e + 2);
            out.push_str("' '");
            i = end;
        } else {
            let c = rest.chars().next().unwrap();
            out.push(c);
            i += c.len_utf8();
        }
    }
    out
}

/// Length of a raw string literal (`r"…"`, `r#"…"#`) starting `text`, if any.
fn raw_string_length(text: &str) -> Option<usize> {
    let after_r = text.strip_prefix('r')?;
    let hashes = after_r.len() - after_r.trim_start_matches('#').len();
    let body = after_r[hashes..].strip_prefix('"')?;
    let closing = format!("\"{}", "#".repeat(hashes));
    let end = body.find(&closing)?;
    Some(1 + hashes + 1 + end + closing.len())
}

/// `'x'` or `'\n'` (a char literal), as opposed to a lifetime `'a`.
fn is_char_literal(text: &str) -> bool {
    let mut chars = text.chars().skip(1);
    matches!(
        (chars.next(), chars.next()),
        (Some('\\'), _) | (Some(_), Some('\''))
    )
}

/// Remove every item annotated `#[cfg(test)]` (up to its matching brace or `;`).
fn strip_test_items(code: &str) -> String {
    let mut out = String::with_capacity(code.len());
    let mut rest = code;
    while let Some(start) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..start]);
        let after = &rest[start..];
        let mut depth = 0usize;
        let mut end = after.len();
        for (offset, c) in after.char_indices() {
            match c {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        end = offset + 1;
                        break;
                    }
                }
                ';' if depth == 0 => {
                    end = offset + 1;
                    break;
                }
                _ => {}
            }
        }
        rest = &after[end..];
    }
    out.push_str(rest);
    out
}

/// Every path named after `crate::`, as its segments (brace groups expanded).
fn crate_paths(code: &str) -> Vec<Vec<String>> {
    let mut paths = Vec::new();
    let mut rest = code;
    while let Some(start) = rest.find("crate::") {
        // Skip identifiers that merely end in "crate" (`my_crate::`).
        let before = rest[..start].chars().next_back();
        rest = &rest[start + "crate::".len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        expand_path(rest, Vec::new(), &mut paths);
    }
    paths
}

/// Read the path at the head of `text` (after a `::`), appending full paths.
fn expand_path(text: &str, prefix: Vec<String>, paths: &mut Vec<Vec<String>>) {
    let text = text.trim_start();
    if let Some(group) = text.strip_prefix('{') {
        for member in split_group(group) {
            expand_path(member, prefix.clone(), paths);
        }
        return;
    }
    let identifier: String = text
        .chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_')
        .collect();
    if identifier.is_empty() {
        if !prefix.is_empty() {
            paths.push(prefix);
        }
        return;
    }
    let mut path = prefix;
    path.push(identifier.clone());
    match text[identifier.len()..].trim_start().strip_prefix("::") {
        Some(next) => expand_path(next, path, paths),
        None => paths.push(path),
    }
}

/// The top-level members of a brace group whose opening `{` was consumed.
fn split_group(group: &str) -> Vec<&str> {
    let mut members = Vec::new();
    let (mut depth, mut start) = (0usize, 0usize);
    for (offset, c) in group.char_indices() {
        match c {
            '{' => depth += 1,
            '}' if depth == 0 => {
                members.push(&group[start..offset]);
                return members;
            }
            '}' => depth -= 1,
            ',' if depth == 0 => {
                members.push(&group[start..offset]);
                start = offset + 1;
            }
            _ => {}
        }
    }
    members
}

/// The module path of a source file (`src/eval/report.rs` → `eval::report`).
fn module_of(source_root: &Path, file: &Path) -> Vec<String> {
    let relative = file.strip_prefix(source_root).unwrap().with_extension("");
    let mut segments: Vec<String> = relative
        .iter()
        .map(|s| s.to_string_lossy().into_owned())
        .collect();
    if segments.last().is_some_and(|s| s == "mod" || s == "lib") {
        segments.pop();
    }
    segments
}

fn rust_files(directory: &Path, files: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(directory).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, files);
        } else if path.extension().is_some_and(|e| e == "rs") {
            files.push(path);
        }
    }
}

/// Files by module path, each with the module paths its code names (resolved to
/// the longest prefix that is a file's module; `super::` resolved too).
fn import_graph(source_root: &Path) -> BTreeMap<Vec<String>, BTreeSet<Vec<String>>> {
    let mut files = Vec::new();
    rust_files(source_root, &mut files);
    files.retain(|f| f.file_name().is_some_and(|n| n != "main.rs"));
    let modules: BTreeSet<Vec<String>> = files.iter().map(|f| module_of(source_root, f)).collect();
    let resolve = |path: &[String]| -> Vec<String> {
        (1..=path.len())
            .rev()
            .map(|n| path[..n].to_vec())
            .find(|prefix| modules.contains(prefix))
            .unwrap_or_else(|| vec![path[0].clone()])
    };
    let codes: Vec<(Vec<String>, String)> = files
        .iter()
        .map(|file| {
            let source = std::fs::read_to_string(file).unwrap();
            let code = strip_test_items(&strip_comments_and_strings(&source));
            (module_of(source_root, file), code)
        })
        .collect();
    let macros = macro_modules(&codes);
    let mut graph = BTreeMap::new();
    for (module, code) in &codes {
        let module = module.clone();
        let mut targets = BTreeSet::new();
        for path in crate_paths(code) {
            let path = match path[0].as_str() {
                "Error" | "Result" => vec!["error".to_string()],
                name if macros.contains_key(name) => macros[name].clone(),
                _ => path,
            };
            targets.insert(resolve(&path));
        }
        for path in super_paths(code, &module) {
            targets.insert(resolve(&path));
        }
        targets.remove(&module);
        graph.insert(module, targets);
    }
    graph
}

/// The module of the file that defines each macro (`macro_rules! name`): a
/// `#[macro_export]` macro is named `crate::name!` wherever it is defined, and
/// naming it imports that module.
fn macro_modules(codes: &[(Vec<String>, String)]) -> BTreeMap<String, Vec<String>> {
    let mut macros = BTreeMap::new();
    for (module, code) in codes {
        let mut rest = code.as_str();
        while let Some(start) = rest.find("macro_rules!") {
            rest = &rest[start + "macro_rules!".len()..];
            let name: String = rest
                .trim_start()
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            macros.insert(name, module.clone());
        }
    }
    macros
}

/// Paths named through `super::` from the file of module `module`, made absolute.
fn super_paths(code: &str, module: &[String]) -> Vec<Vec<String>> {
    // `super` of `a::b` (file `a/b.rs` or `a/b/mod.rs`) is `a`.
    let mut paths = Vec::new();
    let mut rest = code;
    while let Some(start) = rest.find("super::") {
        let before = rest[..start].chars().next_back();
        rest = &rest[start + "super::".len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        let mut parent = module.to_vec();
        parent.pop();
        let mut found = Vec::new();
        expand_path(rest, Vec::new(), &mut found);
        for tail in found {
            let mut path = parent.clone();
            path.extend(tail.into_iter().skip_while(|s| s == "super"));
            if !path.is_empty() {
                paths.push(path);
            }
        }
    }
    paths
}

/// Import arrows that do not point down the layer order, as "from → to" lines.
fn upward_imports(graph: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>) -> Vec<String> {
    let mut bad = Vec::new();
    for (module, targets) in graph {
        let Some(from) = module.first() else { continue };
        for target in targets {
            let to = &target[0];
            if to == from {
                continue;
            }
            match (layer_of(from), layer_of(to)) {
                (Some(a), Some(b)) if b < a => {}
                (None, _) => bad.push(format!("{from}: not in LAYERS")),
                (_, None) => bad.push(format!("{to}: not in LAYERS")),
                _ => bad.push(format!("{} → {}", module.join("::"), target.join("::"))),
            }
        }
    }
    bad
}

/// Cycles among the files of one top-level module (each printed once).
fn file_cycles(graph: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>) -> Vec<String> {
    let mut cycles = BTreeSet::new();
    for start in graph.keys() {
        // Depth-first search for a path back to `start` within its top module.
        let mut stack = vec![(start.clone(), vec![start.clone()])];
        let mut seen = BTreeSet::new();
        while let Some((node, path)) = stack.pop() {
            for next in graph.get(&node).into_iter().flatten() {
                if next.first() != start.first() {
                    continue;
                }
                if next == start {
                    let mut names: Vec<String> = path.iter().map(|m| m.join("::")).collect();
                    let smallest = (0..names.len()).min_by_key(|&i| names[i].clone()).unwrap();
                    names.rotate_left(smallest);
                    cycles.insert(names.join(" → "));
                } else if seen.insert(next.clone()) {
                    let mut longer = path.clone();
                    longer.push(next.clone());
                    stack.push((next.clone(), longer));
                }
            }
        }
    }
    cycles.into_iter().collect()
}

fn source_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

#[test]
fn every_import_points_down_the_layer_order() {
    let bad = upward_imports(&import_graph(&source_root()));
    assert!(
        bad.is_empty(),
        "imports against the layer order:\n{}",
        bad.join("\n")
    );
}

#[test]
fn no_files_of_one_module_import_each_other_in_a_cycle() {
    let cycles = file_cycles(&import_graph(&source_root()));
    assert!(cycles.is_empty(), "file cycles:\n{}", cycles.join("\n"));
}

#[test]
fn every_top_level_module_has_a_layer() {
    let graph = import_graph(&source_root());
    let missing: Vec<String> = graph
        .keys()
        .filter_map(|m| m.first())
        .filter(|m| layer_of(m).is_none())
        .cloned()
        .collect();
    assert!(
        missing.is_empty(),
        "modules missing from LAYERS: {missing:?}"
    );
}

/// The checker itself, on code written to break the rules: it must see through
/// brace groups, `super::`, comments, strings, test modules and exported macros.
#[test]
fn the_checker_finds_upward_imports_and_cycles_it_is_shown() {
    let root = tempfile::tempdir().unwrap();
    let write = |path: &str, text: &str| {
        let file = root.path().join(path);
        std::fs::create_dir_all(file.parent().unwrap()).unwrap();
        std::fs::write(file, text).unwrap();
    };
    write("lib.rs", "pub mod scene;\npub mod nn;\n");
    // Upward, through a brace group (scene is below nn).
    write(
        "scene/mod.rs",
        "use crate::{geometry::Ray, nn::{model::Model}};\n",
    );
    // Only in a comment, a string and a test module: none of these counts.
    write(
        "geometry.rs",
        "// crate::cli::x\nconst S: &str = \"crate::cli::y\";\n#[cfg(test)]\nmod tests { use crate::cli::z; }\n",
    );
    // A file cycle inside nn, one arrow through super::.
    write("nn/mod.rs", "pub mod a;\npub mod b;\n");
    write("nn/a.rs", "use super::b::Thing;\n");
    write("nn/b.rs", "fn f() { crate::nn::a::g(); }\n");
    // Exported macros belong to the module that defines them: geometry's may be
    // named from nn, nn's not from geometry.
    write(
        "geometry/vector.rs",
        "#[macro_export]\nmacro_rules! lanes { () => {} }\nfn f() { crate::widen!(); }\n",
    );
    write(
        "nn/c.rs",
        "#[macro_export]\nmacro_rules! widen { () => {} }\nfn f() { crate::lanes!(); }\n",
    );
    let graph = import_graph(root.path());
    let upward = upward_imports(&graph);
    assert_eq!(
        upward,
        vec![
            "geometry::vector → nn::c".to_string(),
            "scene → nn".to_string()
        ],
        "{upward:?}"
    );
    let cycles = file_cycles(&graph);
    assert_eq!(cycles, vec!["nn::a → nn::b".to_string()], "{cycles:?}");
}

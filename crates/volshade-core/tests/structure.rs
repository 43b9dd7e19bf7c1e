//! Issue 35: no import cycles between the modules of any crate of the
//! workspace. A module is a file or folder directly under a crate's `src/`;
//! an edge A → B is any `crate::B` path in A's non-test code (`use` lines,
//! grouped `use crate::{…}` lines and inline paths alike). The modules of
//! each crate must form a directed acyclic graph, so that lower stages
//! never reach up into higher ones.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The text with `#[cfg(test)] mod x { … }` blocks and `#[cfg(test)] mod x;`
/// declarations removed, and line comments dropped.
fn non_test_code(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(at) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..at]);
        let after = rest[at + "#[cfg(test)]".len()..].trim_start();
        let after = after.strip_prefix("pub ").unwrap_or(after);
        if let Some(module) = after.strip_prefix("mod ") {
            let end = module.find(['{', ';']).expect("a module declaration ends");
            if module.as_bytes()[end] == b';' {
                rest = &module[end + 1..];
                continue;
            }
            let mut depth = 0;
            let mut close = module.len();
            for (i, c) in module[end..].char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' => {
                        depth -= 1;
                        if depth == 0 {
                            close = end + i + 1;
                            break;
                        }
                    }
                    _ => {}
                }
            }
            rest = &module[close..];
        } else {
            rest = &rest[at + "#[cfg(test)]".len()..];
        }
    }
    out.push_str(rest);
    out.lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

fn is_test_file(path: &Path) -> bool {
    let name = path.file_name().unwrap().to_string_lossy();
    name == "tests.rs"
        || name == "test.rs"
        || name == "matrix.rs"
        || path.components().any(|c| c.as_os_str() == "tests")
}

/// Each module's imports of the crate's other modules.
fn edges(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut modules: BTreeMap<String, Vec<PathBuf>> = BTreeMap::new();
    for entry in std::fs::read_dir(src).unwrap() {
        let p = entry.unwrap().path();
        let name = p.file_stem().unwrap().to_string_lossy().into_owned();
        if name == "lib" || name == "main" || name.starts_with("test") {
            continue;
        }
        let mut files = Vec::new();
        if p.is_dir() {
            rust_files(&p, &mut files);
        } else if p.extension().is_some_and(|e| e == "rs") {
            files.push(p.clone());
        } else {
            continue;
        }
        files.retain(|f| !is_test_file(f.strip_prefix(src).unwrap()));
        modules.entry(name).or_default().extend(files);
    }
    let names: BTreeSet<String> = modules.keys().cloned().collect();
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect()
    };
    let mut graph = BTreeMap::new();
    for (module, files) in &modules {
        let mut to = BTreeSet::new();
        for f in files {
            let code = non_test_code(&std::fs::read_to_string(f).unwrap());
            for (i, _) in code.match_indices("crate::") {
                let rest = &code[i + "crate::".len()..];
                let mut targets = vec![ident(rest)];
                if let Some(group) = rest.strip_prefix('{') {
                    // `use crate::{a::X, b};`: every first segment.
                    let group = &group[..group.find("};").unwrap_or(group.len())];
                    let mut depth = 0;
                    let mut start = true;
                    for (k, c) in group.char_indices() {
                        match c {
                            '{' => depth += 1,
                            '}' => depth -= 1,
                            ',' if depth == 0 => start = true,
                            c if start && !c.is_whitespace() => {
                                targets.push(ident(&group[k..]));
                                start = false;
                            }
                            _ => {}
                        }
                    }
                }
                to.extend(
                    targets
                        .into_iter()
                        .filter(|t| names.contains(t) && t != module),
                );
            }
        }
        graph.insert(module.clone(), to);
    }
    graph
}

/// A cycle through the graph, if there is one (depth-first search).
fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        New,
        Open,
        Done,
    }
    fn visit(
        v: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        marks: &mut BTreeMap<String, Mark>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        marks.insert(v.to_string(), Mark::Open);
        path.push(v.to_string());
        for w in graph.get(v).into_iter().flatten() {
            match marks.get(w).copied().unwrap_or(Mark::New) {
                Mark::Open => {
                    let at = path.iter().position(|p| p == w).unwrap();
                    let mut cycle = path[at..].to_vec();
                    cycle.push(w.clone());
                    return Some(cycle);
                }
                Mark::New => {
                    if let Some(c) = visit(w, graph, marks, path) {
                        return Some(c);
                    }
                }
                Mark::Done => {}
            }
        }
        path.pop();
        marks.insert(v.to_string(), Mark::Done);
        None
    }
    let mut marks = BTreeMap::new();
    for v in graph.keys() {
        if marks.get(v).copied().unwrap_or(Mark::New) == Mark::New {
            if let Some(c) = visit(v, graph, &mut marks, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

#[test]
fn issue35_no_crate_has_an_import_cycle_between_its_modules() {
    let crates = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut checked = 0;
    let mut cycles = Vec::new();
    for entry in std::fs::read_dir(&crates).unwrap() {
        let src = entry.unwrap().path().join("src");
        if !src.is_dir() {
            continue;
        }
        // A crate of one file (the Python binding) has no graph to check.
        let graph = edges(&src);
        checked += 1;
        if let Some(cycle) = find_cycle(&graph) {
            cycles.push(format!("{}: {}", src.display(), cycle.join(" → ")));
        }
    }
    assert!(checked >= 7, "every crate of the workspace: {checked}");
    assert!(cycles.is_empty(), "import cycles: {cycles:#?}");
}

#[test]
fn the_cycle_check_finds_a_planted_cycle() {
    let dir = std::env::temp_dir().join(format!("volshade-cycles-{}", std::process::id()));
    let src = dir.join("src");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(src.join("c")).unwrap();
    std::fs::write(src.join("lib.rs"), "pub mod a; pub mod b; pub mod c;").unwrap();
    std::fs::write(src.join("a.rs"), "use crate::{b::X, d};\n").unwrap();
    std::fs::write(
        src.join("b.rs"),
        "pub struct X;\n#[cfg(test)]\nmod tests { use crate::a; }\n",
    )
    .unwrap();
    std::fs::write(
        src.join("c/mod.rs"),
        "fn f() { crate::a::g() } // crate::b\n",
    )
    .unwrap();
    let graph = edges(&src);
    assert_eq!(graph["a"], BTreeSet::from(["b".to_string()]));
    assert!(
        graph["b"].is_empty(),
        "a test module's imports do not count"
    );
    assert_eq!(graph["c"], BTreeSet::from(["a".to_string()]));
    assert_eq!(find_cycle(&graph), None);
    // b → c closes a → b → c → a.
    std::fs::write(src.join("b.rs"), "pub struct X;\nuse crate::c;\n").unwrap();
    let cycle = find_cycle(&edges(&src)).expect("a cycle");
    assert_eq!(cycle.first(), cycle.last());
    assert_eq!(cycle.len(), 4, "{cycle:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

//! Every test file is compiled. Each crate's integration tests are one binary
//! (`tests/it/main.rs`, and `tests/system.rs` here), and cargo builds only the files that
//! binary declares as modules: a file dropped beside them without a `mod` line would never
//! run, silently. This test finds such files.

use std::fs;
use std::path::{Path, PathBuf};

use handarm_system_tests::root as workspace_root;

/// The `.rs` files and module folders in `dir` that `root_file` does not declare as
/// `mod NAME;`. `skip` names files that are not modules of it (the root file itself, a
/// crate's lib).
fn undeclared(dir: &Path, root_file: &Path, skip: &[&str]) -> Vec<PathBuf> {
    let root =
        fs::read_to_string(root_file).unwrap_or_else(|e| panic!("{}: {e}", root_file.display()));
    let declared = |name: &str| {
        root.lines().any(|l| {
            let l = l.trim();
            l == format!("mod {name};") || l == format!("pub mod {name};")
        })
    };
    let mut missing = Vec::new();
    for entry in fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.expect("directory entry").path();
        let module = if path.is_dir() {
            path.join("mod.rs").is_file().then(|| file_name(&path))
        } else if path.extension().is_some_and(|x| x == "rs") {
            Some(file_name(&path).trim_end_matches(".rs").to_owned())
        } else {
            None
        };
        if let Some(m) = module
            && !skip.contains(&m.as_str())
            && !declared(&m)
        {
            missing.push(path);
        }
    }
    missing.sort();
    missing
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .expect("a named entry")
        .to_string_lossy()
        .into_owned()
}

/// Every `tests/it/` folder of the workspace, target folders and `.git` left out.
fn it_dirs(dir: &Path, found: &mut Vec<PathBuf>) {
    for entry in fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.expect("directory entry").path();
        if !path.is_dir() {
            continue;
        }
        let name = file_name(&path);
        if name == "target" || name.starts_with('.') {
            continue;
        }
        if name == "it" && dir.file_name().is_some_and(|n| n == "tests") {
            found.push(path);
        } else {
            it_dirs(&path, found);
        }
    }
}

#[test]
fn every_test_file_is_declared_in_its_test_binary() {
    let root = workspace_root();
    let mut dirs = Vec::new();
    it_dirs(&root, &mut dirs);
    assert!(
        dirs.len() >= 8,
        "found only {} tests/it folders under {}",
        dirs.len(),
        root.display()
    );
    let mut missing = Vec::new();
    for d in &dirs {
        missing.extend(undeclared(d, &d.join("main.rs"), &["main"]));
    }
    let system = root.join("tests");
    missing.extend(undeclared(
        &system,
        &system.join("system.rs"),
        &["lib", "system"],
    ));
    assert!(
        missing.is_empty(),
        "test files that no test binary declares (add a `mod` line): {missing:?}"
    );
}

#[test]
fn an_undeclared_test_file_is_found() {
    let dir = std::env::temp_dir().join(format!("handarm-layout-{}", std::process::id()));
    fs::create_dir_all(dir.join("common")).unwrap();
    fs::write(dir.join("main.rs"), "mod common;\nmod declared;\n").unwrap();
    fs::write(dir.join("common/mod.rs"), "").unwrap();
    fs::write(dir.join("declared.rs"), "").unwrap();
    fs::write(dir.join("forgotten.rs"), "").unwrap();
    fs::write(dir.join("notes.toml"), "").unwrap();
    let missing = undeclared(&dir, &dir.join("main.rs"), &["main"]);
    fs::remove_dir_all(&dir).unwrap();
    assert_eq!(missing, vec![dir.join("forgotten.rs")]);
}

//! The module graph stays layered: the physics knows nothing of how it is
//! stepped, the schedule nothing of how it is run, a figure's shared parts
//! sit below the figures, and nothing under the CLI reads the environment or
//! prints (what an embedding program, the Python package, relies on). Read
//! from the sources: code lines only (comments, and the unit tests after
//! `#[cfg(test)]`, left out).

use std::path::{Path, PathBuf};

fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = vec![];
    for e in std::fs::read_dir(dir).expect("src dir") {
        let p = e.expect("entry").path();
        if p.is_dir() {
            out.extend(rust_files(&p));
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
    out.sort();
    out
}

/// (file, line number, code) of every code line under `dir` (a file or a
/// folder of src/).
fn code(dir: &str) -> Vec<(String, usize, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src").join(dir);
    let files = if root.is_dir() {
        rust_files(&root)
    } else {
        vec![root.with_extension("rs")]
    };
    let mut out = vec![];
    for f in files {
        let text = std::fs::read_to_string(&f).expect("source");
        for (i, line) in text.lines().enumerate() {
            let t = line.trim_start();
            if t.starts_with("#[cfg(test)]") {
                break;
            }
            if t.starts_with("//") {
                continue;
            }
            let name = f.strip_prefix(env!("CARGO_MANIFEST_DIR")).unwrap_or(&f);
            out.push((name.display().to_string(), i + 1, line.to_string()));
        }
    }
    out
}

fn offending(dir: &str, forbidden: &[&str]) -> Vec<String> {
    code(dir)
        .into_iter()
        .filter(|(_, _, l)| forbidden.iter().any(|f| l.contains(f)))
        .map(|(f, n, l)| format!("{f}:{n}: {}", l.trim()))
        .collect()
}

#[test]
fn the_layers_do_not_reach_up() {
    let mut bad = vec![];
    let above_model = [
        "crate::stepping",
        "crate::engine",
        "crate::gpu",
        "crate::schedule",
        "crate::report",
        "crate::solver",
        "crate::observe",
        "crate::cli",
    ];
    bad.extend(offending("model", &above_model));
    // the physics reads Params; Params needs nothing of the physics
    bad.extend(offending("model/params", &["super::physics", "physics::"]));
    bad.extend(offending(
        "schedule",
        &["crate::engine", "crate::gpu", "crate::report", "crate::cli"],
    ));
    bad.extend(offending(
        "report/chart",
        &["super::plots", "super::dynamics_plots"],
    ));
    bad.extend(offending("report/dynamics_plots", &["super::plots"]));
    assert!(
        bad.is_empty(),
        "imports against the layering:\n{}",
        bad.join("\n")
    );
}

#[test]
fn nothing_below_the_cli_reads_the_environment_or_prints() {
    let mut bad = vec![];
    for dir in [
        "model", "stepping", "observe", "solver", "schedule", "engine", "gpu", "job", "orbit",
    ] {
        bad.extend(offending(
            dir,
            &[
                "std::env::var",
                "env::var(",
                "println!",
                "print!(",
                "eprint",
            ],
        ));
    }
    // the one exception: quiet_loader, which the program calls at start-up
    bad.retain(|l| !(l.contains("gpu/context.rs") && l.contains("XDG_RUNTIME_DIR")));
    assert!(
        bad.is_empty(),
        "the library reads the environment or prints:\n{}",
        bad.join("\n")
    );
}

//! The README's config reference is the parser's key list: every key the
//! parser takes (`config::PARAMS`, `config::KEYS`) has a row, every row
//! names a key it takes, and a physical scalar's default in the table is
//! the value `Physical::default()` holds. The axis rows (`[grid]`,
//! `[sweep] speed_rpm`, marked "(required)") describe axes, not keys, and
//! are left out.

use gearlube_gpu::config::{KEYS, PARAMS, param_spec, parse_str};
use gearlube_gpu::model::Physical;
use std::collections::BTreeSet;

/// (table, key, default cell) of every key row of the README's table, a
/// row naming several keys giving one entry each (with its part of the
/// default cell when that cell lists one value per key).
fn readme_keys() -> Vec<(String, String, String)> {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md"))
        .expect("README.md");
    let table = text
        .split("## Config reference")
        .nth(1)
        .expect("a Config reference section")
        .split("\n## ")
        .next()
        .expect("its body");
    let mut out = vec![];
    for line in table.lines().filter(|l| l.starts_with("| `")) {
        let cells: Vec<&str> = line.split(" | ").collect();
        let (first, default) = (cells[0].trim_start_matches("| "), cells[1]);
        if first.contains("(required)") {
            continue;
        }
        let names: Vec<&str> = first.split('`').skip(1).step_by(2).collect();
        let defaults: Vec<&str> = default.split(", ").collect();
        let mut tb = String::new();
        for (i, n) in names.iter().enumerate() {
            let key = match n.strip_prefix('[').and_then(|r| r.split_once("] ")) {
                Some((t, k)) => {
                    tb = t.to_string();
                    k
                }
                None => n,
            };
            let d = if defaults.len() == names.len() {
                defaults[i]
            } else {
                default
            };
            out.push((tb.clone(), key.to_string(), d.to_string()));
        }
    }
    out
}

#[test]
fn the_readme_lists_every_key_the_parser_takes() {
    let readme: BTreeSet<(String, String)> =
        readme_keys().into_iter().map(|(t, k, _)| (t, k)).collect();
    let parser: BTreeSet<(String, String)> = PARAMS
        .iter()
        .map(|p| (p.table.to_string(), p.key.to_string()))
        .chain(
            KEYS.iter()
                // the top-level tables are headings, not rows
                .filter(|(t, k)| !(t.is_empty() && *k != "model"))
                .map(|(t, k)| (t.to_string(), k.to_string())),
        )
        .collect();
    let missing: Vec<_> = parser.difference(&readme).collect();
    let unknown: Vec<_> = readme.difference(&parser).collect();
    assert!(
        missing.is_empty() && unknown.is_empty(),
        "keys without a README row: {missing:?}\nREADME rows the parser does not take: {unknown:?}"
    );
    // and every listed key parses (with a value of its kind it may reject,
    // but never as unknown)
    for (t, k) in &parser {
        let text = if t.is_empty() {
            format!("{k} = 0\n")
        } else {
            format!("[{t}]\n{k} = 0\n")
        };
        if let Err(e) = parse_str(&text, "t.toml") {
            assert!(!e.message.contains("unknown key"), "[{t}] {k}: {e}");
        }
    }
}

#[test]
fn the_readme_gives_the_physical_defaults() {
    let d = Physical::default();
    let mut checked = 0;
    for (t, k, default) in readme_keys() {
        let Some(spec) = param_spec(&k).filter(|s| s.table == t) else {
            continue;
        };
        let want = *(spec.field)(&mut d.clone());
        let got: f64 = default
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("[{t}] {k}: default {default:?} is not a number"));
        assert!(
            (got - want).abs() <= 1e-12 * want.abs(),
            "[{t}] {k}: the README says {got}, the parser's default is {want}"
        );
        checked += 1;
    }
    assert_eq!(
        checked,
        PARAMS.len(),
        "every physical scalar has its default in the README"
    );
}

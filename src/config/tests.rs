use super::*;
use std::collections::BTreeMap;

#[test]
fn edit_distance_counts_edits() {
    assert_eq!(edit_distance("viscosity", "viscosity"), 0);
    assert_eq!(edit_distance("viscosty", "viscosity"), 1);
    assert_eq!(edit_distance("Backlash", "backlash"), 0);
    assert_eq!(edit_distance("", "abc"), 3);
    assert_eq!(edit_distance("kitten", "sitting"), 3);
}

#[test]
fn a_suggestion_is_near_or_nothing() {
    let allowed = ["dt", "discard", "average", "substeps", "stepping"];
    assert_eq!(did_you_mean("substep", &allowed), Some("substeps"));
    assert_eq!(did_you_mean("averge", &allowed), Some("average"));
    assert_eq!(did_you_mean("dT", &allowed), Some("dt"));
    assert_eq!(did_you_mean("disc", &allowed), Some("discard"));
    // far from everything, or a part of two: no guess
    assert_eq!(did_you_mean("torque", &allowed), None);
    assert_eq!(did_you_mean("step", &allowed), None);
}

/// Each kind of misspelling through the parser: the key or value it
/// meant, in the message that is otherwise the one without a guess.
#[test]
fn config_errors_say_what_was_meant() {
    let cases = [
        (
            "[lubricant]\nviscosty = 0.1\n",
            "[lubricant] viscosty",
            Some("did you mean viscosity?"),
        ),
        (
            "[simulaton]\ndt = 1e-5\n",
            "simulaton",
            Some("did you mean simulation?"),
        ),
        (
            "[simulation]\nstepping = \"meshlocked\"\n",
            "[simulation] stepping",
            Some("(did you mean \"mesh-locked\"?)"),
        ),
        (
            "[grid]\nspeed_rmp = [1000.0]\n",
            "[grid] speed_rmp",
            Some("did you mean speed_rpm?"),
        ),
        (
            "[grid]\nspeed_rpm = { from = 1000.0, too = 2000.0, count = 3 }\n",
            "[grid] speed_rpm.too",
            Some("did you mean to?"),
        ),
        ("[gear]\nzzzz = 1.0\n", "[gear] zzzz", None),
    ];
    for (text, key, hint) in cases {
        let e = parse_str(text, "t.toml").expect_err(text);
        let shown = e.to_string();
        assert!(shown.contains(key), "{shown}");
        match hint {
            Some(h) => assert!(shown.contains(h), "{shown}"),
            None => assert!(!shown.contains("did you mean"), "{shown}"),
        }
    }
    // without a guess the message is what it was
    let e = parse_str("[gear]\nzzzz = 1.0\n", "t.toml").unwrap_err();
    assert!(
        e.message.starts_with("unknown key; allowed here: "),
        "{}",
        e.message
    );
}

/// Each field of a config's pretty Debug by its path (`sim.diag.orbits`):
/// the text of its value, less the fields within it. Not the file as parsed.
fn fields(cfg: &Config) -> BTreeMap<String, String> {
    let text = format!("{cfg:#?}");
    let (mut out, mut path) = (BTreeMap::<String, String>::new(), vec![]);
    for line in text.lines().take_while(|l| !l.starts_with("    raw: ")) {
        let t = line.trim_start();
        let indent = line.len() - t.len();
        let closes = t.starts_with(['}', ')', ']']);
        while path
            .last()
            .is_some_and(|&(i, _)| i > indent || i == indent && !closes)
        {
            path.pop();
        }
        let name = t.split_once(": ").map(|(n, _)| n);
        if let Some(n) = name.filter(|n| n.chars().all(|c| c == '_' || c.is_alphanumeric())) {
            path.push((indent, n));
        }
        let p: Vec<&str> = path.iter().map(|p| p.1).collect();
        *out.entry(p.join(".")).or_default() += t;
    }
    out
}

/// Every key of the schema (every_key.toml's, and the physical scalars),
/// set on its own to a value that is not its default, changes its own
/// field of the config and no other: a key parsed into the wrong field
/// fails here. An axis makes an axis of its name, and changes nothing
/// outside its table.
#[test]
fn every_key_sets_its_own_field() {
    let doc: Table = include_str!("every_key.toml").parse().expect("TOML");
    let mut cases: Vec<(&str, &str, String)> = vec![];
    for (t, v) in &doc {
        match v.as_table() {
            Some(keys) => cases.extend(
                keys.iter()
                    .map(|(k, v)| (t.as_str(), k.as_str(), v.to_string())),
            ),
            None => cases.push(("", t.as_str(), v.to_string())),
        }
    }
    for s in PARAMS {
        let d = *(s.field)(&mut Physical::default());
        let x = match s.check {
            Check::PositiveInteger => d + 1.0,
            _ if d == 0.0 => 0.0625,
            _ => d * 1.0625,
        };
        cases.push((s.table, s.key, format!("{x:?}")));
    }
    for (t, k) in KEYS.iter().filter(|(t, k)| !t.is_empty() || *k == "model") {
        assert!(
            cases.iter().any(|c| (c.0, c.1) == (t, k)),
            "[{t}] {k}: no case"
        );
    }
    let speeds = |t| match t {
        "grid" => "speed_rpm = [1000.0]\n",
        "sweep" => "speed_rpm = { from = 1000, to = 2000, ratio = 1.5 }\n",
        "branches" => "speed_rpm = { from = 1000, to = 2000 }\n",
        _ => "",
    };
    let parse = |text: &str| parse_str(text, "t.toml").unwrap_or_else(|e| panic!("{text}: {e}"));
    for (t, k, v) in cases {
        let head = if t.is_empty() {
            String::new()
        } else {
            format!("[{t}]\n")
        };
        let base = fields(&parse(&format!("{head}{}", speeds(t))));
        let speed = if k == "speed_rpm" { "" } else { speeds(t) };
        let cfg = parse(&format!("{head}{speed}{k} = {v}\n"));
        let new = fields(&cfg);
        let changed: Vec<&String> = new.keys().filter(|p| base.get(*p) != new.get(*p)).collect();
        let axes = match t {
            "grid" => cfg.grid.as_ref(),
            "sweep" => cfg.sweep.as_ref().map(|s| &s.axes),
            "branches" => cfg.branches.as_ref().map(|b| &b.axes),
            _ => None,
        };
        if PARAMS.iter().any(|s| s.key == k && s.table == t) || KEYS.contains(&(t, k)) {
            let field = match k {
                "contact_profile" => "profile",
                "metrics" => "window_metrics",
                k => k,
            };
            let own = changed.len() == 1 && changed[0].rsplit('.').next() == Some(field);
            assert!(
                own,
                "[{t}] {k} = {v} changes {changed:?}, not its {field} alone"
            );
        } else if !(t == "sweep" || t == "branches") || k != "speed_rpm" {
            let first = doc[t][k].as_array().expect("a list")[0].to_string();
            let axis = axes.and_then(|a| a.iter().find(|x| x.key.name() == k));
            let axis = format!("{:?}", axis.map(|x| &x.values));
            assert!(
                axis.contains(first.trim_matches('"')),
                "[{t}] {k} = {v}: {axis}"
            );
            let inside = changed.iter().all(|p| p.starts_with(t));
            assert!(inside, "[{t}] {k} = {v} changes {changed:?}");
        }
    }
}

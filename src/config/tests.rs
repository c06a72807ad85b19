use super::*;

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

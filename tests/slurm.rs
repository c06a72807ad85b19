//! The Slurm job-array files users submit (examples/slurm/) on a one-node
//! Slurm cluster brought up by scripts/slurm-local.sh: a 3-task array (one
//! task on the software GPU adapter) and its merge, a task requeued while
//! running (SIGTERM) and one killed (SIGKILL) and requeued, every merged
//! output byte-identical to one run; the cluster's daemons gone at the end.
//! The orchestration is shell (tests/slurm/cluster.sh), as a user's is.
//!
//! Needs root (munged, slurmctld, slurmd, apt-get for the packages). Under
//! CI, or with GEARLUBE_REQUIRE_SLURM=1, not being root fails the test.

use std::process::Command;

#[test]
fn job_array_merge_and_preemption_on_a_local_slurm_cluster() {
    let root = is_root();
    let required = std::env::var("CI").as_deref() == Ok("true")
        || std::env::var("GEARLUBE_REQUIRE_SLURM").as_deref() == Ok("1");
    if !root {
        assert!(
            !required,
            "the Slurm test needs root (it starts munged, slurmctld and slurmd)"
        );
        eprintln!("SKIPPED: the Slurm test needs root; run ./scripts/test.sh as root");
        return;
    }
    let dir = env!("CARGO_MANIFEST_DIR");
    let o = Command::new("bash")
        .arg(format!("{dir}/tests/slurm/cluster.sh"))
        .env("GEARLUBE", env!("CARGO_BIN_EXE_gearlube-gpu"))
        .output()
        .expect("bash runs");
    let out = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    eprintln!("{out}");
    assert!(
        o.status.success(),
        "tests/slurm/cluster.sh failed:\n{out}\n{err}"
    );
    for step in [
        "merged array output byte-identical",
        "merged output byte-identical",
        "down stopped its three daemons",
    ] {
        assert!(out.contains(step), "no {step:?} in:\n{out}");
    }
}

/// Root, by `id -u` (no libc dependency for one call).
fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

/// The README's cluster section shows the files the test above submits,
/// byte for byte, so what a user copies is what was tested.
#[test]
fn the_readme_shows_the_submitted_files() {
    let dir = env!("CARGO_MANIFEST_DIR");
    let readme = std::fs::read_to_string(format!("{dir}/README.md")).unwrap();
    for f in ["grid-array.sbatch", "merge.sbatch"] {
        let text = std::fs::read_to_string(format!("{dir}/examples/slurm/{f}")).unwrap();
        assert!(
            readme.contains(&format!("```bash\n{text}```\n")),
            "README.md does not show examples/slurm/{f} as it is"
        );
    }
}

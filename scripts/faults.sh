#!/usr/bin/env bash
# faults.sh: fault-injection check of the test suite.
#
# For each seeded fault in tests/faults/*.patch (see tests/FAULTS.md): check
# that the tracked tree is clean, `git apply` the patch, run the whole suite
# (`cargo test --release --no-fail-fast`), collect the tests that failed,
# `git apply -R` the patch, and print one line per fault:
#
#     NN-name  CAUGHT  binary::test binary::test ...
#     NN-name  MISSED
#
# A clean-tree run comes first: every test must pass there, or the fault runs
# would mean nothing (skip it with FAULTS_SKIP_BASELINE=1).
#
# Exits 0 when every fault is caught, 1 when any is missed, 2 on an error
# (dirty tree, a patch that does not apply, a build that fails, a failing
# baseline). A fault is never left applied: the patch is reverted on every
# path out, Ctrl-C and kill included (trap).
#
# Takes ~45 minutes on a 2-core dev machine with lavapipe (measured 42 min for
# the baseline and 16 faults, each an incremental release build plus the
# suite, 120-200 s a fault; tests/FAULTS.md).
#
# Usage: scripts/faults.sh [tests/faults/NN-name.patch ...]   (default: all)
# Environment: CARGO_TARGET_DIR is respected; FAULTS_LOG_DIR keeps the cargo
# output of every run (default: a fresh temporary directory, printed).

set -u

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root" || exit 2

if [ "$#" -gt 0 ]; then
    patches=("$@")
else
    patches=(tests/faults/*.patch)
fi
[ -e "${patches[0]}" ] || { echo "faults.sh: no patches in tests/faults" >&2; exit 2; }

logdir=${FAULTS_LOG_DIR:-$(mktemp -d "${TMPDIR:-/tmp}/faults-logs.XXXXXX")}
mkdir -p "$logdir" || exit 2
# wgpu/Mesa want a runtime dir; an empty one is enough
if [ -z "${XDG_RUNTIME_DIR:-}" ]; then
    XDG_RUNTIME_DIR=$(mktemp -d)
    export XDG_RUNTIME_DIR
fi

# cargo runs as a background job in its own process group (set -m), and the
# script waits for it: a signal then reaches the traps at once (bash defers
# traps until a foreground command ends), which stop the whole group (cargo
# and the test binaries) and revert the patch
set -m
current=""   # the patch that may be applied right now
child=""     # the running cargo, if any
revert() {
    if [ -n "$child" ]; then
        kill -TERM -- "-$child" 2>/dev/null || kill -TERM "$child" 2>/dev/null
        wait "$child" 2>/dev/null
        child=""
    fi
    if [ -n "$current" ] && git apply -R --check "$current" 2>/dev/null; then
        git apply -R "$current" && echo "faults.sh: reverted $current" >&2
    fi
    current=""
}
trap 'revert' EXIT
trap 'revert; exit 130' INT
trap 'revert; exit 143' TERM HUP

tree_clean() {
    [ -z "$(git status --porcelain --untracked-files=no)" ]
}

# Failed tests of a cargo test log, as binary::test, one per line. The binary
# is named by the `Running` line above: tests/cli.rs -> cli, unittests
# src/lib.rs -> lib. A binary that failed without a FAILED line (a crash, an
# abort) is listed as binary::<crashed>.
failed_tests() {
    awk '
        /^ *Running / {
            src = ($2 == "unittests") ? $3 : $2
            n = split(src, parts, "/"); bin = parts[n]; sub(/\.rs$/, "", bin)
            next
        }
        /^test .* \.\.\. FAILED$/ {
            name = $0; sub(/^test /, "", name); sub(/ \.\.\. FAILED$/, "", name)
            print bin "::" name; seen[bin] = 1
            next
        }
        # cargo names the failed targets at the end: "error: test failed, to
        # rerun pass `--test cli`", or "error: 2 targets failed:" then one
        # "    `--test cli`" line each
        /^error: test failed, to rerun pass `--/ || /^    `--(test [^`]+|lib)`$/ {
            b = $0; sub(/^[^`]*`--/, "", b); sub(/`.*/, "", b); sub(/^test /, "", b)
            if (!(b in seen) && !(b in crashed)) { print b "::<crashed>"; crashed[b] = 1 }
        }
    ' "$1"
}

run_suite() { # log file; returns cargo's status
    cargo test --release --no-fail-fast >"$1" 2>&1 &
    child=$!
    wait "$child"
    local rc=$?
    child=""
    return "$rc"
}

built() { # did every test binary build (not a compile error)?
    ! grep -qE '^error(\[E[0-9]+\])?: (could not compile|aborting)' "$1"
}

t0=$(date +%s)
echo "faults.sh: logs in $logdir"

if [ "${FAULTS_SKIP_BASELINE:-0}" != 1 ]; then
    tree_clean || { echo "faults.sh: the tree has uncommitted changes; commit or stash them first" >&2; exit 2; }
    run_suite "$logdir/00-clean.log"
    rc=$?
    base=$(failed_tests "$logdir/00-clean.log")
    if [ "$rc" -ne 0 ] || [ -n "$base" ] || ! built "$logdir/00-clean.log"; then
        echo "faults.sh: the clean tree does not pass (status $rc): ${base:-see $logdir/00-clean.log}" >&2
        exit 2
    fi
    echo "baseline: all $(grep -cE '^test .* \.\.\. ok$' "$logdir/00-clean.log") tests pass ($(( $(date +%s) - t0 )) s)"
fi

missed=0
errors=0
summary=()
for p in "${patches[@]}"; do
    name=$(basename "$p" .patch)
    if ! tree_clean; then
        echo "faults.sh: the tree is not clean before $name; stopping" >&2
        exit 2
    fi
    if ! git apply --check "$p"; then
        line=$(printf '%-28s ERROR   (patch does not apply)' "$name")
        echo "$line"; summary+=("$line"); errors=1
        continue
    fi
    current=$p
    git apply "$p" || { current=""; errors=1; continue; }
    t1=$(date +%s)
    log="$logdir/$name.log"
    run_suite "$log"
    rc=$?
    revert
    fails=$(failed_tests "$log" | LC_ALL=C sort | tr '\n' ' ')
    secs=$(( $(date +%s) - t1 ))
    if ! built "$log"; then
        line=$(printf '%-28s ERROR   (does not compile, see %s)' "$name" "$log")
        errors=1
    elif [ -n "$fails" ]; then
        line=$(printf '%-28s CAUGHT  %s' "$name" "$fails")
    elif [ "$rc" -ne 0 ]; then
        line=$(printf '%-28s ERROR   (cargo status %s, no failed test found, see %s)' "$name" "$rc" "$log")
        errors=1
    else
        line=$(printf '%-28s MISSED' "$name")
        missed=1
    fi
    echo "$line  [${secs}s]"
    summary+=("$line")
done

echo
echo "=== faults: $(( $(date +%s) - t0 )) s in all ==="
printf '%s\n' "${summary[@]}"
tree_clean || { echo "faults.sh: the tree is not clean at the end!" >&2; exit 2; }
[ "$errors" -eq 0 ] || exit 2
[ "$missed" -eq 0 ] || exit 1
exit 0

#!/usr/bin/env bash
# same-outputs.sh: does this tree write what COMMIT wrote?
#
# Builds COMMIT's binary (in a detached worktree, its own target directory
# under target/same-outputs, kept between runs) and this tree's, runs both
# on the small configs of tests/data/stepped under both contact-event
# schemes (grid on the CPU and the GPU with --poincare, sweep on both,
# trace, GPU f64 grids, a census with --all-starts on the GPU and without
# on the CPU, basins) and compares every output file byte for byte. The
# manifests are compared too, less what differs from run to run by nature
# (times, rates, the argv and output paths, the version string, the
# census's classification time).
#
# Prints one line per output, "same" or "DIFFERS", and exits 0 when all are
# the same, 1 when any differs, 2 on an error (a build or a run failing).
# The GPU runs need an adapter (lavapipe will do: scripts/test.sh installs
# it). A refactor that must leave behaviour unchanged names the commit it
# started from:
#
#     scripts/same-outputs.sh 1bfd4da
#
# Environment: SAME_OUTPUTS_KEEP=DIR keeps both output directories in DIR.

set -u
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root" || exit 2
[ "$#" -eq 1 ] || { echo "usage: scripts/same-outputs.sh COMMIT" >&2; exit 2; }
base=$(git rev-parse --verify "$1^{commit}" 2>/dev/null) || { echo "same-outputs.sh: no commit $1" >&2; exit 2; }

work=$(mktemp -d "${TMPDIR:-/tmp}/same-outputs.XXXXXX")
wt="$work/tree"
cleanup() {
    git worktree remove --force "$wt" >/dev/null 2>&1
    if [ -n "${SAME_OUTPUTS_KEEP:-}" ]; then
        mkdir -p "$SAME_OUTPUTS_KEEP" && cp -r "$work/before" "$work/after" "$SAME_OUTPUTS_KEEP"/
    fi
    rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

echo "same-outputs.sh: building ${base:0:12} and this tree" >&2
git worktree add --detach "$wt" "$base" >/dev/null 2>&1 || { echo "same-outputs.sh: worktree failed" >&2; exit 2; }
CARGO_TARGET_DIR="$root/target/same-outputs" cargo build --release --quiet --bin gearlube-gpu \
    --manifest-path "$wt/Cargo.toml" || exit 2
cargo build --release --quiet --bin gearlube-gpu || exit 2
before_bin="$root/target/same-outputs/release/gearlube-gpu"
after_bin="$root/target/release/gearlube-gpu"

# run BIN DIR: every command on every config, into DIR
run() {
    local bin=$1 out=$2 ev cfg
    mkdir -p "$out"
    for ev in stepped located; do
        for f in sl_f32 ml_f32 sl_f64 ml_f64 ml_census ml_basins; do
            cfg="$out/${f}_$ev.toml"
            sed "s/^\[simulation\]$/[simulation]\ncontact_events = \"$ev\"/" \
                "$root/tests/data/stepped/$f.toml" > "$cfg"
        done
        for f in sl_f32 ml_f32; do
            cfg="$out/${f}_$ev.toml"
            for b in cpu gpu; do
                "$bin" grid "$cfg" --backend "$b" -o "$out/${f}_${ev}_grid_$b.csv" --poincare --force || return 1
                "$bin" sweep "$cfg" --backend "$b" -o "$out/${f}_${ev}_sweep_$b.csv" --force || return 1
            done
            "$bin" trace "$cfg" --speed 4507 --cycles 3 -o "$out/${f}_${ev}_trace.csv" --force || return 1
        done
        for f in sl_f64 ml_f64; do
            "$bin" grid "$out/${f}_$ev.toml" --backend gpu -o "$out/${f}_${ev}_grid_gpu.csv" --poincare --force || return 1
        done
        "$bin" grid "$out/ml_census_$ev.toml" --backend gpu -o "$out/census_${ev}_gpu.csv" --all-starts --force || return 1
        "$bin" grid "$out/ml_census_$ev.toml" --backend cpu -o "$out/census_${ev}_cpu.csv" --force || return 1
        "$bin" basins "$out/ml_basins_$ev.toml" --speed 3146 --resolution 4 --backend gpu \
            -o "$out/basins_${ev}_gpu.csv" --force || return 1
    done
}
echo "same-outputs.sh: running ${base:0:12}" >&2
run "$before_bin" "$work/before" 2> "$work/before.log" || { cat "$work/before.log" >&2; exit 2; }
echo "same-outputs.sh: running this tree" >&2
run "$after_bin" "$work/after" 2> "$work/after.log" || { cat "$work/after.log" >&2; exit 2; }

python3 - "$work/before" "$work/after" <<'EOF'
import json, os, sys
a, b = sys.argv[1], sys.argv[2]
# what differs between two runs of one binary, or names the binary
volatile = {"argv", "config_file", "output", "finished_unix_s", "instance_steps_per_s",
            "samples_per_s", "timings_s", "wall_time_s", "version", "tool"}
def manifest(p):
    m = json.load(open(p))
    for k in volatile:
        m.pop(k, None)
    # the census's classification time, a timing like the others
    if isinstance(m.get("census"), dict):
        m["census"].pop("classification_s", None)
    return m
names = sorted(set(os.listdir(a)) | set(os.listdir(b)))
bad = 0
for n in names:
    if n.endswith(".toml"):
        continue
    pa, pb = os.path.join(a, n), os.path.join(b, n)
    if not (os.path.exists(pa) and os.path.exists(pb)):
        print(f"DIFFERS  {n}  (only {'before' if os.path.exists(pa) else 'after'})")
        bad += 1
        continue
    if n.endswith(".manifest.json"):
        ma, mb = manifest(pa), manifest(pb)
        same = ma == mb
        why = "" if same else "  keys " + ", ".join(sorted(k for k in set(ma) | set(mb) if ma.get(k) != mb.get(k)))
    else:
        same = open(pa, "rb").read() == open(pb, "rb").read()
        why = ""
    print(f"{'same   ' if same else 'DIFFERS'}  {n}{why}")
    bad += not same
print(f"same-outputs: {len([n for n in names if not n.endswith('.toml')]) - bad} same, {bad} differ")
sys.exit(1 if bad else 0)
EOF

#!/usr/bin/env bash
# One command for a machine with a real GPU (under 8 minutes there): what
# the engine does on it, into one folder.
#
#   scripts/gpu-report.sh [OUT_DIR]      (default results/gpu-report)
#
#   adapter.txt        the adapters wgpu sees (`devices`), the driver, the date
#   bench.json         `bench --json`: DNF and MWF, f32 and (where offered)
#                      f64, at 16k, 131k and 1M instances, against the CPU
#   bench.md           the same as a table
#   check.txt          `check configs/paper.toml` (GPU against CPU RK45)
#   reference.txt      the reference-point tests (tests/reference.rs), when
#                      cargo is here
#   census.csv         the census config of configs/ and its manifest
#   summary.txt        what ran, how long, and each step's exit status
#
# On the software adapter (llvmpipe) the sizes shrink (1k, 4k, 16k
# instances, a small census) so it finishes in a minute or two; the test
# suite runs it that way (tests/gpu_report.rs), so it cannot rot.
# GEARLUBE: the binary (default target/release/gearlube-gpu, built when
# missing); GPU_REPORT_SKIP_CARGO=1 leaves out the cargo test step.
set -uo pipefail
cd "$(dirname "$0")/.."
out="${1:-results/gpu-report}"
mkdir -p "$out"
bin="${GEARLUBE:-target/release/gearlube-gpu}"
if [ ! -x "$bin" ]; then
  cargo build --release >&2 || { echo "gpu-report: cannot build $bin" >&2; exit 1; }
fi
t0=$(date +%s)
: >"$out/summary.txt"
status=0

step() {
  local name="$1" s
  shift
  local t=$(date +%s)
  "$@"
  s=$?
  echo "$name: exit $s, $(($(date +%s) - t)) s" | tee -a "$out/summary.txt" >&2
  [ $s -eq 0 ] || status=1
}

{
  echo "date: $(date -u +%Y-%m-%dT%H:%M:%SZ)"
  echo "host: $(hostname -s), $(nproc) CPUs"
  echo "binary: $bin ($("$bin" --version 2>/dev/null))"
  "$bin" devices
  command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv
} >"$out/adapter.txt" 2>&1
cat "$out/adapter.txt" >&2

# a report without a GPU is no GPU report: under CI (or where a GPU is
# required) that fails, elsewhere the CPU parts still run
if grep -q "no GPU adapters found" "$out/adapter.txt"; then
  if [ "${CI:-}" = true ] || [ "${GEARLUBE_REQUIRE_GPU:-}" = 1 ]; then
    echo "gpu-report: no GPU adapter found" >&2
    exit 1
  fi
  echo "gpu-report: warning: no GPU adapter; the GPU steps will fail" >&2
fi
if grep -q '^\*.*llvmpipe' "$out/adapter.txt"; then
  sizes=(1024 4096 16384)
  samples=400
  small=1
else
  sizes=(16384 131072 1048576)
  samples=2000
  small=0
fi
args=()
for n in "${sizes[@]}"; do args+=(--instances "$n"); done

step bench "$bin" bench --model DNF --model MWF "${args[@]}" --samples "$samples" \
  --precision f32 --precision f64 --repeat 3 --json >"$out/bench.json"
# the table from the same measurements would need a second run: render it
# from the JSON instead
if command -v python3 >/dev/null; then
  python3 - "$out/bench.json" >"$out/bench.md" <<'EOF'
import json, sys
r = json.load(open(sys.argv[1]))
a = r.get("adapter") or {}
print(f"GPU: {a.get('name', 'none')} ({a.get('backend', '')}, {a.get('device_type', '')}); CPU threads: {r['cpu_threads']}\n")
print("| model | N | samples | backend | precision | wall s (min / median) | instance-steps/s | GFLOP/s (min–max path) | vs CPU |")
print("|---|---|---|---|---|---|---|---|---|")
for e in r["entries"]:
    vs = f"{e['vs_cpu']:.2f}x" if e.get("vs_cpu") else ""
    print(f"| {e['model']} | {e['instances']} | {e['samples']} | {e['backend']} | {e['precision']} | {e['wall_s_min']:.3f} / {e['wall_s_median']:.3f} | {e['steps_per_s']:.3e} | {e['gflops_min']:.1f}–{e['gflops_max']:.1f} | {vs} |")
EOF
fi

step check "$bin" check configs/paper.toml >"$out/check.txt" 2>&1

if [ "${GPU_REPORT_SKIP_CARGO:-}" != 1 ] && command -v cargo >/dev/null; then
  step reference cargo test --release --test reference -- --nocapture >"$out/reference.txt" 2>&1
else
  echo "reference: not run (no cargo, or GPU_REPORT_SKIP_CARGO=1)" | tee -a "$out/summary.txt" >&2
fi

census=configs/census_viscosity_speed.toml
if [ "$small" = 1 ]; then
  # the census's physics on a corner of its map: 2 x 2 points, 16 starts
  census="$out/census_small.toml"
  cat >"$census" <<'EOF'
model = "MWF"
[simulation]
stepping = "mesh-locked"
discard = 4000
average = 2000
[grid]
speed_rpm = [2700.0, 6000.0]
viscosity = [0.1, 0.25]
[starts]
count = 16
EOF
fi
step census "$bin" grid "$census" -o "$out/census.csv" --backend gpu --force 2>"$out/census.log"

echo "total: $(($(date +%s) - t0)) s" | tee -a "$out/summary.txt" >&2
exit $status

"""A 1M-instance grid from Python against the CLI writing Parquet.

    python python/bench/grid_1m.py [CONFIG] [--backend B] [--repeat N]

Times `gearlube-gpu grid CONFIG --format parquet` (the CLI's wall time,
process start included) and `gearlube.grid(CONFIG)` to its DataFrame (the
call, and the whole Python process with its start and imports), each in a
fresh process, alternating, best of N; prints both, their ratio, and the
memory: each process's peak resident set, and the Python one's peak over
what it held after its imports, against the DataFrame's size. The
README's numbers are this script's output.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def child(config: str, backend: str) -> None:
    import gearlube

    with open("/proc/self/statm") as f:
        base = int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    t0 = time.perf_counter()
    df = gearlube.grid(config, backend=backend, progress=False)
    took = time.perf_counter() - t0
    m = df.attrs["manifest"]
    print(json.dumps({
        "call_s": took,
        "base_mib": base,
        "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "frame_mib": df.memory_usage(deep=True).sum() / 2**20,
        "shape": df.shape,
        "backend": m["backend"],
        "adapter": (m.get("adapter") or {}).get("name", "CPU"),
    }))


def timed(cmd: list, **kw) -> tuple:
    """(wall s, peak RSS MiB, stdout) of one process."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, **kw)
    out = p.stdout.read()
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        raise SystemExit(f"{cmd[0]} failed with {p.returncode}")
    return wall, ru.ru_maxrss / 1024, out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("config", nargs="?", default=str(ROOT / "configs/million_mwf.toml"))
    ap.add_argument("--backend", default="auto")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--cli", default=str(ROOT / "target/release/gearlube-gpu"))
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        return child(a.config, a.backend)
    cli, py = [], []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "grid.parquet"
        for _ in range(a.repeat):
            wall, rss, _ = timed([a.cli, "grid", a.config, "--backend", a.backend, "--format",
                                  "parquet", "-o", str(out), "--force"])
            cli.append((wall, rss))
            wall, rss, stdout = timed([sys.executable, __file__, a.config, "--backend",
                                       a.backend, "--child"])
            py.append((wall, rss, json.loads(stdout)))
    c = min(cli)
    p = min(py, key=lambda x: x[2]["call_s"])
    r = p[2]
    print(f"config {a.config}: {r['shape'][0]} rows x {r['shape'][1]} columns, "
          f"backend {r['backend']} ({r['adapter']}), best of {a.repeat}")
    print(f"CLI grid --format parquet: {c[0]:.2f} s, peak RSS {c[1]:.0f} MiB "
          f"(all: {', '.join('%.2f' % x[0] for x in cli)} s)")
    print(f"gearlube.grid call:        {r['call_s']:.2f} s "
          f"(all: {', '.join('%.2f' % x[2]['call_s'] for x in py)} s); "
          f"whole process {p[0]:.2f} s")
    print(f"ratio Python / CLI:        {r['call_s'] / c[0]:.3f} (call), {p[0] / c[0]:.3f} (process)")
    print(f"memory: DataFrame {r['frame_mib']:.0f} MiB; Python peak RSS {p[1]:.0f} MiB, "
          f"{r['base_mib']:.0f} MiB after its imports: the run's peak over them "
          f"{p[1] - r['base_mib']:.0f} MiB, the CLI's run {c[1]:.0f} MiB")


if __name__ == "__main__":
    sys.exit(main())

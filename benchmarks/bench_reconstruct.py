"""``reconstruct`` end to end on the real meshes, against an earlier revision in the same run.

    .venv/bin/python benchmarks/bench_reconstruct.py [--baseline REV] [--only NAME ...]
                                                     [--timeout S]

Issue 10's target is reconstruct <= 10 s (freecadcmd start included) for every mesh of
``../shared/data/meshes/real/`` and the rocker arm. The machine is shared and noisy, so each
part runs with both trees in the same run, the order alternating from part to part; wall and
CPU (user + sys of the command and its children) per run, the old / new ratio, and the IoU each
reports. The baseline tree is ``git worktree``-checked out into a temporary folder (removed at
the end) and run with this venv's Python, both trees' numba kernels compiled first (where the
revision has them); a run that exceeds ``--timeout`` shows as ``>T``.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
MESHES = os.path.join(os.path.dirname(REPO), "shared", "data", "meshes")


def parts() -> list[str]:
    real = os.path.join(MESHES, "real")
    out = [os.path.join(real, n) for n in sorted(os.listdir(real))
           if n.lower().endswith((".stl", ".obj", ".ply", ".off"))]
    return out + [os.path.join(MESHES, n) for n in ("rocker-arm.obj", "fandisk.obj")
                  if os.path.exists(os.path.join(MESHES, n))]


def run(tree: str, mesh: str, timeout: float, tmp: str) -> tuple[float, float | None, str]:
    """(wall s, CPU s or None on a timeout, "IoU x" or "")."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    try:
        done = subprocess.run([sys.executable, "-m", "freecad_pcs", "reconstruct", mesh,
                               "--out", os.path.join(tmp, "out.FCStd")], cwd=tree,
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return time.perf_counter() - t, None, ""
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    found = re.findall(r"IoU ([0-9.]+)", done.stdout + done.stderr)
    return wall, cpu, (f"IoU {found[-1]}" if found else f"exit {done.returncode}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="c4537c7", help="git revision to compare against")
    ap.add_argument("--only", nargs="*", help="mesh names to run (substrings)")
    ap.add_argument("--timeout", type=float, default=300.0)
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="pcs-bench-reconstruct-")
    old = os.path.join(tmp, "baseline")
    subprocess.run(["git", "-C", REPO, "worktree", "add", "--detach", old, args.baseline],
                   check=True, capture_output=True)
    try:
        for tree in (old, REPO):
            # each tree's numba kernels compiled before the clock starts (a fresh worktree has
            # no cache: its first part paid 15-20 s of compiling); a revision without them
            # has nothing to compile
            subprocess.run([sys.executable, "-c", "from freecad_pcs.engine import accel; "
                            "accel.warm_up()"], cwd=tree, capture_output=True)
        print(f"| part | wall s, {args.baseline} / now | CPU s, {args.baseline} / now "
              "| CPU ratio | IoU, before / now |")
        print("|---|---|---|---|---|")
        for k, mesh in enumerate(parts()):
            name = os.path.basename(mesh)
            if args.only and not any(o in name for o in args.only):
                continue
            res = {}
            for which in (("old", "new") if k % 2 == 0 else ("new", "old")):
                res[which] = run(old if which == "old" else REPO, mesh, args.timeout, tmp)
            (wo, co, io), (wn, cn, inew) = res["old"], res["new"]

            def fmt(w, c):
                return (f">{args.timeout:.0f}", "-") if c is None else (f"{w:.1f}", f"{c:.1f}")

            (wos, cos_), (wns, cns) = fmt(wo, co), fmt(wn, cn)
            ratio = f"{co / cn:.2f}x" if co and cn else "-"
            print(f"| {name} | {wos} / {wns} | {cos_} / {cns} | {ratio} | {io or '-'} / {inew} |",
                  flush=True)
    finally:
        subprocess.run(["git", "-C", REPO, "worktree", "remove", "--force", old],
                       capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

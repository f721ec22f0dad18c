"""Quality of the sweep sets on every generated sample part (issue 3's acceptance table).

    .venv/bin/python benchmarks/eval_samples.py [--seeds 400] [--out out/eval] [NAME ...]

For each sample: run the whole engine, label every section by the sample's ground truth
(``Sample.component_of`` of its points: the component holding >= 60% of its labelled points,
else "mixed"), then report per part:

* purity: per set, the share of its sections that come from the set's majority component
  (mixed sections count as impure); the table gives the minimum over sets;
* coverage: for every component, the size of the largest set it dominates (>= 5 required);
* sets: the number of sets, against 3 x the number of components.

A set most of whose sections run over several components (a stepped shaft or a mug cut along
its axis: the profile of one revolve) is another design intent rather than an impure set; such
sets are counted (column "cross-component") and in the set total, but not in the purity.

Writes a PNG of the sets per sample and a markdown table (``table.md``) into ``--out``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from freecad_pcs.engine import samples  # noqa: E402
from freecad_pcs.engine.pipeline import AnalysisParams, analyze_mesh  # noqa: E402
from freecad_pcs.engine.plot import plot_sets  # noqa: E402

MIXED = -2


def section_components(sample, sections, share=0.6):
    out = []
    for s in sections:
        lab = sample.component_of(s.points)
        lab = lab[lab >= 0]
        if len(lab) == 0:
            out.append(-1)
            continue
        counts = np.bincount(lab)
        top = int(counts.argmax())
        out.append(top if counts[top] >= share * len(lab) else MIXED)
    return np.array(out, dtype=np.int64)


def evaluate(sample, result):
    comp = section_components(sample, result.sections)
    purities, dominated, kinds = [], {}, {}
    cross = 0
    for st in result.sets:
        ids = np.asarray(st["section_ids"])
        c = comp[ids]
        real = c[c >= 0]
        if (c == MIXED).sum() > 0.5 * len(c):
            # most of its sections run over several components: a profile of the whole part
            # (a stepped shaft or a mug cut along its axis is one revolve): another design
            # intent, not an impure set of one component; counted, not scored
            cross += 1
            continue
        if len(real) == 0:
            purities.append(0.0)
            continue
        top = int(np.bincount(real).argmax())
        purities.append(float((c == top).sum() / len(c)))
        if len(ids) > dominated.get(top, 0):
            dominated[top] = len(ids)
            kinds[top] = st.get("kind", "unknown")
    coverage = {c.name: dominated.get(i, 0) for i, c in enumerate(sample.components)}
    # the kind of the largest set covering each component, against the component's kind
    kind_rows = [(c.name, c.kind, kinds.get(i)) for i, c in enumerate(sample.components)
                 if i in kinds]
    return {
        "sets": len(result.sets),
        "cross_component_sets": cross,
        "kinds": kind_rows,
        "components": len(sample.components),
        "min_purity": min(purities) if purities else 0.0,
        "mean_purity": float(np.mean(purities)) if purities else 0.0,
        "coverage": coverage,
        "covered": all(v >= 5 for v in coverage.values()),
        "sets_ok": len(result.sets) <= 3 * len(sample.components),
        "purity_ok": (min(purities) if purities else 0.0) >= 0.9,
    }


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("names", nargs="*")
    ap.add_argument("--seeds", type=int, default=400)
    ap.add_argument("--out", default="out/eval")
    ap.add_argument("--random-state", type=int, default=0)
    ap.add_argument("--no-sweeps", action="store_true", help="skip the sweeps stage")
    args = ap.parse_args(argv)
    names = args.names or sorted(samples.SAMPLES)
    os.makedirs(args.out, exist_ok=True)
    rows = []
    for name in names:
        s = samples.make_sample(name)
        t = time.perf_counter()
        prm = AnalysisParams(n_seeds=args.seeds, random_state=args.random_state,
                             describe_sweeps=not args.no_sweeps)
        res, model = analyze_mesh(s.mesh, prm)
        dt = time.perf_counter() - t
        ev = evaluate(s, res)
        plot_sets(model, res, os.path.join(args.out, f"{name}.png"),
                  title=f"{name}: {ev['sets']} sets, {len(res.sections)} sections")
        kinds = [st["kind"] for st in res.sets]
        rows.append((name, ev, dt, len(res.sections), int(res.outlier.sum()), kinds))
        cov = ", ".join(f"{k} {v}" for k, v in ev["coverage"].items())
        ok = ev["purity_ok"] and ev["covered"] and ev["sets_ok"]
        print(f"{name:14s} sets {ev['sets']:2d}/{3 * ev['components']:2d} "
              f"(cross {ev['cross_component_sets']})  "
              f"purity min {ev['min_purity']:.2f} mean {ev['mean_purity']:.2f}  "
              f"coverage [{cov}]  {dt:.1f} s  {'ok' if ok else 'FAIL'}", flush=True)
    lines = ["| part | components | sets (limit) | cross-component sets | min purity | "
             "mean purity | coverage "
             "(largest set per component) | sections | outliers | time s | ok |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, ev, dt, n, no, _ in rows:
        cov = ", ".join(f"{k}: {v}" for k, v in ev["coverage"].items())
        ok = ev["purity_ok"] and ev["covered"] and ev["sets_ok"]
        lines.append(f"| {name} | {ev['components']} | {ev['sets']} ({3 * ev['components']}) | "
                     f"{ev['cross_component_sets']} | "
                     f"{ev['min_purity']:.2f} | {ev['mean_purity']:.2f} | {cov} | {n} | {no} | "
                     f"{dt:.1f} | {'yes' if ok else 'no'} |")
    with open(os.path.join(args.out, "table.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    lines += ["", "| part | component | expected kind | kind of its largest set |",
              "|---|---|---|---|"]
    right = total = 0
    for name, ev, *_ in rows:
        for comp, want, got in ev["kinds"]:
            total += 1
            right += want == got
            lines.append(f"| {name} | {comp} | {want} | {got} |")
    lines.append(f"\nkind right for {right} of {total} components' largest sets")
    with open(os.path.join(args.out, "table.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    print(f"kind right for {right} of {total} components' largest sets")
    n_ok = sum(1 for r in rows if r[1]["purity_ok"] and r[1]["covered"] and r[1]["sets_ok"])
    print(f"{n_ok} of {len(rows)} parts meet purity >= 0.9, coverage >= 5, sets <= 3x")
    return 0


if __name__ == "__main__":
    sys.exit(main())

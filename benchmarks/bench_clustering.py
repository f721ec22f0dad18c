"""Time and peak memory of LLE + AAP on chain-like synthetic sections.

Run: ``python benchmarks/bench_clustering.py [N ...]`` (default 500 1000 2000). Times are
wall-clock on whatever else the machine is doing; ``iter`` (message-passing iterations) is
deterministic and, times the cost of one iteration, is what to compare between versions.
ARI compares the chosen sets with the generating chains; "best alternative" is the best ARI
among all the solutions the scan offers.

The data imitate a part made of a few sweeps: every sweep is a chain of sections whose 4
"similarity features" (centroid position along the sweep, orientation, scale, shape) vary
smoothly; chains touch at their ends like features of one part. The similarity vector of two
sections is the component-wise absolute difference of their features, and each section's K
neighbours are the nearest by its norm, as the similarity stage would give them.
"""

from __future__ import annotations

import resource
import sys
import time
import tracemalloc

import numpy as np
from scipy.spatial import cKDTree

from freecad_pcs.engine.clustering import AdaptiveAffinityPropagation
from freecad_pcs.engine.embedding import lle_from_vectors


def chain_sections(n: int, n_chains: int = 5, k: int = 10, seed: int = 0):
    """(neighbors (n, k) int, vectors (n, k, 4) float, chain label (n,) int)."""
    rng = np.random.RandomState(seed)
    sizes = rng.multinomial(n - 20 * n_chains, np.ones(n_chains) / n_chains) + 20
    feats, labels = [], []
    start = np.zeros(4)
    for c, m in enumerate(sizes):
        t = np.sort(rng.uniform(0.0, 1.0, m)) * m * 0.05
        direction = np.zeros(4)
        direction[0] = 1.0
        direction[1 + c % 3] = 0.6
        f = start + t[:, None] * direction + 0.01 * rng.standard_normal((m, 4))
        start = f[-1] + np.array([0.0, 0.1, 0.1, 0.1])  # a jump of similarity at a junction
        feats.append(np.abs(f))
        labels.append(np.full(m, c))
    feats = np.vstack(feats)
    _, nb = cKDTree(feats).query(feats, k + 1)
    nb = nb[:, 1:]
    vectors = np.abs(feats[:, None, :] - feats[nb])
    return nb, vectors, np.concatenate(labels)


def run(n: int) -> None:
    from sklearn.metrics import adjusted_rand_score

    nb, vec, truth = chain_sections(n)
    tracemalloc.start()
    t0 = time.perf_counter()
    emb = lle_from_vectors(nb, vec, n_components=5)
    t1 = time.perf_counter()
    model = AdaptiveAffinityPropagation(random_state=0).fit(emb.Y)
    t2 = time.perf_counter()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    best_alt = max(adjusted_rand_score(truth, a["labels"]) for a in model.alternatives_)
    print(
        f"N={n:5d}  LLE {t1 - t0:6.2f} s  AAP {t2 - t1:6.2f} s  total {t2 - t0:6.2f} s  "
        f"peak traced {peak / 2**20:7.1f} MiB  max RSS {rss:7.1f} MiB  "
        f"iter {model.n_iter_:5d}  K={model.n_clusters_:2d}  sil={model.silhouette_:.3f}  "
        f"ARI={adjusted_rand_score(truth, model.labels_):.3f}  "
        f"best alternative ARI={best_alt:.3f}  "
        f"alternatives={[a['n_sets'] for a in model.alternatives_]}  "
        f"graph components={emb.n_graph_components}",
        flush=True,
    )


if __name__ == "__main__":
    sizes = [int(a) for a in sys.argv[1:]] or [500, 1000, 2000]
    for size in sizes:
        run(size)

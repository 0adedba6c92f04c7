"""Python peers of `apprentice bench cclfd` (run by it, with the venv's python).

Reads the arrays the Rust side wrote (argv[1], JSON) and times, on exactly those arrays:
- dtaidistance exact DTW (C library, steps (1,1), (1,0), (0,1), no window, Euclidean inner
  distance so the accumulated cost is the sum of Euclidean distances like ours): `distance`
  (cost only, linear memory), `warping_paths` + `best_path` (full matrix in C, path traced in
  Python) and `warping_path` (use_c: C end to end; in 2.5.1 its path is not the optimal one
  for the Euclidean inner distance, so the Euclidean cost of its path is reported too);
- scikit-learn `KernelDensity(kernel="gaussian", bandwidth=h)`: fit, sample, score_samples, per
  keyframe.

Each figure is the median over `rounds` of the time for all pairs / all keyframes. Prints one JSON
object: versions, timings (seconds), and the results the Rust side checks against its own (DTW
costs and paths, log densities of every keyframe's own points).
"""

import json
import statistics
import sys
import time

import numpy as np
import sklearn
from sklearn.neighbors import KernelDensity

import dtaidistance
from dtaidistance import dtw, dtw_ndim


def timed(rounds, fn):
    times = []
    out = None
    for _ in range(rounds):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main():
    with open(sys.argv[1]) as f:
        job = json.load(f)
    rounds = job["rounds"]

    ref = np.ascontiguousarray(job["dtw"]["reference"], dtype=np.double)
    others = [np.ascontiguousarray(o, dtype=np.double) for o in job["dtw"]["others"]]
    opts = dict(use_c=True, inner_dist="euclidean")

    def dtw_distance():
        return [dtw_ndim.distance(o, ref, **opts) for o in others]

    def dtw_paths():
        return [dtw.best_path(dtw_ndim.warping_paths(o, ref, **opts)[1]) for o in others]

    def dtw_path_fast():
        return [dtw_ndim.warping_path(o, ref, **opts) for o in others]

    def euclidean_cost(o, path):
        return float(sum(np.linalg.norm(o[i] - ref[j]) for i, j in path))

    t_dist, costs = timed(rounds, dtw_distance)
    t_paths, paths = timed(rounds, dtw_paths)
    t_fast, fast = timed(rounds, dtw_path_fast)

    h = job["kde"]["bandwidth"]
    draws = job["kde"]["draws"]
    kfs = [np.asarray(k, dtype=np.double) for k in job["kde"]["keyframes"]]

    def fit():
        return [KernelDensity(kernel="gaussian", bandwidth=h).fit(k) for k in kfs]

    t_fit, kdes = timed(rounds, fit)
    rng = np.random.RandomState(job["kde"]["seed"])

    def sample():
        return [k.sample(draws, random_state=rng) for k in kdes]

    t_sample, samples = timed(rounds, sample)

    def score():
        return [k.score_samples(s) for k, s in zip(kdes, samples)]

    t_score, _ = timed(rounds, score)
    own = [k.score_samples(p).tolist() for k, p in zip(kdes, kfs)]

    print(
        json.dumps(
            {
                "dtaidistance": dtaidistance.__version__,
                "sklearn": sklearn.__version__,
                "numpy": np.__version__,
                "dtw_distance_s": t_dist,
                "dtw_paths_s": t_paths,
                "dtw_path_fast_s": t_fast,
                "dtw_costs": costs,
                "dtw_paths": [[list(map(int, p)) for p in path] for path in paths],
                "dtw_path_costs": [euclidean_cost(o, p) for o, p in zip(others, paths)],
                "dtw_path_fast_costs": [euclidean_cost(o, p) for o, p in zip(others, fast)],
                "kde_fit_s": t_fit,
                "kde_sample_s": t_sample,
                "kde_score_s": t_score,
                "kde_own_log_density": own,
            }
        )
    )


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Peer side of the perception benchmark: time apriltag-python (the AprilTag C 3.4.5 core) on PGM files.

Run by `cargo bench -p apprentice-perception --bench detect`, which writes the images and passes the
same settings and iteration counts it uses itself.

- `apriltag_python.py --decimate D --iterations N FILE...`: one JSON object per image on stdout,
  {"file", "decimate", "ms_per_frame" (best batch mean), "batches", "iterations", "tags"}.
- `apriltag_python.py --serve`: read requests `DECIMATE ITERATIONS FILE` from stdin, one per line,
  and answer each with one JSON line {"ms_per_frame" (mean of that batch), "tags"}; this lets the
  benchmark alternate Rust and Python batches so that machine load affects both alike.
"""
import argparse
import contextlib
import json
import sys
import time

import numpy as np

# The package prints an optional-OpenCV notice on import; keep stdout for the JSON answers.
with contextlib.redirect_stdout(sys.stderr):
    from apriltag import apriltag


def read_pgm(path):
    with open(path, "rb") as f:
        data = f.read()
    # Binary P5 with no comments, as the Rust side writes it: "P5\n<w> <h>\n255\n".
    fields = data.split(maxsplit=4)
    if fields[0] != b"P5" or int(fields[3]) != 255:
        sys.exit(f"{path}: not an 8-bit binary PGM")
    w, h = int(fields[1]), int(fields[2])
    raster = data[len(data) - w * h:]
    return np.frombuffer(raster, dtype=np.uint8).reshape(h, w).copy()


def serve(args):
    detectors = {}
    images = {}
    for line in sys.stdin:
        if not line.strip():
            continue
        decimate, iterations, path = line.split(maxsplit=2)
        decimate, iterations, path = float(decimate), int(iterations), path.strip()
        if decimate not in detectors:
            detectors[decimate] = apriltag("tag36h11", threads=args.threads,
                                           maxhamming=args.maxhamming, decimate=decimate,
                                           blur=0.0, refine_edges=True)
        det = detectors[decimate]
        if path not in images:
            images[path] = read_pgm(path)
        img = images[path]
        tags = len(det.detect(img))
        t0 = time.perf_counter()
        for _ in range(iterations):
            det.detect(img)
        ms = (time.perf_counter() - t0) / iterations * 1e3
        print(json.dumps({"ms_per_frame": ms, "tags": tags}), flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--serve", action="store_true")
    ap.add_argument("--decimate", type=float, default=2.0)
    ap.add_argument("--iterations", type=int, default=10)
    ap.add_argument("--batches", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--maxhamming", type=int, default=2)
    ap.add_argument("files", nargs="*")
    args = ap.parse_args()
    if args.serve:
        serve(args)
        return
    det = apriltag("tag36h11", threads=args.threads, maxhamming=args.maxhamming,
                   decimate=args.decimate, blur=0.0, refine_edges=True)
    for path in args.files:
        img = read_pgm(path)
        tags = len(det.detect(img))
        for _ in range(2):
            det.detect(img)
        best = float("inf")
        for _ in range(args.batches):
            t0 = time.perf_counter()
            for _ in range(args.iterations):
                det.detect(img)
            best = min(best, (time.perf_counter() - t0) / args.iterations)
        print(json.dumps({"file": path, "decimate": args.decimate, "ms_per_frame": best * 1e3,
                          "batches": args.batches, "iterations": args.iterations, "tags": tags}))


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""The Python module's call overhead against the C++ library, in one run.

One LiftAndRefine per car and one LiftAndRefineBatch (1 thread) over the same
cars, timed in C++ and from Python (keylift.lift_and_refine in a loop;
keylift.lift_and_refine_batch with its numpy outputs read). The C++ peer is
measured twice: in this process (keylift._time_cpp: the same cars prepared
once, the library's calls timed in C++; the ratios use it, since it sees
the same process, memory and moment as the Python side) and as a separate
program (tests/python/solver_peer.cc --repeat, a cross-check). The sides
alternate `--rounds` times; medians of seconds per round (and the ratio of
the fastest rounds, the least disturbed on a shared machine). Cars: the
Car labels of $KEYLIFT_DATA/kitti (real poses, CAD keypoints of the C++
tests' sedan template, 1.5 px noise, ~70 % visible, sigma_px 1.5 px / sqrt(U(0.3, 1))) or, without it, random
poses. Prints a table and writes JSON.

  PYTHONPATH=build/python /usr/bin/python3 bench/python_bench.py \\
      --peer build/tests/python/python_solver_peer --json out/python_bench.json

Targets (issue 32): single calls within 1.5x of C++, the batch within 1.1x.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "python"))
import keylift  # noqa: E402
from keylift_test_util import (kitti_data, random_cars, read_kitti_label, read_kitti_p2,  # noqa: E402
                               sedan_template, write_peer_input)


def kitti_cars(kitti, template, camera, max_cars, rng):
    cars = []
    for frame in range(7481):
        path = os.path.join(kitti, "training", "label_2", "%06d.txt" % frame)
        if not os.path.exists(path):
            continue
        for label in read_kitti_label(path):
            if label["location"][2] < 3:
                continue
            box = keylift.Box3d(label["location"], label["dims"], label["yaw"])
            uv = camera.project(np.array([box.point_in_camera(k) for k in template.keypoints]))
            uv += rng.normal(0, 1.5, (14, 2))
            sigma_px = np.where(rng.random(14) < 0.7, 1.5 / np.sqrt(rng.uniform(0.3, 1.0, 14)), 0.0)
            cars.append(dict(uv=uv, sigma_px=sigma_px, dims=label["dims"],
                             orientation=np.array([label["alpha"] + rng.normal(0, 0.1), 0.2]),
                             box2d=label["box2d"]))
            if len(cars) == max_cars:
                return cars
    return cars


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--peer", required=True, help="tests/python/python_solver_peer of the same build")
    parser.add_argument("--cars", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=1, help="rounds per side per alternation")
    parser.add_argument("--rounds", type=int, default=41, help="alternations of C++ and Python")
    parser.add_argument("--json", help="write the figures here")
    args = parser.parse_args()

    template = sedan_template()
    rng = np.random.default_rng(1)
    kitti = kitti_data()
    if kitti:
        camera = keylift.Camera(read_kitti_p2(os.path.join(kitti, "training", "calib", "000001.txt")), 1242, 375)
        cars = kitti_cars(kitti, template, camera, args.cars, rng)
        source = "KITTI label_2 Car boxes (%s)" % kitti
    else:
        camera = keylift.Camera.kitti_default()
        cars = random_cars(args.cars, 1, camera, template, sigma_px=1.5)
        source = "random poses (KEYLIFT_DATA not set)"
    options = keylift.RefineOptions()

    observations = [keylift.ObjectObservation(c["uv"], sigma_px=c["sigma_px"], dims=c["dims"],
                                              orientation=c["orientation"], box2d=c["box2d"]) for c in cars]
    arrays = dict(keypoints=np.stack([c["uv"] for c in cars]), dims=np.stack([c["dims"] for c in cars]),
                  sigma_px=np.stack([c["sigma_px"] for c in cars]),
                  orientation=np.stack([c["orientation"] for c in cars]),
                  box2d=np.stack([c["box2d"] for c in cars]))

    def python_single_prebuilt():
        for obs in observations:
            keylift.lift_and_refine(obs, template, camera, options)

    def python_single_from_arrays():
        for c in cars:
            obs = keylift.ObjectObservation(c["uv"], sigma_px=c["sigma_px"], dims=c["dims"],
                                            orientation=c["orientation"], box2d=c["box2d"])
            keylift.lift_and_refine(obs, template, camera, options)

    def python_batch():
        b = keylift.lift_and_refine_batch(cameras=camera, cad_templates=template, options=options, num_threads=1,
                                          **arrays)
        b.location_in_cam, b.yaw, b.status

    def cpp_in_process():
        t = keylift._time_cpp(cameras=camera, cad_templates=template, options=options, repeat=args.repeat, **{
            k: arrays[k] for k in ("keypoints", "dims", "sigma_px", "orientation", "box2d")})
        return statistics.median(t["single_s"]), statistics.median(t["batch_s"])

    timings = {k: [] for k in ("cpp_single", "cpp_batch", "peer_single", "peer_batch", "py_single",
                               "py_single_arrays", "py_batch")}
    with tempfile.TemporaryDirectory() as tmp:
        src, out = os.path.join(tmp, "cars.txt"), os.path.join(tmp, "timing.json")
        write_peer_input(src, camera, template, cars)
        for _ in range(args.rounds):
            subprocess.run([args.peer, src, out, "--repeat", str(args.repeat)], check=True)
            with open(out) as f:
                peer = json.load(f)
            timings["peer_single"].append(peer["single_s"])
            timings["peer_batch"].append(peer["batch_s"])
            single, batch = cpp_in_process()
            timings["cpp_single"].append(single)
            timings["cpp_batch"].append(batch)
            for key, fn in (("py_single", python_single_prebuilt), ("py_single_arrays", python_single_from_arrays),
                            ("py_batch", python_batch)):
                runs = []
                for _ in range(args.repeat):
                    t0 = time.perf_counter()
                    fn()
                    runs.append(time.perf_counter() - t0)
                timings[key].append(statistics.median(runs))
    # The batch's own cost, without the solver's: the same number of cars with
    # no visible keypoint (each refused at once), C++ and Python alternating.
    # It bounds the overhead from above: those cars are also re-validated to
    # look for a message, which cars the solver accepts are not.
    empty = dict(arrays, sigma_px=np.zeros((len(cars), 14)))
    overhead = {"cpp": [], "py": []}
    for _ in range(args.rounds):
        overhead["cpp"].append(keylift._time_cpp(cameras=camera, cad_templates=template, options=options, repeat=1,
                                                 **{k: empty[k] for k in ("keypoints", "dims", "sigma_px",
                                                                          "orientation", "box2d")})["batch_s"][0])
        t0 = time.perf_counter()
        b = keylift.lift_and_refine_batch(cameras=camera, cad_templates=template, options=options, num_threads=1,
                                          **empty)
        b.location_in_cam, b.yaw, b.status
        overhead["py"].append(time.perf_counter() - t0)
    overhead_us = 1e6 * (statistics.median(overhead["py"]) - statistics.median(overhead["cpp"])) / len(cars)
    med = {k: statistics.median(v) for k, v in timings.items()}
    # The fastest round of each: the least disturbed by the other jobs on a
    # shared machine (a second view of the same ratios).
    best = {k: min(v) for k, v in timings.items()}
    n = len(cars)
    rows = [
        ("C++ LiftAndRefine, separate program (cross-check)", "peer_single", None, None),
        ("C++ LiftAndRefineBatch, separate program (cross-check)", "peer_batch", None, None),
        ("C++ LiftAndRefine, one call per car", "cpp_single", None, None),
        ("Python lift_and_refine (prebuilt observations)", "py_single", "cpp_single", 1.5),
        ("Python ObjectObservation(...) + lift_and_refine", "py_single_arrays", "cpp_single", 1.5),
        ("C++ LiftAndRefineBatch (1 thread)", "cpp_batch", None, None),
        ("Python lift_and_refine_batch (1 thread, outputs read)", "py_batch", "cpp_batch", 1.1),
    ]
    print("keylift %s, %d cars: %s; medians of %d alternations x %d rounds" % (
        keylift.__version__, n, source, args.rounds, args.repeat))
    print("%-58s %12s %8s %10s %8s" % ("", "us per car", "ratio", "ratio min", "target"))
    for name, key, peer, target in rows:
        print("%-58s %12.2f %8s %10s %8s" % (
            name, 1e6 * med[key] / n, "%.3f" % (med[key] / med[peer]) if peer else "",
            "%.3f" % (best[key] / best[peer]) if peer else "", "%.1fx" % target if target else ""))
    result = dict(version=keylift.__version__, cars=n, source=source, rounds=args.rounds, repeat=args.repeat,
                  seconds_per_round_median=med, timings=timings,
                  us_per_car={k: 1e6 * v / n for k, v in med.items()},
                  ratio_single=med["py_single"] / med["cpp_single"],
                  ratio_single_from_arrays=med["py_single_arrays"] / med["cpp_single"],
                  ratio_batch=med["py_batch"] / med["cpp_batch"],
                  ratio_min_single=best["py_single"] / best["cpp_single"],
                  ratio_min_single_from_arrays=best["py_single_arrays"] / best["cpp_single"],
                  ratio_min_batch=best["py_batch"] / best["cpp_batch"])
    print("batch overhead bound (cars refused at once): %.3f us per car = %.1f %% of a C++ batch car" % (
        overhead_us, 100 * overhead_us / (1e6 * med["cpp_batch"] / n)))
    result["batch_overhead_us_per_car_bound"] = overhead_us
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Refines the cars of a KITTI label file from CAD keypoints and prints depth errors.

Each Car of the label file gets the shipped CAD template its dimensions
assign, whose 14 keypoints are projected from the labelled box, perturbed by
--sigma px of Gaussian noise; the camera-facing ones (the --visible nearest
to the camera) count as visible. The orientation prior is the label's alpha
(+- --alpha-sigma of noise, at that sigma), the 2D box the label's. Then
keylift.lift_and_refine with the labelled dimensions, and the depth error of
the closed-form lift and of the refined box against the label.

  PYTHONPATH=build/python /usr/bin/python3 examples/python/refine_kitti_labels.py \\
      $KEYLIFT_DATA/kitti/training/label_2/000001.txt $KEYLIFT_DATA/kitti/training/calib/000001.txt
"""
import argparse
import sys

import numpy as np

import keylift


def read_cars(path):
    cars = []
    with open(path) as f:
        for number, line in enumerate(f, 1):
            c = line.split()
            if c and c[0] == "Car":
                v = [float(x) for x in c[1:15]]
                cars.append(dict(line=number, alpha=v[2], box2d=np.array(v[3:7]), dims=np.array(v[7:10]),
                                 location=np.array(v[10:13]), yaw=v[13]))
    return cars


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("label_file")
    parser.add_argument("calib_file")
    parser.add_argument("--sigma", type=float, default=1.5, help="keypoint noise, px")
    parser.add_argument("--alpha-sigma", type=float, default=0.15, help="orientation prior sigma, rad")
    parser.add_argument("--visible", type=int, default=8, help="keypoints nearest to the camera that are seen")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--templates", help="templates.json (default: the shipped one)")
    args = parser.parse_args()

    camera = keylift.Camera.from_kitti_calib(args.calib_file, 1242, 375)
    library = keylift.load_templates(args.templates)
    rng = np.random.default_rng(args.seed)
    options = keylift.RefineOptions()
    options.covariance.compute = True

    print("%5s %-10s %8s %10s %10s %9s  %s" % ("line", "template", "depth m", "lift err", "refine err",
                                             "sigma_z", "flags"))
    lift_errors, refine_errors = [], []
    for car in read_cars(args.label_file):
        if car["location"][2] < 2.0:
            continue
        template = library[library.assign(car["dims"])]
        truth = keylift.Box3d(car["location"], car["dims"], car["yaw"])
        points = np.array([truth.point_in_camera(k) for k in template.keypoints])
        uv = camera.project(points) + rng.normal(0.0, args.sigma, (14, 2))
        visible = np.zeros(14, bool)
        visible[np.argsort(np.linalg.norm(points, axis=1))[:args.visible]] = True
        alpha = car["alpha"] + rng.normal(0.0, args.alpha_sigma)
        observation = keylift.ObjectObservation(uv, sigma_px=args.sigma, visible=visible, dims=car["dims"],
                                                orientation=(alpha, args.alpha_sigma), box2d=car["box2d"])
        result = keylift.lift_and_refine(observation, template, camera, options)
        z = car["location"][2]
        if not result.ok:
            print("%5d %-10s %8.2f %s: %s" % (car["line"], template.name, z, result.status.name,
                                             result.lift.message or result.summary.message))
            continue
        lift_error = result.lift.box.location_in_cam[2] - z
        refine_error = result.box.location_in_cam[2] - z
        lift_errors.append(abs(lift_error))
        refine_errors.append(abs(refine_error))
        print("%5d %-10s %8.2f %+10.3f %+10.3f %9.3f  %s" % (
            car["line"], template.name, z, lift_error, refine_error, np.sqrt(result.covariance[2, 2]),
            keylift.quality_flags_to_string(int(result.quality_flags))))
    if refine_errors:
        print("mean |depth error|: lift %.3f m, refined %.3f m over %d cars" % (
            np.mean(lift_errors), np.mean(refine_errors), len(refine_errors)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

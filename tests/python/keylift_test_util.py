"""Shared fixtures of the Python tests and the benchmark: the C++ tests' sedan
template and synthetic observations (tests/solver/solver_test_util.h, the same
numbers), KITTI label reading, and the text format of the C++ peer
(tests/python/solver_peer.cc)."""

import math
import os
import subprocess

import numpy as np

import keylift

# tests/solver/solver_test_util.h SedanTemplate(exact_vertical_pairs=True).
SEDAN_KEYPOINTS = np.array([
    [0.33, -0.2, 0.45], [0.33, -0.2, -0.45], [-0.33, -0.2, 0.45], [-0.33, -0.2, -0.45],
    [0.10, -0.95, 0.40], [0.10, -0.95, -0.40], [0.10, -0.62, 0.40], [0.10, -0.62, -0.40],
    [-0.22, -0.95, 0.40], [-0.22, -0.95, -0.40], [-0.22, -0.64, 0.40], [-0.22, -0.64, -0.40],
    [0.5, -0.45, 0.35], [0.5, -0.45, -0.35]])
SEDAN_DIMS = (1.52, 1.63, 3.88)


def sedan_template():
    return keylift.CadTemplate("test_sedan_vertical", SEDAN_KEYPOINTS, SEDAN_DIMS)


def make_box(x, z, yaw, dims=SEDAN_DIMS):
    return keylift.Box3d((x, 1.65, z), dims, yaw)


def nearest_keypoints(box, template, n):
    points = [box.point_in_camera(k) for k in template.keypoints]
    return sorted(range(14), key=lambda i: np.linalg.norm(points[i]))[:n]


def observe_arrays(box, template, camera, visible, sigma_px=0.0, rng=None):
    """(uv (14, 2), sigma (14,), box2d (4,)) of a car at `box`, as the C++
    Observe(): visible keypoints projected (plus noise of sigma_px), their
    sigma (sigma_px, or 1 px without noise; 0 = not visible), the projected box."""
    uv = np.zeros((14, 2))
    sigma = np.zeros(14)
    points = np.array([box.point_in_camera(template.keypoints[i]) for i in visible])
    uv[visible] = camera.project(points)
    if sigma_px > 0:
        uv[visible] += sigma_px * rng.standard_normal((len(visible), 2))
    sigma[visible] = sigma_px if sigma_px > 0 else 1.0
    corners = camera.project(box.corners_in_camera())
    box2d = np.concatenate([corners.min(axis=0), corners.max(axis=0)])
    return uv, sigma, box2d


def observe(box, template, camera, visible, sigma_px=0.0, rng=None, alpha_sigma=None):
    uv, sigma, box2d = observe_arrays(box, template, camera, visible, sigma_px, rng)
    orientation = None if alpha_sigma is None else (box.alpha(), alpha_sigma)
    return keylift.ObjectObservation(uv, sigma_px=sigma, dims=box.dims,
                                     orientation=orientation, box2d=box2d)


def random_cars(n, seed, camera, template, sigma_px=1.0, num_visible=8):
    """n cars at random poses in front of the camera: a list of dicts with the
    arrays of one observation (uv, sigma_px, dims, orientation, box2d)."""
    rng = np.random.default_rng(seed)
    cars = []
    while len(cars) < n:
        box = make_box(rng.uniform(-12, 12), rng.uniform(6, 60), rng.uniform(-math.pi, math.pi))
        visible = nearest_keypoints(box, template, num_visible)
        uv, sigma, box2d = observe_arrays(box, template, camera, visible, sigma_px, rng)
        cars.append(dict(uv=uv, sigma_px=sigma, dims=np.array(SEDAN_DIMS),
                         orientation=np.array([box.alpha() + rng.normal(0, 0.1), 0.2]),
                         box2d=box2d, truth=box))
    return cars


def kitti_data():
    """$KEYLIFT_DATA/kitti when it holds KITTI training data, else None."""
    root = os.environ.get("KEYLIFT_DATA")
    if not root:
        return None
    kitti = os.path.join(root, "kitti")
    return kitti if os.path.isdir(os.path.join(kitti, "training", "label_2")) else None


def read_kitti_label(path):
    """The Car rows of a KITTI label_2 file: dicts with box2d, dims, location, yaw."""
    cars = []
    with open(path) as f:
        for line in f:
            c = line.split()
            if not c or c[0] != "Car":
                continue
            v = [float(x) for x in c[1:15]]
            cars.append(dict(truncated=v[0], occluded=int(v[1]), alpha=v[2],
                             box2d=np.array(v[3:7]), dims=np.array(v[7:10]),
                             location=np.array(v[10:13]), yaw=v[13]))
    return cars


def read_kitti_p2(path):
    with open(path) as f:
        for line in f:
            if line.startswith("P2:"):
                return np.array([float(x) for x in line.split()[1:13]]).reshape(3, 4)
    raise ValueError(path + ": no P2")


def write_peer_input(path, camera, template, cars, covariance=False, ground=False,
                     refine_dims=False, fit_keypoints=False, box_fit=True):
    r = repr
    with open(path, "w") as f:
        f.write("keylift-peer-1\n")
        f.write(" ".join(r(float(x)) for x in camera.projection.ravel()))
        f.write(" %d %d\n" % (camera.image_width, camera.image_height))
        f.write(" ".join(r(float(x)) for x in template.keypoints.ravel()) + "\n")
        d = template.mean_dims
        f.write("%r %r %r\n" % (d.h, d.w, d.l))
        f.write(" ".join("%d %d" % p for p in template.vertical_pairs) + "\n")
        f.write("%d %d %d %d %d\n" % (covariance, ground, refine_dims, fit_keypoints, box_fit))
        f.write("%d\n" % len(cars))
        for car in cars:
            values = list(car["uv"].ravel()) + list(car["sigma_px"]) + list(car["dims"])
            f.write(" ".join(r(float(x)) for x in values))
            o = car.get("orientation")
            f.write(" 1 %r %r" % (float(o[0]), float(o[1])) if o is not None else " 0 0 0")
            b = car.get("box2d")
            f.write(" 1 " + " ".join(r(float(x)) for x in b) if b is not None else " 0 0 0 0 0")
            f.write("\n")


def run_peer(args):
    peer = os.environ.get("KEYLIFT_SOLVER_PEER")
    if not peer:
        raise RuntimeError("KEYLIFT_SOLVER_PEER is not set (ctest sets it)")
    subprocess.run([peer] + list(args), check=True)


def read_peer_output(path):
    """Per car: a dict of numpy arrays, in solver_peer.cc WriteResult's order."""
    rows = []
    with open(path) as f:
        for line in f:
            v = line.split()
            x = [float(t) for t in v]
            rows.append(dict(status=int(v[0]), quality_flags=int(v[1]), location=np.array(x[2:5]),
                             dims=np.array(x[5:8]), yaw=x[8], converged=bool(int(v[9])),
                             iterations=int(v[10]), num_starts=int(v[11]), initial_cost=x[12],
                             final_cost=x[13], chi2=x[14], dof=int(v[15]), residual_scale=x[16],
                             residuals=np.array(x[17:31]), has_covariance=bool(int(v[31])),
                             covariance=np.array(x[32:48]).reshape(4, 4),
                             lift_status=int(v[48]), lift_location=np.array(x[49:52]),
                             lift_yaw=x[52], lift_depth=x[53], lift_chi2=x[54], lift_dof=int(v[55]),
                             lift_residual_scale=x[56]))
    return rows

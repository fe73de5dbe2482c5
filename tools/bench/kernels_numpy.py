#!/usr/bin/env python3
"""numpy references of the kernels `panconvert bench` times (docs/benchmarks.md).

For each kernel two implementations of the same math as the C++ one:
  fast  - float32, vectorised, in-place ufuncs, per-camera constants and index
          grids prepared outside the timed call (written to be fast);
  naive - float64, straightforward vectorised numpy (what one writes first).
Kernels (C++ names): depth_pose_to_flow (planar depth + pose -> flow with the
occlusion test; the fast version is depth_flow_numpy.DepthToFlow),
distance_to_planar (Hypersim ray distance -> planar z = r * ray.z / |ray|, rays
from the camera's ray_from_pixel matrix, computed per call on both sides),
disparity_to_flow (left reference: flow (-d, 0), valid where 0 < d < max),
backward_warp (img1 sampled bilinearly at p + F(p), 0 out of view).

Usage: kernels_numpy.py --inputs DIR [--repeats N] [--min-seconds S]
DIR is written by `panconvert bench` (inputs, scene.json and the C++ outputs
cpp_*.npy for the agreement check). Prints one JSON document. Exit 77 when
numpy cannot be imported.
"""

import os

# Single-threaded numpy, pinned before numpy is imported.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

try:
    import numpy as np  # noqa: E402
except ImportError as error:  # pragma: no cover - depends on the machine
    sys.stderr.write(f"numpy cannot be imported by {sys.executable}: {error}\n")
    sys.exit(77)

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from depth_flow_numpy import DepthToFlow  # noqa: E402

F32 = np.float32


MAX_CALLS = 5000  # as kMaxCalls in kernel_bench.cc


def timed(fn, repeats, min_seconds):
    """At least `repeats` calls, and more until they add up to
    `min_seconds` (the C++ side's rule, as timeit's autorange)."""
    fn()  # warm-up
    wall, cpu = [], []
    while len(wall) < repeats or (sum(wall) < min_seconds
                                  and len(wall) < MAX_CALLS):
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return {"median_ms": 1e3 * statistics.median(wall),
            "min_ms": 1e3 * min(wall),
            "cpu_median_ms": 1e3 * statistics.median(cpu)}


def compare(ours, cpp, ours_mask=None, cpp_mask=None, relative=False):
    """Max difference on jointly valid pixels and the mask disagreement."""
    out = {}
    if ours_mask is not None:
        both = ours_mask & cpp_mask
        out["mask_mismatch_fraction"] = float((ours_mask != cpp_mask).mean())
        out["jointly_valid"] = int(both.sum())
    else:
        both = np.ones(ours.shape[:2], bool)
    a = ours[both].astype(np.float64)
    b = cpp[both].astype(np.float64)
    diff = np.abs(a - b)
    if relative:
        diff = diff / np.maximum(np.abs(b), 1e-30)
        out["max_rel_diff"] = float(diff.max()) if diff.size else 0.0
    else:
        out["max_abs_diff"] = float(diff.max()) if diff.size else 0.0
    return out


# --- depth + pose -> flow ---------------------------------------------------

def depth_flow_scene(scene):
    def cam(c):
        k = c["K"]
        return {"model": "pinhole", "width": c["width"], "height": c["height"],
                "fx": k[0][0], "fy": k[1][1], "cx": k[0][2], "cy": k[1][2]}
    return {"camera0": cam(scene["camera0"]), "camera1": cam(scene["camera1"]),
            "cam1_from_cam0": {"rotation": scene["R_10"],
                               "translation": scene["t_10"]},
            "depth_kind": "planar_z",
            "occlusion_threshold": scene["occlusion_threshold"]}


def depth_flow_naive(scene, depth0, depth1):
    k0 = np.array(scene["camera0"]["K"], np.float64)
    k1 = np.array(scene["camera1"]["K"], np.float64)
    r = np.array(scene["R_10"], np.float64)
    t = np.array(scene["t_10"], np.float64)
    h, w = depth0.shape
    h1, w1 = depth1.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    pix = np.stack([xs, ys, np.ones_like(xs)], axis=-1)
    rays = pix @ np.linalg.inv(k0).T
    z0 = depth0.astype(np.float64)
    x0 = rays * (z0 / rays[..., 2])[..., None]
    x1 = x0 @ r.T + t
    p = x1 @ k1.T
    u = p[..., 0] / p[..., 2]
    v = p[..., 1] / p[..., 2]
    valid = np.isfinite(z0) & (z0 > 0) & (x1[..., 2] > 0)
    valid &= (u >= 0) & (u <= w1 - 1) & (v >= 0) & (v <= h1 - 1)
    target = depth1.astype(np.float64)
    target = np.where(np.isfinite(target) & (target > 0), target, np.nan)
    ui = np.clip(np.nan_to_num(np.floor(u)), 0, w1 - 1).astype(int)
    vi = np.clip(np.nan_to_num(np.floor(v)), 0, h1 - 1).astype(int)
    best = np.full(u.shape, np.nan)
    gap = np.full(u.shape, np.inf)
    for dy in (0, 1):
        for dx in (0, 1):
            yy, xx = vi + dy, ui + dx
            inside = (yy < h1) & (xx < w1)
            cand = np.where(inside, target[np.minimum(yy, h1 - 1),
                                           np.minimum(xx, w1 - 1)], np.nan)
            g = np.abs(cand - x1[..., 2])
            take = g < gap
            best = np.where(take, cand, best)
            gap = np.where(take, g, gap)
    valid &= np.abs(best - x1[..., 2]) <= scene["occlusion_threshold"] * best
    flow = np.zeros((h, w, 2), np.float32)
    flow[..., 0] = np.where(valid, u - xs, 0)
    flow[..., 1] = np.where(valid, v - ys, 0)
    return flow, valid


# --- Hypersim distance -> planar depth ---------------------------------------

class DistanceToPlanar:
    def __init__(self, scene, shape):
        m = np.array(scene["hypersim_ray_from_pixel"], np.float64)
        self.m = [[F32(m[r, c]) for c in range(3)] for r in range(3)]
        h, w = shape
        ys, xs = np.mgrid[0:h, 0:w]
        self.xs, self.ys = xs.astype(F32), ys.astype(F32)
        self.buf = [np.empty(shape, F32) for _ in range(4)]

    def __call__(self, distance):
        rx, ry, rz, tmp = self.buf
        m, xs, ys = self.m, self.xs, self.ys
        for row, out in zip(m, (rx, ry, rz)):
            np.multiply(xs, row[0], out=out)
            np.multiply(ys, row[1], out=tmp)
            out += tmp
            out += row[2]
        z = rz / np.sqrt(rx * rx + ry * ry + rz * rz)
        z *= distance
        return z


def distance_to_planar_naive(scene, distance):
    m = np.array(scene["hypersim_ray_from_pixel"], np.float64)
    h, w = distance.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    rays = np.stack([xs, ys, np.ones_like(xs)], axis=-1) @ m.T
    return (distance * rays[..., 2] / np.linalg.norm(rays, axis=-1)).astype(
        np.float32)


# --- disparity -> flow --------------------------------------------------------

def disparity_flow_fast(disparity, max_disparity):
    valid = disparity > 0
    valid &= disparity < F32(max_disparity)
    flow = np.zeros(disparity.shape + (2,), F32)
    np.negative(disparity, out=flow[..., 0], where=valid)
    return flow, valid


def disparity_flow_naive(disparity, max_disparity):
    d = disparity.astype(np.float64)
    valid = np.isfinite(d) & (d > 0) & (d < max_disparity)
    flow = np.stack([np.where(valid, -d, 0.0), np.zeros_like(d)], axis=-1)
    return flow.astype(np.float32), valid


# --- backward warp ------------------------------------------------------------

class Warp:
    def __init__(self, shape):
        h, w = shape
        ys, xs = np.mgrid[0:h, 0:w]
        self.xs, self.ys = xs.astype(F32), ys.astype(F32)

    def __call__(self, image1, flow):
        h1, w1 = image1.shape[:2]
        tx = flow[..., 0] + self.xs
        ty = flow[..., 1] + self.ys
        in_view = tx >= 0
        in_view &= tx <= F32(w1 - 1)
        in_view &= ty >= 0
        in_view &= ty <= F32(h1 - 1)
        np.copyto(tx, 0, where=~in_view)
        np.copyto(ty, 0, where=~in_view)
        x0 = tx.astype(np.intp)        # >= 0: truncation == floor
        y0 = ty.astype(np.intp)
        ax = (tx - x0)[..., None]
        ay = (ty - y0)[..., None]
        x1 = np.minimum(x0 + 1, w1 - 1)  # weight ax is 0 where clamped
        y1 = np.minimum(y0 + 1, h1 - 1)
        img = image1.astype(F32)
        top = img[y0, x0]
        top += ax * (img[y0, x1] - top)
        bottom = img[y1, x0]
        bottom += ax * (img[y1, x1] - bottom)
        top += ay * (bottom - top)
        top[~in_view] = 0
        return top, in_view


def warp_naive(image1, flow):
    h1, w1 = image1.shape[:2]
    h, w = flow.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    tx = xs + flow[..., 0].astype(np.float64)
    ty = ys + flow[..., 1].astype(np.float64)
    in_view = (tx >= 0) & (tx <= w1 - 1) & (ty >= 0) & (ty <= h1 - 1)
    tx = np.where(in_view, tx, 0)
    ty = np.where(in_view, ty, 0)
    x0 = np.floor(tx).astype(int)
    y0 = np.floor(ty).astype(int)
    x1 = np.minimum(x0 + 1, w1 - 1)
    y1 = np.minimum(y0 + 1, h1 - 1)
    ax = (tx - x0)[..., None]
    ay = (ty - y0)[..., None]
    img = image1.astype(np.float64)
    value = ((1 - ay) * ((1 - ax) * img[y0, x0] + ax * img[y0, x1]) +
             ay * ((1 - ax) * img[y1, x0] + ax * img[y1, x1]))
    value[~in_view] = 0
    return value.astype(np.float32), in_view


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--inputs", required=True)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--min-seconds", type=float, default=0.0)
    args = parser.parse_args()
    d = args.inputs

    def load(name):
        return np.load(os.path.join(d, name))

    with open(os.path.join(d, "scene.json")) as f:
        scene = json.load(f)
    depth0, depth1 = load("depth0.npy"), load("depth1.npy")
    distance, disparity = load("distance.npy"), load("disparity.npy")
    image1, warp_flow = load("image1.npy"), load("warp_flow.npy")
    n = args.repeats
    min_s = args.min_seconds
    kernels = {}

    fast = DepthToFlow(depth_flow_scene(scene))
    flow, valid = fast(depth0, depth1)
    naive_flow, naive_valid = depth_flow_naive(scene, depth0, depth1)
    cpp_flow, cpp_valid = load("cpp_flow.npy"), load("cpp_valid.npy") != 0
    kernels["depth_pose_to_flow"] = {
        "fast": timed(lambda: fast(depth0, depth1), n, min_s),
        "naive": timed(lambda: depth_flow_naive(scene, depth0, depth1),
                       n, min_s),
        "agreement": compare(flow, cpp_flow, valid, cpp_valid),
        "naive_agreement": compare(naive_flow, cpp_flow, naive_valid, cpp_valid),
    }

    planar = DistanceToPlanar(scene, distance.shape)
    cpp_planar = load("cpp_planar.npy")
    kernels["distance_to_planar"] = {
        "fast": timed(lambda: planar(distance), n, min_s),
        "naive": timed(lambda: distance_to_planar_naive(scene, distance),
                       n, min_s),
        "agreement": compare(planar(distance), cpp_planar, relative=True),
        "naive_agreement": compare(distance_to_planar_naive(scene, distance),
                                   cpp_planar, relative=True),
    }

    max_d = scene["max_disparity"]
    cpp_dflow = load("cpp_disparity_flow.npy")
    cpp_dvalid = load("cpp_disparity_valid.npy") != 0
    f_flow, f_valid = disparity_flow_fast(disparity, max_d)
    n_flow, n_valid = disparity_flow_naive(disparity, max_d)
    kernels["disparity_to_flow"] = {
        "fast": timed(lambda: disparity_flow_fast(disparity, max_d), n, min_s),
        "naive": timed(lambda: disparity_flow_naive(disparity, max_d), n, min_s),
        "agreement": compare(f_flow, cpp_dflow, f_valid, cpp_dvalid),
        "naive_agreement": compare(n_flow, cpp_dflow, n_valid, cpp_dvalid),
    }

    warp = Warp(warp_flow.shape[:2])
    cpp_warp = load("cpp_warp.npy")
    cpp_in_view = load("cpp_warp_in_view.npy") != 0
    w_img, w_in = warp(image1, warp_flow)
    nw_img, nw_in = warp_naive(image1, warp_flow)
    kernels["backward_warp"] = {
        "fast": timed(lambda: warp(image1, warp_flow), n, min_s),
        "naive": timed(lambda: warp_naive(image1, warp_flow), n, min_s),
        "agreement": compare(w_img, cpp_warp, w_in, cpp_in_view),
        "naive_agreement": compare(nw_img, cpp_warp, nw_in, cpp_in_view),
    }

    print(json.dumps({"info": {"numpy_version": np.__version__,
                               "python": sys.version.split()[0],
                               "executable": sys.executable,
                               "repeats": n,
                               "min_seconds": min_s},
                      "kernels": kernels}, indent=1))


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Float32 numpy implementation of depth + pose -> flow with the occlusion test.

The same math as panconvert::DepthPoseToFlow (core/depth_flow.h, DESIGN.md §2)
for pinhole cameras and planar depth, written to be fast: per-pixel rays and
the ray-to-pixel products are precomputed once per camera pair (outside the
timed region), the per-call work is vectorised float32 with in-place ufuncs
and no Python loop over pixels.

  X0 = depth0 * ray0 / ray0.z,  X1 = R X0 + t,  h = K1 X1,  p1 = h.xy / h.z
  valid: depth0 finite and > 0, X1.z > 0, 0 <= x1 <= W1-1, 0 <= y1 <= H1-1,
  and not occluded: among the (up to 4) pixels of depth1 around p1 with
  finite positive depth, the one closest to z1 = X1.z decides; occluded when
  |z1_map - z1| / z1_map > threshold (or when there is none).

Usage: depth_flow_numpy.py --inputs DIR [--repeats N] [--json]
DIR holds what depth_flow_benchmark --write_inputs=DIR writes: depth0.npy,
depth1.npy, scene.json and the C++ result cpp_flow.npy, cpp_valid.npy (used
only for the agreement check). Timing: time.perf_counter around one call,
median (and min) over --repeats calls after one warm-up call; the median
process CPU time (time.process_time) is reported too, as it is less affected
by other jobs on a shared machine.
"""

import os

# Single-threaded numpy (elementwise ufuncs are single-threaded anyway; this
# pins any BLAS/OpenMP pool too). Must happen before numpy is imported.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

F32 = np.float32


def pinhole_k(camera):
    if camera["model"] != "pinhole":
        raise ValueError("only pinhole cameras: " + camera["model"])
    return np.array([[camera["fx"], 0.0, camera["cx"]],
                     [0.0, camera["fy"], camera["cy"]],
                     [0.0, 0.0, 1.0]])


class DepthToFlow:
    """Precomputed per-pixel planes for one camera pair and pose."""

    def __init__(self, scene):
        cam0, cam1 = scene["camera0"], scene["camera1"]
        self.w0, self.h0 = cam0["width"], cam0["height"]
        self.w1, self.h1 = cam1["width"], cam1["height"]
        self.threshold = F32(scene["occlusion_threshold"])
        if scene["depth_kind"] != "planar_z":
            raise ValueError("only planar_z depth")
        k0, k1 = pinhole_k(cam0), pinhole_k(cam1)
        rotation = np.array(scene["cam1_from_cam0"]["rotation"], dtype=np.float64)
        translation = np.array(scene["cam1_from_cam0"]["translation"],
                               dtype=np.float64)
        ray_from_pixel = np.linalg.inv(k0)
        # h = K1 (R X0 + t) = depth0 * (K1 R ray0 / ray0.z) + K1 t.
        m = k1 @ rotation @ ray_from_pixel            # pixel0 -> h per unit ray
        b = k1 @ translation
        # For a pinhole K1 (third row 0 0 1), X1.z == h.z: no separate plane.
        if not np.array_equal(k1[2], [0.0, 0.0, 1.0]):
            raise ValueError("K1's third row must be (0, 0, 1)")
        ys, xs = np.mgrid[0:self.h0, 0:self.w0].astype(np.float64)
        ray_z = ray_from_pixel[2, 0] * xs + ray_from_pixel[2, 1] * ys + \
            ray_from_pixel[2, 2]
        # Per-pixel planes (float32, C-contiguous): P_c = (m p0)_c / ray0.z.
        self.planes = [((m[c, 0] * xs + m[c, 1] * ys + m[c, 2]) / ray_z).astype(F32)
                       for c in range(3)]
        self.offset = [F32(v) for v in b]
        self.xs = xs.astype(F32)
        self.ys = ys.astype(F32)
        n = self.h0 * self.w0
        # Scratch buffers reused by every call (in-place ufuncs).
        self.buf = {name: np.empty((self.h0, self.w0), F32)
                    for name in ("hx", "hy", "hz", "best_v", "best_g", "gap",
                                 "val")}
        self.mask = {name: np.empty((self.h0, self.w0), bool)
                     for name in ("tmp", "take")}
        self.idx = np.empty(n, np.intp)
        self.idx2 = np.empty(n, np.intp)

    def padded_target(self, depth1):
        """depth1 with invalid values as NaN and a NaN column and row appended,
        so that the neighbours x0 + 1 == W1 and y0 + 1 == H1 read NaN."""
        padded = np.full((self.h1 + 1, self.w1 + 1), np.nan, F32)
        # Copy only finite positive depth (NaN compares false).
        ok = depth1 > 0
        ok &= depth1 < np.inf
        np.copyto(padded[:self.h1, :self.w1], depth1, where=ok)
        return padded.reshape(-1)

    def __call__(self, depth0, depth1):
        """Returns (flow H x W x 2 float32, valid H x W bool)."""
        b = self.buf
        hx, hy, hz = b["hx"], b["hy"], b["hz"]
        px, py, pz = self.planes
        ox, oy, oz = self.offset
        w1, h1 = self.w1, self.h1

        np.multiply(depth0, px, out=hx)
        hx += ox
        np.multiply(depth0, py, out=hy)
        hy += oy
        np.multiply(depth0, pz, out=hz)
        hz += oz                            # hz == z1 == X1.z (pinhole K1)

        # Valid so far: depth0 finite and > 0, in front of camera 1.
        valid = depth0 > 0
        tmp = self.mask["tmp"]
        np.less(depth0, np.inf, out=tmp)
        valid &= tmp
        np.greater(hz, 0, out=tmp)
        valid &= tmp

        # p1 = h.xy / h.z (in place: hx -> x1, hy -> y1).
        inv = b["val"]
        np.divide(F32(1), hz, out=inv)
        hx *= inv
        hy *= inv
        x1, y1 = hx, hy
        # In view (NaN compares false).
        np.greater_equal(x1, 0, out=tmp)
        valid &= tmp
        np.less_equal(x1, F32(w1 - 1), out=tmp)
        valid &= tmp
        np.greater_equal(y1, 0, out=tmp)
        valid &= tmp
        np.less_equal(y1, F32(h1 - 1), out=tmp)
        valid &= tmp

        # Occlusion: neighbours (x0, y0), (x0+1, y0), (x0, y0+1), (x0+1, y0+1)
        # of p1 in the padded target. Clamp (NaN -> 0) only to index safely;
        # those pixels are already invalid.
        target = self.padded_target(depth1)
        gap, best_v, best_g = b["gap"], b["best_v"], b["best_g"]
        # Flat index y0 * (W1 + 1) + x0 (truncation == floor, values >= 0).
        np.fmax(x1, 0, out=gap)
        np.fmin(gap, F32(w1 - 1), out=gap)
        idx = self.idx
        np.copyto(idx, gap.reshape(-1), casting="unsafe")
        np.fmax(y1, 0, out=gap)
        np.fmin(gap, F32(h1 - 1), out=gap)
        idx2 = self.idx2
        np.copyto(idx2, gap.reshape(-1), casting="unsafe")
        idx2 *= w1 + 1
        idx += idx2

        take = self.mask["take"]
        val = b["val"]
        best_v.fill(np.nan)
        best_g.fill(np.inf)
        stride = w1 + 1
        for offset in (0, 1, stride, stride + 1):   # 4 neighbours, not pixels
            # mode='clip': no buffered bounds check (indices are in range).
            np.take(target[offset:], idx, out=val.reshape(-1), mode="clip")
            np.subtract(val, hz, out=gap)
            np.abs(gap, out=gap)
            np.less(gap, best_g, out=take)          # NaN (invalid) -> False
            np.copyto(best_v, val, where=take)
            np.copyto(best_g, gap, where=take)
        # Visible iff |best - z1| <= threshold * best (NaN -> occluded).
        np.multiply(best_v, self.threshold, out=val)
        np.subtract(best_v, hz, out=gap)
        np.abs(gap, out=gap)
        np.less_equal(gap, val, out=tmp)
        valid &= tmp

        flow = np.zeros((self.h0, self.w0, 2), F32)
        np.subtract(x1, self.xs, out=flow[..., 0], where=valid)
        np.subtract(y1, self.ys, out=flow[..., 1], where=valid)
        return flow, valid


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--inputs", required=True,
                        help="directory written by depth_flow_benchmark")
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--json", action="store_true",
                        help="print one JSON document")
    args = parser.parse_args()

    with open(os.path.join(args.inputs, "scene.json")) as f:
        scene = json.load(f)
    depth0 = np.load(os.path.join(args.inputs, "depth0.npy"))
    depth1 = np.load(os.path.join(args.inputs, "depth1.npy"))
    assert depth0.dtype == F32 and depth1.dtype == F32

    kernel = DepthToFlow(scene)
    flow, valid = kernel(depth0, depth1)            # warm-up
    times = []
    cpu_times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        cpu_start = time.process_time()
        flow, valid = kernel(depth0, depth1)
        cpu_times.append(time.process_time() - cpu_start)
        times.append(time.perf_counter() - start)

    report = {
        "numpy_version": np.__version__,
        "python": sys.version.split()[0],
        "repeats": args.repeats,
        "median_ms": 1e3 * statistics.median(times),
        "min_ms": 1e3 * min(times),
        # Process CPU time: robust against other jobs on a shared machine.
        "cpu_median_ms": 1e3 * statistics.median(cpu_times),
        "valid_fraction": float(valid.mean()),
    }
    cpp_flow_path = os.path.join(args.inputs, "cpp_flow.npy")
    if os.path.exists(cpp_flow_path):
        cpp_flow = np.load(cpp_flow_path)
        cpp_valid = np.load(os.path.join(args.inputs, "cpp_valid.npy")) != 0
        both = valid & cpp_valid
        diff = np.abs(flow[both] - cpp_flow[both]) if both.any() else np.zeros(1)
        report["agreement"] = {
            "max_abs_diff_px": float(diff.max()),
            "mean_abs_diff_px": float(diff.mean()),
            "jointly_valid": int(both.sum()),
            "valid_mismatch": int((valid != cpp_valid).sum()),
            "valid_mismatch_fraction": float((valid != cpp_valid).mean()),
            "only_numpy_valid": int((valid & ~cpp_valid).sum()),
            "only_cpp_valid": int((cpp_valid & ~valid).sum()),
            "invalid_flow_nonzero_cpp": int(np.count_nonzero(cpp_flow[~cpp_valid])),
        }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"numpy {report['numpy_version']} float32, 1 thread: median "
              f"{report['median_ms']:.2f} ms, min {report['min_ms']:.2f} ms, CPU "
              f"{report['cpu_median_ms']:.2f} ms over {args.repeats} runs; valid fraction {report['valid_fraction']:.4f}")
        if "agreement" in report:
            a = report["agreement"]
            print(f"vs C++: max |flow diff| {a['max_abs_diff_px']:.3g} px on "
                  f"{a['jointly_valid']} jointly valid pixels; valid masks differ "
                  f"at {a['valid_mismatch']} pixels ({a['only_numpy_valid']} only "
                  f"numpy, {a['only_cpp_valid']} only C++)")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""The peer of `panconvert bench`'s end-to-end cases: what a user would write
instead of panconvert, run on the same synthetic tree for the same number of
samples (docs/benchmarks.md).

  flow    FlyingThings3D through torchvision.datasets.FlyingThings3D (clean
          pass, both cameras, both directions: the samples panconvert's
          `--tasks flow` converts);
  flow-chairs  FlyingChairs through torchvision.datasets.FlyingChairs
          (train pairs, then val pairs, as panconvert orders them);
  stereo  CREStereo through torchvision.datasets.CREStereo (left to right
          from the class, right to left from its right disparity);
  posed   Hypersim with h5py + numpy: flow from ray distance + pose for the
          pairs panconvert selected (--pairs, one JSON metadata line each).

Each sample is written into one tar as the members panconvert writes: the
source image bytes, KEY.flow.npy (float32 H x W x 2, invalid = 0),
KEY.valid.png (8-bit, 255 = valid) and KEY.json, hashing every byte written
with SHA-256; the tar is fsynced and renamed into place. Prints one JSON
object: {"peer", "samples", "bytes", "sha256"}, or {"skipped": reason} (exit 0) when
a module the kind needs is not importable.
"""

import argparse
import csv
import hashlib
import io
import itertools
import json
import os
import sys
import tarfile

# The module each kind needs first: its absence is a skip, not a failure.
REQUIRED = {"flow": ["torchvision", "numpy", "PIL"],
            "flow-chairs": ["torchvision", "numpy", "PIL"],
            "stereo": ["torchvision", "numpy", "PIL"],
            "posed": ["h5py", "numpy", "PIL"]}

# Hypersim's relative occlusion threshold on ray distance (panconvert's
# posed default).
OCCLUSION_THRESHOLD = 0.01


def missing_module(kind):
    """The first module of REQUIRED[kind] that does not import, as a reason."""
    for name in REQUIRED[kind]:
        try:
            __import__(name)
        except Exception as e:  # noqa: BLE001 (any failure to import)
            return "%s not importable: %s" % (name, e)
    return None


def peer_name(kind):
    """"torchvision 0.14.1" or "h5py 3.7.0 + numpy 1.24.2": what ran."""
    names = [n for n in REQUIRED[kind] if n != "PIL"]
    if kind != "posed":
        names = names[:1]
    return " + ".join("%s %s" % (n, sys.modules[n].__version__)
                      for n in names)


class HashingFile:
    """A file that hashes (SHA-256) and counts every byte written to it."""

    def __init__(self, f):
        self.f = f
        self.sha = hashlib.sha256()
        self.size = 0

    def write(self, data):
        self.sha.update(data)
        self.size += len(data)
        return self.f.write(data)

    def tell(self):
        return self.size


class TarWriter:
    """One tar written to PATH.tmp, fsynced and renamed to PATH on close."""

    def __init__(self, path):
        self.path = path
        self.raw = open(path + ".tmp", "wb")
        self.file = HashingFile(self.raw)
        self.tar = tarfile.open(fileobj=self.file, mode="w",
                                format=tarfile.USTAR_FORMAT)

    def add(self, name, data):
        info = tarfile.TarInfo(name)
        info.size = len(data)
        self.tar.addfile(info, io.BytesIO(data))

    def close(self):
        self.tar.close()
        self.raw.flush()
        os.fsync(self.raw.fileno())
        self.raw.close()
        os.replace(self.path + ".tmp", self.path)


def encode_sample(key, img0_path, img1_path, flow, valid, sources):
    """The members of one sample: (name, bytes) in panconvert's order."""
    import numpy as np
    from PIL import Image

    flow = np.where(valid[..., None], flow, 0).astype("<f4")
    flow_npy = io.BytesIO()
    np.save(flow_npy, np.ascontiguousarray(flow))
    valid_png = io.BytesIO()
    Image.fromarray(valid.astype(np.uint8) * 255, mode="L").save(
        valid_png, format="PNG")
    members = []
    for name, path in (("img0", img0_path), ("img1", img1_path)):
        with open(path, "rb") as f:
            ext = os.path.splitext(path)[1].lower().lstrip(".")
            members.append(("%s.%s.%s" % (key, name, ext), f.read()))
    members.append((key + ".flow.npy", flow_npy.getvalue()))
    members.append((key + ".valid.png", valid_png.getvalue()))
    meta = {"key": key, "sources": sources}
    members.append((key + ".json", json.dumps(meta).encode()))
    return members


def bounded(flow):
    """Finite flow within twice the image width (panconvert's bound)."""
    import numpy as np

    bound = 2.0 * flow.shape[1]
    return np.isfinite(flow).all(-1) & (np.abs(flow) < bound).all(-1)


def staged_root(root, name, scratch):
    """torchvision wants a parent folder holding <name>/...: a folder
    "staged" in `scratch` with <name> linked to `root` (the dataset's folder
    as panconvert takes it)."""
    staged = os.path.join(scratch, "staged")
    os.makedirs(staged, exist_ok=True)
    link = os.path.join(staged, name)
    if os.path.islink(link):
        os.remove(link)
    os.symlink(os.path.abspath(root), link)
    return staged


def relative(paths, root):
    return [os.path.relpath(p, root) for p in paths]


def key_of(*parts):
    text = "_".join(parts).lower()
    return "".join(c if c.isalnum() else "_" for c in text)


def flow_samples(args, scratch):
    """FlyingThings3D: (key, img0, img1, flow, valid, sources) per sample."""
    from torchvision.datasets import FlyingThings3D

    staged = staged_root(args.root, "FlyingThings3D", scratch)
    base = os.path.join(staged, "FlyingThings3D")
    ds = FlyingThings3D(staged, split="train", pass_name="clean",
                        camera="both")
    for i in range(len(ds)):
        _, _, flow = ds[i]  # decoded images and (2, H, W) flow
        flow = flow.transpose(1, 2, 0)
        img0, img1 = ds._image_list[i]
        # .../frames_cleanpass/TRAIN/A/0000/left/0006.png
        parts = os.path.normpath(img0).split(os.sep)
        key = key_of("flyingthings3d", *parts[-5:-2], "clean", parts[-2],
                     parts[-1][:-4], os.path.basename(img1)[:-4])
        sources = relative([img0, img1, ds._flow_list[i]], base)
        yield key, img0, img1, flow, bounded(flow), sources


def chairs_samples(args, scratch):
    """FlyingChairs: the train pairs, then the val pairs."""
    from torchvision.datasets import FlyingChairs

    staged = staged_root(args.root, "FlyingChairs", scratch)
    base = os.path.join(staged, "FlyingChairs")
    for split in ("train", "val"):
        ds = FlyingChairs(staged, split=split)
        for i in range(len(ds)):
            _, _, flow = ds[i]  # decoded images and (2, H, W) flow
            flow = flow.transpose(1, 2, 0)
            img0, img1 = ds._image_list[i]
            key = key_of("flyingchairs", os.path.basename(img0)[:5], "1", "2")
            sources = relative([img0, img1, ds._flow_list[i]], base)
            yield key, img0, img1, flow, bounded(flow), sources


def disparity_flow(disparity, sign):
    """Flow of a rectified pair from a (H, W) disparity: u = sign d, v = 0
    (sign -1 from the left image to the right one)."""
    import numpy as np

    flow = np.stack([sign * disparity, np.zeros_like(disparity)], axis=-1)
    return flow, (disparity > 0) & bounded(flow)


def stereo_samples(args, scratch):
    """CREStereo: left to right, then right to left, per stereo pair."""
    from torchvision.datasets import CREStereo

    staged = staged_root(args.root, "CREStereo", scratch)
    base = os.path.join(staged, "CREStereo")
    ds = CREStereo(staged)
    for i in range(len(ds)):
        _, _, disparity, _ = ds[i]  # decoded images, (1, H, W) disparity
        left, right = ds._images[i]
        left_disp, right_disp = ds._disparities[i]
        stem = key_of("crestereo", os.path.basename(
            os.path.dirname(left)), os.path.basename(left)[:-9])
        flow, valid = disparity_flow(disparity[0], -1)
        yield (stem + "_l2r", left, right, flow, valid,
               relative([left, right, left_disp], base))
        right_disparity, _ = ds._read_disparity(right_disp)
        flow, valid = disparity_flow(right_disparity[0], 1)
        yield (stem + "_r2l", right, left, flow, valid,
               relative([right, left, right_disp], base))


def read_hdf5(path):
    import h5py
    import numpy as np

    with h5py.File(path, "r") as f:
        return np.asarray(f["dataset"], dtype=np.float64)


def hypersim_cameras(root):
    """scene -> M_cam_from_uv (3 x 3) from metadata_camera_parameters.csv."""
    import numpy as np

    cameras = {}
    with open(os.path.join(root, "metadata_camera_parameters.csv")) as f:
        for row in csv.DictReader(f):
            cameras[row["scene_name"]] = np.array(
                [[float(row["M_cam_from_uv_%d%d" % (r, c)]) for c in range(3)]
                 for r in range(3)])
    return cameras


def meters_per_asset_unit(root, scene):
    with open(os.path.join(root, scene, "_detail", "metadata_scene.csv")) as f:
        for row in csv.DictReader(f):
            if row["parameter_name"] == "meters_per_asset_unit":
                return float(row["parameter_value"])
    raise ValueError("%s: no meters_per_asset_unit" % scene)


def hypersim_flow(distance0, distance1, m_cam_from_uv, pose0, pose1):
    """Flow from view 0 to view 1 and its validity (ray distances in m,
    poses (R world from camera, t in m)); OpenGL camera, uv in [-1, 1]."""
    import numpy as np

    h, w = distance0.shape
    x, y = np.meshgrid(np.arange(w, dtype=np.float64),
                       np.arange(h, dtype=np.float64))
    uv1 = np.stack([(x + 0.5) / w * 2 - 1, 1 - (y + 0.5) / h * 2,
                    np.ones_like(x)], axis=-1)
    rays = uv1 @ m_cam_from_uv.T
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    world = (distance0[..., None] * rays) @ pose0[0].T + pose0[1]
    cam1 = (world - pose1[1]) @ pose1[0]
    q = cam1 @ np.linalg.inv(m_cam_from_uv).T
    with np.errstate(divide="ignore", invalid="ignore"):
        x1 = (q[..., 0] / q[..., 2] + 1) / 2 * w - 0.5
        y1 = (1 - q[..., 1] / q[..., 2]) / 2 * h - 0.5
    flow = np.stack([x1 - x, y1 - y], axis=-1)
    valid = (np.isfinite(distance0) & (distance0 > 0) & (q[..., 2] > 0) &
             (x1 >= 0) & (x1 <= w - 1) & (y1 >= 0) & (y1 <= h - 1))
    xi = np.clip(np.rint(np.nan_to_num(x1)), 0, w - 1).astype(np.int64)
    yi = np.clip(np.rint(np.nan_to_num(y1)), 0, h - 1).astype(np.int64)
    target = distance1[yi, xi]
    with np.errstate(invalid="ignore"):
        seen = np.abs(np.linalg.norm(cam1, axis=-1) - target) <= \
            OCCLUSION_THRESHOLD * target
    return flow.astype(np.float32), valid & seen & bounded(flow)


def posed_samples(args, scratch):
    """Hypersim: the pairs of --pairs, depth and poses read with h5py."""
    cameras = hypersim_cameras(args.root)
    with open(args.pairs) as f:
        pairs = [json.loads(line) for line in f if line.strip()]
    for pair in pairs:
        scene, camera = pair["scene"], pair["camera"]
        images = os.path.join(args.root, scene, "images")
        detail = os.path.join(args.root, scene, "_detail", camera)
        scale = meters_per_asset_unit(args.root, scene)
        rotations = read_hdf5(
            os.path.join(detail, "camera_keyframe_orientations.hdf5"))
        positions = read_hdf5(
            os.path.join(detail, "camera_keyframe_positions.hdf5")) * scale
        frames = [int(pair["frame0"]), int(pair["frame1"])]
        jpgs = [os.path.join(images, "scene_%s_final_preview" % camera,
                             "frame.%04d.tonemap.jpg" % k) for k in frames]
        depths = [os.path.join(images, "scene_%s_geometry_hdf5" % camera,
                               "frame.%04d.depth_meters.hdf5" % k)
                  for k in frames]
        flow, valid = hypersim_flow(
            read_hdf5(depths[0]), read_hdf5(depths[1]), cameras[scene],
            (rotations[frames[0]], positions[frames[0]]),
            (rotations[frames[1]], positions[frames[1]]))
        yield (pair["key"], jpgs[0], jpgs[1], flow, valid,
               relative(jpgs + depths, args.root))


SAMPLES = {"flow": flow_samples, "flow-chairs": chairs_samples,
           "stereo": stereo_samples,
           "posed": posed_samples}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kind", choices=sorted(SAMPLES), required=True)
    parser.add_argument("--root", required=True, help="the dataset's folder")
    parser.add_argument("--samples", type=int, required=True)
    parser.add_argument("--out", required=True, help="the tar to write")
    parser.add_argument("--pairs", help="posed: one JSON metadata per line")
    args = parser.parse_args()
    if args.kind == "posed" and not args.pairs:
        parser.error("--kind posed needs --pairs")
    reason = missing_module(args.kind)
    if reason:
        print(json.dumps({"skipped": reason}))
        return 0
    scratch = os.path.dirname(os.path.abspath(args.out))
    writer = TarWriter(args.out)
    count = 0
    for sample in itertools.islice(SAMPLES[args.kind](args, scratch),
                                   args.samples):
        for name, data in encode_sample(*sample):
            writer.add(name, data)
        count += 1
    writer.close()
    print(json.dumps({"peer": peer_name(args.kind), "samples": count,
                      "bytes": writer.file.size,
                      "sha256": writer.file.sha.hexdigest()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())

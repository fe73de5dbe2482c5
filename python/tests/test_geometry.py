"""The geometry functions against the C++ conversions (a FlyingThings3D
stereo sample the reader converted from its PFM disparity) and against
closed-form cases with docs/conventions.md's conventions; argument checks
raise ValueError naming the argument."""
import os

import numpy as np
import pytest

import panconvert

K = np.array([[100.0, 0.0, 31.5], [0.0, 100.0, 23.5], [0.0, 0.0, 1.0]])


def read_pfm(path):
    """A PFM as float32 rows top to bottom (the file stores them bottom up)."""
    with open(path, "rb") as f:
        kind = f.readline().strip()
        width, height = map(int, f.readline().split())
        scale = float(f.readline())
        data = np.frombuffer(f.read(), "<f4" if scale < 0 else ">f4")
    channels = 3 if kind == b"PF" else 1
    image = data.reshape(height, width, channels)[::-1]
    return np.ascontiguousarray(image[:, :, 0].astype(np.float32))


def test_disparity_to_flow_equals_the_reader(things):
    root, _ = things
    ds = panconvert.open("flyingthings3d", root, tasks="stereo", limit=4)
    checked = 0
    for i in range(len(ds)):
        sample = ds[i]
        (pfm,) = [p for p in ds.describe(i)["source_paths"] if p.endswith(".pfm")]
        reference = "left" if sample["key"].endswith("_l2r") else "right"
        flow, valid = panconvert.disparity_to_flow(read_pfm(os.path.join(root, pfm)),
                                                   reference=reference)
        assert flow.tobytes() == sample["flow"].tobytes()
        assert valid.tobytes() == sample["valid"].tobytes()
        back = panconvert.flow_to_disparity(flow, reference=reference)
        assert np.array_equal(back[valid], read_pfm(os.path.join(root, pfm))[valid])
        checked += 1
    assert checked > 0


def test_disparity_signs():
    d = np.array([[2.0, 0.0], [-1.0, 3.5]], np.float32)
    flow, valid = panconvert.disparity_to_flow(d)
    assert flow[0, 0].tolist() == [-2.0, 0.0] and flow[1, 1].tolist() == [-3.5, 0.0]
    assert valid.tolist() == [[True, False], [False, True]]
    flow, valid = panconvert.disparity_to_flow(d, reference="right", zero_is_valid=True)
    assert flow[1, 1].tolist() == [3.5, 0.0] and valid[0, 1]


def test_depth_pose_to_flow_fronto_parallel_plane():
    # A plane at z = 2 seen by a camera moved by t = (-0.1, 0, 0) in cam0:
    # X1 = X0 + (-0.1, 0, 0), so u = fx * -0.1 / 2 = -5 px everywhere.
    depth = np.full((48, 64), 2.0, np.float32)
    T = np.eye(4)
    T[0, 3] = -0.1
    flow, valid = panconvert.depth_pose_to_flow(depth, K, K, T)
    inside = valid[:, 10:]
    assert inside.all() and not valid[:, :5].any()
    assert np.allclose(flow[:, 10:, 0], -5.0, atol=1e-5)
    assert np.all(flow[:, 10:, 1] == 0.0)
    # The occlusion test against a target depth that disagrees.
    far = np.full((48, 64), 3.0, np.float32)
    _, valid_far = panconvert.depth_pose_to_flow(depth, K, K, T, depth1=far)
    assert not valid_far.any()
    # Back to depth by least squares (large enough parallax for the gate).
    T[0, 3] = -1.0
    flow, valid = panconvert.depth_pose_to_flow(depth, K, K, T)
    z, z_valid = panconvert.flow_to_depth(flow, K, K, T, valid=valid)
    assert z_valid[valid].all() and np.allclose(z[z_valid], 2.0, rtol=1e-5)


def test_distance_to_planar():
    h, w = 48, 64
    y, x = np.mgrid[0:h, 0:w]
    ray = np.stack([(x - K[0, 2]) / K[0, 0], (y - K[1, 2]) / K[1, 1], np.ones((h, w))], -1)
    z = np.full((h, w), 2.5)
    distance = (z * np.linalg.norm(ray, axis=-1)).astype(np.float32)
    planar = panconvert.distance_to_planar(distance, K)
    assert planar.dtype == np.float32 and np.allclose(planar, 2.5, rtol=1e-6)


def test_warp_and_color():
    h, w = 20, 30
    image = np.zeros((h, w, 3), np.uint8)
    image[:, :, 0] = np.arange(w, dtype=np.uint8)[None, :]  # red = x
    image[:, :, 2] = 7
    flow = np.zeros((h, w, 2), np.float32)
    flow[:, :, 0] = 2.0
    warped, in_view = panconvert.warp(image, flow)
    assert in_view[:, : w - 2].all() and not in_view[:, w - 1].any()
    assert np.array_equal(warped[:, : w - 2, 0], image[:, 2:, 0].astype(np.float32))
    assert np.all(warped[:, : w - 2, 2] == 7.0)
    color = panconvert.flow_to_color(flow)
    assert color.shape == (h, w, 3) and color.dtype == np.uint8
    assert tuple(color[0, 0]) == (255, 0, 0)  # +u is red (RGB)


def test_check_conventions_on_a_sample(things):
    root, _ = things
    sample = panconvert.open("flyingthings3d", root, tasks="flow", limit=1)[0]
    good = panconvert.check_conventions(sample["img0"], sample["img1"],
                                        sample["flow"], sample["valid"])
    assert good["verdict"] in ("pass", "undecided") and len(good["alternatives"]) == 11
    flipped = sample["flow"].copy()
    flipped[:, :, 0] *= -1
    bad = panconvert.check_conventions(sample["img0"], sample["img1"], flipped,
                                       sample["valid"])
    if good["verdict"] == "pass":
        assert bad["verdict"] == "fail" and bad["most_likely"] == "u_flip"


def test_argument_checks_name_the_argument():
    flow = np.zeros((4, 5, 2), np.float32)
    with pytest.raises(ValueError, match="disparity: dtype"):
        panconvert.disparity_to_flow(np.zeros((4, 5), np.int32))
    with pytest.raises(ValueError, match=r"disparity: shape \(4, 5, 2\)"):
        panconvert.disparity_to_flow(flow)
    with pytest.raises(ValueError, match="flow: not C-contiguous"):
        panconvert.flow_to_disparity(np.zeros((5, 4, 2), np.float32).transpose(1, 0, 2))
    with pytest.raises(ValueError, match="reference"):
        panconvert.flow_to_disparity(flow, reference="up")
    with pytest.raises(ValueError, match="K1"):
        panconvert.depth_pose_to_flow(np.ones((4, 5), np.float32), K, np.eye(2), np.eye(4))
    bad_pose = np.eye(4)
    bad_pose[0, 0] = 2.0
    with pytest.raises(ValueError, match="T_10"):
        panconvert.depth_pose_to_flow(np.ones((4, 5), np.float32), K, K, bad_pose)
    with pytest.raises(ValueError, match="valid: shape"):
        panconvert.flow_to_color(flow, valid=np.ones((4, 5, 1), bool))
    with pytest.raises(ValueError, match="image1: dtype"):
        panconvert.warp(np.zeros((4, 5), np.float64), flow)


def test_tune_allocator_applies():
    assert panconvert.tune_allocator() is True


def test_depth_pose_to_flow_equals_the_posed_reader(tartanair):
    # The reader's flow of each posed pair from the same depth maps and the
    # K0, K1, T_10 and threshold its JSON records.
    ds = panconvert.open("tartanair", tartanair, tasks="posed", limit=4)
    assert len(ds) > 0
    for i in range(len(ds)):
        sample, meta = ds[i], ds[i]["meta"]
        depth0, depth1 = [np.load(os.path.join(tartanair, p))
                          for p in ds.describe(i)["source_paths"] if p.endswith(".npy")]
        assert meta["depth_kind"] == "planar_z"
        K0, K1, T = (np.array(meta[k]) for k in ("K0", "K1", "T_10"))
        flow, valid = panconvert.depth_pose_to_flow(
            depth0, K0, K1, T, depth1=depth1,
            occlusion_threshold=meta["occlusion_threshold"])
        assert flow.tobytes() == sample["flow"].tobytes(), sample["key"]
        assert valid.tobytes() == sample["valid"].tobytes(), sample["key"]
        z, z_valid = panconvert.flow_to_depth(flow, K0, K1, T, valid=valid)
        assert not (z_valid & ~valid).any()
        if z_valid.any():
            assert np.allclose(z[z_valid], depth0[z_valid], rtol=1e-3)

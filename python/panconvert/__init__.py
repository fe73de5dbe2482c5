"""panconvert from Python: the dataset readers, the shards and the exact
geometry of the C++ toolkit (docs/python.md).

    import panconvert
    ds = panconvert.open("flyingthings3d", "/data/FlyingThings3D", tasks="flow")
    sample = ds[0]   # {"img0", "img1", "flow", "valid", "meta", "key"}

Samples are converted on the fly by the code that writes shards: the arrays
equal the shard members of the same sample bit for bit.
"""
from panconvert._core import (
    InputError,
    check_conventions,
    datasets,
    depth_pose_to_flow,
    disparity_to_flow,
    distance_to_planar,
    flow_to_color,
    flow_to_depth,
    flow_to_disparity,
    tune_allocator,
    warp,
)
from panconvert._dataset import Dataset, open  # noqa: A004 (panconvert.open)
from panconvert._shards import ShardDataset

__all__ = [
    "Dataset", "InputError", "ShardDataset", "check_conventions", "datasets",
    "depth_pose_to_flow", "disparity_to_flow", "distance_to_planar",
    "flow_to_color", "flow_to_depth", "flow_to_disparity", "open",
    "tune_allocator", "warp",
]

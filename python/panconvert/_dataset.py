"""panconvert.open(): a dataset in its native layout as a map-style dataset
(a torch.utils.data.Dataset when torch is installed)."""
import os

from panconvert import _core

try:  # optional: only the base class, so that DataLoader accepts it
    from torch.utils.data import Dataset as _Base
except ImportError:  # pragma: no cover (torch absent)
    _Base = object

ON_ERROR = ("fail", "skip")


class Dataset(_Base):
    """The samples of one reader over a dataset root.

    ds[i] / ds[key] -> {"key", "img0", "img1" (uint8 (H, W, 3) RGB), "flow"
    (float32 (H, W, 2)), "valid" (bool (H, W)), "meta" (the shard's
    KEY.json)}. A bad sample raises panconvert.InputError naming the file,
    or with on_error="skip" gives {"key", "reject": {key, dataset, task,
    source_paths, reason}} (a line of the CLI's rejects.jsonl).

    The plan (enumeration, posed pair selection) is made once, here. Pickled
    (DataLoader with spawn), the dataset is reopened in the worker from its
    name, root and options; a forked worker keeps the plan of its parent.
    Conversions run on `threads` TBB threads (1: no thread is started, so
    forking is safe; 0: all cores).
    """

    def __init__(self, name, root, on_error="fail", threads=1, **options):
        if on_error not in ON_ERROR:
            raise ValueError(f"on_error: {on_error!r}, expected 'fail' or 'skip'")
        if "pass_" in options:  # `pass` is a keyword in Python
            options["pass"] = options.pop("pass_")
        self._args = (name, os.fspath(root), options, on_error, int(threads))
        self._open()

    def _open(self):
        name, root, options, on_error, threads = self._args
        self._reader = _core.Reader(name, root, options, on_error, threads)
        self._keys = None

    @property
    def name(self):
        return self._args[0]

    @property
    def root(self):
        return self._args[1]

    def __len__(self):
        return len(self._reader)

    def keys(self):
        """The sample keys in plan order (the shards' order)."""
        if self._keys is None:
            self._keys = self._reader.keys()
        return self._keys

    def index(self, key):
        return self._reader.index(key)

    def describe(self, i):
        """What the plan knows of sample i: key, dataset, task, group and
        source_paths (relative to the root), without converting it."""
        return self._reader.describe(self._position(i))

    def byte_options(self):
        """The options the plan records (plan.json's source options)."""
        return self._reader.byte_options()

    def _position(self, item):
        if isinstance(item, str):
            return self._reader.index(item)
        i = int(item)  # numpy and torch integers too
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(f"sample index {item} out of range ({len(self)} samples)")
        return i

    def __getitem__(self, item):
        return self._reader.get(self._position(item))

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    def __getstate__(self):
        return {"args": self._args}

    def __setstate__(self, state):
        self._args = state["args"]
        self._open()

    def __repr__(self):
        return f"panconvert.Dataset({self.name!r}, {self.root!r}, {len(self)} samples)"


def open(name, root, tasks=None, split=None, on_error="fail", threads=1,  # noqa: A001
         **reader_options):
    """The dataset `name` (panconvert.datasets()) under `root`, as shipped.

    tasks: "flow", "stereo", ... (a string with commas or a list; None =
    every task the reader offers); split: one of the reader's splits (None =
    all); reader_options: pass_ (or "pass"), camera, limit, seed,
    exclusion_file, split_file, follow_symlinks and the reader's own options
    (panconvert.datasets()[i]["options"]), as `panconvert NAME --root ...`
    takes them.
    """
    options = dict(reader_options)
    if tasks is not None:
        options["tasks"] = tasks
    if split is not None:
        options["split"] = split
    return Dataset(name, root, on_error=on_error, threads=threads, **options)

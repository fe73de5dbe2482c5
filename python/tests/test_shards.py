"""panconvert.ShardDataset over a corpus built by the CLI: a stage's
weighted mixture draws the same samples, in the same order, as the
pure-Python fallback of examples/corpus_loader.py, decoded to the same
arrays; stage=None yields every sample once."""
import itertools
import json
import os
import sys

import numpy as np
import pytest

import panconvert
from conftest import SYNTH_ARGS, run

SOURCE = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DATASETS = ("flyingchairs", "crestereo")


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("corpus")
    with open(os.path.join(SOURCE, "manifests", "synthetic-mini.json")) as f:
        recipe = json.load(f)
    recipe.pop("$schema", None)
    recipe["datasets"] = [d for d in recipe["datasets"] if d["name"] in DATASETS]
    for d in recipe["datasets"]:
        d["root"] = str(folder / "data" / d["name"])
        run("synth", d["name"], "--out", d["root"], *SYNTH_ARGS)
    path = folder / "recipe.json"
    path.write_text(json.dumps(recipe))
    out = str(folder / "corpus")
    run("build", str(path), "--out", out, "--progress", "none")
    return out


def fallback_loader():
    sys.path.insert(0, os.path.join(SOURCE, "examples"))
    try:
        import corpus_loader
    finally:
        sys.path.pop(0)
    return corpus_loader


def test_stage_mixture_matches_the_pure_python_loader(corpus):
    loader = fallback_loader()
    ours = list(itertools.islice(panconvert.ShardDataset(corpus, stage="stage2", seed=4), 30))
    theirs = list(itertools.islice(loader.WeightedCorpus(corpus, "stage2", seed=4), 30))
    assert [s["key"] for s in ours] == [s["key"] for s in theirs]
    assert len({s["meta"]["dataset"] for s in ours}) == len(DATASETS)
    for a, b in zip(ours, theirs):
        for field in ("img0", "img1", "flow", "valid"):
            assert a[field].dtype == b[field].dtype, field
            assert np.array_equal(a[field], b[field]), (a["key"], field)
        assert a["meta"] == b["meta"]
    # The example's own entry point takes the module when it imports.
    assert isinstance(loader.corpus_stream(corpus, "stage2", 4), panconvert.ShardDataset)


def test_one_pass_and_stage_errors(corpus):
    everything = panconvert.ShardDataset(os.path.join(corpus, "corpus.json"))
    keys = [s["key"] for s in everything]
    with open(os.path.join(corpus, "corpus.json")) as f:
        doc = json.load(f)
    assert len(keys) == len(set(keys)) == doc["num_samples"] == len(everything)
    shuffled = [s["key"] for s in panconvert.ShardDataset(corpus, shuffle=True, seed=1)]
    assert sorted(shuffled) == sorted(keys) and shuffled != keys
    with pytest.raises(ValueError, match="stage9"):
        panconvert.ShardDataset(corpus, stage="stage9")
    with pytest.raises(ValueError, match="not a corpus"):
        panconvert.ShardDataset(os.path.join(corpus, "flyingchairs"), stage="stage2")
    single = panconvert.ShardDataset(os.path.join(corpus, "flyingchairs"))
    assert {s["meta"]["dataset"] for s in single} == {"flyingchairs"}

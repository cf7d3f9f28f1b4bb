"""Extra Trees forests on disk as plain arrays: a format that cannot run code when read.

Stage folders travel: researchers share their ``reports/`` so that others can rebuild
a table without retraining. joblib (pickle) rebuilds whatever objects a file names, so
a forest received that way could run code as the reader, and a manifest's hashes do
not help against a folder rewritten on purpose. A fitted tree is nothing but arrays
(scikit-learn's ``Tree.__getstate__``: one record per node and the class fractions of
each node), so a forest is written as those arrays in one npz, read back with
``allow_pickle=False``, and its scalars (constructor parameters, class labels' count,
feature count) as JSON.

Rebuilding goes through ``Tree.__setstate__``: scikit-learn's own prediction code runs
on the very arrays the fitted forest held, so the predictions are bit-identical
(tests/test_forest_store.py checks it on real data). Before that, every node is
checked to point inside its tree, at a later node, on an existing feature: a crafted
file is refused in one sentence rather than sending the prediction code astray.

This module only stores and rebuilds fitted forests; fitting lives in
:mod:`fxdelay.learning.imitators`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.ensemble import ExtraTreesClassifier
from sklearn.tree import ExtraTreeClassifier
from sklearn.tree._tree import Tree

from fxdelay.common.integrity import DamagedFileError

#: The layout written here; a file of another layout is refused, not guessed at.
FORMAT = "fxdelay-forest-npz-1"
_LEAF = -1  # scikit-learn's TREE_LEAF: a leaf's children
_KEY_NONE = "all"  # the key of the one forest on the whole augmented state


def _key_name(key: int | None) -> str:
    return _KEY_NONE if key is None else str(int(key))


def save_forests(path: Path, forests: Mapping[int | None, ExtraTreesClassifier]) -> dict[str, Any]:
    """Write every tree of ``forests`` into the npz ``path``; return the JSON description
    (store it beside: :func:`load_forests` needs both)."""
    arrays: dict[str, np.ndarray] = {}
    described = []
    for i, (key, forest) in enumerate(forests.items()):
        states = [est.tree_.__getstate__() for est in forest.estimators_]
        arrays[f"f{i}_nodes"] = np.concatenate([s["nodes"] for s in states])
        arrays[f"f{i}_values"] = np.concatenate([s["values"] for s in states])
        arrays[f"f{i}_node_count"] = np.array([s["node_count"] for s in states], dtype=np.int64)
        arrays[f"f{i}_max_depth"] = np.array([s["max_depth"] for s in states], dtype=np.int64)
        arrays[f"f{i}_classes"] = np.asarray(forest.classes_)
        params = forest.get_params(deep=False)
        described.append(
            {
                "key": _key_name(key),
                "params": params,
                "n_features": int(forest.n_features_in_),
                "tree_random_state": [int(e.random_state) for e in forest.estimators_],
                "tree_max_features": [int(e.max_features_) for e in forest.estimators_],
            }
        )
    np.savez_compressed(path, allow_pickle=False, **arrays)
    return {"format": FORMAT, "forests": described}


def _check_tree(nodes: np.ndarray, n_features: int) -> bool:
    """Every split node's children lie inside the tree, after it; its feature exists."""
    idx = np.arange(len(nodes))
    left, right, feature = nodes["left_child"], nodes["right_child"], nodes["feature"]
    leaf = left == _LEAF
    split = ~leaf
    return bool(
        len(nodes) > 0
        and np.all(right[leaf] == _LEAF)
        and np.all((left[split] > idx[split]) & (left[split] < len(nodes)))
        and np.all((right[split] > idx[split]) & (right[split] < len(nodes)))
        and np.all((feature[split] >= 0) & (feature[split] < n_features))
    )


def _rebuild(desc: dict[str, Any], z: Any, i: int, n_jobs: int) -> ExtraTreesClassifier:
    params = {**desc["params"], "n_jobs": n_jobs}
    forest = ExtraTreesClassifier(**params)
    n_features = int(desc["n_features"])
    classes = z[f"f{i}_classes"]
    nodes, values = z[f"f{i}_nodes"], z[f"f{i}_values"]
    counts, depths = z[f"f{i}_node_count"], z[f"f{i}_max_depth"]
    seeds, max_features = desc["tree_random_state"], desc["tree_max_features"]
    if not len(counts) == len(depths) == len(seeds) == len(max_features) == params["n_estimators"]:
        raise ValueError("tree counts disagree")
    if int(counts.sum()) != len(nodes) or len(values) != len(nodes):
        raise ValueError("node counts disagree")
    tree_params = {p: params[p] for p in forest.estimator_params}
    n_classes = np.array([len(classes)], dtype=np.intp)
    estimators = []
    start = 0
    for count, depth, seed, mf in zip(counts, depths, seeds, max_features, strict=True):
        part = slice(start, start + int(count))
        start += int(count)
        if not _check_tree(nodes[part], n_features):
            raise ValueError("a node points outside its tree")
        tree = Tree(n_features, n_classes, 1)
        tree.__setstate__(
            {
                "max_depth": int(depth),
                "node_count": int(count),
                "nodes": np.ascontiguousarray(nodes[part]),
                "values": np.ascontiguousarray(values[part]),
            }
        )
        est = ExtraTreeClassifier(**{**tree_params, "random_state": int(seed)})
        est.tree_ = tree
        est.n_features_in_ = n_features
        est.n_outputs_ = 1
        est.classes_ = classes
        est.n_classes_ = n_classes[0]
        est.max_features_ = int(mf)
        estimators.append(est)
    forest.estimators_ = estimators
    forest.estimator_ = ExtraTreeClassifier()
    forest.classes_ = classes
    forest.n_classes_ = len(classes)
    forest.n_outputs_ = 1
    forest.n_features_in_ = n_features
    return forest


def load_forests(
    path: Path, description: dict[str, Any], n_jobs: int
) -> dict[int | None, ExtraTreesClassifier]:
    """The forests :func:`save_forests` wrote to ``path`` (its ``description`` from the
    JSON beside it), predicting with ``n_jobs`` threads. A file that is not what this
    module writes raises :class:`DamagedFileError` naming it; nothing in it is unpickled."""
    path = Path(path)
    if not isinstance(description, dict) or description.get("format") != FORMAT:
        raise DamagedFileError(path, f"it is not a forest in the {FORMAT} layout")
    out: dict[int | None, ExtraTreesClassifier] = {}
    try:
        with np.load(path, allow_pickle=False) as z:
            for i, desc in enumerate(description["forests"]):
                key = None if desc["key"] == _KEY_NONE else int(desc["key"])
                out[key] = _rebuild(desc, z, i, n_jobs)
    except (OSError, EOFError, ValueError, KeyError, TypeError, IndexError) as exc:
        raise DamagedFileError(
            path, f"its trees cannot be rebuilt ({type(exc).__name__}: {exc})"[:200]
        ) from None
    return out


def forest_description(path: Path) -> dict[str, Any]:
    """Read a forest's JSON description; :class:`DamagedFileError` naming it if unreadable."""
    try:
        d = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise DamagedFileError(path, f"it is not the JSON fxdelay wrote ({exc})") from None
    if not isinstance(d, dict):
        raise DamagedFileError(path, "it is not the JSON fxdelay wrote")
    return d


__all__ = ["FORMAT", "forest_description", "load_forests", "save_forests"]

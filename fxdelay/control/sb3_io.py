"""Stable-Baselines3 archives and replay buffers read without running code they carry.

An SB3 ``.zip`` keeps its weights as tensors (SB3 reads them with
``torch.load(weights_only=True)``), but some fields of its ``data`` entry (spaces, the
policy class, schedules, the last observation) are cloudpickled, and SB3 unpickles every
field its caller does not replace; ``save_replay_buffer`` is plain pickle. Both would run
whatever a crafted file names. So fxdelay never lets SB3 unpickle:

- :func:`load_sb3` decodes each pickled field itself, with an unpickler that builds only
  the types on :data:`TRUSTED` (numpy arrays and generators, gymnasium spaces, SB3's
  policy, buffer, schedule and train-frequency classes, a few torch activations), and
  hands every field to SB3 as a ``custom_objects`` entry, so SB3's own cloudpickle call
  never runs. A field that names anything else (the code of a cloudpickled function,
  as older SB3 versions wrote schedules) is replaced where the caller gives a value for
  it, else the file is refused (:class:`~fxdelay.common.integrity.UnsafeFileError`);
- replay buffers are saved as plain arrays in an npz (:func:`save_replay_buffer`).

See docs/security.md.
"""

from __future__ import annotations

import base64
import binascii
import importlib
import io
import json
import os
import pickle
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from fxdelay.common.integrity import DamagedFileError, UnsafeFileError

#: The only globals a pickled SB3 field may name: ``module -> names``. Each builds data
#: (arrays, spaces, small records) or is a class SB3 instantiates itself; none runs code
#: given by the file. Older numpy module names are read as the current ones.
TRUSTED: dict[str, frozenset[str]] = {
    k: frozenset(v)
    for k, v in {
        "builtins": {
            "bool",
            "bytearray",
            "bytes",
            "complex",
            "dict",
            "float",
            "frozenset",
            "int",
            "list",
            "set",
            "slice",
            "str",
            "tuple",
        },
        "collections": {"OrderedDict", "deque"},
        "numpy": {"dtype", "ndarray"},
        "numpy._core.multiarray": {"_reconstruct", "scalar"},
        "numpy._core.numeric": {"_frombuffer"},
        "numpy.random._pickle": {
            "__bit_generator_ctor",
            "__generator_ctor",
            "__randomstate_ctor",
        },
        "numpy.random._pcg64": {"PCG64", "PCG64DXSM"},
        "numpy.random._mt19937": {"MT19937"},
        "numpy.random.bit_generator": {"SeedSequence", "__pyx_unpickle_SeedSequence"},
        "gymnasium.spaces.box": {"Box"},
        "gymnasium.spaces.discrete": {"Discrete"},
        "gymnasium.spaces.multi_discrete": {"MultiDiscrete"},
        "gymnasium.spaces.multi_binary": {"MultiBinary"},
        "torch": {"device"},
        "torch.nn.modules.activation": {"ELU", "GELU", "LeakyReLU", "ReLU", "SiLU", "Tanh"},
        "stable_baselines3.common.type_aliases": {"TrainFreq", "TrainFrequencyUnit"},
        "stable_baselines3.common.utils": {
            "ConstantSchedule",
            "FloatSchedule",
            "LinearSchedule",
        },
        "stable_baselines3.common.buffers": {
            "DictReplayBuffer",
            "DictRolloutBuffer",
            "ReplayBuffer",
            "RolloutBuffer",
        },
        "stable_baselines3.common.policies": {
            "ActorCriticPolicy",
            "MultiInputActorCriticPolicy",
        },
        "stable_baselines3.sac.policies": {"MlpPolicy", "MultiInputPolicy", "SACPolicy"},
        "sb3_contrib.tqc.policies": {"MlpPolicy", "MultiInputPolicy", "TQCPolicy"},
    }.items()
}
_RENAMED = {
    "numpy.core.multiarray": "numpy._core.multiarray",
    "numpy.core.numeric": "numpy._core.numeric",
}


class _Untrusted(Exception):
    pass


class _TrustedUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        module = _RENAMED.get(module, module)
        if name not in TRUSTED.get(module, ()):
            raise _Untrusted(f"{module}.{name}")
        return getattr(importlib.import_module(module), name)


def trusted_loads(data: bytes) -> Any:
    """Unpickle ``data`` if it names only :data:`TRUSTED` globals; else ``_Untrusted``."""
    return _TrustedUnpickler(io.BytesIO(data)).load()


def custom_objects(path: Path, given: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Every pickled field of the SB3 archive ``path``, decoded by the trusted
    unpickler, as SB3 ``custom_objects`` (``given`` values win and replace fields that
    name untrusted code). :class:`UnsafeFileError` names a field that could not be
    decoded safely and was not given; :class:`DamagedFileError` a file that is no
    SB3 archive."""
    path = Path(path)
    out = dict(given or {})
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        raise DamagedFileError(path, f"not a Stable-Baselines3 archive ({exc})"[:200]) from None
    for key, item in data.items():
        if key in out or not (isinstance(item, dict) and ":serialized:" in item):
            continue
        try:
            out[key] = trusted_loads(base64.b64decode(item[":serialized:"]))
        except _Untrusted as exc:
            raise UnsafeFileError(
                path,
                f"its field {key!r} would unpickle {exc}, which fxdelay does not trust; "
                "never unpickled",
            ) from None
        except (pickle.UnpicklingError, binascii.Error, EOFError, ValueError, TypeError) as exc:
            raise DamagedFileError(path, f"its field {key!r} is unreadable ({exc})"[:200]) from None
    return out


def load_sb3(cls: Any, path: Path, given: Mapping[str, Any] | None = None, **kwargs: Any) -> Any:
    """``cls.load(path, **kwargs)`` (an SB3 algorithm class) with every pickled field
    decoded by :func:`custom_objects`, so that SB3 unpickles nothing itself."""
    return cls.load(path, custom_objects=custom_objects(path, given), **kwargs)


#: The arrays of an SB3 replay buffer (``next_observations`` is None when it saves memory).
_BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def save_replay_buffer(buffer: Any, path: Path) -> None:
    """The replay buffer's arrays and write position as an npz (written via a temporary
    file and a rename), instead of SB3's pickle."""
    path = Path(path)
    arrays = {k: getattr(buffer, k) for k in _BUFFER_ARRAYS if getattr(buffer, k, None) is not None}
    tmp = path.with_name(f".{path.name}.tmp.npz")
    np.savez(
        tmp, allow_pickle=False, pos=np.int64(buffer.pos), full=np.bool_(buffer.full), **arrays
    )
    os.replace(tmp, path)


def load_replay_buffer(buffer: Any, path: Path) -> None:
    """Fill ``buffer`` (the model's own, of the same size) from :func:`save_replay_buffer`'s
    file; :class:`DamagedFileError` for a file that does not fit it."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            for k in _BUFFER_ARRAYS:
                mine = getattr(buffer, k, None)
                if mine is None:
                    continue
                saved = z[k]
                if saved.shape != mine.shape or saved.dtype != mine.dtype:
                    raise ValueError(f"{k} is {saved.shape} {saved.dtype}, not {mine.shape}")
                setattr(buffer, k, saved.copy())
            buffer.pos, buffer.full = int(z["pos"]), bool(z["full"])
    except (OSError, KeyError, ValueError, EOFError) as exc:
        raise DamagedFileError(path, f"not this run's replay buffer ({exc})"[:200]) from None


__all__ = [
    "TRUSTED",
    "custom_objects",
    "load_replay_buffer",
    "load_sb3",
    "save_replay_buffer",
    "trusted_loads",
]

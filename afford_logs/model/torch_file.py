"""Read a ``torch.save`` file without torch: tensors come back as numpy arrays.

A torch checkpoint is a zip archive: ``<name>/data.pkl``, a pickle whose tensors are calls to
``torch._utils._rebuild_tensor_v2`` on storages that the pickle names by key (persistent ids),
and ``<name>/data/<key>``, each storage's raw bytes (byte order in ``<name>/byteorder``). This
reader unpickles with a fixed list of what it will build: the tensor rebuild, the typed
storages, ``collections.OrderedDict``; anything else (a class, a function, an old non-zip
file) raises :class:`UnsupportedTorchFile`, and the caller falls back to ``torch.load``. It is
what lets infer's model run, and ``batch``'s workers start, without importing torch (1.5-2 s
of every start-up on the CPUs here).
"""

from __future__ import annotations

import collections
import pickle
import sys
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

STORAGE_DTYPES: dict[str, np.dtype[Any]] = {
    "FloatStorage": np.dtype(np.float32),
    "DoubleStorage": np.dtype(np.float64),
    "HalfStorage": np.dtype(np.float16),
    "LongStorage": np.dtype(np.int64),
    "IntStorage": np.dtype(np.int32),
    "ShortStorage": np.dtype(np.int16),
    "CharStorage": np.dtype(np.int8),
    "ByteStorage": np.dtype(np.uint8),
    "BoolStorage": np.dtype(np.bool_),
}


class UnsupportedTorchFile(ValueError):
    """The file is not a zip-format ``torch.save`` of plain tensors and containers."""


class _StorageType:
    def __init__(self, name: str) -> None:
        self.name = name
        self.dtype = STORAGE_DTYPES[name]


def _rebuild_tensor_v2(
    storage: np.ndarray,
    offset: int,
    size: tuple[int, ...],
    stride: tuple[int, ...],
    requires_grad: bool = False,
    backward_hooks: Any = None,
    metadata: Any = None,
) -> np.ndarray:
    """A tensor as torch rebuilds it: ``size`` elements of ``storage`` from ``offset`` on,
    ``stride`` apart (in elements); a copy, contiguous and writable."""
    del requires_grad, backward_hooks, metadata
    item = storage.itemsize
    if any(s < 0 for s in stride):
        raise UnsupportedTorchFile("a tensor with negative strides")
    needed = (
        offset + 1 + sum((n - 1) * s for n, s in zip(size, stride, strict=True)) if all(size) else 0
    )
    if needed > len(storage):
        raise UnsupportedTorchFile("a tensor that reaches past the end of its storage")
    view = np.lib.stride_tricks.as_strided(
        storage[offset:], shape=tuple(size), strides=tuple(s * item for s in stride)
    )
    return np.array(view, copy=True)


class _Unpickler(pickle.Unpickler):
    def __init__(self, file: Any, archive: zipfile.ZipFile, prefix: str, order: str) -> None:
        super().__init__(file)
        self.archive = archive
        self.prefix = prefix
        self.order = order
        self.storages: dict[str, np.ndarray] = {}

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
            return _rebuild_tensor_v2
        if (module, name) == ("collections", "OrderedDict"):
            return collections.OrderedDict
        if module == "torch" and name in STORAGE_DTYPES:
            return _StorageType(name)
        raise UnsupportedTorchFile(f"the pickle refers to {module}.{name}")

    def persistent_load(self, pid: Any) -> np.ndarray:
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"):
            raise UnsupportedTorchFile(f"a persistent id this reader does not know: {pid!r:.80}")
        kind, key, numel = pid[1], str(pid[2]), int(pid[4])
        if not isinstance(kind, _StorageType):
            raise UnsupportedTorchFile("a storage of an unknown type")
        if key not in self.storages:
            raw = self.archive.read(f"{self.prefix}data/{key}")
            dtype = kind.dtype.newbyteorder("<" if self.order == "little" else ">")
            if len(raw) < numel * dtype.itemsize:
                raise UnsupportedTorchFile(f"storage {key} is shorter than its {numel} elements")
            arr = np.frombuffer(raw, dtype=dtype, count=numel)
            self.storages[key] = arr.astype(kind.dtype, copy=False)
        return self.storages[key]


def read_torch_file(path: str | Path) -> Any:
    """Return what ``torch.load(path, weights_only=True)`` would, with numpy arrays for tensors.

    Raises :class:`UnsupportedTorchFile` for anything but a zip-format file of tensors in
    plain containers (dict, list, tuple, str, numbers), and OSError when it cannot be read.
    """
    try:
        archive = zipfile.ZipFile(path)
    except zipfile.BadZipFile as err:
        raise UnsupportedTorchFile(f"not a zip-format torch file ({err})") from err
    with archive:
        pickles = [n for n in archive.namelist() if n.endswith("data.pkl") and n.count("/") == 1]
        if len(pickles) != 1:
            raise UnsupportedTorchFile("no single <name>/data.pkl in the archive")
        prefix = pickles[0][: -len("data.pkl")]
        try:
            order = archive.read(f"{prefix}byteorder").decode().strip()
        except KeyError:
            order = sys.byteorder  # files written before torch recorded it: the writer's own
        if order not in ("little", "big"):
            raise UnsupportedTorchFile(f"byte order {order!r:.20}")
        with archive.open(pickles[0]) as f:
            try:
                return _Unpickler(f, archive, prefix, order).load()
            except (pickle.UnpicklingError, EOFError, KeyError, TypeError, AttributeError) as err:
                raise UnsupportedTorchFile(f"{type(err).__name__}: {err}") from err

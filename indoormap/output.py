"""Output folders written atomically, and the common parts of ``summary.json``.

Use :func:`output_folder` as a context manager: files go into a hidden sibling folder that is
renamed onto ``OUT`` only when the block ends without an error, so a crash never leaves a
half-written file under a final name. An existing ``OUT`` is replaced only with ``overwrite``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from . import __version__
from .errors import OutputExistsError


@contextlib.contextmanager
def output_folder(out: str | Path, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary folder; on success it becomes ``out``."""
    out = Path(out)
    if out.exists() and not overwrite:
        raise OutputExistsError("output folder exists (use --overwrite to replace it)", path=str(out))
    if out.exists() and not out.is_dir():
        raise OutputExistsError("output path exists and is not a folder", path=str(out))
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    make_ordinary(tmp, folder=True)  # mkdtemp makes 0700; an output folder is an ordinary folder
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if out.exists():
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        os.replace(out, old)
    os.replace(tmp, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path in ``path``'s folder to write to; on success it becomes ``path``
    (an ordinary file's mode, ``os.replace``), on an error it is removed: a crash never leaves a
    half-written file under the final name."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + path.name, suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        make_ordinary(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file, or of every file below a folder (sorted by relative path)."""
    p = Path(path)
    h = hashlib.sha256()
    files = sorted(q for q in p.rglob("*") if q.is_file()) if p.is_dir() else [p]
    for f in files:
        if p.is_dir():
            h.update(str(f.relative_to(p)).encode())
        with open(f, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    return h.hexdigest()


def jsonable(x: Any) -> Any:
    """Plain JSON data from numpy scalars and arrays, paths, tuples; non-finite floats -> None."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, Path):
        return str(x)
    return x


def write_summary(folder: str | Path, body: dict[str, Any], config: dict[str, Any],
                  inputs: list[str | Path]) -> Path:
    """Write ``summary.json`` with ``body`` plus tool version, resolved config, input hashes."""
    doc = dict(body)
    doc.setdefault("warnings", [])
    doc["tool"] = {"name": "indoormap", "version": __version__}
    doc["config"] = config
    doc["inputs"] = [{"path": str(p), "sha256": file_sha256(p)} for p in inputs]
    path = Path(folder) / "summary.json"
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(jsonable(doc), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return path


def make_ordinary(path: str | Path, folder: bool = False) -> None:
    """Give a file (or folder) made by ``tempfile`` (mode 0600/0700) the mode an ordinary
    ``open()``/``mkdir()`` would have given it under the current umask."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, (0o777 if folder else 0o666) & ~umask)

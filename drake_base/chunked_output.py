"""Long runs split into chunks: each chunk an atomic file in ``OUT.parts/``, so an interrupted run
resumes with the chunks still missing; the settings are kept beside them and a rerun with other
settings is refused (:func:`claim_parts`, for any folder of resumable parts).

:class:`ChunkedOutput` runs the missing chunks (on the local cores or a dask cluster), merges them
into ``OUT`` in one atomic write and removes the parts; a subclass says what a chunk holds
(``arrays``, ``counts``) and supplies the hooks :meth:`~ChunkedOutput.chunk_job`,
:meth:`~ChunkedOutput.chunk_units` and :meth:`~ChunkedOutput.describe`. :func:`load_chunked`
reads such a file back."""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import numpy as np

from drake_base.atomic_io import check_writable, save_json, save_npz

#: The settings of the run whose parts a folder holds, beside the parts.
SETTINGS_FILE = "config.json"


def claim_parts(folder: str | os.PathLike, settings: dict) -> Path:
    """Creates ``folder`` for the parts of a run with ``settings`` (JSON-able), stored in
    ``folder/config.json``; a folder already holding parts of a run with other settings is
    refused with a ``ValueError`` naming the folder and each setting that differs."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    meta = folder / SETTINGS_FILE
    want = json.loads(json.dumps(settings))  # tuples as lists, as they read back
    if not meta.exists():
        save_json(meta, want)
        return folder
    have = json.loads(meta.read_text())
    if have != want:
        diff = "; ".join(f"{key} {_setting(have, key)} there, {_setting(want, key)} now"
                         for key in sorted(set(have) | set(want))
                         if key not in have or key not in want or have[key] != want[key])
        raise ValueError(f"{folder} holds an interrupted run with other settings ({diff}); "
                         f"delete it or rerun with those settings")
    return folder


def _setting(settings: dict, key: str) -> str:
    return repr(settings[key]) if key in settings else "(unset)"


class ChunkedOutput:
    """``config`` (a dataclass with ``validate()`` and ``num_chunks``) written to ``out``
    (.npz) through the chunk files of ``OUT.parts/``.

    A subclass names the ``arrays`` each chunk file holds (concatenated into ``OUT``), the scalar
    ``counts`` (summed into the metadata), the ``unit`` of work and a ``desc`` for the progress
    bar, and implements the hooks."""

    #: the arrays of every chunk, concatenated in chunk order into ``OUT``
    arrays: tuple[str, ...] = ()
    #: scalar counts of every chunk, summed into the metadata under the same names
    counts: tuple[str, ...] = ()
    #: what :meth:`chunk_units` counts (the progress bar's unit)
    unit: str = "row"

    # --- hooks ------------------------------------------------------------------------------
    def chunk_job(self, chunk: int) -> tuple[Callable, tuple]:
        """``(fn, args)``, picklable: ``fn(*args)`` writes chunk ``chunk`` atomically to
        :meth:`chunk_path` and returns its :meth:`chunk_units`."""
        raise NotImplementedError

    def chunk_units(self, chunk: int) -> int:
        """Units of work (``unit``) in chunk ``chunk``."""
        raise NotImplementedError

    def describe(self, data: dict[str, np.ndarray], counts: dict[str, int]) -> dict:
        """Metadata of the merged file beyond the settings and the summed ``counts``, which it
        may place (their keys are filled in where this leaves them out)."""
        return {}

    @property
    def desc(self) -> str:
        return f"{getattr(self.config, 'robot', '')} chunks".strip()

    @classmethod
    def for_config(cls, config, out: str | os.PathLike) -> ChunkedOutput:
        """The writer of ``config`` (this class; a subclass may pick one by the settings)."""
        return cls(config, out)

    def __init__(self, config, out: str | os.PathLike):
        config.validate()
        self.config = config
        self.out = check_writable(out)
        if self.out.suffix != ".npz":
            raise ValueError(f"--out {str(self.out)!r} must end in .npz")
        self.parts = self.out.with_name(self.out.name + ".parts")

    def chunk_path(self, chunk: int) -> Path:
        return self.parts / f"chunk_{chunk:06d}.npz"

    def pending(self) -> list[int]:
        return [c for c in range(self.config.num_chunks) if not self.chunk_path(c).exists()]

    def _prepare_parts(self) -> None:
        claim_parts(self.parts, asdict(self.config))

    def run(self, workers: int | None = None, engine: str = "local",
            scheduler: str | None = None, progress: bool = True) -> Path:
        """Runs the chunks not yet in ``OUT.parts/`` on ``engine`` (``local`` or ``dask``, see
        :func:`drake_base.parallel.run_jobs`) and merges them into ``OUT``."""
        from drake_base.parallel import WorkersLost, check_engine, run_jobs
        from drake_base.progress import progress_bar

        check_engine(engine)  # an unknown engine, or dask not installed: before any work
        self._prepare_parts()
        pending = self.pending()
        total = sum(self.chunk_units(c) for c in range(self.config.num_chunks))
        done = total - sum(self.chunk_units(c) for c in pending)
        bar = progress_bar(total=total, initial=done, unit=self.unit, disable=not progress,
                           desc=self.desc, smoothing=0.1)
        jobs = [self.chunk_job(c) for c in pending]
        try:
            run_jobs(jobs, workers, engine, scheduler, on_done=lambda _k, units: bar.update(units))
        except WorkersLost as e:
            raise WorkersLost(f"{e}; finished chunks are kept in {self.parts}, rerun to "
                              f"continue") from None
        finally:
            bar.close()
        return self.merge()

    def merge(self) -> Path:
        """The finished chunks into ``OUT`` (settings, :meth:`describe`, the summed counts and
        the package versions as ``meta``), then the parts folder removed."""
        from drake_base.versions import package_versions

        missing = self.pending()
        if missing:
            raise RuntimeError(f"{len(missing)} chunks are missing in {self.parts}")
        chunks = [dict(np.load(self.chunk_path(c))) for c in range(self.config.num_chunks)]
        data = {name: np.concatenate([chunk[name] for chunk in chunks]) for name in self.arrays}
        counts = {name: int(sum(int(chunk[name]) for chunk in chunks)) for name in self.counts}
        meta = asdict(self.config)
        meta.update(self.describe(data, counts))
        meta.update({name: value for name, value in counts.items() if name not in meta})
        meta["versions"] = package_versions()
        save_npz(self.out, meta=np.array(json.dumps(meta)), **data)
        shutil.rmtree(self.parts)
        return self.out


def load_chunked(path: str | os.PathLike, required: tuple[str, ...], what: str = "dataset"
                 ) -> tuple[dict[str, np.ndarray], dict]:
    """Arrays and metadata of a file a :class:`ChunkedOutput` wrote; errors name ``what``, the
    file and the ``required`` arrays it lacks."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} {str(path)!r} does not exist")
    try:
        with np.load(path) as f:
            data = {name: f[name] for name in f.files}
    except Exception as e:  # noqa: BLE001 - any read failure means a bad file
        raise ValueError(f"{what} {str(path)!r} is not a readable npz file: {e}") from None
    missing = [name for name in (*required, "meta") if name not in data]
    if missing:
        raise ValueError(f"{what} {str(path)!r} lacks arrays {missing}")
    return data, json.loads(str(data.pop("meta")))

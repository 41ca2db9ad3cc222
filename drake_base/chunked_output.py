"""Long runs split into chunks: each chunk an atomic file in ``OUT.parts/``, so an interrupted run
resumes with the chunks still missing; the settings are kept beside them and a rerun with other
settings is refused (:func:`claim_parts`, for any folder of resumable parts). Subclasses generate
the chunks and merge them into ``OUT``."""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path

from drake_base.atomic_io import check_writable, save_json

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
    (.npz) through the chunk files of ``OUT.parts/``."""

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

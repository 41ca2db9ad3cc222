"""Long runs split into chunks: each chunk an atomic file in ``OUT.parts/``, so an interrupted run
resumes with the chunks still missing; the settings are kept beside them and a rerun with other
settings is refused. Subclasses generate the chunks and merge them into ``OUT``."""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path

from drake_base.atomic_io import check_writable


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
        self.parts.mkdir(parents=True, exist_ok=True)
        meta = self.parts / "config.json"
        want = asdict(self.config)
        if meta.exists():
            have = json.loads(meta.read_text())
            if have != want:
                raise ValueError(f"{self.parts} holds an interrupted run with other settings "
                                 f"({have}); delete it or rerun with those settings")
        else:
            meta.write_text(json.dumps(want))

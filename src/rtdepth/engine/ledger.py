"""What ``predict`` has written, kept crash-safe, and what makes a written frame still valid.

Every frame written appends one JSON line to ``OUT/predictions.journal.jsonl`` (flushed at once, after the
frame's files were renamed into place, so a line never names a file that is not complete). At the end of a
run the journal is folded into ``OUT/predictions.json`` (written atomically) and removed. A run killed
at any point therefore loses at most the frames in flight; the next run reads the index *and* the journal.
While a run is writing, it holds a lock on the journal, and a second run into the same folder is refused.

A frame counts as done — and is not recomputed — only when its entry's **key** equals the key of this run:
the source (resolved path, size, mtime in ns; frame index for videos), the model's identity
(:func:`rtdepth.engine.inference.model_identity`) and the output options; and every file it lists exists
with the size recorded. Anything else is recomputed, and the new entry says why (``computed_because``).
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

from ..utils import json_line, write_json_atomic

MANIFEST = "predictions.json"
JOURNAL = "predictions.journal.jsonl"


class PredictionLedger:
    """The frames of an output folder: the index plus the journal (see the module docstring)."""

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        self.manifest_path = self.out / MANIFEST
        self.journal_path = self.out / JOURNAL
        self.entries: dict[str, dict[str, Any]] = {}
        self.unreadable: list[str] = []
        self._lock = threading.Lock()
        self._journal = self.journal_path.open("a", encoding="utf-8")
        self._claim()
        self._load()
        self._drop_torn_tail()

    def _claim(self) -> None:
        """Hold an exclusive advisory lock on the journal for the ledger's lifetime: a second run writing
        into the same folder at once would lose frames from the index (POSIX only; elsewhere a no-op)."""
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows
            return
        try:
            fcntl.flock(self._journal.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._journal.close()
            raise ValueError(f"{self.out}: another prediction run is writing into this folder; wait for it to "
                             f"finish or choose another output folder") from None

    # -- reading ----------------------------------------------------------------------------------
    def _load(self) -> None:
        if self.manifest_path.is_file():
            try:
                frames = json.loads(self.manifest_path.read_text(encoding="utf-8")).get("frames", [])
                for e in frames:
                    self.entries[str(e["name"])] = e
            except (json.JSONDecodeError, KeyError, TypeError, AttributeError, UnicodeDecodeError) as err:
                self.unreadable.append(f"{self.manifest_path}: unreadable index ({err}); its frames are recomputed")
                self.entries = {}
        if self.journal_path.is_file():
            lines = self.journal_path.read_text(encoding="utf-8", errors="replace").splitlines()
            for number, line in enumerate(lines, start=1):
                try:
                    e = json.loads(line)
                    self.entries[str(e["name"])] = e
                except (json.JSONDecodeError, KeyError, TypeError):
                    if number != len(lines):  # a torn last line is what a kill mid-write leaves
                        self.unreadable.append(f"{self.journal_path}:{number}: unreadable journal line, ignored")

    def _drop_torn_tail(self) -> None:
        """Cut a last line without its newline (a kill mid-write), so that appended lines start clean."""
        if not self.journal_path.is_file():
            return
        with self.journal_path.open("r+b") as f:
            data = f.read()
            if data and not data.endswith(b"\n"):
                f.truncate(data.rfind(b"\n") + 1)

    def why_recompute(self, name: str, key: dict[str, Any]) -> str | None:
        """``None`` when frame ``name`` is done under ``key``; else why it must be computed."""
        with self._lock:
            e = self.entries.get(name)
        if e is None:
            return "new"
        old = e.get("key", {})
        for part in ("source", "frame", "model", "options"):
            if old.get(part) != key.get(part):
                return {"frame": "source changed"}.get(part, f"{part} changed")
        for rel, size in (e.get("file_sizes") or {}).items():
            path = self.out / rel
            try:
                if path.stat().st_size != size:
                    return "output changed on disk"
            except OSError:
                return "output missing"
        if not e.get("file_sizes"):
            return "output missing"
        return None

    # -- writing ----------------------------------------------------------------------------------
    def record(self, entry: dict[str, Any]) -> None:
        """Add or replace the entry of ``entry["name"]``; its files must already be in place."""
        line = json_line(entry)
        with self._lock:
            self.entries[str(entry["name"])] = entry
            self._journal.write(line)
            self._journal.flush()

    def previous(self, name: str) -> dict[str, Any] | None:
        with self._lock:
            return self.entries.get(name)

    def fold(self, header: dict[str, Any]) -> dict[str, Any]:
        """Write ``header`` + every entry whose files still exist into the index (atomically) and remove the
        journal; returns the manifest written."""
        with self._lock:
            frames = [e for e in self.entries.values()
                      if e.get("file_sizes") and all((self.out / rel).is_file() for rel in e["file_sizes"])]
            manifest = {**header, "frames": sorted(frames, key=lambda e: e["name"])}
            write_json_atomic(self.manifest_path, manifest)
            self.journal_path.unlink(missing_ok=True)  # still locked: no other run can adopt it meanwhile
            self._journal.close()
            return manifest

    def close(self) -> None:
        with self._lock:
            if not self._journal.closed:
                self._journal.close()

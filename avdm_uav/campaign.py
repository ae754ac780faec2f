"""A campaign's finished flights on disk, one small JSON file per flight, so that a campaign
interrupted (Ctrl-C, a lost machine, a power cut) resumes where it stopped.

A flight is known by its ``FlightKey``: the SHA-256 of the scenario file's bytes and of the
other files it reads (the model config, a terrain profile, a texture picture), the seed, the
detector and the duration override. A scenario file edited since (or a refitted model) gives
another key, so its old result is never taken for a finished flight of the new one; a moved
scenario file with the same content keeps its flights. (The code is not in the key: after
changing the simulator or the companion, start a new ``--out``.) The key's digest names the file: ``DIR/flights/<scenario>-seed<N>-<detector>-<digest>.json``.

A file holds ``{"format": 1, "key": {...}, "status": "ok" | "failed", "summary": {...} | null,
"error": null | "Type: message"}`` (``summary``: ``sim_bridge.summary.summarise``'s dict, NaN
as null). It is written whole or not at all (a temporary file in the same directory, flushed
and synced, then renamed over the name). A file that cannot be read, is not JSON, has
another key or lacks what a result needs is not a finished flight: ``FlightStore.load`` says
why and the campaign flies it again.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from avdm_uav.jsonsafe import json_safe

FORMAT = 1
FLIGHTS_DIR = "flights"
OK, FAILED = "ok", "failed"
# what a finished flight's summary must hold
SUMMARY_KEYS = ("scenario", "detector", "seed", "crashed", "aborted", "flew_away", "agl_min_m", "agl_dev_p95")


def file_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def files_sha256(paths: list[Path]) -> str:
    """One digest of several files' contents, in the order given."""
    h = hashlib.sha256()
    for p in paths:
        h.update(file_sha256(p).encode())
    return h.hexdigest()


@dataclass(frozen=True)
class FlightKey:
    """What makes a flight the same flight: what it flies (by content), its seed, detector and duration."""

    scenario_name: str  # the scenario's `name` (for the file name and the table)
    scenario_sha256: str  # of the scenario file's bytes
    inputs_sha256: str  # of the other files it reads: the model config, a terrain CSV, a texture image
    seed: int
    detector: str  # a registry name or "oracle", optionally with ":no-derotation"
    duration_s: float | None  # the override (None: the file's own, which its hash covers)

    @property
    def digest(self) -> str:
        text = json.dumps(asdict(self), sort_keys=True, allow_nan=False)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @property
    def file_name(self) -> str:
        safe = lambda s: re.sub(r"[^A-Za-z0-9_.-]+", "_", s)  # noqa: E731 - ":no-derotation" -> "_no-derotation"
        return f"{safe(self.scenario_name)}-seed{self.seed}-{safe(self.detector)}-{self.digest}.json"

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def record(key: FlightKey, summary: dict[str, Any] | None = None, error: str | None = None) -> dict[str, Any]:
    """The file's content for a finished flight: its summary, or (failed) its error. JSON-safe
    (NaN as null) and exactly what ``FlightStore.load`` returns for it."""
    if (summary is None) == (error is None):
        raise ValueError("a flight record has a summary or an error, not both nor neither")
    doc = {"format": FORMAT, "key": key.as_dict(), "status": OK if error is None else FAILED, "summary": summary, "error": error}
    loaded: dict[str, Any] = json.loads(json.dumps(json_safe(doc), allow_nan=False))
    return loaded


def _problem(doc: Any, key: FlightKey) -> str | None:
    """Why ``doc`` is not a finished flight of ``key`` (None: it is)."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        return f"not a format-{FORMAT} flight record"
    if doc.get("key") != json_safe(key.as_dict()):
        return "another flight's record (its key differs)"
    status = doc.get("status")
    if status == FAILED:
        return None if isinstance(doc.get("error"), str) and doc["error"] else "a failed flight without its error"
    if status != OK:
        return f"status {status!r} is neither {OK!r} nor {FAILED!r}"
    summary = doc.get("summary")
    if not isinstance(summary, dict):
        return "no summary"
    missing = [k for k in SUMMARY_KEYS if k not in summary]
    if missing:
        return f"the summary lacks {', '.join(missing)}"
    if not isinstance(summary["crashed"], bool) or summary["seed"] != key.seed or summary["detector"] != key.detector:
        return "the summary is not this flight's (seed, detector or crash flag)"
    return None


class FlightStore:
    """The ``flights/`` directory of a campaign's output directory."""

    def __init__(self, out: Path) -> None:
        self.dir = out / FLIGHTS_DIR

    def path(self, key: FlightKey) -> Path:
        return self.dir / key.file_name

    def load(self, key: FlightKey) -> tuple[dict[str, Any] | None, str | None]:
        """``(record, None)`` for a finished flight, ``(None, None)`` when there is no file,
        ``(None, why)`` when the file is there but is not a finished flight of ``key``."""
        p = self.path(key)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            return None, None
        except (OSError, UnicodeDecodeError) as exc:
            return None, f"unreadable ({exc.__class__.__name__}: {exc})"
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            return None, f"not JSON ({exc.msg} at character {exc.pos}: partial or corrupt)"
        why = _problem(doc, key)
        return (None, why) if why else (doc, None)

    def save(self, key: FlightKey, rec: dict[str, Any]) -> Path:
        """Write ``rec`` atomically: a reader sees the old file, no file, or all of the new one."""
        self.dir.mkdir(parents=True, exist_ok=True)
        p = self.path(key)
        tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
        try:
            with tmp.open("w", encoding="utf-8") as f:
                f.write(json.dumps(rec, indent=1, allow_nan=False) + "\n")
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, p)
        finally:
            tmp.unlink(missing_ok=True)
        return p

"""What a recording holds (``hoapstack log info``): channels, counts, rates, gaps, metadata.

A gap is a jump in a channel's MCAP ``sequence`` (each channel counts from 0, +1 per
message, :mod:`.sink`): the recorder skips the numbers of ticks it had no room for, and
a message lost anywhere else shows the same way. The tick channels' sequence is the tick.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.records import Message

from hoapstack.deploy.record.logs.reader import scan


@dataclass
class _Track:
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0
    last_seq: int | None = None
    gaps: list[dict] = field(default_factory=list)

    def see(self, m: Message) -> None:
        if self.count == 0:
            self.first_ns = m.log_time
        elif m.sequence != (self.last_seq + 1) & 0xFFFFFFFF:  # type: ignore[operator]
            missing = (m.sequence - self.last_seq - 1) & 0xFFFFFFFF  # type: ignore[operator]
            self.gaps.append({"after": self.last_seq, "missing": missing,
                              "at_s": m.log_time * 1e-9})
        self.last_seq = m.sequence
        self.last_ns = m.log_time
        self.count += 1


def info(path: str | Path) -> dict:
    """The summary of a complete recording (raises the :mod:`.reader` errors)."""
    tracks: dict[int, _Track] = {}

    def on_message(m: Message) -> None:
        track = tracks.get(m.channel_id)
        if track is None:
            track = tracks[m.channel_id] = _Track()
        track.see(m)

    contents = scan(path, on_message)
    channels: list[dict[str, Any]] = []
    start = min((t.first_ns for t in tracks.values()), default=0)
    end = max((t.last_ns for t in tracks.values()), default=0)
    for cid, ch in sorted(contents.channels.items()):
        t = tracks.get(cid, _Track())
        span = (t.last_ns - t.first_ns) * 1e-9
        schema = contents.schemas.get(ch.schema_id)
        channels.append({
            "topic": ch.topic,
            "schema": schema.name if schema is not None else None,
            "schema_encoding": schema.encoding if schema is not None else None,
            "message_encoding": ch.message_encoding,
            "count": t.count,
            "rate_hz": round((t.count - 1) / span, 2) if t.count > 1 and span > 0 else None,
            "gaps": t.gaps,
            "missing": sum(g["missing"] for g in t.gaps),
        })
    return {
        "file": str(path),
        "profile": contents.header.profile if contents.header else None,
        "library": contents.header.library if contents.header else None,
        "start_s": start * 1e-9,
        "duration_s": (end - start) * 1e-9,
        "messages": sum(t.count for t in tracks.values()),
        "chunks": contents.chunks,
        "channels": channels,
        "gaps": sum(len(c["gaps"]) for c in channels),
        "attachments": [{"name": a.name, "media_type": a.media_type, "bytes": len(a.data)}
                        for a in contents.attachments],
        "metadata": contents.metadata,
    }


def format_info(out: dict) -> str:
    """The summary as text: one line per channel, then gaps and the metadata."""
    rec = out["metadata"].get("recording", {})
    lines = [f"{out['file']}: {out['duration_s']:.3f} s, {out['messages']} messages in "
             f"{out['chunks']} chunks; robot {rec.get('robot_id', '?')}, hoapstack "
             f"{rec.get('software_version', '?')} ({rec.get('git_revision', '?')})"]
    width = max((len(c["topic"]) for c in out["channels"]), default=0)
    for c in out["channels"]:
        rate = f"{c['rate_hz']:9.2f} Hz" if c["rate_hz"] is not None else "        - Hz"
        gap = f", {len(c['gaps'])} gaps ({c['missing']} missing)" if c["gaps"] else ""
        lines.append(f"  {c['topic']:<{width}}  {c['count']:8d}  {rate}  {c['schema']}{gap}")
    if out["gaps"]:
        for c in out["channels"]:
            for g in c["gaps"][:5]:
                lines.append(f"  gap on {c['topic']}: {g['missing']} missing after sequence "
                             f"{g['after']} (t = {g['at_s']:.3f} s)")
    else:
        lines.append("  no gaps: every channel's sequence numbers are consecutive")
    for a in out["attachments"]:
        lines.append(f"  attachment {a['name']} ({a['media_type']}, {a['bytes']} bytes)")
    for name, values in out["metadata"].items():
        lines.append(f"  metadata {name}: " + ", ".join(f"{k}={v}" for k, v in values.items()))
    return "\n".join(lines)

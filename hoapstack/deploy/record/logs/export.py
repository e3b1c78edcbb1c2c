"""A recording as numpy arrays (``hoapstack log export FILE --npz``).

:func:`load_arrays` returns ``{"<channel>.<field>": array}``: for the tick channels
(``joints``, ``sensors``, ``control``) every field, (n,) or (n, k), plus ``seq`` (the
tick) and ``log_time`` [s]; for the other ``hoapstack_msgs`` channels (``state``,
``cmd/com_velocity``, ``status``, ``events``, ...) every field likewise (strings as
unicode arrays). ``metadata`` is the metadata records as one JSON string. Transforms,
the URDF and ``/rosout`` are left out (they are derived or in the metadata).
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np
from mcap.records import Message

from hoapstack.deploy.errors import PayloadRejected
from hoapstack.deploy.record.log_messages import TICK_TYPES, FastEncoder, field_sizes
from hoapstack.deploy.record.logs.reader import CorruptRecording, check_model, scan
from hoapstack.deploy.record.worker import KNOWN_TYPES

_TICK = {cls.NAME: cls for cls in TICK_TYPES}


def load_arrays(path: str | Path, *, check_urdf: bool = True) -> dict[str, np.ndarray]:
    """The recording's arrays (see the module docstring); raises the reader's errors.

    Args:
        path: a complete recording.
        check_urdf: raise :class:`~.reader.ModelMismatch` if it was recorded with
            another URDF than this installation's.
    """
    rows: dict[int, list] = defaultdict(list)
    contents = scan(path, lambda m: rows[m.channel_id].append(m))
    if check_urdf:
        check_model(contents, path)
    robot_id = contents.metadata.get("recording", {}).get("robot_id", "hoap2")
    out: dict[str, np.ndarray] = {}
    for cid, messages in rows.items():
        ch = contents.channels[cid]
        schema = contents.schemas.get(ch.schema_id)
        name = schema.name if schema is not None else ""
        prefix = ch.topic.strip("/")
        if name in _TICK:
            out.update(_tick_arrays(prefix, _TICK[name], robot_id, messages, path))
        elif name in KNOWN_TYPES:
            out.update(_message_arrays(prefix, KNOWN_TYPES[name], messages, path))
    out["metadata"] = np.array(json.dumps(contents.metadata, sort_keys=True))
    return out


def _tick_arrays(prefix: str, cls, robot_id: str, messages: list[Message], path
                 ) -> dict[str, np.ndarray]:
    dec = FastEncoder(cls, robot_id)
    try:
        values = np.array([dec.decode(m.data) for m in messages], dtype=float)
    except ValueError as err:
        raise CorruptRecording(f"{path}: {cls.NAME} payload: {err}") from None
    out = {f"{prefix}.seq": values[:, 0].astype(np.int64),
           f"{prefix}.log_time": np.array([m.log_time for m in messages]) * 1e-9}
    col = 3  # after seq, stamp, schema version
    for name, kind, count in field_sizes(cls):
        block = values[:, col:col + count]
        col += count
        if kind == "bool":
            out[f"{prefix}.{name}"] = block[:, 0].astype(bool)
        elif kind.startswith("uint"):
            out[f"{prefix}.{name}"] = block[:, 0].astype(np.int64)
        else:
            out[f"{prefix}.{name}"] = block[:, 0] if count == 1 else block
    return out


def _message_arrays(prefix: str, cls, messages: list[Message], path) -> dict[str, np.ndarray]:
    try:
        decoded = [cls.decode(m.data) for m in messages]
    except PayloadRejected as err:
        raise CorruptRecording(f"{path}: {cls.NAME} payload: {err.reason}") from None
    out = {f"{prefix}.log_time": np.array([m.log_time for m in messages]) * 1e-9}
    for name in ("seq", "stamp", *(n for n, _, _ in cls.body())):
        out[f"{prefix}.{name}"] = np.array([getattr(d, name) for d in decoded])
    return out


def export_npz(path: str | Path, out: str | Path, *, check_urdf: bool = True) -> dict:
    """Write :func:`load_arrays` to ``out`` (.npz); returns the array names and shapes."""
    arrays = load_arrays(path, check_urdf=check_urdf)
    np.savez_compressed(out, **arrays)  # type: ignore[arg-type]
    return {k: list(v.shape) for k, v in arrays.items()}

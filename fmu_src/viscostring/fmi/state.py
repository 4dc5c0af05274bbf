"""Binary encoding of an FMU state: named float64 / int64 arrays, text and byte blobs.

Deterministic, self-describing and free of pickle, so a state serialized by one process restores
in another (fmi2SerializeFMUstate / fmi2DeSerializeFMUstate) and a corrupt blob is detected.
Layout: MAGIC, u32 entry count, then per entry u16 name length, name (UTF-8), u8 kind,
u64 payload length, payload; all little-endian.
"""

from __future__ import annotations

import struct
from typing import Mapping

import numpy as np

MAGIC = b"VSFMUST1"
_KINDS = {"bytes": 0, "f8": 1, "i8": 2, "str": 3}
_NAMES = {v: k for k, v in _KINDS.items()}


class StateFormatError(ValueError):
    """The bytes are not an FMU state of this format."""


def pack(entries: Mapping[str, object]) -> bytes:
    """Encode ``entries`` (bytes, str, float/int scalars or 1-d arrays) into one blob."""
    out = [MAGIC, struct.pack("<I", len(entries))]
    for name, value in entries.items():
        if isinstance(value, (bytes, bytearray, memoryview)):
            kind, payload = "bytes", bytes(value)
        elif isinstance(value, str):
            kind, payload = "str", value.encode("utf-8")
        else:
            arr = np.asarray(value)
            if arr.dtype.kind in "biu":
                kind, payload = "i8", np.ascontiguousarray(arr, "<i8").ravel().tobytes()
            elif arr.dtype.kind == "f":
                kind, payload = "f8", np.ascontiguousarray(arr, "<f8").ravel().tobytes()
            else:
                raise TypeError(f"state entry {name!r}: cannot encode {type(value).__name__}")
        key = name.encode("utf-8")
        out += [struct.pack("<H", len(key)), key, struct.pack("<BQ", _KINDS[kind], len(payload)), payload]
    return b"".join(out)


def unpack(blob: bytes) -> dict:
    """Inverse of ``pack`` (arrays come back 1-d: float64 / int64); StateFormatError if corrupt."""
    blob = bytes(blob)
    if not blob.startswith(MAGIC):
        raise StateFormatError("not an FMU state of this model (bad header)")
    pos = len(MAGIC)
    try:
        (count,) = struct.unpack_from("<I", blob, pos)
        pos += 4
        entries = {}
        for _ in range(count):
            (n,) = struct.unpack_from("<H", blob, pos)
            pos += 2
            name = blob[pos:pos + n].decode("utf-8")
            pos += n
            kind, size = struct.unpack_from("<BQ", blob, pos)
            pos += 9
            payload = blob[pos:pos + size]
            if len(payload) != size or kind not in _NAMES:
                raise StateFormatError("truncated or corrupt FMU state")
            pos += size
            kind = _NAMES[kind]
            if kind == "bytes":
                entries[name] = payload
            elif kind == "str":
                entries[name] = payload.decode("utf-8")
            else:
                entries[name] = np.frombuffer(payload, "<" + kind).astype(kind, copy=True)
    except (struct.error, UnicodeDecodeError) as exc:
        raise StateFormatError(f"truncated or corrupt FMU state ({exc})") from None
    if pos != len(blob):
        raise StateFormatError("trailing bytes after the FMU state")
    return entries

"""The explored map on the wire: which cells of a visit grid are explored, as a bitset.

A team message may carry its sender's whole team map (``explored_map`` of
``swarmsearch.team/2``, :mod:`sitl_bridge.bus.messages`) so that a receiver repairs what it
missed (a partition, lost messages: :class:`sitl_bridge.agent.team.TeamKnowledge`). On the
wire it is a JSON object::

    {"shape": [14, 14, 3], "bits": "AAAAAAAAAAAAAAAAAAAA...AA=="}

- ``shape``: the visit grid (gx, gy, gz), the scenario's ``space.grid_shape`` (world axes x
  east, y north, z up; cell edge ``space.cell_size`` world units); a receiver that knows its
  grid refuses any other shape.
- ``bits``: standard base64 (RFC 4648, with padding) of ceil(gx*gy*gz / 8) bytes: cell
  (ix, iy, iz) is bit number k = (ix*gy + iy)*gz + iz (numpy's C order), stored in byte k // 8
  as its bit 7 - k % 8 (most significant bit first, :func:`numpy.packbits`); 1 = explored
  (visited at least once), 0 = not known to be. The bits past the last cell are 0.

The encoding carries *which* cells are explored, not how often: 14 x 14 x 3 cells take 100
base64 characters, 40 x 40 x 3 (``swarm32``) 800. Decoding is strict (a wrong shape, a
truncated or padded-out string, characters outside the alphabet, a non-canonical encoding or
bits set past the last cell are refused): :func:`decode_bits` raises ValueError with the
reason, which the field kind (:class:`sitl_bridge.bus.field_kinds.ExploredMap`) reports as a
MessageError naming the field.
"""

from __future__ import annotations

import base64
import binascii
import math
from dataclasses import dataclass

import numpy as np

GridShape = tuple[int, int, int]


def _n_bytes(shape: GridShape) -> int:
    return (math.prod(shape) + 7) // 8


def encoded_length(shape: GridShape) -> int:
    """Characters of the base64 ``bits`` of a grid of ``shape`` (padding included)."""
    return 4 * ((_n_bytes(shape) + 2) // 3)


def decode_bits(text: str, shape: GridShape) -> bytes:
    """The packed bytes of ``bits`` for a grid of ``shape``; ValueError says what is wrong."""
    want = encoded_length(shape)
    if len(text) != want:
        raise ValueError(f"holds {len(text)} characters, a {list(shape)} grid needs {want}")
    try:
        raw = base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError) as exc:
        raise ValueError(f"is not base64 ({exc})") from None
    if len(raw) != _n_bytes(shape) or base64.b64encode(raw).decode("ascii") != text:
        raise ValueError("is not the canonical base64 of the grid's bytes")
    spare = 8 * len(raw) - math.prod(shape)
    if spare and raw[-1] & ((1 << spare) - 1):
        raise ValueError(f"sets some of the {spare} bits past the last cell")
    return raw


@dataclass(frozen=True)
class VisitMap:
    """Explored cells of a visit grid of ``shape`` (gx, gy, gz), packed as the module says
    (``bits``: ceil(gx*gy*gz / 8) bytes). Build one with :meth:`from_explored`."""

    shape: GridShape
    bits: bytes

    def __post_init__(self) -> None:
        if len(self.shape) != 3 or any(isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in self.shape):
            raise ValueError(f"shape must be 3 positive integers, got {self.shape!r}")
        if len(self.bits) != _n_bytes(self.shape):
            raise ValueError(f"a {list(self.shape)} grid packs into {_n_bytes(self.shape)} bytes, "
                             f"got {len(self.bits)}")

    @classmethod
    def from_explored(cls, explored: np.ndarray) -> VisitMap:
        """The map of a (gx, gy, gz) array, explored where it is nonzero (e.g. visit counts)."""
        grid = np.asarray(explored)
        if grid.ndim != 3:
            raise ValueError(f"a visit grid has 3 axes, got shape {grid.shape}")
        shape = (int(grid.shape[0]), int(grid.shape[1]), int(grid.shape[2]))
        return cls(shape, np.packbits(grid.reshape(-1) != 0).tobytes())

    def explored(self) -> np.ndarray:
        """(gx, gy, gz) bool: True where the cell is explored."""
        flat = np.unpackbits(np.frombuffer(self.bits, np.uint8), count=math.prod(self.shape))
        return flat.astype(bool).reshape(self.shape)

    @property
    def n_explored(self) -> int:
        return int(np.unpackbits(np.frombuffer(self.bits, np.uint8)).sum())

    def to_wire(self) -> dict[str, object]:
        """The JSON object it travels as (the module docstring)."""
        return {"shape": list(self.shape), "bits": base64.b64encode(self.bits).decode("ascii")}

    @classmethod
    def from_wire(cls, obj: object) -> VisitMap:
        """A map back from its JSON object (e.g. an agent summary's ``team_map.map``), checked
        as strictly as on receipt (without a grid to compare with); ValueError says what is wrong."""
        if not isinstance(obj, dict) or set(obj) != {"shape", "bits"}:
            raise ValueError(f"a visit map is an object with 'shape' and 'bits', got {repr(obj)[:60]}")
        shape, bits = obj["shape"], obj["bits"]
        if (not isinstance(shape, list) or len(shape) != 3 or not isinstance(bits, str)
                or any(isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in shape)):
            raise ValueError(f"shape must be [gx, gy, gz] integers >= 1 and bits a string, got {repr(obj)[:60]}")
        grid = (shape[0], shape[1], shape[2])
        return cls(grid, decode_bits(bits, grid))

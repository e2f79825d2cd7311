"""The compiled per-recipe codec (``Recipe.pack_values``/``unpack_values``) against a plain
reference: one ``struct`` format over the flattened values, for random recipes of the mock's
field tables, and the same exceptions for bad values."""

from __future__ import annotations

import struct
from collections.abc import Mapping

import numpy as np
import pytest

from drivers.wire.rtde_fields import INPUT_FIELDS, OUTPUT_FIELDS, Recipe, RtdeType

RNG_SEED = 20261216


def _value(kind: RtdeType, rng: np.random.Generator) -> object:
    code = kind.struct_format[-1]
    count = kind.count
    if code == "d":
        values = [float(v) for v in rng.normal(size=count) * 10.0 ** rng.integers(-300, 300)]
    elif code == "?":
        values = [bool(v) for v in rng.integers(0, 2, size=count)]
    elif code == "i":
        values = [int(v) for v in rng.integers(-(2**31), 2**31, size=count)]
    else:
        bits = {"B": 8, "I": 32, "Q": 64}[code]
        values = [int(v) for v in rng.integers(0, 2**bits, size=count, dtype=np.uint64)]
    return values[0] if count == 1 else tuple(values)


@pytest.mark.parametrize("table", [OUTPUT_FIELDS, INPUT_FIELDS])
def test_compiled_codec_equals_the_reference(table: Mapping[str, RtdeType]) -> None:
    rng = np.random.default_rng(RNG_SEED)
    names_all = sorted(table)
    for trial in range(40):
        names = tuple(rng.choice(names_all, size=int(rng.integers(1, 60)), replace=False))
        recipe = Recipe(1 + trial % 255, names, tuple(table[n] for n in names))
        values = {n: _value(table[n], rng) for n in names}
        flat: list[object] = []
        for n in names:
            flat.extend(values[n] if table[n].count > 1 else [values[n]])  # type: ignore[arg-type]
        reference = struct.pack(">" + "".join(table[n].struct_format for n in names), *flat)
        packed = recipe.pack_values(values)
        assert packed == reference
        decoded = recipe.unpack_values(packed)
        assert list(decoded) == list(names)
        assert decoded == values


def test_compiled_codec_raises_as_the_loop_did() -> None:
    recipe = Recipe(1, ("timestamp", "actual_q", "robot_mode"),
                    (RtdeType.DOUBLE, RtdeType.VECTOR6D, RtdeType.INT32))  # fmt: skip
    good = {"timestamp": 1.0, "actual_q": (0.0,) * 6, "robot_mode": 7}
    with pytest.raises(KeyError):
        recipe.pack_values({k: v for k, v in good.items() if k != "actual_q"})
    with pytest.raises(struct.error):
        recipe.pack_values({**good, "actual_q": (0.0,) * 5})
    with pytest.raises(TypeError):
        recipe.pack_values({**good, "actual_q": 0.0})
    with pytest.raises(struct.error):
        recipe.unpack_values(recipe.pack_values(good)[:-1])

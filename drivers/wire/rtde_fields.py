"""RTDE field types and the controller's name -> type tables (protocol 2), as data.

Every RTDE variable has one wire type; both sides of a connection must agree on it, because a
data package (``U``) is the bare concatenation of big-endian values in recipe order. Clients
such as ur_rtde decode with their own copy of this table, so the types here must match the real
controller's exactly: one wrong size shifts every later field of the package.

Sources: UR's "Real-Time Data Exchange (RTDE) Guide" field list and the types UR's own RTDE client
declares for every field in ``examples/record_configuration.xml`` (UniversalRobots/
RTDE_Python_Client_Library), cross-checked against the types ur_rtde 1.6.5 decodes (see
/work/shared/notes/rtde-mock-spec.md section 1). ``tests/data/ur_record_configuration_fields.txt``
holds UR's published name/type list and the tests set it up against the mock field by field.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any

from planner.controllers import MAX_RTDE_REGISTERS

NOT_FOUND = "NOT_FOUND"
"""Placed in a setup reply's type list for a name the controller does not know."""
IN_USE = "IN_USE"
"""Placed in an input setup reply's type list for an input owned by another connection."""


class RtdeType(Enum):
    """An RTDE wire type: its name on the wire and its big-endian ``struct`` format."""

    BOOL = ("BOOL", "?")
    UINT8 = ("UINT8", "B")
    UINT32 = ("UINT32", "I")
    UINT64 = ("UINT64", "Q")
    INT32 = ("INT32", "i")
    DOUBLE = ("DOUBLE", "d")
    VECTOR3D = ("VECTOR3D", "3d")
    VECTOR6D = ("VECTOR6D", "6d")
    VECTOR6INT32 = ("VECTOR6INT32", "6i")
    VECTOR6UINT32 = ("VECTOR6UINT32", "6I")

    @property
    def wire_name(self) -> str:
        """The name used in setup replies, e.g. ``"VECTOR6D"``."""
        return self.value[0]

    @property
    def struct_format(self) -> str:
        """``struct`` format of one value without byte-order prefix, e.g. ``"6d"``."""
        return self.value[1]

    @property
    def size_bytes(self) -> int:
        """Size of one value on the wire, bytes."""
        return struct.calcsize(">" + self.struct_format)

    @property
    def count(self) -> int:
        """Number of scalars in one value (1, 3 or 6)."""
        fmt = self.struct_format
        return int(fmt[:-1]) if len(fmt) > 1 else 1

    @classmethod
    def from_wire_name(cls, name: str) -> RtdeType:
        """Return the type called ``name`` on the wire; raises ``KeyError`` if unknown."""
        return _BY_WIRE_NAME[name]


_BY_WIRE_NAME = {t.wire_name: t for t in RtdeType}

_T = RtdeType

_OUTPUT_VECTOR6D = (
    "target_q", "target_qd", "target_qdd", "target_current", "target_moment",
    "actual_q", "actual_qd", "actual_current", "joint_control_output",
    "actual_TCP_pose", "actual_TCP_speed", "actual_TCP_force",
    "target_TCP_pose", "target_TCP_speed", "joint_temperatures", "actual_joint_voltage",
    "ft_raw_wrench", "payload_inertia", "tcp_offset", "actual_current_window",
    "actual_current_as_torque",
)  # fmt: skip
_OUTPUT_DOUBLE = (
    "timestamp", "speed_scaling", "target_speed_fraction", "actual_execution_time",
    "actual_momentum", "actual_main_voltage", "actual_robot_voltage", "actual_robot_current",
    "payload", "standard_analog_input0", "standard_analog_input1", "standard_analog_output0",
    "standard_analog_output1", "joint_position_deviation_ratio", "tool_analog_input0",
    "tool_analog_input1", "tool_output_current", "tool_temperature", "io_current",
    "tcp_force_scalar", "actual_robot_energy_consumed", "actual_robot_braking_energy_dissipated",
    "euromap67_24V_voltage", "euromap67_24V_current",
)  # fmt: skip
_OUTPUT_INT32 = (
    "robot_mode", "safety_mode", "safety_status", "tool_output_voltage", "encoder0_raw",
    "encoder1_raw",
)  # fmt: skip
_OUTPUT_UINT32 = (
    "runtime_state", "robot_status_bits", "safety_status_bits", "analog_io_types",
    "euromap67_input_bits", "euromap67_output_bits", "script_control_line", "tool_mode",
    "output_bit_registers0_to_31", "output_bit_registers32_to_63", "tool_analog_input_types",
    "input_bit_registers0_to_31", "input_bit_registers32_to_63",
)  # fmt: skip
_OUTPUT_UINT64 = (
    "actual_digital_input_bits", "actual_digital_output_bits",
    "actual_configurable_digital_input_bits", "actual_configurable_digital_output_bits",
)  # fmt: skip
_OUTPUT_VECTOR3D = ("actual_tool_accelerometer", "payload_cog", "elbow_position", "elbow_velocity")
_OUTPUT_UINT8 = ("tool_output_mode", "tool_digital_output0_mode", "tool_digital_output1_mode")

N_REGISTERS = MAX_RTDE_REGISTERS
"""Registers 0..N-1 of each of the int and double banks, from :mod:`planner.controllers`
(48 today: 0-23 for the fieldbus, 24-47 for RTDE clients)."""


def _table(groups: Sequence[tuple[Sequence[str], RtdeType]]) -> dict[str, RtdeType]:
    table: dict[str, RtdeType] = {}
    for names, rtde_type in groups:
        for name in names:
            table[name] = rtde_type
    return table


OUTPUT_FIELDS: Mapping[str, RtdeType] = _table(
    [
        (_OUTPUT_VECTOR6D, _T.VECTOR6D),
        (_OUTPUT_DOUBLE, _T.DOUBLE),
        (_OUTPUT_INT32, _T.INT32),
        (_OUTPUT_UINT32, _T.UINT32),
        (_OUTPUT_UINT64, _T.UINT64),
        (_OUTPUT_VECTOR3D, _T.VECTOR3D),
        (_OUTPUT_UINT8, _T.UINT8),
        (("joint_mode",), _T.VECTOR6INT32),
        ([f"output_int_register_{i}" for i in range(N_REGISTERS)], _T.INT32),
        ([f"output_double_register_{i}" for i in range(N_REGISTERS)], _T.DOUBLE),
        ([f"output_bit_register_{i}" for i in range(64, 128)], _T.BOOL),
        ([f"input_int_register_{i}" for i in range(N_REGISTERS)], _T.INT32),
        ([f"input_double_register_{i}" for i in range(N_REGISTERS)], _T.DOUBLE),
        ([f"input_bit_register_{i}" for i in range(64, 128)], _T.BOOL),
    ]
)
"""Every output (controller -> client) variable the mock serves, name -> type."""

INPUT_FIELDS: Mapping[str, RtdeType] = _table(
    [
        ([f"input_int_register_{i}" for i in range(N_REGISTERS)], _T.INT32),
        ([f"input_double_register_{i}" for i in range(N_REGISTERS)], _T.DOUBLE),
        ([f"input_bit_register_{i}" for i in range(64, 128)], _T.BOOL),
        (("input_bit_registers0_to_31", "input_bit_registers32_to_63"), _T.UINT32),
        (("speed_slider_mask",), _T.UINT32),
        (("speed_slider_fraction", "standard_analog_output_0", "standard_analog_output_1"),
         _T.DOUBLE),
        (
            (
                "standard_digital_output_mask", "standard_digital_output",
                "configurable_digital_output_mask", "configurable_digital_output",
                "tool_digital_output_mask", "tool_digital_output",
                "standard_analog_output_mask", "standard_analog_output_type",
            ),
            _T.UINT8,
        ),
        (("external_force_torque",), _T.VECTOR6D),
    ]
)  # fmt: skip
"""Every input (client -> controller) variable the mock accepts, name -> type."""

MOCK_SERVO_HOLDS_FIELD = "urtraj_mock_servo_holds"
"""A mock-only RTDE output (UINT64, not in UR's table): control periods inside servo streams
in which no new servo target arrived (a stall the controller bridged by executing the previous
target again), counted since the mock started. A real controller answers ``NOT_FOUND`` for it,
so a client that asks learns whether it talks to the mock."""
MOCK_SERVO_OVERWRITTEN_FIELD = "urtraj_mock_servo_overwritten"
"""A mock-only RTDE output (UINT64): servo setpoints replaced by a newer one before any control
tick executed them (two arrived within one period: the first is lost, as on a controller),
counted since the mock started."""
MOCK_OUTPUT_FIELDS: Mapping[str, RtdeType] = {
    MOCK_SERVO_HOLDS_FIELD: _T.UINT64,
    MOCK_SERVO_OVERWRITTEN_FIELD: _T.UINT64,
}
"""Outputs only the mock serves (:data:`OUTPUT_FIELDS` stays UR's table)."""


@dataclass(frozen=True)
class Recipe:
    """An ordered list of RTDE variables and their types: the layout of one data package.

    Attributes:
        recipe_id: the id the controller assigned (1..255).
        names: variable names in package order.
        types: their wire types, same length as ``names``.
    """

    recipe_id: int
    names: tuple[str, ...]
    types: tuple[RtdeType, ...]

    def __post_init__(self) -> None:
        if not 0 < self.recipe_id < 256:
            raise ValueError(f"recipe id must be in 1..255, got {self.recipe_id}")
        if len(self.names) != len(self.types) or not self.names:
            raise ValueError("a recipe needs one type per name and at least one name")
        counts = tuple(t.count for t in self.types)
        packer = struct.Struct(">" + self.struct_format)
        object.__setattr__(self, "_struct", packer)
        object.__setattr__(self, "_layout", tuple(zip(self.names, counts, strict=False)))
        pack, unpack = _compile_codec(packer, self.names, counts)
        object.__setattr__(self, "_pack", pack)
        object.__setattr__(self, "_unpack", unpack)

    @property
    def struct_format(self) -> str:
        """``struct`` format of the values in order without byte-order prefix, e.g. ``"i6dd"``."""
        return "".join(t.struct_format for t in self.types)

    @property
    def size_bytes(self) -> int:
        """Size of the packed values, bytes (without the recipe-id byte)."""
        return self._packer.size

    @property
    def _packer(self) -> struct.Struct:
        packer: struct.Struct = self.__dict__["_struct"]
        return packer

    def pack_values(self, values: Mapping[str, Any]) -> bytes:
        """Pack ``values[name]`` for every name in order (vectors as sequences).

        Raises ``KeyError`` for a missing name and ``struct.error`` for a wrong value.
        """
        packed: bytes = self.__dict__["_pack"](values)
        return packed

    def framed_packer(
        self, header_format: str, header: tuple[int, ...]
    ) -> Callable[[Mapping[str, Any]], bytes]:
        """A compiled packer of whole messages: ``header`` (packed with ``struct`` format
        ``header_format``, big-endian, e.g. an RTDE frame's size, type and recipe id) followed
        by :meth:`pack_values`, in one ``struct.Struct.pack`` call: ``packer(values)`` is
        ``struct.pack(">" + header_format, *header) + self.pack_values(values)``, the same
        bytes and exceptions (tested for every field type). Cached per header."""
        cache: dict[tuple[str, tuple[int, ...]], Callable[[Mapping[str, Any]], bytes]]
        cache = self.__dict__.setdefault("_framed", {})
        packer = cache.get((header_format, header))
        if packer is None:
            whole = struct.Struct(">" + header_format + self.struct_format)
            counts = tuple(t.count for t in self.types)
            packer = _compile_codec(whole, self.names, counts, header)[0]
            cache[(header_format, header)] = packer
        return packer

    def unpack_values(self, payload: bytes) -> dict[str, object]:
        """Decode packed values into ``{name: value}`` (vectors as tuples).

        Raises ``struct.error`` when ``payload`` is not exactly :attr:`size_bytes` long.
        """
        values: dict[str, object] = self.__dict__["_unpack"](payload)
        return values


def _compile_codec(
    packer: struct.Struct,
    names: tuple[str, ...],
    counts: tuple[int, ...],
    header: tuple[int, ...] = (),
) -> tuple[Callable[[Mapping[str, Any]], bytes], Callable[[bytes], dict[str, object]]]:
    """A recipe's packer and unpacker, compiled once: one generated function each that reads
    every name straight into ``packer.pack(...)`` (vectors star-expanded) and builds the
    decoded dict in one expression. Same results and exceptions as a loop over the names
    (``KeyError``, ``TypeError``, ``struct.error``), without its per-package Python loop: the
    mock packs one output package per client every 2 ms. The names enter the generated code as
    indexes into a tuple, never as source text. ``header``: integers packed before the values
    (the unpacker is then meaningless: :meth:`Recipe.framed_packer` uses the packer only)."""
    args = ", ".join([*(f"_h[{i}]" for i in range(len(header))),
                      *(f"values[_n[{i}]]" if c == 1 else f"*values[_n[{i}]]"
                        for i, c in enumerate(counts))])  # fmt: skip
    items, pos = [], 0
    for i, c in enumerate(counts):
        items.append(f"_n[{i}]: f[{pos}]" if c == 1 else f"_n[{i}]: f[{pos}:{pos + c}]")
        pos += c
    source = (
        f"def pack(values):\n    return _pack({args})\n"
        f"def unpack(payload):\n    f = _unpack(payload)\n    return {{{', '.join(items)}}}\n"
    )
    namespace: dict[str, Any] = {"_pack": packer.pack, "_unpack": packer.unpack, "_n": names,
                                 "_h": header}  # fmt: skip
    exec(compile(source, "<rtde recipe codec>", "exec"), namespace)  # noqa: S102
    return namespace["pack"], namespace["unpack"]


def resolve_types(names: Sequence[str], table: Mapping[str, RtdeType]) -> list[str]:
    """Wire type names for ``names`` looked up in ``table``; unknown names give ``NOT_FOUND``."""
    return [table[n].wire_name if n in table else NOT_FOUND for n in names]

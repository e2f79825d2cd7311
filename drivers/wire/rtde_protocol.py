"""RTDE wire messages and framing (protocols 1 and 2), without I/O.

Every message on TCP port 30004 is ``uint16 size`` (whole message, header included), ``uint8
type``, payload; big-endian, no padding. Requests and replies of the same type differ in layout,
so each direction has its own dataclass; every class has ``pack() -> bytes`` (the complete
frame) and ``unpack(payload: bytes)`` (the payload after the 3-byte header).

:class:`FrameDecoder` turns a byte stream into ``(type, payload)`` frames; it never touches a
socket. Both the mock controller's server and the project's own RTDE client use this module.

Protocol 1 (UR's RTDE guide, the layout UR's client library and URCL still speak) differs in
four messages: ``O`` carries no frequency (outputs come at the control rate) and its reply no
recipe id; ``U`` carries no recipe id in either direction; ``M`` is ``uint8 level`` + message
text. Those layouts are the ``None`` recipe id / frequency of :class:`SetupOutputs`,
:class:`SetupReply` and :class:`DataPackage`, and :class:`TextMessageV1`; pick the decoders of
a connection's negotiated version with :func:`client_decoders` / :func:`server_decoders`.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import IntEnum
from typing import TYPE_CHECKING, Any

from drivers.wire.errors import RtdeProtocolError

if TYPE_CHECKING:
    from drivers.wire.rtde_fields import Recipe

HEADER = struct.Struct(">HB")
HEADER_SIZE_BYTES = HEADER.size
MAX_MESSAGE_SIZE_BYTES = 0xFFFF
"""The size field is a uint16: no frame can be longer."""
MAX_RECIPE_NAMES_BYTES = 2048
"""Longest comma-separated list of variable names in one setup request (UR's RTDE guide)."""
PROTOCOL_VERSION = 2
"""The version clients negotiate first (and the layout before any ``V``)."""
SUPPORTED_PROTOCOL_VERSIONS = (1, 2)


class MessageType(IntEnum):
    """RTDE message types: the ASCII letter of each command."""

    REQUEST_PROTOCOL_VERSION = ord("V")
    GET_URCONTROL_VERSION = ord("v")
    TEXT_MESSAGE = ord("M")
    DATA_PACKAGE = ord("U")
    CONTROL_PACKAGE_SETUP_OUTPUTS = ord("O")
    CONTROL_PACKAGE_SETUP_INPUTS = ord("I")
    CONTROL_PACKAGE_START = ord("S")
    CONTROL_PACKAGE_PAUSE = ord("P")


def frame(message_type: int, payload: bytes = b"") -> bytes:
    """Prefix ``payload`` with the RTDE header; raises if the frame would exceed 65535 bytes."""
    size = HEADER_SIZE_BYTES + len(payload)
    if size > MAX_MESSAGE_SIZE_BYTES:
        raise RtdeProtocolError(f"RTDE message of {size} bytes exceeds {MAX_MESSAGE_SIZE_BYTES}")
    return HEADER.pack(size, message_type) + payload


def _expect_size(payload: bytes, size: int, what: str) -> None:
    if len(payload) != size:
        raise RtdeProtocolError(f"{what} payload must be {size} bytes, got {len(payload)}")


def _u8(value: int, what: str) -> None:
    if not 0 <= value <= 255:
        raise ValueError(f"{what} must fit in a uint8, got {value}")


def _check_names(names: tuple[str, ...], what: str) -> None:
    for name in names:
        if not name or "," in name:
            raise ValueError(f"{what} must be non-empty and comma-free, got {name!r}")


def _names_csv(names: tuple[str, ...]) -> bytes:
    return ",".join(names).encode("utf-8")


def _split_csv(data: bytes) -> tuple[str, ...]:
    """Comma-separated names; empty items (ur_rtde's trailing comma) are dropped."""
    return tuple(item for item in data.decode("utf-8", errors="replace").split(",") if item)


@dataclass(frozen=True)
class RequestProtocolVersion:
    """``V`` client -> controller: uint16 protocol version."""

    protocol: int = PROTOCOL_VERSION

    def __post_init__(self) -> None:
        if not 0 <= self.protocol <= 0xFFFF:
            raise ValueError(f"protocol version must fit in a uint16, got {self.protocol}")

    def pack(self) -> bytes:
        return frame(MessageType.REQUEST_PROTOCOL_VERSION, struct.pack(">H", self.protocol))

    @classmethod
    def unpack(cls, payload: bytes) -> RequestProtocolVersion:
        _expect_size(payload, 2, "V request")
        return cls(struct.unpack(">H", payload)[0])


@dataclass(frozen=True)
class Accepted:
    """Reply of ``V``, ``S`` and ``P``: a single uint8 (1 accepted, 0 refused)."""

    message_type: MessageType
    accepted: bool

    def __post_init__(self) -> None:
        if self.message_type not in _ACCEPT_REPLY_TYPES:
            raise ValueError(f"{self.message_type!r} has no accepted-byte reply")

    def pack(self) -> bytes:
        return frame(self.message_type, bytes([1 if self.accepted else 0]))

    @classmethod
    def unpacker(cls, message_type: MessageType) -> Callable[[bytes], Accepted]:
        def unpack(payload: bytes) -> Accepted:
            _expect_size(payload, 1, f"{chr(message_type)} reply")
            return cls(message_type, payload[0] != 0)

        return unpack


_ACCEPT_REPLY_TYPES = (
    MessageType.REQUEST_PROTOCOL_VERSION,
    MessageType.CONTROL_PACKAGE_START,
    MessageType.CONTROL_PACKAGE_PAUSE,
)


@dataclass(frozen=True)
class EmptyRequest:
    """``v``, ``S`` and ``P`` client -> controller: no payload."""

    message_type: MessageType

    def __post_init__(self) -> None:
        if self.message_type not in _EMPTY_REQUEST_TYPES:
            raise ValueError(f"{self.message_type!r} requests are not empty")

    def pack(self) -> bytes:
        return frame(self.message_type)

    @classmethod
    def unpacker(cls, message_type: MessageType) -> Callable[[bytes], EmptyRequest]:
        def unpack(payload: bytes) -> EmptyRequest:
            _expect_size(payload, 0, f"{chr(message_type)} request")
            return cls(message_type)

        return unpack


_EMPTY_REQUEST_TYPES = (
    MessageType.GET_URCONTROL_VERSION,
    MessageType.CONTROL_PACKAGE_START,
    MessageType.CONTROL_PACKAGE_PAUSE,
)


@dataclass(frozen=True)
class ControllerVersion:
    """``v`` controller -> client: uint32 major, minor, bugfix, build."""

    major: int
    minor: int
    bugfix: int
    build: int

    def __post_init__(self) -> None:
        for value in (self.major, self.minor, self.bugfix, self.build):
            if not 0 <= value <= 0xFFFFFFFF:
                raise ValueError(f"controller version parts must fit in a uint32, got {value}")

    def pack(self) -> bytes:
        payload = struct.pack(">4I", self.major, self.minor, self.bugfix, self.build)
        return frame(MessageType.GET_URCONTROL_VERSION, payload)

    @classmethod
    def unpack(cls, payload: bytes) -> ControllerVersion:
        _expect_size(payload, 16, "v reply")
        return cls(*struct.unpack(">4I", payload))


@dataclass(frozen=True)
class TextMessage:
    """``M`` either direction: uint8 len + message, uint8 len + source, uint8 level."""

    message: str
    source: str
    level: int

    def __post_init__(self) -> None:
        _u8(self.level, "text message level")
        for part in (self.message, self.source):
            if len(part.encode("utf-8")) > 255:
                raise ValueError("text message and source are limited to 255 bytes each")

    def pack(self) -> bytes:
        msg, src = self.message.encode("utf-8"), self.source.encode("utf-8")
        payload = bytes([len(msg)]) + msg + bytes([len(src)]) + src + bytes([self.level])
        return frame(MessageType.TEXT_MESSAGE, payload)

    @classmethod
    def unpack(cls, payload: bytes) -> TextMessage:
        try:
            n_msg = payload[0]
            msg = payload[1 : 1 + n_msg]
            n_src = payload[1 + n_msg]
            src = payload[2 + n_msg : 2 + n_msg + n_src]
            level_pos = 2 + n_msg + n_src
            _expect_size(payload, level_pos + 1, "M")
        except IndexError:
            raise RtdeProtocolError(f"truncated M payload of {len(payload)} bytes") from None
        return cls(
            msg.decode("utf-8", errors="replace"),
            src.decode("utf-8", errors="replace"),
            payload[level_pos],
        )


@dataclass(frozen=True)
class TextMessageV1:
    """``M`` either direction in protocol 1: uint8 level + the message text (no source)."""

    level: int
    message: str

    def __post_init__(self) -> None:
        _u8(self.level, "text message level")

    @property
    def source(self) -> str:
        """Protocol 1 messages name no source: always ``""``."""
        return ""

    def pack(self) -> bytes:
        return frame(MessageType.TEXT_MESSAGE, bytes([self.level]) + self.message.encode("utf-8"))

    @classmethod
    def unpack(cls, payload: bytes) -> TextMessageV1:
        if not payload:
            raise RtdeProtocolError("protocol 1 M payload needs a level byte")
        return cls(payload[0], payload[1:].decode("utf-8", errors="replace"))


@dataclass(frozen=True)
class SetupOutputs:
    """``O`` client -> controller: double frequency (Hz) + comma-separated names.

    ``frequency_hz`` None is protocol 1's layout: names only, outputs at the control rate.
    The frequency is not validated here: the controller must be able to decode and refuse
    whatever a client sends (NaN, 0, above the control rate).
    """

    frequency_hz: float | None
    names: tuple[str, ...]

    def __post_init__(self) -> None:
        _check_names(self.names, "variable names")

    def pack(self) -> bytes:
        head = b"" if self.frequency_hz is None else struct.pack(">d", self.frequency_hz)
        return frame(MessageType.CONTROL_PACKAGE_SETUP_OUTPUTS, head + _names_csv(self.names))

    @classmethod
    def unpack(cls, payload: bytes) -> SetupOutputs:
        if len(payload) < 8:
            raise RtdeProtocolError(f"O request needs at least 8 bytes, got {len(payload)}")
        return cls(struct.unpack(">d", payload[:8])[0], _split_csv(payload[8:]))

    @classmethod
    def unpack_v1(cls, payload: bytes) -> SetupOutputs:
        """Protocol 1: the payload is the name list alone."""
        return cls(None, _split_csv(payload))


@dataclass(frozen=True)
class SetupInputs:
    """``I`` client -> controller: comma-separated names."""

    names: tuple[str, ...]

    def __post_init__(self) -> None:
        _check_names(self.names, "variable names")

    def pack(self) -> bytes:
        return frame(MessageType.CONTROL_PACKAGE_SETUP_INPUTS, _names_csv(self.names))

    @classmethod
    def unpack(cls, payload: bytes) -> SetupInputs:
        return cls(_split_csv(payload))


@dataclass(frozen=True)
class SetupReply:
    """``O``/``I`` controller -> client: uint8 recipe id + comma-separated type names.

    A refused setup (a ``NOT_FOUND`` or ``IN_USE`` in ``types``) carries recipe id 0.
    ``recipe_id`` None is protocol 1's output reply: the type names alone.
    """

    message_type: MessageType
    recipe_id: int | None
    types: tuple[str, ...]

    def __post_init__(self) -> None:
        if self.message_type not in (
            MessageType.CONTROL_PACKAGE_SETUP_OUTPUTS,
            MessageType.CONTROL_PACKAGE_SETUP_INPUTS,
        ):
            raise ValueError(f"{self.message_type!r} is not a setup message")
        if self.recipe_id is None:
            if self.message_type != MessageType.CONTROL_PACKAGE_SETUP_OUTPUTS:
                raise ValueError("only a protocol 1 output setup reply has no recipe id")
        else:
            _u8(self.recipe_id, "recipe id")
        _check_names(self.types, "type names")

    @property
    def refused(self) -> bool:
        """True when a type slot says ``NOT_FOUND``/``IN_USE`` (or, protocol 2, the id is 0)."""
        return self.recipe_id == 0 or any(t in ("NOT_FOUND", "IN_USE") for t in self.types)

    def pack(self) -> bytes:
        head = b"" if self.recipe_id is None else bytes([self.recipe_id])
        return frame(self.message_type, head + _names_csv(self.types))

    @classmethod
    def unpack_outputs_v1(cls, payload: bytes) -> SetupReply:
        """Protocol 1 output setup reply: the type names alone."""
        return cls(MessageType.CONTROL_PACKAGE_SETUP_OUTPUTS, None, _split_csv(payload))

    @classmethod
    def unpacker(cls, message_type: MessageType) -> Callable[[bytes], SetupReply]:
        def unpack(payload: bytes) -> SetupReply:
            if not payload:
                raise RtdeProtocolError(f"{chr(message_type)} reply needs a recipe id byte")
            return cls(message_type, payload[0], _split_csv(payload[1:]))

        return unpack


@dataclass(frozen=True)
class DataPackage:
    """``U`` either direction: uint8 recipe id + values packed per the recipe (opaque here).

    ``recipe_id`` None is protocol 1's layout: the packed values alone.
    """

    recipe_id: int | None
    values: bytes

    def __post_init__(self) -> None:
        if self.recipe_id is not None:
            _u8(self.recipe_id, "recipe id")

    def pack(self) -> bytes:
        if self.recipe_id is None:
            return frame(MessageType.DATA_PACKAGE, self.values)
        return frame(MessageType.DATA_PACKAGE, bytes([self.recipe_id]) + self.values)

    @staticmethod
    def packer(recipe: Recipe, recipe_id: int | None) -> Callable[[Mapping[str, Any]], bytes]:
        """The compiled packer of ``recipe``'s whole ``U`` frames: ``packer(values)`` is
        ``DataPackage(recipe_id, recipe.pack_values(values)).pack()`` in one ``struct`` call
        (:meth:`~drivers.wire.rtde_fields.Recipe.framed_packer`; the controller sends one per
        client every control tick). ``recipe_id`` None: protocol 1 (no id byte). Raises
        :class:`RtdeProtocolError` when the frame would exceed 65535 bytes."""
        if recipe_id is not None:
            _u8(recipe_id, "recipe id")
        size = HEADER_SIZE_BYTES + (recipe_id is not None) + recipe.size_bytes
        if size > MAX_MESSAGE_SIZE_BYTES:
            raise RtdeProtocolError(
                f"RTDE message of {size} bytes exceeds {MAX_MESSAGE_SIZE_BYTES}"
            )
        if recipe_id is None:
            return recipe.framed_packer("HB", (size, int(MessageType.DATA_PACKAGE)))
        return recipe.framed_packer("HBB", (size, int(MessageType.DATA_PACKAGE), recipe_id))

    @classmethod
    def unpack(cls, payload: bytes) -> DataPackage:
        if not payload:
            raise RtdeProtocolError("U package needs a recipe id byte")
        return cls(payload[0], bytes(payload[1:]))

    @classmethod
    def unpack_v1(cls, payload: bytes) -> DataPackage:
        """Protocol 1: the payload is the packed values alone."""
        return cls(None, bytes(payload))


ClientMessage = (
    RequestProtocolVersion
    | EmptyRequest
    | TextMessage
    | TextMessageV1
    | SetupOutputs
    | SetupInputs
    | DataPackage
)
ServerMessage = (
    Accepted | ControllerVersion | TextMessage | TextMessageV1 | SetupReply | DataPackage
)

_MT = MessageType
CLIENT_DECODERS: dict[int, Callable[[bytes], ClientMessage]] = {
    _MT.REQUEST_PROTOCOL_VERSION: RequestProtocolVersion.unpack,
    _MT.GET_URCONTROL_VERSION: EmptyRequest.unpacker(_MT.GET_URCONTROL_VERSION),
    _MT.TEXT_MESSAGE: TextMessage.unpack,
    _MT.CONTROL_PACKAGE_SETUP_OUTPUTS: SetupOutputs.unpack,
    _MT.CONTROL_PACKAGE_SETUP_INPUTS: SetupInputs.unpack,
    _MT.CONTROL_PACKAGE_START: EmptyRequest.unpacker(_MT.CONTROL_PACKAGE_START),
    _MT.CONTROL_PACKAGE_PAUSE: EmptyRequest.unpacker(_MT.CONTROL_PACKAGE_PAUSE),
    _MT.DATA_PACKAGE: DataPackage.unpack,
}
"""Payload decoders of messages a client sends, by type byte."""

SERVER_DECODERS: dict[int, Callable[[bytes], ServerMessage]] = {
    _MT.REQUEST_PROTOCOL_VERSION: Accepted.unpacker(_MT.REQUEST_PROTOCOL_VERSION),
    _MT.GET_URCONTROL_VERSION: ControllerVersion.unpack,
    _MT.TEXT_MESSAGE: TextMessage.unpack,
    _MT.CONTROL_PACKAGE_SETUP_OUTPUTS: SetupReply.unpacker(_MT.CONTROL_PACKAGE_SETUP_OUTPUTS),
    _MT.CONTROL_PACKAGE_SETUP_INPUTS: SetupReply.unpacker(_MT.CONTROL_PACKAGE_SETUP_INPUTS),
    _MT.CONTROL_PACKAGE_START: Accepted.unpacker(_MT.CONTROL_PACKAGE_START),
    _MT.CONTROL_PACKAGE_PAUSE: Accepted.unpacker(_MT.CONTROL_PACKAGE_PAUSE),
    _MT.DATA_PACKAGE: DataPackage.unpack,
}
"""Payload decoders of messages a controller sends, by type byte."""

_V1_CLIENT: dict[int, Callable[[bytes], ClientMessage]] = {
    **CLIENT_DECODERS,
    _MT.TEXT_MESSAGE: TextMessageV1.unpack,
    _MT.CONTROL_PACKAGE_SETUP_OUTPUTS: SetupOutputs.unpack_v1,
    _MT.DATA_PACKAGE: DataPackage.unpack_v1,
}
_V1_SERVER: dict[int, Callable[[bytes], ServerMessage]] = {
    **SERVER_DECODERS,
    _MT.TEXT_MESSAGE: TextMessageV1.unpack,
    _MT.CONTROL_PACKAGE_SETUP_OUTPUTS: SetupReply.unpack_outputs_v1,
    _MT.DATA_PACKAGE: DataPackage.unpack_v1,
}


def _check_version(protocol: int) -> None:
    if protocol not in SUPPORTED_PROTOCOL_VERSIONS:
        raise ValueError(
            f"RTDE protocol must be one of {SUPPORTED_PROTOCOL_VERSIONS}, got {protocol}"
        )


def client_decoders(protocol: int) -> dict[int, Callable[[bytes], ClientMessage]]:
    """Decoders of client messages in ``protocol`` (1 or 2), by type byte."""
    _check_version(protocol)
    return CLIENT_DECODERS if protocol == 2 else _V1_CLIENT


def server_decoders(protocol: int) -> dict[int, Callable[[bytes], ServerMessage]]:
    """Decoders of controller messages in ``protocol`` (1 or 2), by type byte."""
    _check_version(protocol)
    return SERVER_DECODERS if protocol == 2 else _V1_SERVER


@dataclass(frozen=True)
class RawFrame:
    """One complete frame cut from the stream: type byte (possibly unknown) and payload."""

    message_type: int
    payload: bytes


class FrameDecoder:
    """Cuts a TCP byte stream into :class:`RawFrame` s; keeps partial frames until complete.

    A size field below the 3-byte header cannot be resynchronised: :meth:`feed` raises
    :class:`RtdeProtocolError` and the connection must be closed.
    """

    def __init__(self) -> None:
        self._buffer = bytearray()

    @property
    def pending_bytes(self) -> int:
        """Bytes of an incomplete frame held back so far."""
        return len(self._buffer)

    def feed(self, data: bytes) -> list[RawFrame]:
        """Append ``data`` and return every frame it completes, in order."""
        self._buffer += data
        frames: list[RawFrame] = []
        buf = self._buffer
        pos = 0
        while len(buf) - pos >= HEADER_SIZE_BYTES:
            size, message_type = HEADER.unpack_from(buf, pos)
            if size < HEADER_SIZE_BYTES:
                raise RtdeProtocolError(f"RTDE size field {size} is smaller than the header")
            if len(buf) - pos < size:
                break
            frames.append(RawFrame(message_type, bytes(buf[pos + HEADER_SIZE_BYTES : pos + size])))
            pos += size
        del buf[:pos]
        return frames

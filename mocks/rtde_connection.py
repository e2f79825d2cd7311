"""Server side of one RTDE connection as an I/O-free state machine (bytes in -> events out).

The asyncio adapter (:class:`mocks.servers.RtdeProtocol`) feeds received bytes to
:meth:`RtdeServerConnection.receive_data` and acts on the returned events: it writes
:class:`Reply` bytes to the socket, hands :class:`InputReceived` values to the controller, logs
:class:`PacketDropped` and closes the socket on :class:`ProtocolViolation`. Input variables are
owned by at most one connection at a time (:class:`InputOwnership`, shared by all connections).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from drivers.wire.errors import RtdeProtocolError
from drivers.wire.rtde_fields import (
    IN_USE,
    INPUT_FIELDS,
    MOCK_OUTPUT_FIELDS,
    NOT_FOUND,
    OUTPUT_FIELDS,
    Recipe,
    RtdeType,
    resolve_types,
)
from drivers.wire.rtde_protocol import (
    HEADER_SIZE_BYTES,
    MAX_MESSAGE_SIZE_BYTES,
    MAX_RECIPE_NAMES_BYTES,
    PROTOCOL_VERSION,
    SUPPORTED_PROTOCOL_VERSIONS,
    Accepted,
    ControllerVersion,
    DataPackage,
    EmptyRequest,
    FrameDecoder,
    MessageType,
    RequestProtocolVersion,
    SetupInputs,
    SetupOutputs,
    SetupReply,
    TextMessage,
    TextMessageV1,
    client_decoders,
)

SERVED_OUTPUTS = {**OUTPUT_FIELDS, **MOCK_OUTPUT_FIELDS}
"""The outputs a client may subscribe to: UR's table plus the mock-only fields."""


@dataclass(frozen=True)
class Reply:
    """Bytes to write back to this client, in order."""

    data: bytes


@dataclass(frozen=True)
class InputReceived:
    """A valid input data package: ``values`` by variable name, ``arrival_ns`` monotonic."""

    recipe_id: int
    values: Mapping[str, object]
    arrival_ns: int


@dataclass(frozen=True)
class PacketDropped:
    """A frame that was ignored (connection kept): unknown type/recipe, wrong size, ..."""

    reason: str
    message_type: int
    size_bytes: int
    input_names: tuple[str, ...] = ()
    """The variables of the input recipe of a dropped data package (empty otherwise)."""


@dataclass(frozen=True)
class ClientText:
    """A text message (``M``) the client logged on the controller."""

    message: TextMessage | TextMessageV1


@dataclass(frozen=True)
class StreamingChanged:
    """The client started (``S``) or paused (``P``) the output stream."""

    started: bool


@dataclass(frozen=True)
class RecipeConfigured:
    """A setup request was answered: ``recipe`` is None when it was refused.

    ``refusal`` says why a recipe that names only known variables was refused (too large).
    """

    direction: str  # "output" or "input"
    names: tuple[str, ...]
    recipe: Recipe | None
    refusal: str = ""


@dataclass(frozen=True)
class ProtocolViolation:
    """The stream cannot be resynchronised: the server must close the connection."""

    reason: str


Event = (
    Reply
    | InputReceived
    | PacketDropped
    | ClientText
    | StreamingChanged
    | RecipeConfigured
    | ProtocolViolation
)


def recipe_overflow(
    names: tuple[str, ...], table: Mapping[str, RtdeType]
) -> tuple[int, str] | None:
    """The first name that does not fit in a recipe, and why; None when all fit.

    A recipe fits when its comma-separated names take at most :data:`MAX_RECIPE_NAMES_BYTES`
    (UR's RTDE guide) and one data package of it (header, recipe id, values) is at most
    :data:`MAX_MESSAGE_SIZE_BYTES`, the largest RTDE message.
    """
    names_bytes = -1
    package_bytes = HEADER_SIZE_BYTES + 1
    for i, name in enumerate(names):
        names_bytes += len(name.encode()) + 1
        if names_bytes > MAX_RECIPE_NAMES_BYTES:
            return i, (
                f"{len(names)} names take more than the {MAX_RECIPE_NAMES_BYTES} bytes a "
                f"recipe's name list may have (from name {i}, {name[:40]!r})"
            )
        if name not in table:  # answered NOT_FOUND anyway
            continue
        package_bytes += table[name].size_bytes
        if package_bytes > MAX_MESSAGE_SIZE_BYTES:
            return i, (
                f"a data package of these {len(names)} variables would exceed the "
                f"{MAX_MESSAGE_SIZE_BYTES}-byte RTDE message limit (from name {i}, {name[:40]!r})"
            )
    return None


@dataclass
class InputOwnership:
    """Which connection owns each input variable (shared by every connection of one server)."""

    owners: dict[str, int] = field(default_factory=dict)

    def claim(self, connection_id: int, names: tuple[str, ...]) -> list[str]:
        """Type names for an input setup; ``IN_USE``/``NOT_FOUND`` slots refuse the recipe.

        Ownership is taken only when every name is free (or already this connection's).
        """
        types = resolve_types(names, INPUT_FIELDS)
        for i, name in enumerate(names):
            owner = self.owners.get(name, connection_id)
            if types[i] != NOT_FOUND and owner != connection_id:
                types[i] = IN_USE
        if all(t not in (NOT_FOUND, IN_USE) for t in types):
            for name in names:
                self.owners[name] = connection_id
        return types

    def release(self, connection_id: int) -> None:
        """Free every input owned by ``connection_id`` (on disconnect)."""
        for name in [n for n, owner in self.owners.items() if owner == connection_id]:
            del self.owners[name]


_DATA_PACKAGE = int(MessageType.DATA_PACKAGE)
_V2_DECODERS = client_decoders(PROTOCOL_VERSION)
_INPUT_HEADER_BYTES = HEADER_SIZE_BYTES + 1
"""Size, type and recipe id: what precedes a protocol 2 input package's values."""


class RtdeServerConnection:
    """State of one client connection: negotiated version, recipes, streaming flag.

    Protocols 1 and 2 are served (UR's RTDE guide). Until a ``V`` is accepted, messages are read
    in protocol 2's layout, the one every current client negotiates. Protocol 1 outputs carry no
    frequency and come at the control rate; its data packages carry no recipe id, so an input
    package fills the most recently set up input recipe (a protocol 1 client has one).

    Args:
        connection_id: unique per server, used for input ownership.
        controller_version: what ``v`` answers.
        control_frequency_hz: the controller's tick rate; output frequencies are capped to it.
        ownership: the server-wide :class:`InputOwnership` table.
    """

    def __init__(
        self,
        connection_id: int,
        controller_version: ControllerVersion,
        control_frequency_hz: float,
        ownership: InputOwnership,
    ) -> None:
        self.connection_id = connection_id
        self._version = controller_version
        self._control_frequency_hz = control_frequency_hz
        self._ownership = ownership
        self._decoder = FrameDecoder()
        self.protocol_version: int | None = None
        self._decoders = client_decoders(PROTOCOL_VERSION)
        self.output_recipe: Recipe | None = None
        self.output_frequency_hz = 0.0
        self.input_recipes: dict[int, Recipe] = {}
        self.started = False
        self._next_output_id = 1
        self._output_phase = 0.0
        self._output_packer: tuple[Recipe, int | None, Callable[[Mapping[str, Any]], bytes]] | None
        self._output_packer = None
        """The output recipe's compiled frame packer (:meth:`DataPackage.packer`), with the
        recipe and id it was made for."""

    def receive_data(self, data: bytes, arrival_ns: int) -> list[Event]:
        """Consume bytes from the socket; return the replies and events they cause, in order."""
        try:
            frames = self._decoder.feed(data)
        except RtdeProtocolError as exc:
            return [ProtocolViolation(str(exc))]
        events: list[Event] = []
        for raw in frames:
            if raw.message_type == _DATA_PACKAGE and self._decoders is _V2_DECODERS:
                # an input package of a known recipe, the streaming case: decoded directly
                # (what DataPackage.unpack and _input_package do when nothing is wrong)
                payload = raw.payload
                recipe = self.input_recipes.get(payload[0]) if payload else None
                if recipe is not None:
                    try:
                        values = recipe.unpack_values(payload[1:])
                    except struct.error:
                        pass  # the general path reports it
                    else:
                        events.append(InputReceived(payload[0], values, arrival_ns))
                        continue
            decode = self._decoders.get(raw.message_type)
            if decode is None:
                events.append(
                    PacketDropped(f"unknown message type {raw.message_type}", raw.message_type,
                                  len(raw.payload) + 3)
                )  # fmt: skip
                continue
            try:
                message = decode(raw.payload)
            except RtdeProtocolError as exc:
                events.append(PacketDropped(str(exc), raw.message_type, len(raw.payload) + 3))
                continue
            events.extend(self._handle(message, arrival_ns))
        return events

    def input_values(self, data: bytes) -> dict[str, object] | None:
        """The decoded values when ``data`` is exactly one whole input package of a known
        recipe (protocol 2) and no partial frame is pending: the streaming case, one read
        per package. Else None, and nothing is consumed: :meth:`receive_data` takes ``data``.

        The values equal those of :meth:`receive_data`'s :class:`InputReceived` for the same
        bytes (tested on random recipes and streams); no frame, event or list is made.
        """
        if (
            len(data) < _INPUT_HEADER_BYTES
            or data[2] != _DATA_PACKAGE
            or (data[0] << 8 | data[1]) != len(data)
            or self._decoders is not _V2_DECODERS
            or self._decoder.pending_bytes
        ):
            return None
        recipe = self.input_recipes.get(data[3])
        if recipe is None:
            return None
        try:
            return recipe.unpack_values(data[_INPUT_HEADER_BYTES:])
        except struct.error:
            return None  # receive_data reports it

    def close(self) -> None:
        """Release the inputs this connection owned."""
        self._ownership.release(self.connection_id)

    def _handle(self, message: object, arrival_ns: int) -> list[Event]:
        mt = MessageType
        if isinstance(message, DataPackage):
            return [self._input_package(message, arrival_ns)]
        if isinstance(message, RequestProtocolVersion):
            ok = message.protocol in SUPPORTED_PROTOCOL_VERSIONS
            if ok:
                self.protocol_version = message.protocol
                self._decoders = client_decoders(message.protocol)
            return [Reply(Accepted(mt.REQUEST_PROTOCOL_VERSION, ok).pack())]
        if isinstance(message, EmptyRequest):
            if message.message_type == mt.GET_URCONTROL_VERSION:
                return [Reply(self._version.pack())]
            start = message.message_type == mt.CONTROL_PACKAGE_START
            self.started = start
            # the first package goes out on the next tick, then one every 1/f s
            self._output_phase = 1.0 - self.output_frequency_hz / self._control_frequency_hz
            return [Reply(Accepted(message.message_type, True).pack()), StreamingChanged(start)]
        if isinstance(message, SetupOutputs):
            refusal = recipe_overflow(message.names, SERVED_OUTPUTS)
            reply = self._setup_outputs(message, refusal)
            recipe = None if reply.refused else self.output_recipe
            return self._setup_answer("output", message.names, reply, recipe, refusal)
        if isinstance(message, SetupInputs):
            refusal = recipe_overflow(message.names, INPUT_FIELDS)
            reply = self._setup_inputs(message, refusal)
            recipe = self.input_recipes.get(reply.recipe_id) if reply.recipe_id else None
            return self._setup_answer("input", message.names, reply, recipe, refusal)
        if isinstance(message, TextMessage | TextMessageV1):
            return [ClientText(message)]
        raise TypeError(f"unhandled RTDE message {message!r}")  # unreachable: decoders are total

    @staticmethod
    def _setup_answer(
        direction: str, names: tuple[str, ...], reply: SetupReply, recipe: Recipe | None,
        refusal: tuple[int, str] | None,
    ) -> list[Event]:  # fmt: skip
        try:
            data = reply.pack()
        except RtdeProtocolError:  # e.g. 30,000 one-letter names: no answer fits a message
            return [ProtocolViolation(f"{direction} setup of {len(names)} names cannot be "
                                      "answered in one RTDE message")]  # fmt: skip
        reason = refusal[1] if refusal else ""
        return [Reply(data), RecipeConfigured(direction, names, recipe, reason)]

    def _setup_outputs(self, message: SetupOutputs, refusal: tuple[int, str] | None) -> SetupReply:
        types = resolve_types(message.names, SERVED_OUTPUTS)
        if refusal is not None:  # the names that do not fit are not available, as NOT_FOUND
            types[refusal[0] :] = [NOT_FOUND] * (len(types) - refusal[0])
        v1 = message.frequency_hz is None  # protocol 1: the control rate, no recipe id
        freq = self._control_frequency_hz if message.frequency_hz is None else message.frequency_hz
        valid = bool(message.names) and NOT_FOUND not in types
        if not (math.isfinite(freq) and freq > 0):
            valid = False
        if not valid:
            return SetupReply(MessageType.CONTROL_PACKAGE_SETUP_OUTPUTS, None if v1 else 0,
                              tuple(types))  # fmt: skip
        recipe_id = self._next_output_id
        self._next_output_id = self._next_output_id % 255 + 1
        self.output_recipe = Recipe(
            recipe_id, message.names, tuple(RtdeType.from_wire_name(t) for t in types)
        )
        self.output_frequency_hz = min(freq, self._control_frequency_hz)
        self._output_phase = 1.0 - self.output_frequency_hz / self._control_frequency_hz
        return SetupReply(MessageType.CONTROL_PACKAGE_SETUP_OUTPUTS, None if v1 else recipe_id,
                          tuple(types))  # fmt: skip

    def _setup_inputs(self, message: SetupInputs, refusal: tuple[int, str] | None) -> SetupReply:
        if refusal is not None:  # the names that do not fit are not available, as NOT_FOUND
            types = resolve_types(message.names, INPUT_FIELDS)
            types[refusal[0] :] = [NOT_FOUND] * (len(types) - refusal[0])
            return SetupReply(MessageType.CONTROL_PACKAGE_SETUP_INPUTS, 0, tuple(types))
        types = self._ownership.claim(self.connection_id, message.names)
        if not message.names or NOT_FOUND in types or IN_USE in types:
            return SetupReply(MessageType.CONTROL_PACKAGE_SETUP_INPUTS, 0, tuple(types))
        recipe_id = len(self.input_recipes) + 1
        if recipe_id > 255:
            return SetupReply(MessageType.CONTROL_PACKAGE_SETUP_INPUTS, 0, tuple(types))
        self.input_recipes[recipe_id] = Recipe(
            recipe_id, message.names, tuple(RtdeType.from_wire_name(t) for t in types)
        )
        return SetupReply(MessageType.CONTROL_PACKAGE_SETUP_INPUTS, recipe_id, tuple(types))

    def _input_package(self, package: DataPackage, arrival_ns: int) -> Event:
        size = len(package.values) + HEADER_SIZE_BYTES + (package.recipe_id is not None)
        if package.recipe_id is None:  # protocol 1: the latest input recipe
            if not self.input_recipes:
                return PacketDropped("input package before any input setup",
                                     MessageType.DATA_PACKAGE, size)  # fmt: skip
            recipe_id = max(self.input_recipes)
        else:
            recipe_id = package.recipe_id
        recipe = self.input_recipes.get(recipe_id)
        if recipe is None:
            return PacketDropped(
                f"unknown input recipe id {package.recipe_id}", MessageType.DATA_PACKAGE, size
            )
        try:
            values = recipe.unpack_values(package.values)
        except struct.error:
            return PacketDropped(
                f"input recipe {recipe_id} needs {recipe.size_bytes} value bytes, "
                f"got {len(package.values)}",
                MessageType.DATA_PACKAGE,
                size,
                tuple(recipe.names),
            )
        return InputReceived(recipe_id, values, arrival_ns)

    def output_due(self) -> bool:
        """Call once per control tick: True when this connection's next output package is due.

        Packages go out at the recipe's frequency (capped at the control rate) while started.
        """
        if not self.started or self.output_recipe is None:
            return False
        self._output_phase += self.output_frequency_hz / self._control_frequency_hz
        if self._output_phase >= 1.0 - 1e-9:
            self._output_phase = min(self._output_phase - 1.0, 1.0)
            return True
        return False

    def output_package(self, values: Mapping[str, object]) -> bytes:
        """The ``U`` frame of the output recipe filled from ``values`` (every recipe name)."""
        if self.output_recipe is None:
            raise RtdeProtocolError("no output recipe has been set up on this connection")
        recipe = self.output_recipe
        recipe_id = None if self.protocol_version == 1 else recipe.recipe_id
        packer = self._output_packer
        if packer is None or packer[0] is not recipe or packer[1] != recipe_id:
            packer = self._output_packer = (
                recipe,
                recipe_id,
                DataPackage.packer(recipe, recipe_id),
            )
        return packer[2](values)

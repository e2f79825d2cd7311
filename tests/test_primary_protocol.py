"""Primary/secondary (30001/30002) and real-time (30003) wire formats: sizes, exact bytes,
pack -> unpack round trips of every package type, chunked streams, truncated and corrupt input.
Also the calibration file of :mod:`planner.calibration`."""

from __future__ import annotations

import dataclasses
import math
import struct

import numpy as np
import pytest

from drivers.wire.errors import PrimaryProtocolError, UnsupportedVersionError
from drivers.wire.primary import (
    CartesianInfo,
    ConfigurationData,
    Euromap67,
    JointData,
    KinematicsInfo,
    MasterboardData,
    MessageDecoder,
    PrimaryLayout,
    RawMessage,
    RawRobotMessage,
    RawSubPackage,
    RobotModeData,
    RobotStateMessage,
    StateType,
    ToolData,
    VersionMessage,
    decode_message,
)
from drivers.wire.realtime import (
    LAYOUTS,
    REALTIME_3_5,
    REALTIME_3_10,
    REALTIME_5_10,
    RealtimeDecoder,
    layout_for_version,
    pack_realtime,
    unpack_realtime,
)
from planner.calibration import (
    ArmCalibration,
    CalibrationError,
    DhParameters,
    format_calibration_toml,
    parse_calibration_toml,
)
from planner.controllers import CONTROLLERS
from planner.robot import UR5, UR5E

CB3 = PrimaryLayout.for_version(CONTROLLERS["cb3"].version)
E_SERIES = PrimaryLayout.for_version(CONTROLLERS["e-series"].version)
RNG_SEED = 20240611


def _f32(rng: np.random.Generator, n: int = 6) -> tuple[float, ...]:
    """Values exactly representable as float32 (they travel as floats)."""
    return tuple(float(np.float32(v)) for v in rng.uniform(-50, 50, n))


def _packages(rng: np.random.Generator, euromap: bool, layout: PrimaryLayout = E_SERIES) -> list:
    six = lambda lo=-3.0, hi=3.0: tuple(rng.uniform(lo, hi, 6).tolist())  # noqa: E731
    return [
        RobotModeData(
            123456789, True, True, True, False, True, False, True, 7, 1, 0.5, 0.25, 1.0, 0
        ),  # fmt: skip
        JointData(
            six(),
            six(),
            six(),
            _f32(rng),
            _f32(rng),
            _f32(rng),
            _f32(rng),
            (253, 253, 252, 251, 253, 236),
        ),  # fmt: skip
        ToolData(1, 0, 0.125, -2.5, 24.0, 12, 0.5, 31.25, 253),
        MasterboardData(
            0x12345678,
            0x00FF00FF,
            1,
            0,
            3.5,
            -0.25,
            0,
            1,
            0.004,
            7.5,
            24.0,
            48.0,
            1.5,
            0.125,
            3,
            True,
            Euromap67(7, 9, 24.0, 0.5) if euromap else None,
            0xDEADBEEF,
            2,
            True,
            int(layout.masterboard_trailing_reserved),
        ),  # fmt: skip
        CartesianInfo(six(-1, 1), six(-0.1, 0.1)),
        KinematicsInfo(
            (1, 2, 3, 0xFFFFFFFF, 5, 6),
            six(-0.01, 0.01),
            six(-0.5, 0.5),
            six(-0.2, 0.2),
            six(-2, 2),
            7,
        ),  # fmt: skip
        ConfigurationData(
            six(-7, -6),
            six(6, 7),
            six(3, 3.5),
            six(30, 40),
            1.05,
            1.4,
            0.25,
            1.2,
            0.25,
            six(-0.5, 0.5),
            six(0, 0.2),
            six(-2, 2),
            six(-0.1, 0.1),
            6,
            4,
            1,
            3,
        ),  # fmt: skip
        RawSubPackage(int(StateType.FORCE_MODE_DATA), bytes(range(56))),
    ]


# Sub-package sizes, header included: UR's client-interface tables; the e-Series ones match a
# robot state message of URSim 5.8 (UR5e) byte for byte in size.
SIZES = {
    RobotModeData: 47, JointData: 251, ToolData: 37, CartesianInfo: 101, KinematicsInfo: 225,
    ConfigurationData: 445,
}  # fmt: skip


@pytest.mark.parametrize("layout", [CB3, E_SERIES], ids=["cb3", "e-series"])
@pytest.mark.parametrize("euromap", [False, True])
def test_every_package_type_round_trips_with_the_documented_size(
    layout: PrimaryLayout, euromap: bool
) -> None:
    rng = np.random.default_rng(RNG_SEED)
    packages = _packages(rng, euromap, layout)
    for package in packages:
        packed = package.pack(layout)
        size, kind = struct.unpack_from(">iB", packed)
        assert size == len(packed)
        expected = SIZES.get(type(package))
        if isinstance(package, MasterboardData):
            expected = (75 if layout.masterboard_trailing_reserved else 74) + 16 * euromap
        if expected is not None:
            assert size == expected, type(package).__name__
        if isinstance(package, RawSubPackage):
            assert (kind, packed[5:]) == (package.state_type, package.body)
            continue
        assert kind == package.TYPE
        assert type(package).unpack(packed[5:], layout) == package
    message = RobotStateMessage(tuple(packages))
    frame = message.pack(layout)
    decoded = decode_message(frame, layout)
    assert decoded == message
    assert decoded.get(KinematicsInfo) == packages[5]  # type: ignore[union-attr]
    assert decode_message(frame, None) == RawMessage(16, frame[5:])  # no layout: not decoded


def test_masterboard_reserved_byte_exists_on_e_series_only() -> None:
    mb = _packages(np.random.default_rng(RNG_SEED), False)[3]
    cb3, e_series = mb.pack(CB3), mb.pack(E_SERIES)
    assert cb3[:5] == b"\x00\x00\x00\x4a\x03" and e_series[:5] == b"\x00\x00\x00\x4b\x03"
    assert e_series[5:-1] == cb3[5:]
    assert mb.pack(E_SERIES)[-1] == 1  # reserved2
    assert MasterboardData.unpack(mb.pack(CB3)[5:], CB3).reserved2 == 0


def test_version_message_exact_bytes_and_round_trip() -> None:
    message = VersionMessage("URControl", 5, 24, 0, 0, "04-10-2025, 00:25:33")
    expected = (b"\x00\x00\x00\x37\x14" + bytes(8) + b"\xfe\x03" + b"\x09URControl" + b"\x05\x18"
                + bytes(8) + b"04-10-2025, 00:25:33")  # fmt: skip
    assert message.pack() == expected
    assert decode_message(expected, None) == message
    cb3 = CONTROLLERS["cb3"].version
    v = VersionMessage("URControl", *cb3, "mock", timestamp=99, source=-2)
    assert decode_message(v.pack(), None) == v and v.version == cb3


def test_other_robot_messages_come_back_raw() -> None:
    body = b"\x00" * 8 + b"\xfe\x00hello"  # a text message (robot message type 0)
    frame = struct.pack(">iB", 5 + len(body), 20) + body
    assert decode_message(frame, CB3) == RawRobotMessage(0, -2, 0, b"hello")
    other = struct.pack(">iB", 9, 25) + b"abcd"
    assert decode_message(other, CB3) == RawMessage(25, b"abcd")


def test_stream_decoder_cuts_messages_in_any_chunking() -> None:
    rng = np.random.default_rng(RNG_SEED)
    frames = [VersionMessage("URControl", 3, 15, 8, 106339, "x").pack(),
              RobotStateMessage(tuple(_packages(rng, False, CB3))).pack(CB3),
              RobotStateMessage(tuple(_packages(rng, True, CB3))).pack(CB3)]  # fmt: skip
    stream = b"".join(frames)
    for chunk in (1, 7, 1000, len(stream)):
        decoder = MessageDecoder()
        out: list[bytes] = []
        for i in range(0, len(stream), chunk):
            out += decoder.feed(stream[i : i + chunk])
        assert out == frames


def test_truncated_and_corrupt_input_raise() -> None:
    rng = np.random.default_rng(RNG_SEED)
    frame = RobotStateMessage(tuple(_packages(rng, False, CB3))).pack(CB3)
    with pytest.raises(PrimaryProtocolError, match="announces"):
        decode_message(frame[:-1], CB3)  # size field says one byte more
    cut = struct.pack(">iB", len(frame) - 10, 16) + frame[5:-10]
    with pytest.raises(PrimaryProtocolError, match="sub-package type"):
        decode_message(cut, CB3)  # the last sub-package runs past the message
    with pytest.raises(PrimaryProtocolError, match="at least 42 bytes"):
        RobotModeData.unpack(b"\x00" * 41, CB3)
    with pytest.raises(PrimaryProtocolError, match="not a primary stream"):
        MessageDecoder().feed(b"\x00\x00\x00\x02\x10")
    with pytest.raises(PrimaryProtocolError, match="not a primary stream"):
        MessageDecoder().feed(b"\x7f\xff\xff\xff\x10")
    with pytest.raises(PrimaryProtocolError, match="project name length"):
        decode_message(struct.pack(">iBQbbb", 16, 20, 0, -2, 3, -1), None)


def test_longer_packages_of_later_versions_are_read_by_prefix() -> None:
    """UR: later versions may append fields; the known ones are read, the rest ignored."""
    rmd = _packages(np.random.default_rng(RNG_SEED), False)[0]
    assert RobotModeData.unpack(rmd.pack(CB3)[5:] + b"\x01\x02", CB3) == rmd


def test_only_versions_with_known_layouts_are_accepted() -> None:
    with pytest.raises(UnsupportedVersionError) as info:
        PrimaryLayout(3, 1)
    assert info.value.version == (3, 1)
    with pytest.raises(UnsupportedVersionError):
        PrimaryLayout(10, 0)
    with pytest.raises(UnsupportedVersionError):
        layout_for_version((1, 8))


# ------------------------------------------------------------------ real-time


def test_realtime_layouts_sizes_and_versions() -> None:
    assert [x.size_bytes for x in LAYOUTS] == [1108, 1116, 1220]
    assert layout_for_version(CONTROLLERS["cb3"].version) is REALTIME_3_10
    assert layout_for_version(CONTROLLERS["e-series"].version) is REALTIME_5_10
    assert layout_for_version((3, 9)) is REALTIME_3_5
    assert (
        layout_for_version((5, 3)) is REALTIME_3_5 and layout_for_version((5, 9)) is REALTIME_3_10
    )
    # documented offsets (byte offset of a field = 4 + 8 * first double)
    assert 4 + 8 * REALTIME_3_10.slices["q_actual"].start == 252
    assert 4 + 8 * REALTIME_3_10.slices["tool_vector_actual"].start == 444
    assert 4 + 8 * REALTIME_3_10.slices["safety_status"].start == 1108


@pytest.mark.parametrize("layout", LAYOUTS, ids=lambda x: str(x.size_bytes))
def test_realtime_round_trip_and_chunked_stream(layout) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(RNG_SEED)
    values = {name: tuple(rng.normal(size=where.stop - where.start).tolist())
              for name, where in layout.slices.items()}  # fmt: skip
    data = pack_realtime(layout, values)
    assert len(data) == layout.size_bytes == struct.unpack_from(">i", data)[0]
    packet = unpack_realtime(data)
    assert packet.layout is layout and dict(packet.values) == values
    assert packet.scalar("time") == values["time"][0]
    partial = unpack_realtime(pack_realtime(layout, {"time": 1.5}))
    assert partial.scalar("time") == 1.5 and partial.values["q_actual"] == (0.0,) * 6
    decoder, out = RealtimeDecoder(), []
    for i in range(0, 3 * len(data), 5):
        out += decoder.feed((data * 3)[i : i + 5])
    assert out == [data] * 3


def test_realtime_bad_input_raises() -> None:
    data = pack_realtime(REALTIME_3_10, {})
    with pytest.raises(PrimaryProtocolError, match="announces"):
        unpack_realtime(data[:-8])
    with pytest.raises(PrimaryProtocolError, match="no real-time layout"):
        unpack_realtime(struct.pack(">i", 12) + bytes(8))
    with pytest.raises(PrimaryProtocolError, match="announces"):
        RealtimeDecoder().feed(b"\x00\x00\x00\x02")
    with pytest.raises(ValueError, match="not a field"):
        pack_realtime(REALTIME_3_5, {"safety_status": 1.0})
    with pytest.raises(ValueError, match="needs 6 values"):
        pack_realtime(REALTIME_3_5, {"q_actual": (1.0, 2.0)})
    longer = pack_realtime(REALTIME_5_10, {"time": 2.0})[4:] + bytes(16)
    assert unpack_realtime(struct.pack(">i", 4 + len(longer)) + longer).layout is REALTIME_5_10


# ---------------------------------------------------------------- calibration

CAL = ArmCalibration(
    "ur5", (0.0, 3.1e-4, -7e-4, 0.0, 0.0, 0.0), (2e-4, 0.0, 1.1e-3, -2.3e-4, 0.0, 1.7e-4),
    (0.0, 4e-4, 0.0, 0.0, -3e-4, 0.0), (-1.5e-5, 0.0, 0.0, 2.5e-4, 0.0, 0.0),
    (1, 2, 3, 4, 5, 0xFFFFFFFF), 3, "3.15.8.106339",
)  # fmt: skip


def test_calibration_file_round_trips_bit_for_bit() -> None:
    text = format_calibration_toml(CAL)
    assert parse_calibration_toml(text) == CAL
    assert 'robot = "ur5"' in text and text.count("[[joint]]") == 6
    bare = ArmCalibration("ur5e")
    assert parse_calibration_toml(format_calibration_toml(bare)) == bare


def test_calibrated_dh_is_nominal_plus_delta_and_back() -> None:
    dh = CAL.dh()
    assert dh.a_m[1] == UR5.a_m[1] + 3.1e-4 and dh.theta_rad[0] == -1.5e-5
    back = ArmCalibration.from_dh("ur5", dh, checksums=CAL.checksums, calibration_status=3,
                                  controller_version=CAL.controller_version)  # fmt: skip
    nominal = DhParameters.nominal(UR5).as_array()
    # one float rounding in nominal + delta: at most half an ulp of the nominal value
    err = np.abs(back.dh().as_array() - dh.as_array())
    assert np.all(err == 0.0)
    for key, row in zip(("delta_a_m", "delta_d_m", "delta_alpha_rad", "delta_theta_rad"),
                        nominal, strict=True):  # fmt: skip
        assert np.all(np.abs(np.subtract(getattr(back, key), getattr(CAL, key)))
                      <= np.spacing(np.abs(row)) / 2)  # fmt: skip
    assert DhParameters.nominal(UR5E).d_m == UR5E.d_m


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ('robot = "ur5"\n' + "[[joint]]\n" * 5, "joint"),
        ('robot = "ur99"\n' + "[[joint]]\n" * 6, "robot"),
        ('robot = "ur5"\nfoo = 1\n' + "[[joint]]\n" * 6, "foo"),
        (
            'robot = "ur5"\n' + "[[joint]]\ndelta_a_m = nan\n" + "[[joint]]\n" * 5,
            "joint[0].delta_a_m",
        ),
        ('robot = "ur5"\n' + "[[joint]]\ndelta_q = 1.0\n" + "[[joint]]\n" * 5, "joint[0].delta_q"),
        ('robot = "ur5"\n' + "[[joint]]\nchecksum = -1\n" + "[[joint]]\n" * 5, "joint[0].checksum"),
        ('robot = "ur5"\n' + "[[joint]]\nchecksum = 1\n" + "[[joint]]\n" * 5, "joint.checksum"),
        ('robot = "ur5"\nversion = 2\n' + "[[joint]]\n" * 6, "version"),
    ],
)
def test_calibration_file_errors_name_the_key(text: str, key: str) -> None:
    with pytest.raises(CalibrationError) as info:
        parse_calibration_toml(text, source="cal.toml")
    assert info.value.key == key and info.value.source == "cal.toml"
    assert "cal.toml" in str(info.value)


def test_calibration_values_are_validated() -> None:
    with pytest.raises(ValueError, match="6 finite"):
        ArmCalibration("ur5", delta_a_m=(math.inf,) * 6)
    with pytest.raises(ValueError, match="uint32"):
        ArmCalibration("ur5", checksums=(1 << 32,) * 6)


def test_robot_mode_data_is_46_bytes_on_3_2_to_3_4_and_47_from_3_5() -> None:
    """3.5 appended a reserved byte to the robot mode data; both sizes round-trip."""
    rmd = _packages(np.random.default_rng(RNG_SEED), False)[0]
    assert isinstance(rmd, RobotModeData)
    for (major, minor), size in {
        (3, 2): 46,
        (3, 4): 46,
        (3, 5): 47,
        (3, 15): 47,
        (5, 0): 47,
    }.items():
        layout = PrimaryLayout(major, minor)
        packed = rmd.pack(layout)
        assert len(packed) == size and int.from_bytes(packed[:4], "big") == size
        back = RobotModeData.unpack(packed[5:], layout)
        assert back == (rmd if size == 47 else dataclasses.replace(rmd, reserved=0))

"""The emulated Myrmex on its pty, read with pyserial as the driver reads the module."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest
import serial
from haptic_drivers import myrmex_protocol as mp
from haptic_emulators.myrmex_device import MyrmexDevice, MyrmexFaults

IMAGE = np.random.default_rng(7).random((16, 16))
IMAGE[3, 12] = 1.0  # fully pressed: raw 0
IMAGE[0, 0] = 0.0  # unloaded: raw 4095
RAW = np.rint((1.0 - IMAGE) * 4095).astype(np.uint16)


@pytest.fixture
def device() -> Iterator[MyrmexDevice]:
    dev = MyrmexDevice(frame_rate=200.0)
    yield dev
    dev.close()


@pytest.fixture
def port(device: MyrmexDevice) -> Iterator[serial.Serial]:
    ser = serial.Serial(device.path, 115200, timeout=0.01)
    yield ser
    ser.close()


def pump(device: MyrmexDevice, ser: serial.Serial, dec: mp.FrameDecoder, seconds: float,
         image: np.ndarray = IMAGE) -> list[mp.Frame]:
    """Tick the device every 2 ms and decode what reaches the port, for `seconds`."""
    frames: list[mp.Frame] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        device.tick(time.monotonic(), image)
        frames += dec.feed(ser.read(ser.in_waiting or 1))
    return frames


def start(ser: serial.Serial, period_us: int | None = None) -> None:
    ser.write((mp.period_command(1, period_us) if period_us else b"") + mp.start_command())


def test_silent_until_started_then_frames_show_the_image(device, port) -> None:
    dec = mp.FrameDecoder()
    assert pump(device, port, dec, 0.1) == []
    start(port)
    frames = pump(device, port, dec, 0.3)
    assert len(frames) >= 40  # 200 Hz for 0.3 s, less the start
    assert all(np.array_equal(f.values, RAW) for f in frames)
    assert dec.checksum_errors == 0 and dec.garbage_bytes == 0
    stamps = np.diff([f.timestamp for f in frames])
    assert np.all(stamps > 0) and np.median(stamps) == pytest.approx(5000, abs=1)  # us
    s = device.status()
    assert s["streaming"] and s["frames_sent"] >= len(frames) and s["commands"] == 1


def test_channel_bits_are_set_and_the_lut_is_inverted() -> None:
    lut = np.random.default_rng(1).permutation(256)
    with MyrmexDevice(frame_rate=100.0, lut=lut) as dev, \
            serial.Serial(dev.path, timeout=0.01) as ser:
        start(ser)
        raw = b""
        end = time.monotonic() + 0.2
        while time.monotonic() < end and len(raw) < 2 * mp.FRAME_LEN:
            dev.tick(time.monotonic(), IMAGE)
            raw += ser.read(ser.in_waiting or 1)
        words = np.frombuffer(raw, "<u2", count=256, offset=7)
        assert np.array_equal(words >> 12, np.arange(256) % 16)
        assert np.array_equal(words & 0xFFF, RAW.ravel()[lut])  # wire order
        (frame, *_) = mp.FrameDecoder(lut=lut).feed(raw)
        assert np.array_equal(frame.values, RAW)
        (plain, *_) = mp.FrameDecoder().feed(raw)
        assert not np.array_equal(plain.values, RAW)


def test_period_stop_and_config_commands(device, port) -> None:
    dec = mp.FrameDecoder()
    start(port, period_us=20000)  # 50 Hz
    frames = pump(device, port, dec, 0.5)
    assert 20 <= len(frames) <= 27
    assert device.status()["frame_rate"] == pytest.approx(50.0)
    port.write(mp.stop_command())
    pump(device, port, dec, 0.05)
    assert not device.status()["streaming"]
    assert pump(device, port, dec, 0.2) == []
    port.write(mp.config_request() + b"\xf0\xc4\x00\x77" + bytes([0xF0 ^ 0xC4 ^ 0x77]))
    pump(device, port, dec, 0.05)
    assert dec.take_replies() == [mp.ConfigReply(1, 0x01, ((0x1616, 512),)),
                                  mp.DeviceError(mp.ERR_UNKNOWN_COMMAND)]
    assert device.status()["bad_commands"] == 1


def test_faults_checksum_garbage_drop_silent(device, port) -> None:
    dec = mp.FrameDecoder()
    start(port)
    pump(device, port, dec, 0.05)
    device.set_faults(checksum_error=0.5)
    before = dec.frames
    good = pump(device, port, dec, 0.5)
    corrupted = device.status()["frames_corrupted"]
    assert corrupted > 10 and dec.checksum_errors >= corrupted
    assert all(np.array_equal(f.values, RAW) for f in good)
    assert dec.frames - before + corrupted == pytest.approx(device.status()["frames_sent"]
                                                          - before, abs=2)
    device.set_faults(checksum_error=0.0, garbage_bytes=37)
    pump(device, port, dec, 0.05)
    g0, n0 = dec.garbage_bytes, device.status()["garbage_bytes_sent"]
    frames = pump(device, port, dec, 0.3)
    assert len(frames) > 20
    assert dec.garbage_bytes - g0 == device.status()["garbage_bytes_sent"] - n0
    device.set_faults(MyrmexFaults(drop=1.0))
    pump(device, port, dec, 0.05)
    assert pump(device, port, dec, 0.2) == [] and device.status()["frames_dropped_fault"] > 30
    device.set_faults(drop=0.0, silent=True)
    assert pump(device, port, dec, 0.2) == []
    device.set_faults(silent=False)
    assert len(pump(device, port, dec, 0.2)) > 30  # recovered


@pytest.mark.parametrize(
    ("changes", "match"),
    [({"checksum_error": 1.5}, "checksum_error"), ({"drop": float("nan")}, "drop"),
     ({"garbage_bytes": -1}, "garbage_bytes"), ({"garbage_bytes": 2.5}, "garbage_bytes"),
     ({"silent": 1}, "silent")],
)
def test_bad_faults_are_refused_and_change_nothing(device, changes, match) -> None:
    device.set_faults(drop=0.25)
    with pytest.raises(ValueError, match=match):
        device.set_faults(**changes)
    assert device.faults == MyrmexFaults(drop=0.25)
    with pytest.raises(TypeError):
        device.set_faults(loss=0.1)


def test_bad_images_are_refused(device) -> None:
    for bad in (np.zeros((16, 15)), np.full((16, 16), np.nan), np.full((16, 16), 1.2)):
        with pytest.raises(ValueError, match="Myrmex image"):
            device.tick(0.0, bad)


def test_already_streaming_nobody_reading_never_blocks_then_a_reader_resyncs() -> None:
    with MyrmexDevice(frame_rate=500.0, streaming=True) as dev:
        worst = 0.0
        end = time.monotonic() + 0.6
        while time.monotonic() < end:  # ~300 frames offered, nobody reading
            t0 = time.perf_counter()
            dev.tick(time.monotonic(), IMAGE)
            worst = max(worst, time.perf_counter() - t0)
            time.sleep(0.001)
        s = dev.status()
        assert s["frames_dropped_overflow"] > 50 and worst < 0.05
        with serial.Serial(dev.path, timeout=0.01) as ser:
            dec = mp.FrameDecoder()
            ser.read(700)  # a reader that starts mid-stream (no stop, no flush)
            frames = pump(dev, ser, dec, 0.3)
        assert len(frames) > 50 and all(np.array_equal(f.values, RAW) for f in frames)


def test_close_removes_the_port() -> None:
    dev = MyrmexDevice()
    path = dev.path
    ser = serial.Serial(path, timeout=0.05)
    dev.close()
    with pytest.raises(serial.SerialException):
        for _ in range(5):
            ser.read(1)
            ser.in_waiting  # noqa: B018 - raises once the pty is gone
    ser.close()
    with pytest.raises(serial.SerialException):
        serial.Serial(path, timeout=0.05)
    with pytest.raises(ValueError, match="closed"):
        dev.tick(0.0, IMAGE)

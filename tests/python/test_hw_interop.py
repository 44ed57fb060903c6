"""Vendor software against dexwm's device emulators over pseudo-terminals:
ROBOTIS's `dynamixel-sdk` drives the LEAP emulator, PSYONIC's `ability-hand`
client drives the Ability emulator. The emulators run in `dexwm hw emulate`."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def emulator(request: pytest.FixtureRequest, dexwm_exe: str) -> Iterator[str]:
    exe = dexwm_exe
    proc = subprocess.Popen(
        [exe, "hw", "emulate", "--hand", request.param], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
    )
    assert proc.stdout is not None
    path = proc.stdout.readline().strip()
    assert path.startswith("/dev/"), path
    try:
        yield path
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        proc.stdout.close()


@pytest.mark.parametrize("emulator", ["leap"], indirect=True)
def test_dynamixel_sdk_pings_writes_and_reads_the_leap_emulator(emulator: str) -> None:
    sdk = pytest.importorskip("dynamixel_sdk")
    port = sdk.PortHandler(emulator)
    assert port.openPort()
    assert port.setBaudRate(4_000_000)
    ph = sdk.PacketHandler(2.0)
    try:
        for dxl_id in range(16):
            model, result, error = ph.ping(port, dxl_id)
            assert result == sdk.COMM_SUCCESS and error == 0, ph.getTxRxResult(result)
            assert model == 1240
        # A missing servo times out like a real bus.
        _, result, _ = ph.ping(port, 42)
        assert result != sdk.COMM_SUCCESS
        # Operating mode is EEPROM: writable with torque off, refused (access error) with torque on.
        result, error = ph.write1ByteTxRx(port, 1, 11, 5)
        assert result == sdk.COMM_SUCCESS and error == 0
        result, error = ph.write1ByteTxRx(port, 1, 64, 1)
        assert result == sdk.COMM_SUCCESS and error == 0
        result, error = ph.write1ByteTxRx(port, 1, 11, 3)
        assert result == sdk.COMM_SUCCESS and error == 7
        mode, result, error = ph.read1ByteTxRx(port, 1, 11)
        assert (mode, result, error) == (5, sdk.COMM_SUCCESS, 0)
        # Goal position by a plain write, then by a group sync write to every servo.
        result, error = ph.write4ByteTxRx(port, 1, 116, 3000)
        assert result == sdk.COMM_SUCCESS and error == 0
        for dxl_id in range(16):
            ph.write1ByteTxRx(port, dxl_id, 64, 1)
        writer = sdk.GroupSyncWrite(port, ph, 116, 4)
        goals = {dxl_id: 1500 + 100 * dxl_id for dxl_id in range(16)}
        for dxl_id, g in goals.items():
            assert writer.addParam(dxl_id, list(int(g).to_bytes(4, "little")))
        assert writer.txPacket() == sdk.COMM_SUCCESS
        time.sleep(0.4)
        reader = sdk.GroupSyncRead(port, ph, 132, 4)
        for dxl_id in range(16):
            assert reader.addParam(dxl_id)
        assert reader.txRxPacket() == sdk.COMM_SUCCESS
        for dxl_id, g in goals.items():
            assert reader.isAvailable(dxl_id, 132, 4)
            assert abs(reader.getData(dxl_id, 132, 4) - g) <= 2, dxl_id
        position, result, error = ph.read4ByteTxRx(port, 5, 132)
        assert result == sdk.COMM_SUCCESS and abs(position - goals[5]) <= 2
        if hasattr(sdk, "GroupFastSyncRead"):
            fast = sdk.GroupFastSyncRead(port, ph, 132, 4)
            for dxl_id in range(16):
                assert fast.addParam(dxl_id)
            assert fast.txRxPacket() == sdk.COMM_SUCCESS
            assert abs(fast.getData(7, 132, 4) - goals[7]) <= 2
    finally:
        port.closePort()


@pytest.mark.parametrize("emulator", ["ability"], indirect=True)
def test_psyonic_client_drives_the_ability_emulator(
    emulator: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The vendor client writes a config.py into the working directory and imports it.
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("config", None)
    client_mod = pytest.importorskip("ah_wrapper.ah_serial_client")
    client = client_mod.AHSerialClient(port=emulator, baud_rate=460800, rate_hz=200)
    try:
        target = [20.0, 30.0, 40.0, 50.0, 25.0, -35.0]
        client.set_position(positions=target)
        deadline = time.time() + 5
        pos = None
        while time.time() < deadline:
            pos = client.hand.get_position()
            if pos and all(abs(a - b) < 1.0 for a, b in zip(pos, target)):
                break
            time.sleep(0.05)
        assert pos is not None and all(abs(a - b) < 1.0 for a, b in zip(pos, target)), pos
    finally:
        client.close()

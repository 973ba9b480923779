"""MAVLink 2 signing without sockets: the vehicle's frame decoder with a signing session, the
persisted timestamp store, and pymavlink-packed frames (signed by pymavlink's own code)."""

from __future__ import annotations

import json
import os
import stat
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.mavlink.framing import FrameDecoder
from sitl_bridge.mavlink.signing_session import (
    NEW_STREAM_MAX_BEHIND_TICKS,
    RESERVE_AHEAD_TICKS,
    SigningSession,
    SigningStateError,
    TimestampStore,
    default_state_path,
    timestamp_at,
)

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))


def arm_message(target: int = 1) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_command_long_message(target, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)


def packed(msg: mavlink.MAVLink_message, key: bytes | None, timestamp: int, link_id: int = 0,
           sysid: int = 245, compid: int = 190) -> bytes:
    """``msg`` framed (and signed with ``key`` at ``timestamp``, if a key) by pymavlink."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing = key, True
        mav.signing.link_id, mav.signing.timestamp = link_id, timestamp
    return msg.pack(mav)


def now_ticks() -> int:
    return timestamp_at(time.time())


def decoder(tmp_path: Path | None = None, **kwargs) -> FrameDecoder:  # type: ignore[no-untyped-def]
    store = TimestampStore(None if tmp_path is None else tmp_path / "sitl.state")
    return FrameDecoder(SigningSession(KEY, store, **kwargs))


def test_signed_frame_is_decoded_and_unsigned_one_refused_as_unsigned() -> None:
    dec = decoder()
    t = now_ticks()
    assert [m.get_type() for m in dec.decode(packed(arm_message(), KEY, t))] == ["COMMAND_LONG"]
    assert dec.decode(packed(arm_message(), None, 0)) == []
    assert dec.rejects == {"unsigned": 1}


def test_mavlink1_frame_counts_as_unsigned() -> None:
    dec = decoder()
    mav = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
    frame = arm_message().pack(mav, force_mavlink1=True)
    assert frame[0] == 0xFE
    assert dec.decode(frame) == []
    assert dec.rejects == {"unsigned": 1}


def test_wrong_key_is_refused_as_bad_signature() -> None:
    dec = decoder()
    assert dec.decode(packed(arm_message(), OTHER_KEY, now_ticks())) == []
    assert dec.rejects == {"bad_signature": 1}


def test_tampered_signed_frame_with_fixed_crc_is_a_bad_signature() -> None:
    """Change the payload and recompute the CRC: only the signature can tell."""
    dec = decoder()
    frame = bytearray(packed(arm_message(), KEY, now_ticks()))
    good = packed(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0), KEY, now_ticks())
    # the disarm frame signed by KEY, its signature swapped for the arm frame's
    forged = bytearray(good[:-6]) + frame[-6:]
    assert dec.decode(bytes(forged)) == []
    assert dec.rejects == {"bad_signature": 1}


def test_replayed_frame_is_refused_as_replay() -> None:
    dec = decoder()
    frame = packed(arm_message(), KEY, now_ticks())
    assert len(dec.decode(frame)) == 1
    assert dec.decode(frame) == []
    assert dec.rejects == {"replay": 1}
    # an older timestamp on the same stream is a replay too; a newer one is fine
    assert dec.decode(packed(arm_message(), KEY, now_ticks() - 1000)) == []
    assert len(dec.decode(packed(arm_message(), KEY, now_ticks() + 10))) == 1
    assert dec.rejects == {"replay": 2}


def test_streams_are_per_link_sysid_and_compid() -> None:
    dec = decoder()
    t = now_ticks()
    assert len(dec.decode(packed(arm_message(), KEY, t, link_id=0))) == 1
    assert len(dec.decode(packed(arm_message(), KEY, t, link_id=1))) == 1
    assert len(dec.decode(packed(arm_message(), KEY, t, sysid=246))) == 1
    assert len(dec.decode(packed(arm_message(), KEY, t, compid=191))) == 1
    assert not dec.rejects


def test_new_stream_more_than_a_minute_behind_is_stale() -> None:
    dec = decoder()
    assert dec.decode(packed(arm_message(), KEY, now_ticks() - NEW_STREAM_MAX_BEHIND_TICKS - 500_000)) == []
    assert dec.rejects == {"stale_timestamp": 1}


def test_forged_frame_with_huge_timestamp_does_not_lock_the_stream_out() -> None:
    """pymavlink alone stores the stream timestamp before comparing the signature."""
    dec = decoder()
    assert dec.decode(packed(arm_message(), OTHER_KEY, (1 << 48) - 2)) == []
    assert dec.rejects == {"bad_signature": 1}
    assert len(dec.decode(packed(arm_message(), KEY, now_ticks()))) == 1


def test_allow_listed_unsigned_radio_status_passes_but_not_when_wrongly_signed() -> None:
    dec = decoder()
    radio = mavlink.MAVLink_radio_status_message(200, 190, 100, 10, 5, 0, 0)
    assert [m.get_type() for m in dec.decode(packed(radio, None, 0))] == ["RADIO_STATUS"]
    assert dec.signing is not None and dec.signing.accepted_unsigned == 1
    assert dec.decode(packed(radio, OTHER_KEY, now_ticks())) == []
    assert dec.rejects == {"bad_signature": 1}
    heartbeat = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    assert dec.decode(packed(heartbeat, None, 0)) == []  # neither PX4 nor ArduPilot allow it
    assert dec.rejects == {"bad_signature": 1, "unsigned": 1}


def test_decoders_sharing_a_session_share_streams() -> None:
    """A frame heard on the API link cannot be replayed on the GCS link of the same vehicle."""
    session = SigningSession(KEY, TimestampStore(None))
    api, gcs = FrameDecoder(session), FrameDecoder(session)
    frame = packed(arm_message(), KEY, now_ticks())
    assert len(api.decode(frame)) == 1
    assert gcs.decode(frame) == []
    assert gcs.rejects == {"replay": 1}


def test_outgoing_frames_are_signed_and_read_by_a_pymavlink_peer() -> None:
    session = SigningSession(KEY, TimestampStore(None), link_id=3)
    vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    session.attach(vehicle)
    session.before_send(2)
    frames = [mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(vehicle) for _ in range(2)]
    peer = mavlink.MAVLink(None)
    peer.signing.secret_key = KEY
    peer.signing.allow_unsigned_callback = lambda _m, _i: False
    for frame in frames:
        msg = peer.decode(bytearray(frame))
        assert msg.get_signed() and msg.get_link_id() == 3
    stamps = [int.from_bytes(f[-12:-6], "little") for f in frames]
    assert stamps[1] == stamps[0] + 1 and abs(stamps[0] - now_ticks()) < 2 * RESERVE_AHEAD_TICKS


def test_store_writes_ahead_atomically_with_mode_0600(tmp_path: Path) -> None:
    path = tmp_path / "k.sitl.state"
    store = TimestampStore(path)
    assert store.loaded == 0 and not path.exists()
    store.reserve(1000)
    assert json.loads(path.read_text()) == {"version": 1, "timestamp": 1000 + RESERVE_AHEAD_TICKS}
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    store.reserve(1000 + RESERVE_AHEAD_TICKS)  # within the reservation: no write
    assert store.writes == 1
    store.reserve(1001 + RESERVE_AHEAD_TICKS)
    assert store.writes == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k.sitl.state"]  # no temporary left
    assert TimestampStore(path).loaded == 1001 + 2 * RESERVE_AHEAD_TICKS


def test_restart_refuses_frames_captured_before_it(tmp_path: Path) -> None:
    """A frame accepted before a restart (kill -9: nothing saved at exit) is a replay after."""
    first = decoder(tmp_path)
    captured = packed(arm_message(), KEY, now_ticks())
    assert len(first.decode(captured)) == 1
    persisted = TimestampStore(tmp_path / "sitl.state").loaded
    assert persisted >= int.from_bytes(captured[-12:-6], "little")
    second = decoder(tmp_path)  # same state file, empty stream table
    assert second.decode(captured) == []
    assert second.rejects == {"replay": 1}
    assert second.signing is not None
    # the restarted party's own timestamp is above everything persisted
    assert second.signing.signing.timestamp > persisted


def test_own_timestamp_resumes_above_the_state_even_with_a_clock_behind(tmp_path: Path) -> None:
    path = tmp_path / "s.state"
    far = now_ticks() + 3600 * 100_000
    TimestampStore(path).reserve(far)
    session = SigningSession(KEY, TimestampStore(path), clock=lambda: 1_500_000_000.0)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    session.attach(mav)
    assert mav.signing.timestamp > far


@pytest.mark.parametrize(("content", "needle"), [
    ("{", "unreadable"),
    ('{"version": 2, "timestamp": 5}', "unreadable"),
    ('{"version": 1, "timestamp": -1}', "unreadable"),
    ('{"version": 1}', "unreadable"),
])
def test_corrupt_state_file_is_a_clear_error(tmp_path: Path, content: str, needle: str) -> None:
    path = tmp_path / "bad.state"
    path.write_text(content)
    path.chmod(0o600)
    with pytest.raises(SigningStateError, match=f"{path}.*{needle}"):
        TimestampStore(path)


def test_state_file_writable_by_others_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "s.state"
    TimestampStore(path).reserve(5)
    os.chmod(path, 0o666)
    with pytest.raises(SigningStateError, match="chmod 600"):
        TimestampStore(path)


def test_state_in_missing_directory_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(SigningStateError, match="does not exist"):
        TimestampStore(tmp_path / "no" / "s.state")


def test_default_state_path_sits_next_to_the_key(tmp_path: Path) -> None:
    assert default_state_path(tmp_path / "swarm.key", "sitl") == tmp_path / "swarm.key.sitl.state"
    assert default_state_path("k", "link-udpin://0.0.0.0:14540").name == "k.link-udpin---0.0.0.0-14540.state"

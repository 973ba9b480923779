"""Wire compatibility with deployed agents: the exact bytes each message encodes to.

The expected payloads were written from the hand-written encoders (``to_json`` per message,
commit 77e96c6) before the messages were declared as data (:mod:`sitl_bridge.bus.schema`): field
order, float formatting, omitted versus null optional fields, UTF-8 (not ``\\u`` escapes) and
the version strings must stay what agents already in the field send and read. The team message
is version 2 since it may carry the whole team map (``explored_map``): a message without one is
version 1's bytes with the new version string; one with a map ends with it (:data:`TEAM_MAP`).
"""

from __future__ import annotations

import pytest

from sitl_bridge.bus.messages import (
    ObstacleTruth,
    RadarDetection,
    RadarMessage,
    TargetReport,
    TargetTruth,
    TeamMessage,
    VehicleTruth,
    VisitMap,
    WorldMessage,
    decode_radar,
    decode_team,
    decode_world,
    encode,
)

RADAR = RadarMessage(stamp_s=1717171717.25, uav=3, detections=(
    RadarDetection("obstacle", (70.0, 60.125, -25.0), 0.5, vel_ned_m_s=(0.0, 2.0, -0.1), vel_sigma_m_s=0.4,
                   radius_m=5.0, sensor_id=7),
    RadarDetection("target", (130.0, 20.0, -15.0), 0.25, sensor_id="trk-é1"),
    RadarDetection("obstacle", (1e-7, 12345.678901234567, -3.0), 1.0, radius_m=0.0),
))
RADAR_BYTES = (
    b'{"schema":"swarmsearch.radar/1","stamp_s":1717171717.25,"uav":3,"frame":"local_ned","detections":['
    b'{"kind":"obstacle","pos_ned_m":[70.0,60.125,-25.0],"pos_sigma_m":0.5,"vel_ned_m_s":[0.0,2.0,-0.1],'
    b'"vel_sigma_m_s":0.4,"radius_m":5.0,"sensor_id":7},'
    b'{"kind":"target","pos_ned_m":[130.0,20.0,-15.0],"pos_sigma_m":0.25,"sensor_id":"trk-\xc3\xa91"},'
    b'{"kind":"obstacle","pos_ned_m":[1e-07,12345.678901234567,-3.0],"pos_sigma_m":1.0,"radius_m":0.0}]}'
)

TEAM = TeamMessage(uav=2, seq=41, stamp_s=1717171717.5, pos_ned_m=(10.0, 80.0, -20.0), vel_ned_m_s=(4.0, -0.5, 0.0),
                   status="searching", mission_complete=True,
                   targets_found=(TargetReport((130.0, 20.0, -15.0)), TargetReport((1.5, 2.0, -3.0), id="t1"),
                                  TargetReport((0.1, 0.2, -0.3), id=12)),
                   explored=((8, 13, 2, 1), (8, 14, 2, 2)))
TEAM_BYTES = (
    b'{"schema":"swarmsearch.team/2","uav":2,"seq":41,"stamp_s":1717171717.5,"frame":"local_ned",'
    b'"pos_ned_m":[10.0,80.0,-20.0],"vel_ned_m_s":[4.0,-0.5,0.0],"status":"searching","mission_complete":true,'
    b'"targets_found":[{"pos_ned_m":[130.0,20.0,-15.0],"id":null},{"pos_ned_m":[1.5,2.0,-3.0],"id":"t1"},'
    b'{"pos_ned_m":[0.1,0.2,-0.3],"id":12}],"explored":[[8,13,2,1],[8,14,2,2]]}'
)

WORLD = WorldMessage(stamp_s=1717171718.0,
                     vehicles=(VehicleTruth(0, (1.0, 2.0, -3.0), (0.0, 0.5, 0.0)),
                               VehicleTruth(1, (4.0, 5.0, -6.0), (1.0, 0.0, -0.25))),
                     obstacles=(ObstacleTruth((5.0, 5.0, -5.0), (1.0, 0.0, 0.0), 5.0),),
                     targets=(TargetTruth((9.0, 9.0, -9.0), True), TargetTruth((19.0, 9.0, -9.0), False)))
WORLD_BYTES = (
    b'{"schema":"swarmsearch.world/1","stamp_s":1717171718.0,"frame":"local_ned","vehicles":['
    b'{"uav":0,"pos_ned_m":[1.0,2.0,-3.0],"vel_ned_m_s":[0.0,0.5,0.0]},'
    b'{"uav":1,"pos_ned_m":[4.0,5.0,-6.0],"vel_ned_m_s":[1.0,0.0,-0.25]}],'
    b'"obstacles":[{"pos_ned_m":[5.0,5.0,-5.0],"vel_ned_m_s":[1.0,0.0,0.0],"radius_m":5.0}],'
    b'"targets":[{"pos_ned_m":[9.0,9.0,-9.0],"found":true},{"pos_ned_m":[19.0,9.0,-9.0],"found":false}]}'
)

#: Python ints stay JSON integers (the encoder does not coerce), defaults are written out.
MINIMAL_TEAM = TeamMessage(uav=0, seq=0, stamp_s=1717171717, pos_ned_m=(1, 2, -3), vel_ned_m_s=(0, 0, 0),
                           status="starting")
MINIMAL_TEAM_BYTES = (
    b'{"schema":"swarmsearch.team/2","uav":0,"seq":0,"stamp_s":1717171717,"frame":"local_ned",'
    b'"pos_ned_m":[1,2,-3],"vel_ned_m_s":[0,0,0],"status":"starting","mission_complete":false,'
    b'"targets_found":[],"explored":[]}'
)
#: ... and decode to floats, so the decoded message re-encodes with float literals.
MINIMAL_TEAM_REENCODED = (
    b'{"schema":"swarmsearch.team/2","uav":0,"seq":0,"stamp_s":1717171717.0,"frame":"local_ned",'
    b'"pos_ned_m":[1.0,2.0,-3.0],"vel_ned_m_s":[0.0,0.0,0.0],"status":"starting","mission_complete":false,'
    b'"targets_found":[],"explored":[]}'
)
#: A full map of a 2 x 2 x 3 grid with cells (0, 0, 0) and (1, 1, 2) explored: bits 0 and 11 of
#: 12, most significant bit first, so bytes 0x80 0x10, base64 "gBA=" (worked out by hand).
TEAM_MAP = TeamMessage(uav=1, seq=7, stamp_s=1717171717.5, pos_ned_m=(1.0, 2.0, -3.0), vel_ned_m_s=(0.0, 0.0, 0.0),
                       status="searching", explored_map=VisitMap((2, 2, 3), b"\x80\x10"))
TEAM_MAP_BYTES = (
    b'{"schema":"swarmsearch.team/2","uav":1,"seq":7,"stamp_s":1717171717.5,"frame":"local_ned",'
    b'"pos_ned_m":[1.0,2.0,-3.0],"vel_ned_m_s":[0.0,0.0,0.0],"status":"searching","mission_complete":false,'
    b'"targets_found":[],"explored":[],"explored_map":{"shape":[2,2,3],"bits":"gBA="}}'
)
EMPTY_RADAR_BYTES = b'{"schema":"swarmsearch.radar/1","stamp_s":0.0,"uav":0,"frame":"local_ned","detections":[]}'
EMPTY_WORLD_BYTES = (b'{"schema":"swarmsearch.world/1","stamp_s":1.5,"frame":"local_ned",'
                     b'"vehicles":[],"obstacles":[],"targets":[]}')

CASES = [
    pytest.param(RADAR, RADAR_BYTES, decode_radar, RADAR_BYTES, id="radar"),
    pytest.param(TEAM, TEAM_BYTES, decode_team, TEAM_BYTES, id="team"),
    pytest.param(WORLD, WORLD_BYTES, decode_world, WORLD_BYTES, id="world"),
    pytest.param(MINIMAL_TEAM, MINIMAL_TEAM_BYTES, decode_team, MINIMAL_TEAM_REENCODED, id="team-minimal"),
    pytest.param(TEAM_MAP, TEAM_MAP_BYTES, decode_team, TEAM_MAP_BYTES, id="team-with-map"),
    pytest.param(RadarMessage(stamp_s=0.0, uav=0), EMPTY_RADAR_BYTES, decode_radar, EMPTY_RADAR_BYTES,
                 id="radar-empty"),
    pytest.param(WorldMessage(stamp_s=1.5), EMPTY_WORLD_BYTES, decode_world, EMPTY_WORLD_BYTES, id="world-empty"),
]


@pytest.mark.parametrize("msg, expected, decoder, reencoded", CASES)
def test_encoding_is_byte_for_byte_what_deployed_agents_send(msg, expected, decoder, reencoded) -> None:
    assert encode(msg) == expected


@pytest.mark.parametrize("msg, expected, decoder, reencoded", CASES)
def test_deployed_agents_bytes_decode_to_the_same_message(msg, expected, decoder, reencoded) -> None:
    decoded = decoder(expected)
    assert decoded == msg
    assert encode(decoded) == reencoded

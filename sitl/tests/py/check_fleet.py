#!/usr/bin/env python3
"""Interoperability check of a running wingman-sitl fleet with pymavlink.

Usage: check_fleet.py LAT0 LON0 SYS_ID:PORT:V:PSI:X:Y [...]

For every vehicle: connect with mavutil 'udpout:127.0.0.1:PORT', send a GCS heartbeat so the
simulator learns the peer, read HEARTBEAT and GLOBAL_POSITION_INT from that system id and check
them against the configured initial state: position within 1 m after converting lat/lon back to
the local frame with the same WGS-84 tangent plane, heading within 1 degree. Exits non-zero with a
message on any failure, or if pymavlink is missing (it never skips).
"""
import math
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
try:
    from pymavlink import mavutil
except ImportError as e:  # the test must fail, never skip
    print(f"pymavlink is missing ({e}); install it with: pip install -r tests/requirements.txt",
          file=sys.stderr)
    sys.exit(3)

A = 6378137.0
F = 1.0 / 298.257223563


def to_local(lat0, lon0, lat, lon):
    e2 = F * (2.0 - F)
    p0 = math.radians(lat0)
    w = 1.0 - e2 * math.sin(p0) ** 2
    n = A / math.sqrt(w)
    m = A * (1.0 - e2) / (w * math.sqrt(w))
    x = (math.radians(lat) - p0) * m
    y = (math.radians(lon) - math.radians(lon0)) * n * math.cos(p0)
    return x, y


def check_vehicle(lat0, lon0, sys_id, port, v, psi, x0, y0):
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                      source_component=190)
    conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                            0, 0, 0)
    need = {"HEARTBEAT": None, "GLOBAL_POSITION_INT": None}
    deadline = time.time() + 10.0
    last_hb = time.time()
    while any(m is None for m in need.values()):
        if time.time() > deadline:
            raise SystemExit(f"sys {sys_id}: timeout, still missing "
                             f"{[k for k, m in need.items() if m is None]}")
        if time.time() - last_hb > 0.5:  # in case the first datagram was lost
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                    mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            last_hb = time.time()
        msg = conn.recv_match(type=list(need.keys()), blocking=True, timeout=0.5)
        if msg is None or msg.get_srcSystem() != sys_id:
            continue
        if need[msg.get_type()] is None:
            need[msg.get_type()] = msg
    hb = need["HEARTBEAT"]
    if hb.type != mavutil.mavlink.MAV_TYPE_FIXED_WING:
        raise SystemExit(f"sys {sys_id}: HEARTBEAT type {hb.type} is not FIXED_WING")
    if hb.custom_mode != 1:
        raise SystemExit(f"sys {sys_id}: HEARTBEAT custom_mode {hb.custom_mode}, expected 1 (CRUISE)")
    if hb.get_srcComponent() != 1:
        raise SystemExit(f"sys {sys_id}: component {hb.get_srcComponent()}, expected 1")
    gp = need["GLOBAL_POSITION_INT"]
    x, y = to_local(lat0, lon0, gp.lat * 1e-7, gp.lon * 1e-7)
    # The vehicle flies: compare with the initial state propagated to the message's time.
    t = gp.time_boot_ms / 1000.0
    ex, ey = x0 + v * math.cos(psi) * t, y0 + v * math.sin(psi) * t
    err = math.hypot(x - ex, y - ey)
    if err > 1.0:
        raise SystemExit(f"sys {sys_id}: position ({x:.2f}, {y:.2f}) at t={t:.3f}s is {err:.2f} m "
                         f"from expected ({ex:.2f}, {ey:.2f})")
    hdg = gp.hdg / 100.0
    dh = (hdg - math.degrees(psi) + 180.0) % 360.0 - 180.0
    if abs(dh) > 1.0:
        raise SystemExit(f"sys {sys_id}: heading {hdg} deg, expected {math.degrees(psi) % 360.0}")
    print(f"sys {sys_id} ok: pos err {err:.3f} m, heading err {dh:.3f} deg, t={t:.3f}s")
    conn.close()


def main():
    if len(sys.argv) < 4:
        raise SystemExit(__doc__)
    lat0, lon0 = float(sys.argv[1]), float(sys.argv[2])
    for spec in sys.argv[3:]:
        sys_id, port, v, psi, x0, y0 = spec.split(":")
        check_vehicle(lat0, lon0, int(sys_id), int(port), float(v), float(psi), float(x0),
                      float(y0))
    print("all vehicles ok")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""pymavlink reads a wingman-sitl `ardupilot-plane` fleet as ArduPlane (what MAVProxy shows).

Usage: check_modes.py SYS_ID:PORT [...]

For every vehicle: connect with mavutil 'udpout:127.0.0.1:PORT', send a GCS heartbeat so the
simulator learns the peer, read its HEARTBEAT and check that pymavlink sees an ArduPilot fixed
wing (MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_TYPE_FIXED_WING), armed, with mavutil.mode_string_v10()
= "LOITER"; then switch modes with pymavlink's own set_mode() by name (GUIDED, CRUISE, RTL,
FBWA, LOITER), each time waiting for a HEARTBEAT that mode_string_v10() names that way and for
conn.flightmode to follow. Exits non-zero with a message on any failure, or if pymavlink is
missing (it never skips).
"""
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


def gcs_heartbeat(conn):
    conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                            0, 0, 0)


def next_heartbeat(conn, sys_id, timeout=10.0):
    deadline = time.time() + timeout
    last_hb = 0.0
    while time.time() < deadline:
        if time.time() - last_hb > 0.5:  # in case the first datagram was lost
            gcs_heartbeat(conn)
            last_hb = time.time()
        msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if msg is not None and msg.get_srcSystem() == sys_id:
            return msg
    raise SystemExit(f"sys {sys_id}: no HEARTBEAT within {timeout} s")


def wait_mode(conn, sys_id, name, timeout=10.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        hb = next_heartbeat(conn, sys_id)
        if mavutil.mode_string_v10(hb) == name:
            return hb
    raise SystemExit(f"sys {sys_id}: never saw mode {name}")


def check_vehicle(sys_id, port):
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                      source_component=190)
    hb = next_heartbeat(conn, sys_id)
    if hb.autopilot != mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        raise SystemExit(f"sys {sys_id}: autopilot {hb.autopilot} is not ARDUPILOTMEGA")
    if hb.type != mavutil.mavlink.MAV_TYPE_FIXED_WING:
        raise SystemExit(f"sys {sys_id}: type {hb.type} is not FIXED_WING")
    if not hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
        raise SystemExit(f"sys {sys_id}: not armed (base_mode {hb.base_mode})")
    name = mavutil.mode_string_v10(hb)
    if name != "LOITER":
        raise SystemExit(f"sys {sys_id}: mode {name!r} (custom_mode {hb.custom_mode}), "
                         "expected LOITER")
    conn.target_system, conn.target_component = sys_id, 1
    if "GUIDED" not in conn.mode_mapping():
        raise SystemExit(f"sys {sys_id}: pymavlink's mode map has no GUIDED: "
                         f"{conn.mode_mapping()}")
    for mode in ["GUIDED", "CRUISE", "RTL", "FBWA", "LOITER"]:
        conn.set_mode(mode)
        hb = wait_mode(conn, sys_id, mode)
        if conn.flightmode != mode:
            raise SystemExit(f"sys {sys_id}: conn.flightmode {conn.flightmode!r}, want {mode}")
        print(f"sys {sys_id}: {mode} = custom_mode {hb.custom_mode}, base_mode {hb.base_mode}")
    conn.close()


def main():
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    for spec in sys.argv[1:]:
        sys_id, port = spec.split(":")
        check_vehicle(int(sys_id), int(port))
    print("all vehicles ok")


if __name__ == "__main__":
    main()

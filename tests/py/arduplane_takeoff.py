#!/usr/bin/env python3
"""Take ArduPlane SITL planes off and leave them loitering in GUIDED at ALT m, as a ground
station would, before the companion takes over (used by the ArduPlane SITL test tier).

usage: arduplane_takeoff.py --plane SYSID=CONNECTION ... [--alt 100] [--timeout 240]

CONNECTION is a pymavlink connection string for the plane's GCS port (e.g. tcp:127.0.0.1:5760,
or tcpin:127.0.0.1:PORT when ArduPlane was started with a tcpclient serial port). For every
plane, in turn and interleaved: wait for its HEARTBEAT, a 3D GPS fix and the pre-arm checks, set
TKOFF_ALT, switch to TAKEOFF, arm, wait until it is above 90 % of ALT, switch to GUIDED and
reposition to where it is at ALT (it loiters there). Exits 0 when every plane loiters in GUIDED,
1 with the reason otherwise.
"""
import argparse
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

TAKEOFF, GUIDED = 13, 15
PREARM = mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK


class Plane:
    def __init__(self, sysid, conn):
        self.sysid = sysid
        self.m = mavutil.mavlink_connection(conn, source_system=255, source_component=190)
        self.s = {}
        self.step = "heartbeat"
        self.since = time.time()
        self.beat = 0.0

    def pump(self):
        now = time.time()
        if now - self.beat >= 1.0:
            self.m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                      mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self.beat = now
        while True:
            msg = self.m.recv_match(blocking=False)
            if msg is None:
                return
            if msg.get_srcSystem() != self.sysid or msg.get_srcComponent() != 1:
                continue
            t = msg.get_type()
            if t == "HEARTBEAT":
                self.s["mode"] = msg.custom_mode
                self.s["armed"] = bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            elif t == "GPS_RAW_INT":
                self.s["fix"] = msg.fix_type
            elif t == "SYS_STATUS":
                self.s["prearm"] = bool(msg.onboard_control_sensors_health & PREARM)
            elif t == "GLOBAL_POSITION_INT":
                self.s["alt"] = msg.relative_alt / 1000.0
                self.s["latlon"] = (msg.lat, msg.lon)
            elif t == "STATUSTEXT":
                print("sys %d: %s" % (self.sysid, msg.text), flush=True)

    def command(self, cmd, *params):
        p = list(params) + [0.0] * (7 - len(params))
        self.m.mav.command_long_send(self.sysid, 1, cmd, 0, *p)

    def goto(self, step):
        print("sys %d: %s -> %s (%s)" % (self.sysid, self.step, step, self.s), flush=True)
        self.step, self.since = step, time.time()

    def advance(self, alt):
        """One step of the take-off sequence; re-sends its command every 2 s."""
        s, due = self.s, time.time() - self.since > 2.0
        if self.step == "heartbeat" and "mode" in s:
            for msgid, hz in ((33, 5), (24, 2), (1, 2)):
                self.command(mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msgid, 1e6 / hz)
            self.goto("ready")
        elif self.step == "ready" and s.get("fix", 0) >= 3 and s.get("prearm"):
            self.goto("takeoff")
        elif self.step == "takeoff":
            if s.get("mode") == TAKEOFF:
                self.goto("arm")
            elif due or time.time() - self.since < 0.05:
                self.m.mav.param_set_send(self.sysid, 1, b"TKOFF_ALT", alt,
                                          mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
                self.command(mavutil.mavlink.MAV_CMD_DO_SET_MODE,
                             mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, TAKEOFF)
                self.since = time.time()
        elif self.step == "arm":
            if s.get("armed"):
                self.goto("climb")
            elif due:
                self.command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                self.since = time.time()
        elif self.step == "climb" and s.get("alt", 0.0) > 0.9 * alt:
            self.goto("guided")
        elif self.step == "guided":
            if s.get("mode") == GUIDED:
                lat, lon = s["latlon"]
                self.m.mav.command_int_send(
                    self.sysid, 1, mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                    mavutil.mavlink.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, 0, lat, lon, alt)
                self.goto("done")
            elif due or time.time() - self.since < 0.05:
                self.command(mavutil.mavlink.MAV_CMD_DO_SET_MODE,
                             mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED)
                self.since = time.time()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--plane", action="append", required=True, help="SYSID=CONNECTION")
    ap.add_argument("--alt", type=float, default=100.0)
    ap.add_argument("--timeout", type=float, default=240.0)
    a = ap.parse_args()
    planes = []
    for p in a.plane:
        sysid, conn = p.split("=", 1)
        planes.append(Plane(int(sysid), conn))
    t0 = time.time()
    while any(p.step != "done" for p in planes):
        if time.time() - t0 > a.timeout:
            left = ["sys %d at %s %s" % (p.sysid, p.step, p.s) for p in planes if p.step != "done"]
            sys.exit("take-off timed out after %.0f s: %s" % (a.timeout, "; ".join(left)))
        for p in planes:
            p.pump()
            p.advance(a.alt)
        time.sleep(0.02)
    print("all %d planes loiter in GUIDED at %.0f m after %.0f s"
          % (len(planes), a.alt, time.time() - t0), flush=True)


if __name__ == "__main__":
    main()

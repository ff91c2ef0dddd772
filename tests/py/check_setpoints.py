#!/usr/bin/env python3
"""Fake vehicle in pymavlink, for wingman's link tests.

Listens on udpin:127.0.0.1:0 (prints "PORT <n>" first), waits for the companion's HEARTBEAT,
then plays a vehicle: sends HEARTBEAT and GLOBAL_POSITION_INT, answers COMMAND_LONG with an
accepted COMMAND_ACK, and decodes SET_ATTITUDE_TARGET. Exits 0 after --count setpoints whose
roll (from the quaternion, w x y z) and thrust match --roll and --thrust; non-zero otherwise.
"""
import argparse
import math
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
try:
    from pymavlink import mavutil
except ImportError:
    print("pymavlink is missing: pip install -r tests/requirements.txt", flush=True)
    sys.exit(3)


def roll_from_wxyz(q):
    w, x, y, z = q
    return math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sysid", type=int, required=True)
    ap.add_argument("--companion", type=int, required=True)
    ap.add_argument("--roll", type=float, required=True)
    ap.add_argument("--thrust", type=float, required=True)
    ap.add_argument("--type-mask", type=int, required=True)
    ap.add_argument("--count", type=int, default=5)
    ap.add_argument("--timeout", type=float, default=10.0)
    a = ap.parse_args()

    m = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=a.sysid,
                                   source_component=1, dialect="common")
    print("PORT %d" % m.port.getsockname()[1], flush=True)
    deadline = time.time() + a.timeout
    heard = False
    got = 0
    boot = time.time()
    last_tx = 0.0
    while time.time() < deadline:
        now = time.time()
        if heard and now - last_tx > 0.05:
            last_tx = now
            ms = int((now - boot) * 1000) + 1
            m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_FIXED_WING,
                                 mavutil.mavlink.MAV_AUTOPILOT_GENERIC, 1, 2, 4)
            m.mav.global_position_int_send(ms, 473977420, 85455940, 500000, 100000,
                                           2000, 0, 0, 0)
        msg = m.recv_match(blocking=True, timeout=0.02)
        if msg is None:
            continue
        t = msg.get_type()
        if t == "BAD_DATA":
            print("BAD_DATA %r" % (msg,), flush=True)
            return 1
        if msg.get_srcSystem() != a.companion:
            continue
        if t == "HEARTBEAT":
            if msg.get_srcComponent() != 191 or msg.type != mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER:
                print("bad companion heartbeat %r" % (msg,), flush=True)
                return 1
            heard = True
        elif t == "COMMAND_LONG":
            m.mav.command_ack_send(msg.command, mavutil.mavlink.MAV_RESULT_ACCEPTED)
        elif t == "SET_ATTITUDE_TARGET":
            roll = roll_from_wxyz(msg.q)
            ok = (msg.target_system == a.sysid and msg.target_component == 1
                  and msg.type_mask == a.type_mask
                  and abs(roll - a.roll) < 1e-4 and abs(msg.thrust - a.thrust) < 1e-5)
            if not ok:
                print("MISMATCH target=%d/%d type_mask=%d roll=%.6f thrust=%.6f" % (
                    msg.target_system, msg.target_component, msg.type_mask, roll, msg.thrust),
                    flush=True)
                return 1
            got += 1
            if got >= a.count:
                print("OK %d roll=%.6f thrust=%.6f" % (got, roll, msg.thrust), flush=True)
                return 0
    print("TIMEOUT heard=%s setpoints=%d" % (heard, got), flush=True)
    return 2


if __name__ == "__main__":
    sys.exit(main())

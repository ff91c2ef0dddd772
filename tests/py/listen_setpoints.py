#!/usr/bin/env python3
"""Listen on a udpin port (printed first, as `PORT n`) for the companion's SET_ATTITUDE_TARGET and
print one JSON line per message: target system, type_mask, roll from the quaternion, thrust.

Usage: listen_setpoints.py SECONDS. Stops after SECONDS of wall time.
"""
import json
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


def main():
    seconds = float(sys.argv[1])
    m = mavutil.mavlink_connection("udpin:127.0.0.1:0", dialect="common")
    print("PORT %d" % m.port.getsockname()[1], flush=True)
    end = time.time() + seconds
    while time.time() < end:
        msg = m.recv_match(type="SET_ATTITUDE_TARGET", blocking=True, timeout=0.2)
        if msg is None:
            continue
        w, x, y, z = msg.q
        roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
        print(json.dumps({
            "src_system": msg.get_srcSystem(),
            "src_component": msg.get_srcComponent(),
            "target_system": msg.target_system,
            "type_mask": msg.type_mask,
            "roll": roll,
            "norm": math.sqrt(w * w + x * x + y * y + z * z),
            "thrust": msg.thrust,
        }), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

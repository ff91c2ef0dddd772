#!/usr/bin/env python3
"""Read a .tlog with pymavlink and print one line: the frame count, then TYPE=count pairs.

Exits 1 if pymavlink reports any BAD_DATA (a frame that is not intact).
"""
import os
import sys

os.environ.setdefault("MAVLINK20", "1")
try:
    from pymavlink import mavutil
except ImportError:
    print("pymavlink is missing: pip install -r tests/requirements.txt", flush=True)
    sys.exit(3)


def main():
    m = mavutil.mavlink_connection(sys.argv[1], dialect="common")
    counts = {}
    n = 0
    last_ts = 0.0
    while True:
        msg = m.recv_match()
        if msg is None:
            break
        t = msg.get_type()
        if t == "BAD_DATA":
            print("BAD_DATA %r" % (msg,))
            return 1
        ts = getattr(msg, "_timestamp", 0.0)
        if ts + 1.0 < last_ts or ts < 1.6e9:
            print("BAD_TIMESTAMP %f" % ts)
            return 1
        last_ts = ts
        n += 1
        counts[t] = counts.get(t, 0) + 1
    print(" ".join([str(n)] + ["%s=%d" % kv for kv in sorted(counts.items())]))
    return 0


if __name__ == "__main__":
    sys.exit(main())

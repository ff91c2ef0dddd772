#!/usr/bin/env python3
"""Formation metrics of a flight, from the vehicles' own GLOBAL_POSITION_INT in a .tlog, read
with pymavlink (independent of wingman's own telemetry code).

usage: formation_metrics.py FLIGHT.tlog --leader SYSID --slot SYSID:FORWARD:RIGHT ...
                            [--from-s T0] [--to-s T1] [--step-s 0.1] [--json OUT]
                            [--any-assignment]

Every vehicle's fixes are put on one time base: time_boot_ms plus the smallest arrival offset
(arrival minus time_boot_ms) among that vehicle's fixes of the next ENVELOPE_S seconds. Not one
offset for the whole flight: an ArduPlane SITL that is starved of CPU pauses its simulated clock
(and its aircraft) and falls behind the wall clock for good, by 50-90 ms a time on a loaded
two-core machine, and a whole-flight offset would then date every later fix that much too
early (about 2 m at 25 m/s). Fixes are then interpolated linearly onto a common grid, projected onto a
tangent plane at the leader's first fix, and compared with the slots: offsets FORWARD and
RIGHT (m) of the leader along and across its course (from its velocity). Prints one JSON
object: per-sample series (t_s, largest slot error, closest pair) and summaries over
[from_s, to_s] (seconds from the first common sample): p50/p95/max slot error, the closest
pair and the lowest ground speed. With --any-assignment the wingmen may hold the slots in any
order (for a companion that assigns slots itself): the largest slot error is that of the best
matching of wingmen to the wingmen's slots (the leader keeps its own).
"""
import argparse
import collections
import itertools
import json
import math
import os
import struct
import sys

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

EARTH_R = 6378137.0
# Look-ahead of the arrival-offset envelope, s: long enough to see a fix that came without
# delay, short enough to follow a clock slip within a second.
ENVELOPE_S = 1.0


def read_fixes(path, sysids, whole_flight=False):
    """{sysid: [(t, lat, lon, vn, ve)]} on each vehicle's own clock mapped to tlog time (with
    whole_flight, by one offset for the whole flight: only for the self-test)."""
    raw = {s: [] for s in sysids}
    mlog = mavutil.mavlink_connection(path, dialect="common")
    while True:
        m = mlog.recv_match(type="GLOBAL_POSITION_INT")
        if m is None:
            break
        s = m.get_srcSystem()
        if s in raw and m.get_srcComponent() == 1:
            raw[s].append((m._timestamp, m.time_boot_ms / 1000.0, m.lat / 1e7, m.lon / 1e7,
                           m.vx / 100.0, m.vy / 100.0))
    fixes = {}
    for s, rows in raw.items():
        if not rows:
            continue
        rows.sort(key=lambda r: r[1])
        offsets = envelope([arrival - boot for arrival, boot, *_ in rows],
                           [boot for _, boot, *_ in rows])
        if whole_flight:
            offsets = [min(offsets)] * len(offsets)
        seen = set()
        out = []
        for (arrival, boot, lat, lon, vn, ve), offset in zip(rows, offsets):
            if boot in seen:
                continue
            seen.add(boot)
            out.append((boot + offset, lat, lon, vn, ve))
        out.sort()
        fixes[s] = out
    return fixes


def envelope(offsets, boots):
    """Per fix, the smallest offset among the fixes from its own boot time to ENVELOPE_S later
    (both lists sorted by boot time)."""
    out = []
    window = collections.deque()  # candidate indices, offsets increasing front to back
    for i in range(len(offsets) - 1, -1, -1):
        # Walk backwards: the window is [i, last index with boot <= boots[i] + ENVELOPE_S].
        while window and offsets[window[-1]] >= offsets[i]:
            window.pop()
        window.append(i)
        while boots[window[0]] > boots[i] + ENVELOPE_S:
            window.popleft()
        out.append(offsets[window[0]])
    out.reverse()
    return out


def interp(rows, t, idx):
    """Linear interpolation of (lat, lon, vn, ve) at t; idx is a cursor kept by the caller."""
    while idx[0] + 1 < len(rows) and rows[idx[0] + 1][0] <= t:
        idx[0] += 1
    i = idx[0]
    if i + 1 >= len(rows) or rows[i][0] > t:
        return None
    a, b = rows[i], rows[i + 1]
    if b[0] - a[0] > 1.0:  # a gap: no sample
        return None
    w = (t - a[0]) / (b[0] - a[0])
    return tuple(a[k] + w * (b[k] - a[k]) for k in range(1, 5))


def percentile(xs, q):
    if not xs:
        return None
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(math.ceil(q * len(xs))) - 1)]


def formation_series(fixes, slots, leader, step_s, any_assignment):
    """[(t_s, largest slot error, closest pair, slowest ground speed)] on a step_s grid."""
    t0 = max(rows[0][0] for rows in fixes.values())
    t1 = min(rows[-1][0] for rows in fixes.values())
    lat0, lon0 = fixes[leader][0][1], fixes[leader][0][2]
    coslat = math.cos(math.radians(lat0))
    cursors = {s: [0] for s in fixes}
    series = []
    t = t0
    while t <= t1:
        at = {s: interp(fixes[s], t, cursors[s]) for s in fixes}
        if all(v is not None for v in at.values()):
            pos = {s: (math.radians(v[0] - lat0) * EARTH_R,
                       math.radians(v[1] - lon0) * EARTH_R * coslat) for s, v in at.items()}
            lv = at[leader]
            course = math.atan2(lv[3], lv[2])
            c, sn = math.cos(course), math.sin(course)
            lx, ly = pos[leader]
            def err(s, slot):
                f, r = slot
                want = (lx + f * c - r * sn, ly + f * sn + r * c)
                return math.hypot(pos[s][0] - want[0], pos[s][1] - want[1])
            if any_assignment:
                wing = [s for s in slots if s != leader]
                worst = min(max(err(s, slots[t]) for s, t in zip(wing, perm))
                            for perm in itertools.permutations(wing))
            else:
                worst = max(err(s, slot) for s, slot in slots.items())
            ids = sorted(pos)
            closest = min(math.hypot(pos[p][0] - pos[q][0], pos[p][1] - pos[q][1])
                          for i, p in enumerate(ids) for q in ids[i + 1:])
            slowest = min(math.hypot(v[2], v[3]) for v in at.values())
            series.append((t - t0, worst, closest, slowest))
        t += step_s
    return series


def self_test():
    """Two aircraft fly north at 25 m/s, the wingman 20 m right of the leader; at 10 s the
    wingman's simulator pauses for 80 ms, so its time_boot_ms runs 80 ms behind the wall clock
    from then on while it flies on in its slot. The judge must still see it in its slot; one
    offset for the whole flight sees it 2 m out. Exits non-zero on failure."""
    import tempfile
    from pymavlink.dialects.v20 import common as mav

    lat0, lon0 = 47.0, 8.0
    path = os.path.join(tempfile.mkdtemp(), "slip.tlog")
    with open(path, "wb") as f:
        links = {s: mav.MAVLink(None, srcSystem=s, srcComponent=1) for s in (1, 2)}
        for k in range(300):
            wall = 0.1 * k
            for s, east, slip in ((1, 0.0, 0.0), (2, 20.0, 0.08 if wall >= 10.0 else 0.0)):
                north = 25.0 * wall
                lat = lat0 + math.degrees(north / EARTH_R)
                lon = lon0 + math.degrees(east / (EARTH_R * math.cos(math.radians(lat0))))
                msg = mav.MAVLink_global_position_int_message(
                    int(round((wall - slip) * 1000)), int(lat * 1e7), int(lon * 1e7),
                    100000, 100000, 2500, 0, 0, 0)
                arrival = wall + 0.002 + (0.3 if k == 150 else 0.0)  # one fix held up
                f.write(struct.pack(">Q", int(arrival * 1e6)) + msg.pack(links[s]))
    slots = {1: (0.0, 0.0), 2: (0.0, 20.0)}
    worst = {}
    for whole in (False, True):
        series = formation_series(read_fixes(path, [1, 2], whole), slots, 1, 0.1, False)
        worst[whole] = max(e for t, e, c, v in series if t > 11.0)
    print(json.dumps({"enveloped_max_m": worst[False], "whole_flight_max_m": worst[True]}))
    if not (worst[False] < 0.3 and worst[True] > 1.5):
        sys.exit("self-test failed: a clock slip moves the judged slot error")


def main():
    if sys.argv[1:] == ["--self-test"]:
        return self_test()

    ap = argparse.ArgumentParser()
    ap.add_argument("tlog")
    ap.add_argument("--leader", type=int, required=True)
    ap.add_argument("--slot", action="append", required=True, help="SYSID:FORWARD:RIGHT")
    ap.add_argument("--from-s", type=float, default=0.0)
    ap.add_argument("--to-s", type=float, default=float("inf"))
    ap.add_argument("--step-s", type=float, default=0.1)
    ap.add_argument("--json", help="also write the result, with the series, here")
    ap.add_argument("--any-assignment", action="store_true")
    a = ap.parse_args()
    slots = {}
    for s in a.slot:
        sid, f, r = s.split(":")
        slots[int(sid)] = (float(f), float(r))
    if a.leader not in slots:
        slots[a.leader] = (0.0, 0.0)
    fixes = read_fixes(a.tlog, list(slots))
    missing = [s for s in slots if s not in fixes]
    if missing:
        sys.exit("no GLOBAL_POSITION_INT from system id(s) %s in %s" % (missing, a.tlog))
    series = formation_series(fixes, slots, a.leader, a.step_s, a.any_assignment)
    window = [row for row in series if a.from_s <= row[0] <= a.to_s]
    errs = [row[1] for row in window]
    out = {
        "samples": len(series),
        "duration_s": series[-1][0] if series else 0.0,
        "window": [a.from_s, min(a.to_s, series[-1][0] if series else 0.0)],
        "slot_error_p50_m": percentile(errs, 0.5),
        "slot_error_p95_m": percentile(errs, 0.95),
        "slot_error_max_m": max(errs) if errs else None,
        "closest_pair_m": min((row[2] for row in window), default=None),
        "closest_pair_all_m": min((row[2] for row in series), default=None),
        "slowest_ground_speed_mps": min((row[3] for row in window), default=None),
        "series": [[round(x, 3) for x in row] for row in series],
    }
    text = json.dumps(out)
    if a.json:
        with open(a.json, "w") as f:
            f.write(text)
    summary = {k: v for k, v in out.items() if k != "series"}
    print(json.dumps(summary))


if __name__ == "__main__":
    main()

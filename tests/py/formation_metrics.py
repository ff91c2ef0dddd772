#!/usr/bin/env python3
"""Formation metrics of a flight, from the vehicles' own GLOBAL_POSITION_INT in a .tlog, read
with pymavlink (independent of wingman's own telemetry code).

usage: formation_metrics.py FLIGHT.tlog --leader SYSID --slot SYSID:FORWARD:RIGHT ...
                            [--from-s T0] [--to-s T1] [--step-s 0.1] [--json OUT]
                            [--any-assignment]

Every vehicle's fixes are put on one time base (time_boot_ms plus the smallest arrival offset
seen for that vehicle in the tlog), interpolated linearly onto a common grid, projected onto a
tangent plane at the leader's first fix, and compared with the slots: offsets FORWARD and
RIGHT (m) of the leader along and across its course (from its velocity). Prints one JSON
object: per-sample series (t_s, largest slot error, closest pair) and summaries over
[from_s, to_s] (seconds from the first common sample): p50/p95/max slot error, the closest
pair and the lowest ground speed. With --any-assignment the wingmen may hold the slots in any
order (for a companion that assigns slots itself): the largest slot error is that of the best
matching of wingmen to the wingmen's slots (the leader keeps its own).
"""
import argparse
import itertools
import json
import math
import os
import sys

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

EARTH_R = 6378137.0


def read_fixes(path, sysids):
    """{sysid: [(t, lat, lon, vn, ve)]} on each vehicle's own clock mapped to tlog time."""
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
        offset = min(arrival - boot for arrival, boot, *_ in rows)
        seen = set()
        out = []
        for arrival, boot, lat, lon, vn, ve in rows:
            if boot in seen:
                continue
            seen.add(boot)
            out.append((boot + offset, lat, lon, vn, ve))
        out.sort()
        fixes[s] = out
    return fixes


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


def main():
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
    t0 = max(rows[0][0] for rows in fixes.values())
    t1 = min(rows[-1][0] for rows in fixes.values())
    lat0, lon0 = fixes[a.leader][0][1], fixes[a.leader][0][2]
    coslat = math.cos(math.radians(lat0))
    cursors = {s: [0] for s in fixes}
    series = []
    t = t0
    while t <= t1:
        at = {s: interp(fixes[s], t, cursors[s]) for s in fixes}
        if all(v is not None for v in at.values()):
            pos = {s: (math.radians(v[0] - lat0) * EARTH_R,
                       math.radians(v[1] - lon0) * EARTH_R * coslat) for s, v in at.items()}
            lv = at[a.leader]
            course = math.atan2(lv[3], lv[2])
            c, sn = math.cos(course), math.sin(course)
            lx, ly = pos[a.leader]
            def err(s, slot):
                f, r = slot
                want = (lx + f * c - r * sn, ly + f * sn + r * c)
                return math.hypot(pos[s][0] - want[0], pos[s][1] - want[1])
            if a.any_assignment:
                wing = [s for s in slots if s != a.leader]
                worst = min(max(err(s, slots[t]) for s, t in zip(wing, perm))
                            for perm in itertools.permutations(wing))
            else:
                worst = max(err(s, slot) for s, slot in slots.items())
            ids = sorted(pos)
            closest = min(math.hypot(pos[p][0] - pos[q][0], pos[p][1] - pos[q][1])
                          for i, p in enumerate(ids) for q in ids[i + 1:])
            slowest = min(math.hypot(v[2], v[3]) for v in at.values())
            series.append((t - t0, worst, closest, slowest))
        t += a.step_s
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

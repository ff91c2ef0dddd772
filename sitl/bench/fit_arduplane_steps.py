#!/usr/bin/env python3
"""Fit the `ardupilot-plane` personality's plant defaults to step responses of ArduPlane SITL.

Usage: fit_arduplane_steps.py RESULTS.json TLOG [RESULTS.json TLOG ...] [--weight-n 20]

Input: the step-response measurements of real ArduPlane SITL (GUIDED, SET_ATTITUDE_TARGET 0x86
at 10 Hz, 25 Hz ATTITUDE / VFR_HUD / GLOBAL_POSITION_INT): each `*_results.json` (its "steps"
schedule on the vehicle time base, "thr" settled throttle holds, "turn" bank holds) with the
`.tlog` it was analysed from (see /work/notes/arduplane_steps.md). Needs pymavlink only.

Fits, for the plant of sitl/src/plane.rs:
- roll_delay_s, roll_tau_s, roll_rate_max_rad_s: least squares of the model's roll step response
  (dead time, then a rate-limited first-order lag; closed form) against ATTITUDE.roll over the
  first 3.5 s of every roll step, grid search;
- thrust_max_n / drag_coeff_n_per_mps2: v^2 = u T_max / k through the settled throttle holds with
  throttle >= 0.45 (below it TECS cannot hold height and speed and the speed never settles), v =
  the ground speed (no wind: the speed through the air that moves the plane);
- drag_coeff_n_per_mps2 for weight W: the speed time constant, from each upward throttle step's
  measured t63 and the model's closed form t63 = W / (2 g k v2) [L(v63) - L(v1)],
  L(v) = ln((v2 + v) / (v2 - v)); median over the steps; W itself is a free scale (only W/k and
  T_max/k enter the dynamics);
- hud_airspeed_ratio: VFR_HUD airspeed / ground speed in the settled holds;
- turn_rate_factor: measured course rate / (g tan(phi) / V) in the bank holds.
"""
import argparse
import json
import math
import os
import statistics

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

G = 9.80665


def attitude(tlog):
    m = mavutil.mavlink_connection(tlog, robust_parsing=True)
    out = []
    while True:
        msg = m.recv_match(type="ATTITUDE")
        if msg is None:
            return out
        if msg.get_srcComponent() == 1:
            out.append((msg.time_boot_ms / 1000.0, msg.roll))


def roll_model(t, phi0, target, delay, tau, rate):
    """Dead time, then a first-order lag with a rate limit (the plant's roll), closed form."""
    if t <= delay:
        return phi0
    t -= delay
    e0 = target - phi0
    sign = 1.0 if e0 >= 0 else -1.0
    if abs(e0) > rate * tau:
        t1 = (abs(e0) - rate * tau) / rate
        if t <= t1:
            return phi0 + sign * rate * t
        return target - sign * rate * tau * math.exp(-(t - t1) / tau)
    return target - e0 * math.exp(-t / tau)


def roll_steps(results, att):
    steps = []
    sched = results["steps"]
    for prev, cur in zip(sched, sched[1:]):
        if prev["roll"] == cur["roll"]:
            continue
        t0 = cur["t0"]
        before = [r for (t, r) in att if t0 - 0.5 <= t < t0]
        window = [(t - t0, r) for (t, r) in att if t0 <= t < t0 + 3.5]
        if before and window:
            steps.append((statistics.fmean(before), math.radians(cur["roll"]), window,
                          f"{prev['roll']:+.0f} -> {cur['roll']:+.0f}"))
    return steps


def fit_roll(steps, fixed_tau=None):
    def cost(d, tau, rate):
        return sum((roll_model(t, p0, tgt, d, tau, rate) - r) ** 2
                   for (p0, tgt, win, _) in steps for (t, r) in win)

    best = None
    grid = [(d / 100, tau / 100, math.radians(rate))
            for d in range(10, 42, 2) for tau in range(2, 60, 2) for rate in range(50, 150, 5)]
    if fixed_tau is not None:
        grid = [(d, fixed_tau, r) for (d, _, r) in grid if _ == 0.02]
    for p in grid:
        c = cost(*p)
        if best is None or c < best[0]:
            best = (c, p)
    d0, tau0, r0 = best[1]
    fine = [(d0 + i * 0.005, tau0 + (0 if fixed_tau is not None else j * 0.005), r0 + math.radians(k))
            for i in range(-4, 5) for j in range(-4, 5) for k in range(-5, 6)]
    for p in fine:
        if p[1] > 0 and p[0] >= 0:
            c = cost(*p)
            if c < best[0]:
                best = (c, p)
    n = sum(len(s[2]) for s in steps)
    return best[1], math.sqrt(best[0] / n)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pairs", nargs="+", help="RESULTS.json TLOG [RESULTS.json TLOG ...]")
    ap.add_argument("--weight-n", type=float, default=20.0)
    ap.add_argument("--roll-tau-s", type=float, default=None,
                    help="fix roll_tau_s (fit only delay and rate), e.g. when it is not identifiable")
    ap.add_argument("--airspeed-cruise", type=float, default=22.0,
                    help="AIRSPEED_CRUISE (VFR_HUD airspeed) TECS holds without a thrust target")
    a = ap.parse_args()
    if len(a.pairs) % 2:
        raise SystemExit("give RESULTS.json TLOG pairs")
    steps, holds, thr_steps, turns = [], [], [], []
    for res_path, tlog in zip(a.pairs[::2], a.pairs[1::2]):
        res = json.load(open(res_path))
        steps += roll_steps(res, attitude(tlog))
        prev = None
        for h in res["thr"]:
            settled = abs(h["aspd_slope_last8"]) < 0.05 and h["aspd_sd"] < 0.2
            if settled and h["thrust"] >= 0.45:
                holds.append((h["thrust"], h["aspd"], h["gspd"]))
            # Throttle-up steps whose speed change is not coupled with a climb / descent of more
            # than 10 m (TECS trading height for speed): 0.45 -> 0.6 and 0.2 -> 0.5 are.
            if settled and h["thrust"] >= 0.45 and h.get("thrust_from") is not None \
                    and h["thrust"] > h["thrust_from"] and h.get("t63") \
                    and h["alt_max"] - h["alt_min"] <= 10.0:
                thr_steps.append(h)
        turns += res["turn"]
    (delay, tau, rate), rms = fit_roll(steps, a.roll_tau_s)
    print(f"roll: {len(steps)} steps, roll_delay_s = {delay:.3f}, roll_tau_s = {tau:.3f}, "
          f"roll_rate_max_rad_s = {rate:.3f} ({math.degrees(rate):.1f} deg/s), "
          f"rms {math.degrees(rms):.2f} deg")
    for (p0, tgt, win, name) in steps:
        e = math.sqrt(statistics.fmean([(roll_model(t, p0, tgt, delay, tau, rate) - r) ** 2
                                        for (t, r) in win]))
        print(f"  {name}: rms {math.degrees(e):.2f} deg")
    c = sum(g * g * u for (u, _, g) in holds) / sum(u * u for (u, _, _) in holds)
    ratio = statistics.fmean([asp / g for (_, asp, g) in holds])
    print(f"trim: {len(holds)} settled holds, v_ground^2 = {c:.1f} u "
          f"(trim {math.sqrt(0.5 * c):.2f} m/s at 0.5); hud_airspeed_ratio = {ratio:.4f}")
    for (u, asp, g) in holds:
        print(f"  u {u:.2f}: ground {g:.2f} m/s (model {math.sqrt(c * u):.2f}), airspeed {asp:.2f}")
    ks = []
    w = a.weight_n
    for h in thr_steps:
        v1, v2 = h["aspd0"] / ratio, h["aspd"] / ratio
        v63 = v1 + 0.632 * (v2 - v1)
        lg = lambda v: math.log((v2 + v) / (v2 - v))  # noqa: E731
        k = w / (2 * G * v2 * h["t63"]) * (lg(v63) - lg(v1))
        ks.append(k)
        print(f"  step {h['thrust_from']:.2f} -> {h['thrust']:.2f}: t63 {h['t63']:.2f} s, "
              f"{v1:.1f} -> {v2:.1f} m/s: k = {k:.5f}")
    k = statistics.median(ks)
    print(f"speed: weight_n = {w}, drag_coeff_n_per_mps2 = {k:.6f}, thrust_max_n = {c * k:.4f}, "
          f"speed time constant W/(2gkv) at {math.sqrt(0.5 * c):.1f} m/s = "
          f"{w / (2 * G * k * math.sqrt(0.5 * c)):.2f} s")
    u_cruise = (a.airspeed_cruise / ratio) ** 2 / c
    print(f"cruise: AIRSPEED_CRUISE {a.airspeed_cruise} = {a.airspeed_cruise / ratio:.3f} m/s ground: "
          f"trim_throttle_frac = {u_cruise:.4f}")
    fr = [t["ratio"] for t in turns]
    print(f"turn: turn_rate_factor = {statistics.fmean(fr):.3f} "
          f"(course rate / (g tan(phi) / V), {len(fr)} holds, {min(fr):.3f}..{max(fr):.3f})")


if __name__ == "__main__":
    main()

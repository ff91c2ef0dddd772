#!/usr/bin/env python3
"""Writes a fleet config with N vehicles (default 50) at SPEEDUP (default 10) to stdout."""
import sys

n = int(sys.argv[1]) if len(sys.argv) > 1 else 50
speedup = float(sys.argv[2]) if len(sys.argv) > 2 else 10.0
print(f"speedup = {speedup}\n[origin]\nlat_deg = 47.397742\nlon_deg = 8.545594\nalt_m = 488.0\n")
for i in range(1, n + 1):
    print(f"[[vehicle]]\nsys_id = {i}\nstate = [15.0, 0.0, 0.0, {10.0 * i}]\n"
          f"endpoint = \"udp:127.0.0.1:0\"\n")

#!/usr/bin/env python3
"""Reads `sys N udp IP:PORT` lines on stdin (wingman-sitl's output), sends a GCS heartbeat to
every vehicle once a second from one UDP socket and drains all telemetry for DURATION seconds,
printing the datagram rate received. Used to load the simulator for the CPU measurement."""
import select
import socket
import sys
import time

duration = float(sys.argv[1]) if len(sys.argv) > 1 else 15.0
addrs = []
for line in sys.stdin:
    parts = line.split()
    if len(parts) == 4 and parts[0] == "sys":
        host, port = parts[3].rsplit(":", 1)
        addrs.append((host, int(port)))
    if len(sys.argv) > 2 and len(addrs) == int(sys.argv[2]):
        break
# MAVLink 2 HEARTBEAT from sys 255 comp 190 (GCS), precomputed.
from pymavlink.dialects.v20 import common as mav
m = mav.MAVLink(None, srcSystem=255, srcComponent=190)
hb = m.heartbeat_encode(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(m)
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
s.bind(("127.0.0.1", 0))
s.setblocking(False)
start = time.time()
last_hb = 0.0
count = 0
while time.time() - start < duration:
    if time.time() - last_hb > 1.0:
        for a in addrs:
            s.sendto(hb, a)
        last_hb = time.time()
    r, _, _ = select.select([s], [], [], 0.1)
    while r:
        try:
            s.recv(2048)
            count += 1
        except BlockingIOError:
            break
print(f"{len(addrs)} vehicles, {count / duration:.0f} datagrams/s received")

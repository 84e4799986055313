#!/usr/bin/env python3
"""Count the UDP datagrams to a multicast group that arrive on one network interface.

    udp_multicast_count.py IFACE      # runs until SIGTERM/SIGINT, then prints "COUNT" and up to
                                      # five "src -> group:port" lines of what it saw

Why not the kernel's counters: ``IpExt InMcastPkts`` (which tools/netns.sh counters
once printed) counts every multicast IP packet of the namespace, IGMP included, and a kernel
sends an IGMPv3 membership report (to 224.0.0.22) whenever a socket joins a
group — which DDS participants do in every discovery mode. The static-peers
test of tests/test_two_hosts.py counted such a report as "SPDP multicast" in 2
runs of 4. This counter reads the frames themselves (an AF_PACKET socket on
IFACE, root or CAP_NET_RAW) and keeps only UDP to 224.0.0.0/4. Standard library only.
"""

from __future__ import annotations

import select
import signal
import socket
import struct
import sys

ETH_P_IP = 0x0800
PACKET_OUTGOING = 4


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_IP))
    sock.bind((argv[1], 0))
    stop = []
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.append(True))
    print("ready", flush=True)
    count, seen = 0, []
    while not stop:
        try:
            readable, _, _ = select.select([sock], [], [], 0.2)
        except InterruptedError:
            continue
        if not readable:
            continue
        frame, address = sock.recvfrom(65535)
        ip = frame[14:]
        if address[2] == PACKET_OUTGOING or len(ip) < 20 or ip[9] != socket.IPPROTO_UDP:
            continue
        if not 224 <= ip[16] <= 239:
            continue
        count += 1
        if len(seen) < 5:
            header = (ip[0] & 0x0F) * 4
            port = struct.unpack("!H", ip[header + 2:header + 4])[0]
            seen.append(f"{socket.inet_ntoa(ip[12:16])} -> {socket.inet_ntoa(ip[16:20])}:{port}")
    print(count)
    for line in seen:
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

#!/usr/bin/env bash
# Two "hosts" on one machine: Linux network namespaces TAG-a and TAG-b joined
# by a veth pair (TAG-a in the first, TAG-b in the second) on a private /24,
# each with its loopback up. Nothing is routed outside the pair. Needs root
# (CAP_NET_ADMIN and CAP_SYS_ADMIN for `ip netns add`).
#
# usage: tools/netns.sh up TAG [ADDR_A ADDR_B]   # default 10.77.0.1 10.77.0.2 (/24)
#        tools/netns.sh down TAG                 # removes both (and the veth); no error if absent
#        tools/netns.sh counters TAG             # "RX_BYTES TX_BYTES": bytes through TAG-a's veth end
#                                                #   (UDP multicast: tools/udp_multicast_count.py)
#
# TAG: at most 13 characters of [A-Za-z0-9_] (interface names are limited to
# 15). Run a program in a namespace with `ip netns exec TAG-a COMMAND`.
# tests/test_two_hosts.py and bench/two_hosts.py use it; docs/distributed.md.
set -euo pipefail

usage() { sed -n '7,10p' "$0" | sed 's/^# //' >&2; exit 2; }
[ "$#" -ge 2 ] || usage
action=$1 tag=$2
[[ $tag =~ ^[A-Za-z0-9_]{1,13}$ ]] || { echo "netns.sh: TAG '$tag' must be 1-13 of [A-Za-z0-9_]" >&2; exit 2; }
a=$tag-a b=$tag-b

case $action in
up)
    addr_a=${3:-10.77.0.1} addr_b=${4:-10.77.0.2}
    for ns in "$a" "$b"; do
        if [ -e "/run/netns/$ns" ]; then echo "netns.sh: namespace $ns exists already" >&2; exit 1; fi
    done
    trap '"$0" down "$tag"' ERR     # half-made: leave nothing behind
    ip netns add "$a"
    ip netns add "$b"
    ip link add "$a" netns "$a" type veth peer name "$b" netns "$b"
    ip -n "$a" addr add "$addr_a/24" dev "$a"
    ip -n "$b" addr add "$addr_b/24" dev "$b"
    for ns in "$a" "$b"; do
        # IPv4 only (DDS here uses UDPv4): no IPv6 neighbour discovery chatter on the link
        ip netns exec "$ns" sh -c "echo 1 > /proc/sys/net/ipv6/conf/$ns/disable_ipv6"
        ip -n "$ns" link set lo up
        ip -n "$ns" link set "$ns" up
    done
    ;;
down)
    # deleting a namespace deletes the veth end inside it, and with it its peer
    for ns in "$a" "$b"; do
        if [ -e "/run/netns/$ns" ]; then ip netns delete "$ns"; fi
    done
    ;;
counters)
    # bytes from TAG-a's end of the veth (its namespace-wide IpExt InMcastPkts would count IGMP
    # membership reports as multicast: tools/udp_multicast_count.py counts UDP multicast instead)
    ip netns exec "$a" cat /sys/class/net/$a/statistics/rx_bytes /sys/class/net/$a/statistics/tx_bytes \
        | paste -sd' '
    ;;
*)
    usage
    ;;
esac

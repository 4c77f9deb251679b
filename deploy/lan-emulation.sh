#!/bin/sh
# Emulate a LAN of N hosts on one Linux box with network namespaces (root needed), the same
# layout tests/integration/test_lan.py builds: namespaces agvh0..agvh{N-1}, each with eth0 =
# 10.213.7.{i+1}/24, all veth-paired to a bridge in namespace agvsw. Nothing is added to the
# host's own namespace or interfaces.
#
#   sudo deploy/lan-emulation.sh up 3
#   sudo deploy/lan-emulation.sh loss 1 0.05        # host 1 drops 5 % of what it receives
#   sudo deploy/lan-emulation.sh exec 0 agv-fleet world paper-random --listen tcp/10.213.7.1:7447
#   sudo deploy/lan-emulation.sh exec 1 agv-fleet agent --id agv1 \
#        --connect tcp/10.213.7.1:7447 --listen tcp/10.213.7.2:0
#   sudo deploy/lan-emulation.sh down
# (`tc netem` would add delay/jitter too; iptables' statistic match is enough for loss.)
set -eu
SUBNET=10.213.7
SW=agvsw

up() {
    n=${1:-3}
    ip netns add "$SW"
    ip netns exec "$SW" ip link add br0 type bridge
    ip netns exec "$SW" ip link set br0 up
    i=0
    while [ "$i" -lt "$n" ]; do
        h="agvh$i"
        ip netns add "$h"
        ip link add eth0 netns "$h" type veth peer name "port$i" netns "$SW"
        ip netns exec "$SW" ip link set "port$i" master br0
        ip netns exec "$SW" ip link set "port$i" up
        ip netns exec "$h" ip addr add "$SUBNET.$((i + 1))/24" dev eth0
        ip netns exec "$h" ip link set eth0 up
        ip netns exec "$h" ip link set lo up
        ip netns exec "$h" ip route add 224.0.0.0/4 dev eth0   # multicast scouting
        echo "$h: $SUBNET.$((i + 1))"
        i=$((i + 1))
    done
}

down() {
    for ns in $(ip netns list | awk '{print $1}' | grep -E '^agv(h[0-9]+|sw)$' || true); do
        ip netns del "$ns"
    done
}

case "${1:-}" in
    up) shift; up "$@" ;;
    down) down ;;
    loss) ip netns exec "agvh$2" iptables -A INPUT -m statistic --mode random \
              --probability "$3" -j DROP ;;
    noloss) ip netns exec "agvh$2" iptables -F INPUT ;;
    exec) h="agvh$2"; shift 2; exec ip netns exec "$h" "$@" ;;
    *) echo "usage: $0 up [N] | down | loss HOST P | noloss HOST | exec HOST CMD..." >&2
       exit 2 ;;
esac

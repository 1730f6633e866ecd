# Hosts made of network namespaces (sourced by scripts and tests, as root,
# inside a private network and mount namespace: `unshare --net --mount
# --fork`). netns_hosts_up NAME... gives each NAME a namespace of its own
# (`ip netns exec NAME ...`), joined by a veth pair to one bridge, with the
# address 10.44.0.<k> (k = 1, 2, ... in argument order) on its eth0 and
# multicast on. The bridge end of NAME's link is v-NAME: its transmit
# counter is what the bridge sent to NAME. Nothing leaves the private
# namespace.
netns_hosts_up() {
  mount --make-rprivate /
  mount -t tmpfs tmpfs /run
  mkdir -p /run/netns
  ip link set lo up
  ip link add br0 type bridge && ip link set br0 up
  local i=0 h
  for h in "$@"; do
    i=$((i + 1))
    ip netns add "$h"
    ip link add "v-$h" type veth peer name eth0 netns "$h"
    ip link set "v-$h" master br0 up
    ip -n "$h" addr add "10.44.0.$i/24" dev eth0
    ip -n "$h" link set eth0 up multicast on
    ip -n "$h" link set lo up
  done
}

"""``ray start`` for a second node on the same machine's loopback (for the tests only).

Ray resolves 127.0.0.1 to the machine's network address, and with that switched off
(``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``, so every process binds to loopback) it refuses
to start a second node. This wrapper keeps the switch off for every process the node
starts and lets ``ray start`` itself add the node, with 127.0.0.1 as its address.
Usage: ``python ray_node.py start [ray start options]``.
"""

import sys

from ray._private import ray_constants, services

ray_constants.ENABLE_RAY_CLUSTER = True
services.node_ip_address_from_perspective = lambda address=None: "127.0.0.1"

from ray.scripts.scripts import main  # noqa: E402

if __name__ == "__main__":  # a script (pytest's --doctest-modules imports it)
    sys.exit(main())

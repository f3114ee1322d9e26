"""A node that gets SIGINT while it holds a queued connection's lock, as a publish does.

``python signal_node.py armvision`` joins the graph with
:func:`armvision.ros.node.init_node`, ``python signal_node.py rospy`` with
``rospy.init_node``. It publishes on :data:`TOPIC` until shut down and prints
``clean exit``. Once a subscriber is connected, the 50th message queued for it sends
SIGINT to the node from inside ``QueuedConnection.write_data``, under its lock: with
rospy's own handler, whose shutdown needs that lock, the node then never exits.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

#: The topic published, private to this test.
TOPIC = "/armvision_test/sigint"


def main(how: str) -> int:
    import rospy
    from rospy.impl import tcpros_pubsub
    from std_msgs.msg import String

    class Trap(threading.Condition):
        notified = 0

        def notify(self, n: int = 1) -> None:
            if threading.current_thread() is threading.main_thread():
                Trap.notified += 1
                if Trap.notified == 50:
                    os.kill(os.getpid(), signal.SIGINT)  # handled here, still under the lock
            super().notify(n)

    init = tcpros_pubsub.QueuedConnection.__init__

    def trapped_init(self, *args, **kwargs) -> None:
        init(self, *args, **kwargs)
        self._cond_data_available = Trap(self._lock)

    tcpros_pubsub.QueuedConnection.__init__ = trapped_init
    if how == "armvision":
        from armvision.ros.node import init_node

        init_node("armvision_signal_test")
    else:
        rospy.init_node("armvision_signal_test")
    pub = rospy.Publisher(TOPIC, String, queue_size=10)
    print("publishing", flush=True)
    rate = rospy.Rate(200)
    while not rospy.is_shutdown():
        try:
            pub.publish(String("x" * 1000))
            rate.sleep()
        except Exception:
            if rospy.is_shutdown():
                break
            raise
    print("clean exit", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))

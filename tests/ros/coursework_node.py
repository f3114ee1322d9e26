"""A node written the way the coursework's image1.py / image2.py were: subscribe to a
camera topic, turn each message into an image, look at it. No armvision import, no
cv_bridge (it needs numpy < 2): the image comes from the message's bytes.

    python coursework_node.py N    # exits after N frames of each camera
"""

import sys

import numpy as np
import rospy
from sensor_msgs.msg import Image

frames = {"camera1": [], "camera2": []}
wanted = int(sys.argv[1]) if len(sys.argv) > 1 else 10


def callback(name):
    def on_image(msg):
        image = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width, 3)
        frames[name].append((image.shape, msg.encoding, float(image.mean())))
        if all(len(f) >= wanted for f in frames.values()):
            rospy.signal_shutdown("enough frames")

    return on_image


rospy.init_node("image_processing", anonymous=True)
for name in frames:
    rospy.Subscriber(f"/{name}/robot/image_raw", Image, callback(name), buff_size=2**24)
rospy.spin()
for name, got in frames.items():
    (height, width, _), encoding, mean = got[-1]
    print(f"{name} {width}x{height} {encoding} frames={len(got)} mean={mean:.1f}")

"""The coursework tasks.

The only place that wires sim, vision and control together, and the only place that
reads ground truth.
"""

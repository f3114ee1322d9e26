"""The coursework tasks.

The only place that wires sim, vision and control together, and the only place that
reads ground truth.
"""

#: Every task of the coursework, in the order the report shows them (a report's task
#: folders are named by them).
ALL_TASKS = ("2.1", "2.2", "3.1", "3.2", "4.1", "4.2", "4.3")

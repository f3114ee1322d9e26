"""The seed team's published method, rewritten as the baseline every task compares with.

Their code (GitHub ``IvanSunjg/ivr_assignment``) is the reference, not their report: where
the two disagree, these modules follow the code. One module per part of it:

- :mod:`.merge`: what their ``state_estimation.py`` does with the pixels the two camera
  nodes publish (fixed pixel origin, z from camera 1 unless it reports 0, 0.04 m/px),
  and :class:`NoAnswer` for a frame their nodes would publish nothing for.
- :mod:`.targets`: the target detection of their ``image1.py`` / ``image2.py``.
- :mod:`.joints`: the sphere detection of ``image1.py`` / ``image2.py`` and the angles of
  ``state_estimation.py`` (tasks 2.1, 3.1, 4.1).
- :mod:`.black`: the black-arm detection of ``image1_Q4.3.py`` / ``image2_Q4.3.py``
  (task 4.3).

Their controller (``robot_control.py``) is :mod:`armvision.control.baseline`.
"""

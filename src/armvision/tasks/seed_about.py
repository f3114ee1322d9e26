"""What the seed team's baseline is, per task: the report's paragraph under each task.

Each names the files of their code (GitHub ``IvanSunjg/ivr_assignment``) it follows and,
in one line, where their code and their report excerpt disagree (the code is followed).
"""

from __future__ import annotations

_VISION = (
    "BGR masks (the sphere's channel at least 100, the other two exactly 0), dilated, "
    "moment centres truncated to whole pixels, a sphere not seen reported as (392, 0); "
    "the pixel origin fixed at (392, 529), not the yellow sphere; z from camera 1 unless "
    "camera 1 reports 0; q2 = atan2(|dy|, hypot(dx, dz)) and q3 = atan2(|dx|, hypot(dy, "
    "dz)) of blue-to-green with sign rules, q4 the arccos of the two link directions with "
    "a sign rule comparing heights scaled by horizontal lengths"
)
_NO_ANSWER = (
    "Each camera node detects the target in the same callback; where that crashes (no "
    "orange in a view) or never returns (their erosion loop, when the sphere and the box "
    "merge into one blob and erosion never leaves exactly two) the node publishes "
    "nothing, so the frame has no answer: those frames are counted (`no_answer_frames`) "
    "and left out of the errors."
)

BASELINE = {
    "2.1": (
        f"The seed team's baseline follows their `image1.py`, `image2.py` and "
        f"`state_estimation.py`: {_VISION}; q1 is 0. {_NO_ANSWER} The report excerpt "
        f"does not describe this method, so there is nothing for the code to disagree with."
    ),
    "2.2": (
        "The seed team's baseline follows `detect_target` of their `image1.py` and "
        "`image2.py` and the merge of `state_estimation.py`: a BGR mask (B 5-11, G and R "
        "50-255), every contour holes included, the target the one with most points and "
        "its centre that of its least enclosing circle, whole pixels; a single contour "
        "under 15 points is not seen, (392, 0); a single larger one (sphere and box "
        "merged) is eroded until exactly two are left; then the fixed origin (392, 529), "
        "z from camera 1 unless it reports 0, 0.04 m/px, no memory between frames. Their "
        "code has no box, so the baseline finds none. Where it crashes (no orange) or its "
        "erosion never ends, the frame has no answer (`no_answer_frames` in `details.json`, "
        "also counted as lost). The report excerpt does not describe this method."
    ),
    "3.1": (
        "The seed team's baseline: the end effector by vision is their red sphere "
        "through `image1.py`, `image2.py` and `state_estimation.py` (fixed origin (392, "
        "529), z from camera 1 unless it reports 0, 0.04 m/px); a frame their nodes answer "
        "nothing for is left out and counted. Their FK (`task3.1_foward_kinematics_test.py`) "
        "is the DH forward kinematics; the excerpt prints x_e with 3 cos(q4) sin(q2) where "
        "the code has 3 cos(q2) sin(q4): the code is followed."
    ),
    "3.2": (
        "The seed team's baseline is their vision (as in 2.1 and 2.2) and their "
        "`robot_control.py`: q_new = q + dt J+(q) (Kp e + Kd de + Ki e_i), Kp 0.5, Kd 0.7, "
        "Ki 1e-5, q their own previous command from 0 (their joint estimate is never used), "
        "e the mean of the last 4 targets minus the mean of the last 6 end effectors, "
        "de = (e - e_prev) / dt with e_prev = 0 at the start, e_i the sum of the last 11 "
        "errors used only while 10 < |sum| < 25; no limits, damping or feed-forward. A frame "
        "their vision answers nothing for sends no command (counted). The excerpt writes "
        "de = e_t - e_(t-1) and e_i as an integral; the code divides by dt and sums the last "
        "11 errors: the code is followed."
    ),
    "4.1": (
        f"The seed team's baseline: their code has no q1 (their part 4 was the black "
        f"arm), so it is their task 2.1 method, `image1.py`, `image2.py` and "
        f"`state_estimation.py`, with q1 = 0: {_VISION}. {_NO_ANSWER} The report excerpt "
        f"does not describe a method for this task."
    ),
    "4.3": (
        "The seed team's baseline follows their `image1_Q4.3.py`, `image2_Q4.3.py` and "
        "`state_estimation.py`: a BGR black mask (0, 0, 0) to (180, 255, 50), HoughCircles "
        "(dp 0.9, minDist 0.8, maxRadius 17, param1 100, param2 6) rounded to whole pixels, "
        "circles within 45 px of their fixed yellow (399, 529) and blue ((399, 472) in "
        "camera 1, (396, 471) in camera 2) dropped, the radius shrinking by 5 px until two "
        "are left, the nearest to blue green and the farthest red (one circle: both), the "
        "blue published at its fixed pixel; then the 2.1 merge and angles. No circle at "
        "all crashes their code (it rounds None), as does their target detection in the "
        "same callback: such frames have no answer (`no_answer_frames`). Their code and "
        "the excerpt agree; the excerpt does not give the shrinking radius."
    ),
}

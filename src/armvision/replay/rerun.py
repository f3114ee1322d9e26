"""A replayed bag as a Rerun recording (``armvision replay BAG --rerun FILE.rrd``).

Written after the replay, from its result, in the main process (a replay may run in
several): the bag's camera images (every ``image_every``-th pair, decoded again from
the bag), one method's estimated arm, sphere and box (3D and the overlays on the
images) and the bag's truth where it has any, on the ``sim_time`` timeline (each pair's
camera-1 stamp, less the first pair's). The file appears whole or not at all.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from armvision.replay.bag import decode_image, read_pairs
from armvision.replay.run import Replay
from armvision.vision.estimates import JointEstimate, TargetEstimate

Array = np.ndarray


def _row(values: Array | None, i: int) -> Array | None:
    if values is None or not np.all(np.isfinite(values[i])):
        return None
    return np.asarray(values[i], dtype=float)


def write_rerun(
    result: Replay, path: str | Path, *, method: str | None = None, image_every: int = 2
) -> Path:
    """Write ``result`` to the Rerun recording ``path``; returns it.

    Parameters
    ----------
    result : Replay
    path : path
        A ``.rrd`` file name (checked by :func:`armvision.rerun_log.check_rrd_path`).
    method : str, optional
        Whose estimates to show (default: the replay's first method).
    image_every : int
        Log the images of every n-th pair.

    Raises
    ------
    InputError
        No Rerun SDK (one line saying how to install it).
    KeyError
        ``method`` is not one of the replay's.
    """
    from armvision.rerun_log import RerunLogger

    name = next(iter(result.methods)) if method is None else method
    series = result.methods[name]
    path = Path(path)
    truth = result.truth
    # Closed and put in place at the end; on an error the partial file is deleted.
    with RerunLogger(
        path,
        variant=result.settings.variant,
        image_every=1,  # the images handed in are already every n-th pair's
        application=f"armvision replay ({name})",
        atomic=True,
    ) as log:
        pairs = read_pairs(result.bag, result.topics, result.settings)
        for pair in pairs:
            i = pair.index
            if i >= len(result.t):
                break
            images = None
            if i % image_every == 0:
                images = (
                    decode_image(pair.messages[0][1], pair.messages[0][0], "camera 1"),
                    decode_image(pair.messages[1][1], pair.messages[1][0], "camera 2"),
                )
            q = _row(series.q, i)
            target, box = _row(series.target, i), _row(series.box, i)
            targets = None
            if target is not None or box is not None:
                targets = TargetEstimate(
                    target_base=target,
                    box_base=box,
                    target_seen=np.full(2, target is not None),
                    box_seen=np.full(2, box is not None),
                )
            log.frame(
                float(result.t[i]),
                images=images,
                joint=None if q is None else JointEstimate.from_q(q, log.arm),
                targets=targets,
                q_true=_row(truth.q, i),
                target_true_base=_row(truth.target, i),
                box_true_base=_row(truth.box, i),
            )
    return path

"""The target detector's settings (:class:`TargetSettings`), apart from the detector.

:class:`~armvision.vision.targets.TargetDetector` (and its steps' modules, which take
the settings) read them; ``from armvision.vision.targets import TargetSettings`` keeps
working.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TargetSettings:
    """Settings of the target detector.

    Attributes
    ----------
    outline_points : int or None
        Orange boundary points kept per view (evenly spaced; None keeps all).
    min_area_px : int
        Orange blobs smaller than this (px^2) are ignored.
    radius_px : tuple of float
        Image radii a sphere candidate may have, px (about 10.6 at 18 m).
    circle_tolerance_px : float
        A point within this of a candidate circle agrees with it.
    min_circle_points : int
        A circle needs at least this many agreeing silhouette points.
    triple_spacings : tuple of int
        Index steps along the contour between the three points of a trial circle.
    circle_candidates : int
        Distinct circles refined and checked per view, most agreed-with first.
    pair_tolerance_px : float
        Two circles (one per view) are one sphere when the triangulated sphere predicts
        both, centres and radii, within this (RMS, px).
    probe_fraction : float
        Probes inside a shape sit this fraction of the way from its centre to its outline.
    max_background_probes : int
        A shape with more of its probes (17 for a disc) on background than this is not
        there.
    boundary_inset_px : float
        Boundary pixel centres lie this far inside an object's true outline on average.
    huber_px : float
        Residuals beyond this (px) count linearly, not quadratically.
    max_iterations : int
    step_tolerance_m : float
        The fit stops when no centre moves more than this.
    seen_tolerance_px : float
        A silhouette point this close to an object's predicted outline is one of its
        points.
    min_seen_points : int
        An object is seen in a view with at least this many points on its outline.
    good_fit_px : float
        A fit is taken without trying further starts when its RMS residual is below this
        ...
    explained_fraction : float
        ... and at least this fraction of the silhouette points are on an outline.
    slide_range : tuple of float
        An object seen in one view only may slide along that view's ray between these
        multiples of its distance to find where the other view hides it ...
    slide_step_m : float
        ... in steps of this, m.
    min_noise_px : float
        Floor of the pixel noise measured from an object's own residuals (robust sigma),
        px, for its sigma.
    correlation : float
        Factor on the sigma for neighbouring boundary points that are not independent.
    max_object_residual_px : float
        An object whose own points' RMS residual exceeds this is flagged, px.
    max_sigma_m : float
        An object whose sigma exceeds this is flagged, m.
    trim_px : float
        Among orange that is neither target, a point of the chosen blobs more than this
        off the fitted outlines (px) is another shape's, left out and the fit redone.
    blob_points : int
        Silhouette points kept per blob when the blobs are taken one by one.
    blob_min_area_px, blob_count : int
        Only the ``blob_count`` largest blobs of at least ``blob_min_area_px`` (px^2) are
        taken (a target half hidden at 27 m still has some 80 px^2).
    blob_radius_px : tuple of float
        Image radii of a sphere candidate then, px (the target sphere's 10.6 px at 18 m,
        from about 13 to 27 m away).
    box_pair_tolerance_px : float
        Two blobs (one per view) are the box when the box at their triangulated centroids
        predicts both centroids and extents within this (RMS, px).
    soft_refine : bool
        In a blurred frame (below), read the orange silhouette at its ramps' half levels
        (:func:`~armvision.vision.targets_views.soft_silhouette`), not at the labelled
        boundary pixels, and take out the sphere's measured shrink
        (:mod:`~armvision.vision.targets_soft`).
    soft_refine_sigma_px : float
        A frame is read so when the soft edges refine it
        (:meth:`~armvision.vision.soft_edges.SoftEdgeSettings.refines`) and its edges are
        at least this wide (``ColourFrame.edge_sigma``, px): JPEG's are at most 1.29 px
        on the benchmark's 20 poses (every severity), and its ringing and chroma blocks
        misplace the half levels (sphere median 14.4 -> 18.3 mm at quality 18 read so);
        defocus and motion blur reach 1.2-1.4 px at severity 1 or 2, 2-3 px at 3.
    shrink_band_px : float
        In a view read at its half levels, the sphere's points within this of its fitted
        outline measure how far a blur shrank it (:mod:`~armvision.vision.targets_soft`),
        px ...
    min_shrink_points : int
        ... at least this many ...
    min_shrink_cover : float
        ... covering at least this fraction of its outline's directions ...
    max_shrink_px : float
        ... and the shrink taken is at most this, px.
    soft_min_noise_px : float
        Floor of the pixel noise for the sigmas of a fit to views read at their half
        levels, px: their points scatter by 0.1-0.2 px, but the measured shrink and the
        blur's kernel leave the centres some 0.5 px off (defocus at severity 3: error
        median 6.9 mm against a sigma of 4.9 with ``min_noise_px``).
    blur_shift : bool
        Measure a soft (blurred) view's whole-image shift on the fixed yellow sphere
        and fit that view with the shift (see :meth:`TargetDetector.blur_shifts`).
    block_shift : bool
        Read a pixelated view's whole-image shift off its block grid and fit that view
        with it (see :meth:`TargetDetector.block_shifts`).
    block_unwarp : bool
        And move a pixelated view's silhouette points block by block to where the
        scene's outline was (:meth:`~armvision.vision.block_grid.BlockGrid.unwarp`: the
        warp the shift leaves, up to a pixel at ImageNet-C's factor 0.4).
    block_half_levels : bool
        Read a pixelated view's silhouette at its ramps' half levels before it is
        unwarped (:func:`~armvision.vision.targets_views.block_half_levels`): the
        labelled boundary places an edge only to its block (sphere median at
        ImageNet-C's pixelation 3, benchmark poses of seeds 0 and 1: 10.5 and 7.0 mm
        labelled, 5.3 and 4.1 read so; every severity better, 1 to 5).
    robot_offset_px : pair of pairs of float
        The robot's own image offset in camera 1 and camera 2 on sharp frames, px: what
        the yellow sphere shows that the targets do not (SPEC section 2: about (0, -3.4)
        in the original Gazebo frames; 0 for this world's nominal cameras). Taken off the
        yellow sphere's offset to leave the shift a blur gave the whole image.
    min_blur_shift_px : float
        A measured shift smaller than this is left out (px): the yellow sphere's offset
        under a symmetric blur, which shifts nothing, is up to 0.9 px (its outline
        beside the base and link 1 spreads unevenly; defocus and pixelate at severities
        1-3), while ImageNet-C's motion blur shifts by 2.1 px at severity 1.
    streak_sigma_px : float
        A measured shift is taken without testing it when every view it moves has soft
        edges this wide (``ColourFrame.edge_sigma``, px): a streak that moves an image by
        2 px or more spreads its edges so (ImageNet-C's motion blur at severities 2 and
        up: 1.1 to 4.4 px), JPEG and pixelation at any severity do not (at most 1.28 and
        1.42 px, measured on the benchmark's poses).
    soft_probe_sigmas : float
        In a soft (blurred) view, the probes inside an object's predicted image move this
        many edge sigmas (``ColourFrame.edge_sigma``) towards its centre.
    shift_sigma_px : float
        1-sigma of a measured blur shift per axis, px, added to the sigma of a view
        fitted with it.
    occluded_background_probes : int
        When the search loses one object, the second look for it
        (:class:`~armvision.vision.targets_occluded.OccludedSearch`) lets this many of
        an object's probes be background (about half a disc's 17: a shape of the sky's
        grey over part of it, or a denoised target's shaded side).
    occluded_hidden_probes : int
        ... but where a view shows background inside the lost object (more than the
        above), at most this many of its probes (10 of a disc's 17: at least 40 % of it
        left) ...
    occluded_outline_share : float
        ... and at least this fraction as many points on its outline as the other view
        shows (a sliver's, a cap's: not an edge of other orange beside where it would be;
        measured: a grey disc's remains 10 of 17 background, 52-64 %; spheres made of
        orange occluders, 5-13 m off, 11-13 and 16-37 %).
    occluded_max_move_m : float
        The second look keeps its fit only when the object already found moves less than
        this, m.
    ray_step_m : float
        The second look places an object seen in one view along that view's ray (between
        ``slide_range`` times the distance its image size gives) where the other view
        shows its outline, trying distances this far apart, m: 15-21 m from the cameras,
        its image in the other view moves by 1.2 to 1.7 px a step (five target
        positions), about the ``seen_tolerance_px`` its outline's points are counted
        within.
    sphere_floor_m, box_floor_m : float
        Model-error floor of each object's sigma, added in quadrature to the fit's own,
        m: the RMS centre error that clean renders show beyond what the fit's
        covariance knows (``benchmarks/sigma_calibration.py``, 200 clean poses of its
        own stream, none of the robustness benchmark's: the sphere's fit sigma already
        covers its error, RMS 3.0 mm against 5.8; the box's is 12.3 mm RMS against
        4.9, its outline's model error, so its floor is
        sqrt(12.3^2 - 4.9^2) = 11 mm).
    """

    outline_points: int | None = 128
    min_area_px: int = 4
    radius_px: tuple[float, float] = (4.0, 40.0)
    circle_tolerance_px: float = 1.0
    min_circle_points: int = 8
    triple_spacings: tuple[int, ...] = (5, 9, 14)
    circle_candidates: int = 3
    pair_tolerance_px: float = 2.5
    probe_fraction: float = 0.8
    max_background_probes: int = 1
    boundary_inset_px: float = 0.5
    huber_px: float = 1.0
    max_iterations: int = 10
    step_tolerance_m: float = 5e-4
    seen_tolerance_px: float = 1.5
    min_seen_points: int = 5
    good_fit_px: float = 0.8
    explained_fraction: float = 0.95
    slide_range: tuple[float, float] = (0.6, 1.6)
    slide_step_m: float = 0.02
    min_noise_px: float = 0.25
    correlation: float = 1.5
    max_object_residual_px: float = 0.8
    max_sigma_m: float = 0.05
    sphere_floor_m: float = 0.0
    box_floor_m: float = 0.011
    trim_px: float = 3.0
    blob_points: int = 384
    blob_min_area_px: int = 20
    blob_count: int = 12
    blob_radius_px: tuple[float, float] = (6.0, 20.0)
    box_pair_tolerance_px: float = 4.0
    soft_refine: bool = True
    soft_refine_sigma_px: float = 1.3
    shrink_band_px: float = 2.0
    min_shrink_points: int = 12
    min_shrink_cover: float = 0.5
    max_shrink_px: float = 1.5
    soft_min_noise_px: float = 0.5
    blur_shift: bool = True
    block_shift: bool = True
    block_unwarp: bool = True
    block_half_levels: bool = True
    robot_offset_px: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 0.0), (0.0, 0.0))
    min_blur_shift_px: float = 1.25
    streak_sigma_px: float = 1.3
    soft_probe_sigmas: float = 2.0
    shift_sigma_px: float = 0.5
    occluded_background_probes: int = 8
    occluded_hidden_probes: int = 10
    occluded_outline_share: float = 0.4
    occluded_max_move_m: float = 0.1
    ray_step_m: float = 0.05

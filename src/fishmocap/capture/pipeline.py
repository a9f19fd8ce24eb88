"""The capture pipeline: frame → pose (:class:`CaptureSession`); a whole source → motion
is :func:`fishmocap.io.videocapture.capture_video`. Paper §III "Motion Capture" and the
opening of §IV:

background subtraction (ViBe [23] or another method) → morphological opening → salient
connected components → the selected fish, tracked → Otsu [26] shadow removal → contour →
contour-based feature extraction (§IV A–D, :mod:`fishmocap.capture.features`).

Per-frame timings carry the stages of the paper's Table II: ``background`` (grey conversion,
processing-scale resize, subtraction), ``filter`` (opening, components, tracking, Otsu,
contour) and ``features``, plus ``total``, in milliseconds.

Seeding (so a fish in view from the first frame leaves no ghost): from a file, the temporal
median of ``seed_count`` frames spread through it (a video's keyframes where it has enough;
else frames decoded from its start and kept to be processed, in io/videocapture.py)
initialises the background; live, the
model starts from the first frame and is re-seeded with the running median of the frames
seen so far after 8, 16 and 32 frames (ViBe's spatial propagation also absorbs ghosts).
"""

from __future__ import annotations

import collections
import math
import time as _time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import cv2
import numpy as np

from ..errors import FeatureError, FishmocapError
from ..motion import L_NUM, U_NUM, FishPose
from .background import BACKGROUND_METHODS, DEFAULT_BACKGROUND, make_background, seed_image
from .features import extract_pose
from .segment import mask_contour, open_mask
from .track import FishTracker

__all__ = ["CaptureParams", "CaptureResult", "CaptureSession", "Prepared", "Segmented"]

#: Frames after which a live (unseeded) session re-seeds its background with the median.
LIVE_RESEED_AT: tuple[int, ...] = (8, 16, 32)


@dataclass(frozen=True)
class CaptureParams:
    """Every option of a capture (recorded in ``Motion.params``).

    Attributes
    ----------
    u_num, l_num : int
        Medial-axis samples centre→head and centre→tail (Table I; 3 and 15 in Table II).
    harmonics : int
        Elliptic Fourier harmonics S (Eqs. 2–6; 5 in Table II).
    background : str
        Background method: ``"vibe"`` (ref. [23], patented), ``"median"``, ``"mog2"``,
        ``"knn"``; see docs/capture.md for the measured choice of the default.
    background_options : mapping
        Keyword options of that method (e.g. ``{"radius": 20}`` for ViBe).
    scale : float
        Processing scale in (0, 4]: the paper processes 1920x1088 video at 960x544
        (``scale=0.5``). Poses are always given back in source pixels.
    select : (x, y) or None
        A point on the fish in frame ``start``, source pixels; None: the largest moving object.
    start : int
        First frame index processed (earlier frames are skipped).
    min_area : float
        Smallest salient component, as a fraction of the frame area (§IV "components whose
        areas are too small"); at least 4 processing pixels.
    opening : int
        Radius of the opening's structuring element at processing scale, pixels (§IV).
    polarity : {"auto", "dark", "bright"}
        The fish relative to the background (Otsu keeps this class).
    shadow : bool or "auto"
        A second Otsu split inside the fish that drops its lighter part as a shadow ([26]);
        off by default: on the synthetic videos it also drops translucent fins and costs
        more accuracy than the shadow does (docs/capture.md). The first Otsu split (object
        vs background in the blob's dilated region) always runs.
    seed_count : int
        Frames sampled through a file to seed the background (temporal median).
    colour : bool
        With colour input and a seeded background, tell the shadow (the floor, darker in
        every channel alike) from translucent fins (another colour) per pixel
        (:func:`~fishmocap.capture.segment.colour_classes`). Grey input: no effect.
    """

    u_num: int = U_NUM
    l_num: int = L_NUM
    harmonics: int = 5
    background: str = DEFAULT_BACKGROUND
    background_options: Mapping[str, Any] = field(default_factory=dict)
    scale: float = 1.0
    select: tuple[float, float] | None = None
    start: int = 0
    min_area: float = 1e-4
    opening: int = 1
    polarity: Literal["auto", "dark", "bright"] = "auto"
    shadow: bool | Literal["auto"] = False
    seed_count: int = 15
    colour: bool = True

    def __post_init__(self) -> None:
        def integer(name: str, lo: int, hi: int) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or not lo <= v <= hi:
                raise ValueError(f"{name}: expected an integer in {lo}..{hi}, got {v!r}")

        integer("u_num", 1, 1000)
        integer("l_num", 1, 1000)
        integer("harmonics", 1, 1000)
        integer("start", 0, 10**12)
        integer("opening", 0, 50)
        integer("seed_count", 1, 1000)
        if self.background not in BACKGROUND_METHODS:
            raise ValueError(
                f"background: expected one of {', '.join(BACKGROUND_METHODS)}, got {self.background!r}"
            )
        if not isinstance(self.background_options, Mapping):
            raise ValueError(
                f"background_options: expected a mapping, got {type(self.background_options).__name__}"
            )
        object.__setattr__(self, "background_options", dict(self.background_options))
        s = self.scale
        if isinstance(s, bool) or not isinstance(s, int | float) or not (0 < s <= 4) or math.isnan(s):
            raise ValueError(f"scale: expected a number in (0, 4], got {s!r}")
        object.__setattr__(self, "scale", float(s))
        a = self.min_area
        if isinstance(a, bool) or not isinstance(a, int | float) or not (0 < a < 1):
            raise ValueError(f"min_area: expected a fraction of the frame area in (0, 1), got {a!r}")
        if self.select is not None:
            try:
                x, y = (float(v) for v in self.select)
            except (TypeError, ValueError):
                raise ValueError(f"select: expected an (x, y) pair, got {self.select!r}") from None
            if not (math.isfinite(x) and math.isfinite(y) and x >= 0 and y >= 0):
                raise ValueError(f"select: expected non-negative finite (x, y), got {self.select!r}")
            object.__setattr__(self, "select", (x, y))
        if self.polarity not in ("auto", "dark", "bright"):
            raise ValueError(f"polarity: expected 'auto', 'dark' or 'bright', got {self.polarity!r}")
        if not isinstance(self.colour, bool):
            raise ValueError(f"colour: expected True or False, got {self.colour!r}")
        if not (isinstance(self.shadow, bool) or self.shadow == "auto"):
            raise ValueError(f"shadow: expected True, False or 'auto', got {self.shadow!r}")
        # Fail early on bad background options.
        make_background(self.background, **self.background_options)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict of every parameter (for ``Motion.params``)."""
        d = asdict(self)
        d["background_options"] = dict(self.background_options)
        d["select"] = list(self.select) if self.select is not None else None
        return d


@dataclass(frozen=True, eq=False)
class CaptureResult:
    """One processed frame.

    Attributes
    ----------
    pose : FishPose or None
        Source pixels; None when the fish is not tracked in this frame.
    mask : (h, w) uint8 {0, 255}
        The foreground mask at processing scale (what the background method found), opened
        where the tracker looked: the whole frame while searching, the crop around the
        fish while tracking (outside it as the background method gave it).
    contour : (K, 2) float64 or None
        The fish's closed contour, source pixels (also when feature extraction failed).
    timings : dict of str to float
        Milliseconds: ``background``, ``filter``, ``features``, ``total`` (Table II).
    fish_mask : (h, w) uint8 {0, 255} or None
        The tracked fish at processing scale.
    state : str
        The tracker's state (``acquired``, ``tracked``, ``held``, ``lost``, ``searching``).
    error : str or None
        Why features failed on a tracked contour (the frame is then untracked).
    confidence : float
        In [0, 1]: the tracker's evidence that the contour is the fish and all of it
        (docs/capture.md, "Confidence"); 0 when untracked.
    """

    pose: FishPose | None
    mask: np.ndarray
    contour: np.ndarray | None
    timings: dict[str, float]
    fish_mask: np.ndarray | None = None
    state: str = ""
    error: str | None = None
    confidence: float = 0.0


@dataclass(frozen=True, eq=False)
class Prepared:
    """:meth:`CaptureSession.prepare`'s result: the frame's grey image at processing
    scale, its colour image at processing scale (None when the session uses no colour),
    and the milliseconds that took (counted in the ``background`` stage). It depends on
    the frame alone, so :func:`capture_video`'s reader thread makes it ahead."""

    gray: np.ndarray
    rgb: np.ndarray | None
    ms: float


@dataclass(frozen=True, eq=False)
class Segmented:
    """:meth:`CaptureSession.segment`'s result, for :meth:`CaptureSession.finish`:
    ``mask``, ``fish_mask``, ``state`` as in :class:`CaptureResult`; ``contour`` at
    processing scale (or None); the stage times in ms; the session's reselect count."""

    index: int
    mask: np.ndarray
    fish_mask: np.ndarray | None
    state: str
    contour: np.ndarray | None
    background_ms: float
    filter_ms: float
    epoch: int
    gray: np.ndarray | None = None  # the grey frame at processing scale (features' image cues)
    confidence: float = 0.0
    background: np.ndarray | None = None  # the seed's background there (the faint-tail trace)
    merged: bool = False  # the tracker cut the fish back from something it touched


#: A background pixel is *unsure* where more than this fraction of the seed frames differ
#: from their median by more than :data:`UNSURE_LEVELS` grey levels (a fish resting there
#: in a third or more of them).
UNSURE_FRACTION = 0.25
UNSURE_LEVELS = 25
#: The body's travel given to the feature extraction (``travel=``, head/tail against
#: continuity): its centre's displacement over this many tracked frames.
TRAVEL_FRAMES = 5


def unsure_background(frames: list[np.ndarray], median: np.ndarray) -> np.ndarray | None:
    """Where the seed frames disagree with their median, ``(H, W) uint8`` {0, 255} (None
    for fewer than 3 frames: nothing known, see below).

    A floor, dark patches included, is the same in every seed frame; where a fish rested
    while they were taken the median may hold the fish (a ghost) and the frames disagree.
    There "differs from the background" means nothing, and the tracker lets Otsu's class
    decide alone (:func:`~fishmocap.capture.segment.segment_tracked`'s ``unsure``).
    """
    if len(frames) < 3:
        return np.full(median.shape, 255, np.uint8)
    count = np.zeros(median.shape, np.uint8)
    for f in frames:
        count += cv2.absdiff(f, median) > UNSURE_LEVELS
    out = (count > UNSURE_FRACTION * len(frames)).view(np.uint8) * np.uint8(255)
    # A little margin: the frames' disagreement ends where a ghost's penumbra fades.
    return cv2.dilate(out, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5)))


def _to_gray(image: np.ndarray, size: tuple[int, int] | None) -> np.ndarray:
    if image.ndim == 2:
        g = image
    elif image.shape[2] == 4:
        g = cv2.cvtColor(image, cv2.COLOR_RGBA2GRAY)
    else:
        g = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    if size is not None and (g.shape[1], g.shape[0]) != size:
        g = cv2.resize(g, size, interpolation=cv2.INTER_AREA)
    return g


class CaptureSession:
    """Frame-by-frame capture of one fish (one session per video; also used by ``live``).

    Parameters
    ----------
    width, height : int
        Source frame size, pixels.
    params : CaptureParams
    seed_frames : list of (H, W, 3) uint8 RGB, optional
        Frames spread through the file (``FrameSource.sample_frames``): their temporal
        median seeds the background. None for live input (see the module docstring).
    """

    def __init__(
        self,
        width: int,
        height: int,
        params: CaptureParams,
        *,
        seed_frames: list[np.ndarray] | None = None,
    ) -> None:
        if not isinstance(params, CaptureParams):
            raise TypeError(f"params: expected CaptureParams, got {type(params).__name__}")
        if int(width) < 8 or int(height) < 8:
            raise FishmocapError(f"capture: frame size must be at least 8x8, got {width}x{height}")
        self.params = params
        self.width, self.height = int(width), int(height)
        s = params.scale
        self.proc_size = (max(8, round(self.width * s)), max(8, round(self.height * s)))
        # Exact factors back to source pixels (rounding of the processing size included).
        self._back = np.array([self.width / self.proc_size[0], self.height / self.proc_size[1]])
        self._unit_scale = bool(np.allclose(self._back, 1.0))
        self._extract = extract_pose
        self._bg = make_background(params.background, **params.background_options)
        pw, ph = self.proc_size
        self.min_area_px = max(4, int(round(params.min_area * pw * ph)))
        self._live = not seed_frames
        self._buffer: list[np.ndarray] = []
        self._bg_rgb: np.ndarray | None = None  # the background's colour (colour input)
        self._unsure: np.ndarray | None = None
        self._seed_ref: np.ndarray | None = None
        if seed_frames:
            grey_seed = [self._gray(f) for f in seed_frames]
            self._bg.seed(grey_seed)
            self._unsure = unsure_background(grey_seed, self._bg.reference())
            # the seed's median, kept as it is (the model's own may learn a still fish's
            # faint tail): the scene the faint tail is traced against (features)
            self._seed_ref = self._bg.reference().copy()
            if params.colour:
                self._bg_rgb = self._colour_background(seed_frames, grey_seed)
            del grey_seed
        self._tracker = self._new_tracker(params.select)
        self._freeze: np.ndarray | None = None
        self._prev_m_dir: np.ndarray | None = None
        self._prev_head: np.ndarray | None = None  # processing pixels, as the contour
        self._centres: collections.deque[np.ndarray] = collections.deque(maxlen=TRAVEL_FRAMES + 1)
        self._epoch = 0  # reselect() count, stamped on each Segmented
        self._finished_epoch = 0
        self._n = 0
        #: Frames whose feature extraction raised something other than the expected
        #: FeatureError / ValueError / LinAlgError (a bug; the frames are untracked).
        self.unexpected_errors = 0
        self.first_unexpected: str | None = None

    # ----------------------------------------------------------------- helpers

    def _gray(self, image: np.ndarray) -> np.ndarray:
        if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim not in (2, 3):
            raise FishmocapError(
                f"capture: expected an RGB uint8 (H, W, 3) frame, got "
                f"{getattr(image, 'shape', type(image).__name__)} {getattr(image, 'dtype', '')}"
            )
        if image.shape[:2] != (self.height, self.width):
            raise FishmocapError(
                f"capture: expected {self.width}x{self.height} frames, got {image.shape[1]}x{image.shape[0]}"
            )
        return _to_gray(image, self.proc_size)

    def _rgb(self, image: np.ndarray) -> np.ndarray:
        rgb = image[..., :3]
        if (rgb.shape[1], rgb.shape[0]) != self.proc_size:
            rgb = cv2.resize(rgb, self.proc_size, interpolation=cv2.INTER_AREA)
        return rgb

    def _colour_background(self, frames: list[np.ndarray], grey: list[np.ndarray]) -> np.ndarray | None:
        """Per-pixel median colour of the seed frames (without the fish, as the grey
        background: :func:`~.background.seed_image`), or None for grey footage."""
        first = frames[0]
        if first.ndim != 3:
            return None
        sub = first[::8, ::8, :3].astype(np.int16)
        if np.abs(np.diff(sub, axis=2)).mean() < 1.0:
            return None  # grey video stored as RGB: colour cannot tell anything apart
        return seed_image(grey, colour=[self._rgb(f) for f in frames])[1]

    def _new_tracker(self, select: tuple[float, float] | None) -> FishTracker:
        sel = None
        if select is not None:
            sel = (select[0] / self._back[0], select[1] / self._back[1])
        return FishTracker(
            min_area=self.min_area_px,
            select=sel,
            polarity=self.params.polarity,
            shadow=self.params.shadow,
        )

    def reselect(self, point: tuple[float, float] | None) -> None:
        """Track the fish under ``point`` (source pixels) from the next frame on; None: the
        largest moving object."""
        self._tracker = self._new_tracker(point)
        self._freeze = None
        self._epoch += 1  # finish() forgets the orientation history at the next frame

    # --------------------------------------------------------------------- API

    def resume_from(self, pose: FishPose) -> None:
        """Take ``pose`` (source pixels; a neighbouring frame's) as the previous frame's:
        its ``m_dir`` and head decide the next frame's head (the backward pass of
        :mod:`~fishmocap.capture.backfill`)."""
        self._prev_m_dir = np.asarray(pose.m_dir, dtype=np.float64).copy()
        self._prev_head = np.asarray(pose.head, dtype=np.float64) / self._back

    def prepare(self, image: np.ndarray) -> Prepared:
        """The grey (and, with a colour background, colour) image of ``image`` at
        processing scale: the first step of :meth:`segment`, which needs nothing but the
        frame and may run in another thread (the caller then passes it to
        :meth:`segment`)."""
        t0 = _time.perf_counter()
        gray = self._gray(image)
        rgb = self._rgb(image) if self._bg_rgb is not None else None
        return Prepared(gray, rgb, (_time.perf_counter() - t0) * 1e3)

    def process(
        self, image: np.ndarray, index: int, time: float, prepared: Prepared | None = None
    ) -> CaptureResult:
        """Capture the fish in one frame: :meth:`segment` then :meth:`finish`.

        Parameters
        ----------
        image : (H, W, 3) uint8
            RGB frame of the source's size.
        index : int
            Frame index (for messages).
        time : float
            Seconds (kept for symmetry with ``Frame``; not used by the capture itself).
        prepared : Prepared, optional
            :meth:`prepare`'s result for ``image``, if another thread made it already.

        Raises
        ------
        NoFishError
            ``select`` points at empty background in the first processed frame.
        """
        return self.finish(self.segment(image, index, prepared))

    def segment(self, image: np.ndarray, index: int, prepared: Prepared | None = None) -> Segmented:
        """The first half of :meth:`process`: background subtraction and the filter stage
        (opening, components, tracking, Otsu, contour), which carry state from frame to
        frame. :meth:`finish` (feature extraction) depends only on the contour and on the
        previous frame's ``m_dir``, never the other way round, so it may run in another
        thread, one or more frames behind (:func:`capture_video` does, see
        :data:`FEATURES_THREAD`). Call :meth:`finish` on the results
        in frame order. ``prepared``: :meth:`prepare`'s result for ``image``, if made
        already."""
        t0 = _time.perf_counter()
        if prepared is None:
            prepared = self.prepare(image)
            prep_ms = 0.0  # within t0..t1
        else:
            prep_ms = prepared.ms
        gray = prepared.gray
        if self._live:
            self._live_seed(gray)
        fg = self._bg.apply(gray, freeze=self._freeze)
        t1 = _time.perf_counter()
        # §IV: opening against salt and pepper, only where the tracker looks (the crop
        # around a tracked fish; the whole frame while searching).
        roi = self._tracker.search_region(fg.shape)
        fg_fraction = None
        if roi is None:
            fg_fraction = cv2.countNonZero(fg) / fg.size  # before the opening: noise shows
            fg = open_mask(fg, radius=self.params.opening)
        else:
            x0, y0, x1, y1 = roi
            fg[y0:y1, x0:x1] = open_mask(fg[y0:y1, x0:x1], radius=self.params.opening)
        ref = self._bg.reference()
        if self._bg_rgb is not None and prepared.rgb is not None:
            tr = self._tracker.update(
                gray,
                fg,
                index,
                rgb=prepared.rgb,
                rgb_background=self._bg_rgb,
                reference=ref,
                unsure=self._unsure,
                foreground_fraction=fg_fraction,
            )
        else:
            # Grey footage: no background-difference gate. A fish part that never moves (a
            # head-restrained larva's head) or rested through the seed frames is in the
            # background model, and a grey difference cuts it off; in grey the fish is told
            # from a floor patch by Otsu's class and the tracker's gates alone.
            tr = self._tracker.update(
                gray, fg, index, reference=None, unsure=self._unsure, foreground_fraction=fg_fraction
            )
        self._freeze = tr.freeze  # do not learn the tracked fish into the background
        contour = None
        if tr.mask is not None:
            contour = self._contour(tr.mask, tr.box)
        self._n += 1
        t2 = _time.perf_counter()
        bg_ms = (t1 - t0) * 1e3 + prep_ms
        return Segmented(
            index,
            fg,
            tr.mask,
            tr.state,
            contour,
            bg_ms,
            (t2 - t1) * 1e3,
            self._epoch,
            gray,
            tr.confidence,
            background=self._seed_ref,
            merged=tr.merged,
        )

    def finish(self, seg: Segmented) -> CaptureResult:
        """The second half of :meth:`process`: feature extraction (§IV A–D) on the contour
        :meth:`segment` found, poses back in source pixels, the Table II timings."""
        t2 = _time.perf_counter()
        contour = seg.contour
        if seg.epoch != self._finished_epoch:  # the first frame after a reselect()
            self._prev_m_dir = None
            self._prev_head = None
            self._centres.clear()
            self._finished_epoch = seg.epoch
        pose: FishPose | None = None
        error: str | None = None
        ends_conf = 1.0  # the head/tail decision's share of the confidence (ends.Ends)
        if contour is not None:
            try:
                cs = self._centres
                got = self._extract(
                    contour,
                    u_num=self.params.u_num,
                    l_num=self.params.l_num,
                    harmonics=self.params.harmonics,
                    prev_m_dir=self._prev_m_dir,
                    image=seg.gray,
                    prev_head=self._prev_head,
                    background=seg.background if seg.gray is not None else None,
                    held=seg.merged,  # beyond the cut: what the fish touches (a splash)
                    travel=cs[-1] - cs[0] if len(cs) == cs.maxlen else None,
                )
                pose, ends_conf = got.pose, got.ends.confidence
            except (FeatureError, ValueError, np.linalg.LinAlgError) as exc:
                # A bad contour is an untracked frame, never a crash.
                error = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                pose = None
            except Exception as exc:  # noqa: BLE001 - one frame never aborts a long capture
                # An unexpected extractor failure (a bug): counted, named in ``error`` with
                # its type so it shows in tests and reports, and the frame is untracked.
                self.unexpected_errors += 1
                msg = str(exc).splitlines()[0] if str(exc) else ""
                error = f"unexpected {type(exc).__name__} in feature extraction" + (f": {msg}" if msg else "")
                if self.first_unexpected is None:
                    self.first_unexpected = f"frame {seg.index}: {error}"
                pose = None
        t3 = _time.perf_counter()
        if pose is not None:
            self._prev_m_dir = pose.m_dir.copy()
            self._prev_head = pose.head.copy()
            self._centres.append(pose.center.copy())
            if not self._unit_scale:
                sx, sy = self._back
                pose = pose.transformed(np.array([[sx, 0.0, 0.0], [0.0, sy, 0.0]]))
        elif seg.fish_mask is None:
            self._prev_m_dir = None
            self._prev_head = None
            self._centres.clear()
        src_contour = contour * self._back if contour is not None else None
        feat = (t3 - t2) * 1e3
        timings = {
            "background": seg.background_ms,
            "filter": seg.filter_ms,
            "features": feat,
            "total": seg.background_ms + seg.filter_ms + (_time.perf_counter() - t2) * 1e3,
        }
        return CaptureResult(
            pose=pose,
            mask=seg.mask,
            contour=src_contour,
            timings=timings,
            fish_mask=seg.fish_mask,
            state=seg.state,
            error=error,
            confidence=seg.confidence * ends_conf if pose is not None else 0.0,
        )

    @staticmethod
    def _contour(mask: np.ndarray, box: tuple[int, int, int, int] | None) -> np.ndarray | None:
        if box is None:
            return mask_contour(mask)
        # On the fish's box (1 pixel of margin), not the whole frame.
        x, y, w, h = box
        x0, y0 = max(x - 1, 0), max(y - 1, 0)
        c = mask_contour(mask[y0 : y + h + 1, x0 : x + w + 1])
        return None if c is None else c + np.array([x0, y0], np.float64)

    def _live_seed(self, gray: np.ndarray) -> None:
        n = self._n
        if n == 0:
            self._bg.seed([gray])
            self._unsure = np.full(gray.shape, 255, np.uint8)  # one frame: nothing known
        if n < LIVE_RESEED_AT[-1]:
            self._buffer.append(gray)
        if n in LIVE_RESEED_AT:
            self._bg.seed(self._buffer)
            self._unsure = unsure_background(self._buffer, self._bg.reference())
            self._seed_ref = self._bg.reference().copy()
        if n >= LIVE_RESEED_AT[-1]:
            self._buffer.clear()
            self._live = False

"""The scene matrix: kinds of floor, fish, motion, shadow and file the generator makes.

A :class:`Scene` names one choice on each axis; :data:`SCENES` is the matrix that
``benchmarks/accuracy_capture.py`` scores, one cell per name (each varies one axis from
the default, plus the combinations that failed on real tanks). The default
``Scene()`` is the generator's original video, frame for frame.

>>> from fishmocap.synth import SCENES, generate_fish_video
>>> SCENES["orange-mottled"].fish, SCENES["orange-mottled"].floor
('orange', 'mottled')
>>> video = generate_fish_video("fish.mp4", seconds=4, scene="c-bend")    # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from .raster import FISH_KINDS, FLOOR_KINDS, SHADOW_KINDS

__all__ = ["MOTION_KINDS", "SCENES", "Scene", "get_scene"]

#: Motion kinds (see :class:`Scene`).
MOTION_KINDS = ("swim", "straight", "turning", "c-bend", "wall", "crossing")


@dataclass(frozen=True)
class Scene:
    """One cell of the scene matrix.

    Attributes
    ----------
    floor : str
        ``"gravel"`` (default), ``"plain"``, ``"fine-gravel"``, ``"mottled"`` (coarse
        blotches as dark as the fish), ``"dark"`` (a dark dish, for the larva).
    vignette : float
        Corner darkening (0.07 by default; 0.35 is a strong vignette).
    flicker : float
        Relative amplitude of the global illumination's slow sinusoid (0.01 by default).
    flicker_hz : float or None
        Its frequency (None: random in 0.2–0.6 Hz, the default).
    fish : str
        ``"dark"`` (default), ``"orange"`` (a goldfish), ``"pale"``, ``"larva"`` (a
        thin bright larva on a dark floor whose last third of the tail is 20–40 grey
        levels above the background; use it with ``floor="dark"`` and ~56 px BL).
    motion : str
        ``"swim"`` (default wandering), ``"straight"``, ``"turning"`` (fast turns),
        ``"c-bend"`` (C-starts down to head-to-tail 0.4 BL), ``"wall"`` (along the top
        edge of the frame, touching it), ``"crossing"`` (a second fish crosses the first
        mid-clip; the truth is the first fish).
    shadow : str
        ``"soft"`` (default: a proportional darkening, never below 0.68), ``"none"``,
        ``"dark"`` (darker than the fish), ``"coloured"``, ``"hard"`` (sharp-edged).
    keyframes : int or None
        Keyframe interval in frames (None: one a second; 250 is what ffmpeg writes).
    size : (width, height) or None
        Frame size this scene is meant for (None: the caller's).
    body_length : float or None
        ``BL`` this scene is meant for, pixels (None: the caller's).
    """

    floor: str = "gravel"
    vignette: float = 0.07
    flicker: float = 0.01
    flicker_hz: float | None = None
    fish: str = "dark"
    motion: str = "swim"
    shadow: str = "soft"
    keyframes: int | None = None
    size: tuple[int, int] | None = None
    body_length: float | None = None

    def __post_init__(self) -> None:
        for name, kinds in (
            ("floor", FLOOR_KINDS),
            ("fish", FISH_KINDS),
            ("motion", MOTION_KINDS),
            ("shadow", SHADOW_KINDS),
        ):
            if getattr(self, name) not in kinds:
                raise ValueError(f"{name}: expected one of {kinds}, got {getattr(self, name)!r}")
        if not 0.0 <= self.vignette < 1.0:
            raise ValueError(f"vignette: expected 0 <= v < 1, got {self.vignette!r}")
        if not 0.0 <= self.flicker < 0.5:
            raise ValueError(f"flicker: expected 0 <= f < 0.5, got {self.flicker!r}")
        if self.keyframes is not None and not (isinstance(self.keyframes, int) and self.keyframes >= 1):
            raise ValueError(f"keyframes: expected an integer >= 1, got {self.keyframes!r}")


_BASE = Scene()
_LARVA = Scene(fish="larva", floor="dark", shadow="none", size=(320, 320), body_length=56.0)

#: The matrix: each cell varies one axis from the default (dark fish, gravel, soft
#: shadow, wandering swim), plus the combinations that broke the capture on real tanks.
SCENES: dict[str, Scene] = {
    "default": _BASE,
    # floors
    "plain": replace(_BASE, floor="plain"),
    "fine-gravel": replace(_BASE, floor="fine-gravel"),
    "mottled": replace(_BASE, floor="mottled"),
    "vignette": replace(_BASE, vignette=0.35),
    "flicker": replace(_BASE, flicker=0.03, flicker_hz=0.7),
    # fish
    "orange": replace(_BASE, fish="orange"),
    "orange-mottled": replace(
        _BASE, fish="orange", floor="mottled", vignette=0.2, flicker=0.03, flicker_hz=0.7
    ),
    "orange-mottled-turning": replace(_BASE, fish="orange", floor="mottled", motion="turning"),
    "pale": replace(_BASE, fish="pale"),
    "larva": _LARVA,
    "larva-c-bend": replace(_LARVA, motion="c-bend"),
    # motions
    "straight": replace(_BASE, motion="straight"),
    "turning": replace(_BASE, motion="turning"),
    "c-bend": replace(_BASE, motion="c-bend"),
    "wall": replace(_BASE, motion="wall"),
    "crossing": replace(_BASE, motion="crossing"),
    # shadows
    "shadow-dark": replace(_BASE, shadow="dark"),
    "shadow-coloured": replace(_BASE, shadow="coloured"),
    "shadow-hard": replace(_BASE, shadow="hard"),
    # files
    "keyframes-250": replace(_BASE, keyframes=250),
}


def get_scene(scene: Scene | str | None) -> Scene:
    """A :class:`Scene` from a name of :data:`SCENES`, a Scene, or None (the default)."""
    if scene is None:
        return _BASE
    if isinstance(scene, Scene):
        return scene
    try:
        return SCENES[scene]
    except KeyError:
        raise ValueError(f"scene: expected one of {sorted(SCENES)}, got {scene!r}") from None

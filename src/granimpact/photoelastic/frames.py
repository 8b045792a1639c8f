"""Experimental frames: a folder of images, a TIFF stack or a video; and their calibration.

Frames are returned as float64 grey images in [0, 1] (integer images are divided by the largest
value of their type; colour images are averaged over their channels), cropped to the region of
interest of the :class:`Calibration` when it has one.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..fileio import atomic_path

IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv")


@dataclass
class Calibration:
    """How frames map to the world.

    pixel_size : metres per pixel, > 0.
    frame_rate : frames per second (Hz), > 0.
    t0 : time of frame 0 in s (e.g. relative to the impact).
    surface_row : image row (px, continuous) of the bed surface: the depth z of the intruder's
        lowest point is measured from it, positive down. None: z from the first frame's position.
    roi : (row0, row1, col0, col1) crop in px, or None for the whole frame.
    background : path of a background frame (e.g. before the impact), or None.
    """

    pixel_size: float
    frame_rate: float
    t0: float = 0.0
    surface_row: float | None = None
    roi: tuple | None = None
    background: str | None = None

    def __post_init__(self):
        if not (self.pixel_size > 0):
            raise InputError(f"pixel_size: must be > 0 (m per pixel), got {self.pixel_size}")
        if not (self.frame_rate > 0):
            raise InputError(f"frame_rate: must be > 0 (Hz), got {self.frame_rate}")
        if self.roi is not None:
            roi = tuple(int(v) for v in self.roi)
            if len(roi) != 4 or roi[1] <= roi[0] or roi[3] <= roi[2] or min(roi) < 0:
                raise InputError(f"roi: must be (row0, row1, col0, col1) with row0 < row1, "
                                 f"col0 < col1, all >= 0; got {self.roi}")
            self.roi = roi

    def times(self, n: int) -> np.ndarray:
        """Times (s) of frames 0..n-1."""
        return self.t0 + np.arange(n) / self.frame_rate

    def crop(self, image: np.ndarray) -> np.ndarray:
        if self.roi is None:
            return image
        r0, r1, c0, c1 = self.roi
        if r1 > image.shape[0] or c1 > image.shape[1]:
            raise InputError(f"roi: {self.roi} exceeds the frame size {image.shape[:2]}")
        return image[r0:r1, c0:c1]

    def background_image(self) -> np.ndarray | None:
        if self.background is None:
            return None
        return self.crop(read_image(self.background))

    def save(self, path) -> Path:
        path = Path(path)
        with atomic_path(path) as tmp:
            Path(tmp).write_text(json.dumps(asdict(self), indent=1))
        return path

    @classmethod
    def load(cls, path) -> "Calibration":
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"calibration: cannot read {path}: {exc}") from None
        known = {k: data[k] for k in cls.__dataclass_fields__ if k in data}
        return cls(**known)


def to_grey(image) -> np.ndarray:
    """A float64 grey image in [0, 1] from any image array."""
    a = np.asarray(image)
    scale = float(np.iinfo(a.dtype).max) if np.issubdtype(a.dtype, np.integer) else 1.0
    a = a.astype(np.float64) / scale
    if a.ndim == 3:
        a = a[..., :3].mean(axis=2)
    if a.ndim != 2:
        raise InputError(f"image: expected a 2-D grey or colour image, got shape {a.shape}")
    return a


def read_image(path) -> np.ndarray:
    import imageio.v3 as iio

    try:
        return to_grey(iio.imread(path))
    except Exception as exc:  # imageio raises many types
        raise InputError(f"frames: cannot read image {path}: {exc}") from None


class FrameStack:
    """A sequence of frames from a folder, a TIFF stack or a video (random access by index)."""

    def __init__(self, path, calibration: Calibration | None = None):
        self.path = Path(path)
        self.calibration = calibration
        self._files: list[Path] | None = None
        self._stack: np.ndarray | None = None
        if not self.path.exists():
            raise InputError(f"frames: no such file or folder: {self.path}")
        if self.path.is_dir():
            files = sorted(p for p in self.path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
            if not files:
                raise InputError(f"frames: no images ({', '.join(IMAGE_SUFFIXES)}) in {self.path}")
            self._files = files
        elif self.path.suffix.lower() in (".tif", ".tiff"):
            import tifffile

            self._stack = np.asarray(tifffile.imread(self.path))
            if self._stack.ndim == 2:
                self._stack = self._stack[None]
        elif self.path.suffix.lower() in VIDEO_SUFFIXES:
            import imageio.v2 as iio2

            try:
                with iio2.get_reader(self.path, "ffmpeg") as reader:
                    self._stack = np.stack([to_grey(f) for f in reader])
            except Exception as exc:
                raise InputError(f"frames: cannot read video {self.path}: {exc}") from None
        else:
            raise InputError(f"frames: {self.path} is not a folder, TIFF stack or video "
                             f"({', '.join(VIDEO_SUFFIXES)})")

    def __len__(self) -> int:
        return len(self._files) if self._files is not None else len(self._stack)

    def __getitem__(self, k: int) -> np.ndarray:
        if not -len(self) <= k < len(self):
            raise IndexError(k)
        img = read_image(self._files[k]) if self._files is not None else to_grey(self._stack[k])
        return self.calibration.crop(img) if self.calibration else img

    def __iter__(self):
        for k in range(len(self)):
            yield self[k]


def open_frames(path, calibration: Calibration | None = None) -> FrameStack:
    """Frames from a folder of images (sorted by name), a multi-page TIFF or a video file."""
    return FrameStack(path, calibration)


def write_frame(path, image: np.ndarray) -> Path:
    """Write a [0, 1] image as a 16-bit PNG or TIFF (by suffix), atomically."""
    import imageio.v3 as iio

    path = Path(path)
    data = np.round(np.clip(image, 0.0, 1.0) * 65535).astype(np.uint16)
    with atomic_path(path) as tmp:
        iio.imwrite(tmp, data, extension=path.suffix)
    return path

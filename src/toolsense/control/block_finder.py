"""Where the blocks lie in the pot, from the head camera: what a cook sees before sliding under one.

The camera is fixed on the robot's chest, so a pixel is a ray in the kitchen. A frame of the pot
is compared with a frame of the empty pot taken from the same place with the arm where it is now
(`empty_pot_view`: the robot's own view of its pot before the ingredient goes in); the pixels
inside the pot's rim that changed are the ingredient. Each connected patch of them is one block:
its pixels, cast onto the plane half a block above the pot's bottom, give its centre, the
direction of its long side and its extents. A patch covering most of the pot is a bed (grains, a
liquid), not a block.

Nothing here reads the simulator's ingredient poses: only two rendered frames and the camera's
fixed geometry, as a calibrated camera on a real robot gives them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..world.kitchen import Kitchen
from ..world.layout import KitchenLayout
from .demonstrator import slide_under
from .scripted import SlideSettings

CAMERA = "head_camera"


@dataclass(frozen=True)
class FinderSettings:
    """How a changed pixel and a block are told apart from the rest."""

    threshold: float = 40.0  # summed absolute RGB difference from the empty pot that counts as changed
    min_pixels: int = 3  # smaller patches are noise (a block 2 cm across covers about 4 pixels at 128 x 96)
    bed_share: float = 0.45  # changed pixels over this share of the pot's floor in view: a bed, no blocks
    plane_above_bottom: float = 0.01  # m: the plane the pixels are cast onto (a block's middle height)
    rim_margin: float = 0.004  # m: pixels this close inside the rim are left out (its shading changes)


@dataclass(frozen=True)
class SeenBlock:
    """One block as the camera sees it."""

    position: np.ndarray  # (3,) world, on the cast plane
    yaw: float  # rad: its long side's direction about the vertical
    size: tuple[float, float]  # m: its extents along its long and short sides
    pixels: int


@dataclass(frozen=True)
class CameraGeometry:
    """A fixed pinhole camera: where it is, how it is turned, its vertical field of view and size."""

    position: np.ndarray  # (3,)
    rotation: np.ndarray  # (3, 3) camera to world; the camera looks along its -z, x right, y up
    fovy_deg: float
    height: int
    width: int

    @classmethod
    def of(cls, kitchen: Kitchen) -> "CameraGeometry":
        camera = kitchen.model.camera(CAMERA).id
        return cls(kitchen.data.cam_xpos[camera].copy(), kitchen.data.cam_xmat[camera].reshape(3, 3).copy(),
                   float(kitchen.model.cam_fovy[camera]), kitchen.config.image_height, kitchen.config.image_width)

    def on_plane(self, rows: np.ndarray, cols: np.ndarray, z: float) -> np.ndarray:
        """(N, 3) where the rays through the pixel centres ``rows``, ``cols`` meet the plane at height ``z``."""
        focal = 0.5 * self.height / math.tan(math.radians(self.fovy_deg) / 2)
        local = np.stack([(np.asarray(cols) + 0.5 - self.width / 2) / focal,
                          -(np.asarray(rows) + 0.5 - self.height / 2) / focal,
                          -np.ones(len(rows))], axis=1)
        directions = local @ self.rotation.T
        distance = (z - self.position[2]) / directions[:, 2]
        return self.position + distance[:, None] * directions


def empty_pot_view(kitchen: Kitchen) -> np.ndarray:
    """The camera's frame with the ingredient taken out of view, the kitchen then exactly as it was."""
    state, command = kitchen.full_state(), kitchen.command
    far = np.zeros((kitchen.count, 3))
    far[:, 0] = -5.0 - np.arange(kitchen.count)  # behind the robot, out of the camera's view
    kitchen.set_ingredient_positions(far)
    image = kitchen.render()
    kitchen.restore(state, command)
    return image


def find_blocks(image: np.ndarray, empty: np.ndarray, camera: CameraGeometry, layout: KitchenLayout,
                settings: FinderSettings = FinderSettings()) -> list[SeenBlock]:
    """The blocks in ``image`` (H, W, 3) against the empty pot's ``empty``; none when the changed
    pixels are a bed filling the pot."""
    rows, cols = np.mgrid[0:camera.height, 0:camera.width]
    z = layout.pot_bottom_z + settings.plane_above_bottom
    floor = camera.on_plane(rows.ravel(), cols.ravel(), z)
    inside = (np.linalg.norm(floor[:, :2] - np.asarray(layout.pot_center), axis=1)
              < layout.pot_radius - settings.rim_margin).reshape(rows.shape)
    changed = (np.abs(image.astype(np.int32) - empty.astype(np.int32)).sum(axis=2) > settings.threshold) & inside
    if not inside.any() or changed.sum() > settings.bed_share * inside.sum():
        return []
    labels, count = ndimage.label(changed)
    floor_grid = floor.reshape(*rows.shape, 3)
    blocks = []
    for label in range(1, count + 1):
        patch = labels == label
        if patch.sum() < settings.min_pixels:
            continue
        points = floor_grid[patch][:, :2]
        centre = points.mean(axis=0)
        spread = np.cov((points - centre).T) if len(points) > 2 else np.eye(2) * 1e-6
        values, vectors = np.linalg.eigh(spread)  # ascending
        long_axis = vectors[:, 1]
        # a uniform rectangle of side a has variance a^2 / 12 along it
        extents = tuple(float(math.sqrt(12.0 * max(v, 0.0))) for v in values[::-1])
        blocks.append(SeenBlock(np.array([centre[0], centre[1], z]), float(math.atan2(long_axis[1], long_axis[0])),
                                (extents[0], extents[1]), int(patch.sum())))
    return blocks


def slide_for_seen(layout: KitchenLayout, seen: list[SeenBlock], rng: np.random.Generator,
                   slide: SlideSettings = SlideSettings()) -> tuple[int, np.ndarray, np.ndarray, float]:
    """The demonstrator's slide (`slide_under`: block index, start, end, yaw, chosen as ``slide``
    says) under the blocks ``seen``, all taken to be the size of their median."""
    size = np.median(np.array([block.size for block in seen]), axis=0)
    return slide_under(layout, np.array([block.position for block in seen]), np.array([block.yaw for block in seen]),
                       (float(size[0]), float(size[1])), rng, slide=slide)

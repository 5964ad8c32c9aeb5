"""Camera geometry shared by every source: back-projection, pose and intrinsics checks, and the
conversions that bring a reader's pose convention to the one in `base.py` (camera-to-world,
OpenCV camera axes, world z up, metres)."""
from __future__ import annotations

import numpy as np

from herodb.errors import InvalidArgument

ROTATION_TOLERANCE = 1e-2   # max |R^T R - I| entry accepted as a rigid rotation

# Camera axes: OpenGL (x right, y up, looking down -z) -> OpenCV (x right, y down, looking down +z).
OPENGL_TO_OPENCV = np.diag([1.0, -1.0, -1.0, 1.0])

# World axes: the y-up world (x, y, z) becomes the z-up world (x, -z, y): +90 deg about x.
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0, 0.0],
                         [0.0, 0.0, -1.0, 0.0],
                         [0.0, 1.0, 0.0, 0.0],
                         [0.0, 0.0, 0.0, 1.0]])

AXES = {"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1)}


def backproject(depth: np.ndarray, intrinsics: np.ndarray, pose: np.ndarray, *, stride: int = 1,
                max_depth: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """World points (N x 3 float64) of the valid depth pixels (depth > 0 and finite, and at most
    `max_depth`), and their pixel indices (N x 2 int, rows then columns) so that
    `color[ij[:, 0], ij[:, 1]]` gives their colours. Every `stride`-th row and column is used."""
    d = depth[::stride, ::stride].astype(np.float64)
    rows, cols = np.mgrid[0:depth.shape[0]:stride, 0:depth.shape[1]:stride]
    valid = np.isfinite(d) & (d > 0)
    if max_depth is not None:
        valid &= d <= max_depth
    z, v, u = d[valid], rows[valid], cols[valid]
    fx, fy, cx, cy = intrinsics[0, 0], intrinsics[1, 1], intrinsics[0, 2], intrinsics[1, 2]
    cam = np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], axis=1)
    points = cam @ pose[:3, :3].T + pose[:3, 3]
    return points, np.stack([v, u], axis=1)


def check_pose(pose, where: str, *, field: str = "pose") -> np.ndarray:
    """The 4 x 4 rigid transform `pose` as float64 with its rotation re-orthonormalised (SVD), or
    InvalidArgument naming `where` (a file) and `field` if it is not finite, not 4 x 4, has a
    last row other than 0 0 0 1, or a rotation that is not orthonormal with determinant +1."""
    try:
        p = np.asarray(pose, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InvalidArgument(f"pose is not numeric: {e}", path=where, field=field) from None
    if p.shape != (4, 4):
        raise InvalidArgument(f"pose must be 4 x 4, got shape {p.shape}", path=where, field=field)
    if not np.isfinite(p).all():
        raise InvalidArgument("pose has NaN or infinite entries", path=where, field=field)
    if not np.allclose(p[3], [0, 0, 0, 1], atol=1e-6):
        raise InvalidArgument(f"pose last row must be 0 0 0 1, got {p[3].tolist()}",
                              path=where, field=field)
    r = p[:3, :3]
    err = np.abs(r.T @ r - np.eye(3)).max()
    if err > ROTATION_TOLERANCE or np.linalg.det(r) < 0:
        raise InvalidArgument(f"pose rotation is not rigid (|R^T R - I| = {err:.3g}, "
                              f"det = {np.linalg.det(r):.3g})", path=where, field=field)
    u, _, vt = np.linalg.svd(r)
    p[:3, :3] = u @ vt
    return p


def check_intrinsics(K, width: int, height: int, where: str, *,
                     field: str = "intrinsics") -> np.ndarray:
    """The 3 x 3 pinhole matrix `K` as float64, or InvalidArgument naming `where` and `field` if it
    cannot describe a `width` x `height` camera: non-finite, wrong shape or last row, focal
    lengths not positive or outside 5..170 degrees of field of view, aspect fx/fy outside
    [0.5, 2], or the principal point outside the image."""
    try:
        k = np.asarray(K, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InvalidArgument(f"intrinsics are not numeric: {e}", path=where, field=field) from None
    if k.shape != (3, 3):
        raise InvalidArgument(f"intrinsics must be 3 x 3, got shape {k.shape}", path=where,
                              field=field)
    if not np.isfinite(k).all():
        raise InvalidArgument("intrinsics have NaN or infinite entries", path=where, field=field)
    if not np.allclose(k[2], [0, 0, 1]) or k[1, 0] != 0:
        raise InvalidArgument(f"intrinsics rows must be [fx s cx; 0 fy cy; 0 0 1], got "
                              f"{k.tolist()}", path=where, field=field)
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    if fx <= 0 or fy <= 0:
        raise InvalidArgument(f"focal lengths must be positive, got fx={fx}, fy={fy}", path=where,
                              field=field)
    fov = np.degrees(2 * np.arctan(width / (2 * fx)))
    if not 5 <= fov <= 170 or not 0.5 <= fx / fy <= 2:
        raise InvalidArgument(f"fx={fx:g}, fy={fy:g} give a {fov:.1f} deg horizontal field of "
                              f"view on a {width} px wide image: not a real camera",
                              path=where, field=field)
    if not (0 < cx < width and 0 < cy < height):
        raise InvalidArgument(f"principal point ({cx:g}, {cy:g}) lies outside the {width} x "
                              f"{height} image", path=where, field=field)
    return k


def w2c_to_c2w(pose: np.ndarray) -> np.ndarray:
    """Invert a rigid world-to-camera transform (works both ways)."""
    inv = np.eye(4)
    inv[:3, :3] = pose[:3, :3].T
    inv[:3, 3] = -pose[:3, :3].T @ pose[:3, 3]
    return inv


def opengl_to_opencv(pose: np.ndarray) -> np.ndarray:
    """Camera-to-world pose of an OpenGL camera -> the same camera with OpenCV axes."""
    return pose @ OPENGL_TO_OPENCV


def y_up_to_z_up(pose: np.ndarray) -> np.ndarray:
    """Camera-to-world pose in a y-up world -> the same pose in the z-up world."""
    return Y_UP_TO_Z_UP @ pose


def up_to_z(up) -> np.ndarray:
    """The 4 x 4 world rotation taking the direction `up` (a 3-vector or an axis name such as
    "y", "-y", "z") to +z with the smallest rotation (so headings change as little as possible)."""
    if isinstance(up, str):
        sign = -1.0 if up.startswith("-") else 1.0
        if up.lstrip("+-") not in AXES:
            raise InvalidArgument(f"up axis must be one of x, y, z, -x, -y, -z, got {up!r}",
                                  field="up")
        up = sign * np.array(AXES[up.lstrip("+-")], dtype=np.float64)
    a = np.asarray(up, dtype=np.float64)
    a = a / np.linalg.norm(a)
    z = np.array([0.0, 0.0, 1.0])
    v, c = np.cross(a, z), float(a @ z)
    out = np.eye(4)
    if c < -1 + 1e-12:                       # up is -z: half a turn about x
        out[:3, :3] = np.diag([1.0, -1.0, -1.0])
        return out
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    out[:3, :3] = np.eye(3) + vx + vx @ vx / (1 + c)     # Rodrigues, rotating a onto z
    return out


def normalise_pose(pose: np.ndarray, *, direction: str = "c2w", axes: str = "opencv",
                   world: np.ndarray | None = None) -> np.ndarray:
    """Bring a pose given as `direction` ("c2w" or "w2c") with camera `axes` ("opencv" or
    "opengl") to camera-to-world OpenCV, then apply the 4 x 4 world transform `world` (for
    instance `up_to_z("y")`) so the world is z up."""
    if direction not in ("c2w", "w2c"):
        raise InvalidArgument(f"pose direction must be c2w or w2c, got {direction!r}",
                              field="direction")
    if axes not in ("opencv", "opengl"):
        raise InvalidArgument(f"camera axes must be opencv or opengl, got {axes!r}", field="axes")
    p = w2c_to_c2w(pose) if direction == "w2c" else pose
    if axes == "opengl":
        p = opengl_to_opencv(p)
    return p if world is None else world @ p

"""Stage 7, the camera: ``Camera`` (look-at + ``gluPerspective``) and auto-framing.

Conventions (SPEC section 9): world space is right-handed; the camera looks from
``eye`` to ``target``; the projection is OpenGL's ``gluPerspective`` with aspect
W / H; NDC x points right and y up; pixel (row i, column j) samples NDC
``x = 2 (j + 0.5) / W - 1``, ``y = 1 - 2 (i + 0.5) / H``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import TexfuseError
from .geometry import MAX_COORDINATE, check_vector
from .params import show


def _vec3(value, name) -> np.ndarray:
    return check_vector(value, f"camera `{name}`")


def _number(value, name) -> float:
    """``float(value)``, or a TexfuseError naming the camera parameter."""
    try:
        return float(value)
    except (TypeError, ValueError):
        raise TexfuseError(f"camera `{name}` must be a number, got {show(value)}") from None


def check_extent(vertices, what: str = "the mesh", limit: float = MAX_COORDINATE, to: str = "render") -> None:
    """Refuse a mesh whose finite coordinates are too large ``to`` render (more than ``limit``, 1e150, in size).

    ``run`` and ``map`` check against ``MAX_MODEL_COORDINATE`` (float32's
    largest, ``to="export"``): they write a glTF file, and their chart stage
    overflows well before 1e150.
    """
    v = np.asarray(vertices)
    if v.size == 0:
        return
    lo, hi = float(v.min()), float(v.max())  # two passes, no temporaries
    if not (np.isfinite(lo) and np.isfinite(hi)):  # NaN or infinities: the largest finite coordinate
        with np.errstate(invalid="ignore"):
            lo = hi = float(np.max(np.abs(np.where(np.isfinite(v), v, 0.0))))
    largest = max(abs(lo), abs(hi))
    if largest > limit:
        raise TexfuseError(f"{what}'s coordinates are too large to {to}: the largest is {largest:.3g} "
                           f"(at most {limit:.2g}; scale the mesh down)")


def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


@dataclass(eq=False)  # arrays inside: compare fields yourself
class Camera:
    """A perspective camera looking from ``eye`` to ``target``.

    Parameters
    ----------
    eye : (3,) float
        Camera position in world space.
    target : (3,) float
        The point looked at; must differ from ``eye``.
    up : (3,) float, default (0, 1, 0)
        Up direction; must not be parallel to ``target - eye``.
    fov_y_deg : float, default 45
        Vertical field of view in degrees, in (0, 180).
    near, far : float, default 0.1, 100
        Clip distances along the view axis, ``0 < near < far``. Geometry closer
        than ``near`` is clipped away, geometry beyond ``far`` is not drawn.

    Examples
    --------
    >>> cam = Camera(eye=(0, 0, 3), target=(0, 0, 0))
    >>> cam.view_matrix() @ [0, 0, 0, 1]
    array([ 0.,  0., -3.,  1.])
    """

    eye: np.ndarray
    target: np.ndarray
    up: np.ndarray = (0.0, 1.0, 0.0)
    fov_y_deg: float = 45.0
    near: float = 0.1
    far: float = 100.0

    def __post_init__(self):
        self.eye = _vec3(self.eye, "eye")
        self.target = _vec3(self.target, "target")
        self.up = _vec3(self.up, "up")
        for name in ("eye", "target"):
            if np.abs(getattr(self, name)).max() > MAX_COORDINATE:
                raise TexfuseError(f"camera `{name}` {show(getattr(self, name))} is too far out to render "
                                   f"(coordinates at most {MAX_COORDINATE:.0e})")
        forward = self.target - self.eye
        # relative to where they are: a camera 1e-10 from a target at 1e-9 is fine
        if np.linalg.norm(forward) <= 1e-14 * max(np.abs(self.eye).max(), np.abs(self.target).max()):
            raise TexfuseError(f"camera `eye` {show(self.eye)} equals `target`: no view direction")
        if np.linalg.norm(self.up) == 0:
            raise TexfuseError("camera `up` must not be the zero vector")
        if np.linalg.norm(np.cross(_normalize(forward), _normalize(self.up))) < 1e-9:
            raise TexfuseError(f"camera `up` {show(self.up)} is parallel to the view direction")
        self.fov_y_deg = _number(self.fov_y_deg, "fov_y_deg")
        if not (0.0 < self.fov_y_deg < 180.0):
            raise TexfuseError(f"camera `fov_y_deg` must be in (0, 180), got {show(self.fov_y_deg)}")
        self.near, self.far = _number(self.near, "near"), _number(self.far, "far")
        if not (np.isfinite(self.near) and np.isfinite(self.far) and 0.0 < self.near < self.far):
            raise TexfuseError(f"camera needs 0 < near < far, got near={show(self.near)}, far={show(self.far)}")

    @property
    def forward(self) -> np.ndarray:
        """(3,) float64: the unit view direction, from eye toward target."""
        return _normalize(self.target - self.eye)

    def view_matrix(self) -> np.ndarray:
        """World -> view (eye at the origin, looking down -z), as ``gluLookAt``.

        Returns
        -------
        (4, 4) float64
        """
        f = self.forward
        s = _normalize(np.cross(f, self.up))  # camera right
        u = np.cross(s, f)  # camera up
        m = np.eye(4)
        m[0, :3], m[1, :3], m[2, :3] = s, u, -f
        m[:3, 3] = -m[:3, :3] @ self.eye
        return m

    def projection_matrix(self, aspect: float) -> np.ndarray:
        """View -> clip, as ``gluPerspective(fov_y_deg, aspect, near, far)``.

        Parameters
        ----------
        aspect : float
            Image width / height.

        Returns
        -------
        (4, 4) float64
            Clip ``w`` is the view-space distance along the camera axis.
        """
        f = 1.0 / np.tan(np.radians(self.fov_y_deg) / 2.0)
        n, fa = self.near, self.far
        p = np.zeros((4, 4))
        p[0, 0] = f / aspect
        p[1, 1] = f
        p[2, 2] = (fa + n) / (n - fa)
        p[2, 3] = 2.0 * fa * n / (n - fa)
        p[3, 2] = -1.0
        return p

    @classmethod
    def frame(cls, mesh, *, direction=(1.0, 0.8, 2.0), up=(0.0, 1.0, 0.0), fov_y_deg=45.0,
              aspect=1.0, margin=1.05) -> "Camera":
        """Place a camera so that the whole mesh is in view.

        The camera looks at the centre of the mesh's bounding box from
        ``direction`` (a vector from the centre toward the eye), far enough that
        the bounding sphere (radius x ``margin``) fits both fields of view.
        ``near`` and ``far`` bracket that sphere. Everything is relative to the
        mesh's own size, so a mesh 1e-10 across or one 1e8 away from the
        origin is framed as well as a unit one (a mesh smaller than about
        1e-13 of its distance from the origin cannot be told apart in float64
        and is framed at that size).

        Parameters
        ----------
        mesh : Mesh, TexturedMesh or (V, 3) array
            Only its finite vertices are used.
        direction : (3,) float
            From the target toward the eye; not the zero vector.
        up : (3,) float
            Replaced by another axis when parallel to ``direction``.
        fov_y_deg : float
        aspect : float
            Image width / height the camera will be used with.
        margin : float, >= 1
            Extra room around the bounding sphere.

        Returns
        -------
        Camera
        """
        vertices = np.asarray(getattr(mesh, "vertices", mesh), dtype=np.float64).reshape(-1, 3)
        vertices = vertices[np.all(np.isfinite(vertices), axis=1)]
        if len(vertices) == 0:
            raise TexfuseError("cannot frame the camera: the mesh has no finite vertices")
        check_extent(vertices)
        direction = _vec3(direction, "direction")
        if np.linalg.norm(direction) == 0:
            raise TexfuseError("camera `direction` must not be the zero vector")
        fov_y_deg, aspect, margin = (_number(fov_y_deg, "fov_y_deg"), _number(aspect, "aspect"),
                                     _number(margin, "margin"))
        if not 0.0 < fov_y_deg < 180.0:
            raise TexfuseError(f"camera `fov_y_deg` must be in (0, 180), got {fov_y_deg}")
        if not (np.isfinite(aspect) and aspect > 0):
            raise TexfuseError(f"`aspect` must be > 0, got {aspect}")
        if not (np.isfinite(margin) and margin >= 1):
            raise TexfuseError(f"`margin` must be >= 1, got {margin}")
        up = _vec3(up, "up")
        d = _normalize(direction)
        if np.linalg.norm(np.cross(d, _normalize(up))) < 1e-6:
            up = np.array([0.0, 0.0, -1.0]) if abs(d[1]) > 0.5 else np.array([0.0, 1.0, 0.0])
        center = (vertices.min(axis=0) + vertices.max(axis=0)) / 2.0
        radius = float(np.sqrt(((vertices - center) ** 2).sum(axis=1).max()))
        # a size float64 can resolve at this distance from the origin (a point: a unit ball around it)
        offset = float(np.abs(center).max())
        radius = max(radius, 1e-13 * offset) if radius > 0 else max(1e-6 * offset, 1.0)
        half_y = np.radians(fov_y_deg) / 2.0
        half_x = np.arctan(aspect * np.tan(half_y))
        dist = radius * margin / np.sin(min(half_y, half_x))
        return cls(eye=center + dist * d, target=center, up=up, fov_y_deg=fov_y_deg,
                   near=max(0.5 * (dist - radius), 1e-4 * dist), far=2.0 * (dist + radius))


def frame_camera(mesh, **kwargs) -> Camera:
    """Same as :meth:`Camera.frame`: a camera with the whole mesh in view."""
    return Camera.frame(mesh, **kwargs)

"""PyBullet rendering of the unlit scene: albedo, metric depth and segmentation.

Renderer policy
---------------
* ``"tiny"``: PyBullet's CPU TinyRenderer. Rendered with ambient coefficient 1,
  diffuse 0, specular 0 and no shadow, its RGB output is exactly ``rgbaColor x
  texel`` (measured: colour 0.2 renders as 51 = round(0.2 * 255)), i.e. the albedo,
  textures included. It samples pixels half a pixel off their centres; the
  projection compensates (:data:`TINY_SAMPLE_OFFSET_PX`).
* ``"egl"``: the EGL plugin (hardware OpenGL, Mesa llvmpipe here). It must be
  loaded with :func:`load_egl` *before* any body is created (bodies created earlier
  are invisible to it), and once loaded it serves every ``getCameraImage`` request
  of that client, whatever renderer is asked for. Its shader ignores the ambient /
  diffuse / specular coefficients, so albedo is recovered by dividing out its
  (measured) shading ``cf = 0.5 + 0.5 * (0.5 + 0.5 * n.l)`` for surfaces facing the
  light and ``0.5 + 0.35 * (0.5 + 0.5 * n.l)`` otherwise, with the light direction
  ``l`` set towards the camera and ``n`` the depth-derived normal (see
  :func:`egl_shading`). It is never asked for more than 1024x768 (it upscales beyond).
* ``"gl"``: OpenGL through moderngl over headless EGL (:mod:`sim.glrender`): the
  scene is rasterised from PyBullet's state in one G-buffer pass (albedo, exact
  normals, depth, body id), on llvmpipe or a GPU. Needs only an EGL context, any size.
* ``"auto"``: ``"gl"`` when an EGL context can be made in this process; otherwise
  the EGL plugin when it is loaded in the client and the image is at least
  640x480 (and at most 1024x768), and TinyRenderer below. With the plugin loaded
  every PyBullet size goes through it anyway.

Depth: PyBullet returns the OpenGL depth buffer ``d`` in [0, 1]; the distance
along the optical axis is ``z = far * near / (far - (far - near) * d)`` metres.
Segmentation: with ``ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX`` each pixel holds
``body + ((link + 1) << 24)``, -1 where nothing was drawn (sky). Positions and
normals in the optical frame come from the metric depth (:func:`surface_geometry`).
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
import pybullet as p

from adtrack.errors import InvalidValue

if TYPE_CHECKING:
    from sim.camera import CameraPose, Intrinsics

RendererPolicy = Literal["auto", "tiny", "egl", "gl"]

#: Largest image the EGL plugin renders natively.
EGL_MAX_SIZE = (1024, 768)
#: Smallest image for which ``"auto"`` picks EGL.
EGL_MIN_AUTO_SIZE = (640, 480)

_SEG_BODY_MASK = (1 << 24) - 1


def load_egl(client: int) -> int | None:
    """Load the EGL renderer plugin into ``client``; return its plugin id, or None if it fails.

    Call before creating any body: bodies created earlier are not drawn by EGL.
    """
    spec = importlib.util.find_spec("eglRenderer")
    if spec is not None and spec.origin:
        plugin = p.loadPlugin(spec.origin, "_eglRendererPlugin", physicsClientId=client)
    else:
        plugin = p.loadPlugin("eglRendererPlugin", physicsClientId=client)
    return plugin if plugin >= 0 else None


def choose_renderer(policy: RendererPolicy, width: int, height: int, egl_loaded: bool,
                    gl_available: bool = False) -> str:
    """Resolve a renderer policy to ``"gl"``, ``"tiny"`` or ``"egl"``.

    Parameters
    ----------
    policy : RendererPolicy
    width, height : int
        Image size, pixels.
    egl_loaded : bool
        Whether PyBullet's EGL plugin is loaded in the client.
    gl_available : bool
        Whether this process can render with OpenGL (:func:`sim.glrender.available`).

    Raises
    ------
    ValueError
        ``"gl"`` asked for without an OpenGL context; ``"egl"`` asked for without
        the plugin, or above :data:`EGL_MAX_SIZE`; ``"tiny"`` asked for in a client
        where EGL is loaded (EGL would answer).
    """
    fits_egl = width <= EGL_MAX_SIZE[0] and height <= EGL_MAX_SIZE[1]
    if policy == "gl":
        if not gl_available:
            raise InvalidValue("renderer 'gl' requested but OpenGL over EGL is unavailable in "
                             "this process (see the logged reason)")
        return "gl"
    if policy == "tiny":
        if egl_loaded:
            raise InvalidValue("renderer 'tiny' requested but the EGL plugin is loaded in this "
                             "client; PyBullet would render with EGL")
        return "tiny"
    if policy == "egl":
        if not egl_loaded:
            raise InvalidValue("renderer 'egl' requested but the EGL plugin is not loaded")
        if not fits_egl:
            raise InvalidValue(f"renderer 'egl' supports at most {EGL_MAX_SIZE[0]}x"
                             f"{EGL_MAX_SIZE[1]}, got {width}x{height}")
        return "egl"
    if policy != "auto":
        raise InvalidValue(f"renderer policy must be 'auto', 'tiny', 'egl' or 'gl', got {policy!r}")
    if gl_available:
        return "gl"
    if egl_loaded:
        if not fits_egl:
            raise InvalidValue(f"EGL is loaded and serves every request, but {width}x{height} "
                             f"exceeds its {EGL_MAX_SIZE[0]}x{EGL_MAX_SIZE[1]} limit")
        return "egl"
    return "tiny"


def wants_egl(policy: RendererPolicy, width: int, height: int,
              gl_available: bool = False) -> bool:
    """Whether a world about to be built for this camera should try :func:`load_egl`.

    Never when ``"auto"`` will render with OpenGL (``gl_available``).
    """
    big = width >= EGL_MIN_AUTO_SIZE[0] and height >= EGL_MIN_AUTO_SIZE[1]
    fits = width <= EGL_MAX_SIZE[0] and height <= EGL_MAX_SIZE[1]
    return policy == "egl" or (policy == "auto" and big and fits and not gl_available)


def view_matrix(pose: CameraPose) -> list[float]:
    """OpenGL view matrix (column-major, 16 floats) of a camera pose."""
    r = pose.rotation
    right, down, forward = r[:, 0], r[:, 1], r[:, 2]
    eye_axes = np.stack([right, -down, -forward])  # rows: OpenGL eye x (right), y (up), z (back)
    m = np.eye(4)
    m[:3, :3] = eye_axes
    m[:3, 3] = -eye_axes @ pose.position
    return m.T.reshape(-1).tolist()


#: TinyRenderer quirk: it samples pixel ``(col i, row j)`` at continuous image
#: coordinates ``(i, j + 1)`` instead of the pixel centre ``(i + 0.5, j + 0.5)``
#: (measured: its depth of a tilted plane matches the pinhole model to 1e-5 only
#: with this offset; EGL samples the centres). :func:`render_raw` compensates by
#: moving the principal point of the projection by this offset.
TINY_SAMPLE_OFFSET_PX = (-0.5, 0.5)


def projection_matrix(intrinsics: Intrinsics, near_m: float, far_m: float,
                      sample_offset_px: tuple[float, float] = (0.0, 0.0)) -> list[float]:
    """OpenGL projection matrix (column-major, 16 floats) matching the pinhole intrinsics.

    ``sample_offset_px`` moves the principal point by ``(du, dv)`` pixels, for a
    renderer that samples each pixel at its centre plus that offset.
    """
    w, h = intrinsics.width, intrinsics.height
    cx = intrinsics.cx + sample_offset_px[0]
    cy = intrinsics.cy + sample_offset_px[1]
    m = np.zeros((4, 4))
    m[0, 0] = 2.0 * intrinsics.fx / w
    m[1, 1] = 2.0 * intrinsics.fy / h
    m[0, 2] = 1.0 - 2.0 * cx / w
    m[1, 2] = 2.0 * cy / h - 1.0
    m[2, 2] = -(far_m + near_m) / (far_m - near_m)
    m[2, 3] = -2.0 * far_m * near_m / (far_m - near_m)
    m[3, 2] = -1.0
    return m.T.reshape(-1).tolist()


def depth_to_metres(depth_buffer: np.ndarray, near_m: float, far_m: float) -> np.ndarray:
    """Convert an OpenGL depth buffer (H, W) in [0, 1] to depth along the axis (H, W) float32, m."""
    d = np.asarray(depth_buffer, dtype=np.float64)
    return ((far_m * near_m) / (far_m - (far_m - near_m) * d)).astype(np.float32)


def egl_shading(normal_dot_light: np.ndarray) -> np.ndarray:
    """The EGL plugin's diffuse shading factor (ambient 0.5) as a function of ``n . l``.

    Measured on a sphere of known colour with ``shadow=0``: ``cf = 0.75 + 0.25 x``
    for ``x = n . l >= 0`` and ``0.675 + 0.175 x`` below (the shader multiplies
    back-facing light by 0.7).
    """
    x = np.clip(normal_dot_light, -1.0, 1.0)
    intensity = 0.5 + 0.5 * x
    intensity = np.where(x >= 0.0, intensity, 0.7 * intensity)
    return (0.5 + 0.5 * intensity).astype(np.float32)


@dataclass(frozen=True)
class SurfaceGeometry:
    """Per-pixel geometry in the camera optical frame.

    Attributes
    ----------
    position : (3, H, W) float32
        X, Y, Z planes of the surface point, metres (x right, y down, z forward).
    normal : (3, H, W) float32
        Unit surface normal facing the camera.
    sky : (H, W) bool
        True where no geometry was rendered (depth at the far plane).
    """

    position: np.ndarray
    normal: np.ndarray
    sky: np.ndarray


def _one_sided_step(z: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """Depth step along ``axis`` on the side with the smaller step, and the neighbour's depth.

    Returns ``(step, z_side)``, each like ``z``: forward difference ``z[i+1] - z[i]``
    with ``z_side = z[i+1]`` where it is the smaller (in magnitude), else backward
    ``z[i] - z[i-1]`` with ``z_side = z[i-1]``; the borders use their only side.
    """
    d = np.diff(z, axis=axis)
    step = np.empty_like(z)
    bwd = np.empty_like(z)
    inf = np.float32(np.inf)
    if axis == 1:
        step[:, :-1], step[:, -1] = d, inf
        bwd[:, 1:], bwd[:, 0] = d, inf
    else:
        step[:-1], step[-1] = d, inf
        bwd[1:], bwd[0] = d, inf
    use_bwd = np.abs(bwd) < np.abs(step)
    np.copyto(step, bwd, where=use_bwd)
    # Neighbour depth: z + step forward, z - step backward.
    z_side = np.negative(step, where=use_bwd, out=step.copy())
    z_side += z
    return step, z_side


def surface_geometry(depth_m: np.ndarray, intrinsics: Intrinsics,
                     sky: np.ndarray) -> SurfaceGeometry:
    """Reconstruct positions and normals from a metric depth image.

    Parameters
    ----------
    depth_m : (H, W) float32
        Depth along the optical axis (not range), metres, > 0.
    intrinsics : Intrinsics
        Must match the image size.
    sky : (H, W) bool
        Pixels without geometry.

    Returns
    -------
    SurfaceGeometry

    Notes
    -----
    With ``X = gx z``, ``Y = gy z`` and ray steps ``dx = 1/fx``, ``dy = 1/fy``, the
    one-sided position differences are ``du = (gx a + dx zu, gy a, a)`` and
    ``dv = (gx b, gy b + dy zv, b)`` (``a``, ``b`` the chosen depth steps, ``zu``,
    ``zv`` the neighbour depths; forward and backward cases give the same form), so
    ``dv x du = (dy zv a, dx zu b, -(dx dy zu zv + dx gy zu b + dy gx zv a))``
    exactly; it faces the camera for visible surfaces.
    """
    if depth_m.shape != (intrinsics.height, intrinsics.width):
        raise InvalidValue(f"depth shape {depth_m.shape} does not match intrinsics "
                         f"{(intrinsics.height, intrinsics.width)}")
    gx, gy = intrinsics.rays
    z = depth_m.astype(np.float32, copy=False)
    position = np.empty((3, *z.shape), dtype=np.float32)
    np.multiply(gx, z, out=position[0])
    np.multiply(gy, z, out=position[1])
    position[2] = z
    a, zu = _one_sided_step(z, axis=1)
    b, zv = _one_sided_step(z, axis=0)
    step_x = np.float32(1.0 / intrinsics.fx)
    step_y = np.float32(1.0 / intrinsics.fy)
    normal = np.empty_like(position)
    nx, ny, nz = normal
    np.multiply(zv, a, out=nx)
    nx *= step_y
    np.multiply(zu, b, out=ny)
    ny *= step_x
    # nz = -(dx dy zu zv + dx gy zu b + dy gx zv a) = -(dx dy zu zv + gy ny + gx nx)
    np.multiply(gy, ny, out=nz)
    tmp = gx * nx
    nz += tmp
    np.multiply(zu, zv, out=tmp)
    tmp *= step_x * step_y
    nz += tmp
    np.negative(nz, out=nz)
    norm = nx * nx
    np.multiply(ny, ny, out=tmp)
    norm += tmp
    np.multiply(nz, nz, out=tmp)
    norm += tmp
    np.sqrt(norm, out=norm)
    norm += np.float32(1e-30)
    np.reciprocal(norm, out=norm)
    normal *= norm
    return SurfaceGeometry(position=position, normal=normal, sky=np.asarray(sky, dtype=bool))


def render_raw(
    client: int,
    pose: CameraPose,
    intrinsics: Intrinsics,
    near_m: float,
    far_m: float,
    renderer: str,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Call ``getCameraImage``; return ``(rgb (H, W, 3) uint8, depth buffer (H, W), seg (H, W))``.

    For ``"egl"`` the light direction is set towards the camera (minus the optical
    axis) so that :func:`egl_shading` can be divided out.
    """
    w, h = intrinsics.width, intrinsics.height
    offset = (0.0, 0.0)
    if renderer == "tiny":
        kwargs: dict[str, object] = dict(
            renderer=p.ER_TINY_RENDERER, lightAmbientCoeff=1.0, lightDiffuseCoeff=0.0,
            lightSpecularCoeff=0.0, shadow=0,
        )
        offset = TINY_SAMPLE_OFFSET_PX
    elif renderer == "egl":
        kwargs = dict(renderer=p.ER_BULLET_HARDWARE_OPENGL, shadow=0,
                      lightDirection=(-pose.forward).tolist())
    else:
        raise InvalidValue(f"renderer must be 'tiny' or 'egl', got {renderer!r}")
    _, _, rgba, depth, seg = p.getCameraImage(
        w, h, view_matrix(pose), projection_matrix(intrinsics, near_m, far_m, offset),
        flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX, physicsClientId=client, **kwargs,
    )
    rgb = np.reshape(np.asarray(rgba, dtype=np.uint8), (h, w, 4))[:, :, :3]
    return rgb, np.reshape(np.asarray(depth, dtype=np.float32), (h, w)), np.reshape(
        np.asarray(seg, dtype=np.int32), (h, w)
    )


@dataclass(frozen=True)
class RenderBuffers:
    """One unlit render, processed.

    Attributes
    ----------
    albedo : (3, H, W) float32
        Linear albedo planes in [0, 1] (8-bit quantised by the renderer); 0 on sky.
    depth_m : (H, W) float32
        Depth along the optical axis, metres (``far`` on sky pixels).
    segmentation : (H, W) int32
        ``body + ((link + 1) << 24)``; -1 on sky pixels.
    geometry : SurfaceGeometry
        Positions and normals reconstructed from ``depth_m``.
    renderer : str
        ``"tiny"``, ``"egl"`` or ``"gl"``.
    emission : (3, H, W) float32 or None
        Luminance emitted by the surfaces (lit windows, signs, LED strips), cd/m^2
        per channel, 0 on sky; None from PyBullet's renderers, which do not draw
        emission (only the OpenGL renderer, :mod:`sim.glrender`, does).
    """

    albedo: np.ndarray
    depth_m: np.ndarray
    segmentation: np.ndarray
    geometry: SurfaceGeometry
    renderer: str
    emission: np.ndarray | None = None

    @property
    def sky(self) -> np.ndarray:
        """(H, W) bool: pixels where nothing was drawn."""
        return self.geometry.sky

    @property
    def body_ids(self) -> np.ndarray:
        """(H, W) int32 body id per pixel (-1 on sky)."""
        seg = self.segmentation
        return np.where(seg < 0, -1, seg & _SEG_BODY_MASK).astype(np.int32)


def process(
    rgb: np.ndarray,
    depth_buffer: np.ndarray,
    seg: np.ndarray,
    intrinsics: Intrinsics,
    near_m: float,
    far_m: float,
    renderer: str,
) -> RenderBuffers:
    """Turn raw render output into :class:`RenderBuffers` (albedo, metric depth, geometry).

    Parameters
    ----------
    rgb : (H, W, 3) uint8
    depth_buffer : (H, W) float32 in [0, 1]
    seg : (H, W) int32
    intrinsics : Intrinsics
    near_m, far_m : float
        Clip planes used for the render, metres.
    renderer : str
        ``"tiny"`` (albedo = rgb / 255) or ``"egl"`` (albedo = rgb / 255 divided by
        :func:`egl_shading` of ``n . l``, the light towards the camera).
    """
    sky = seg < 0
    depth_m = depth_to_metres(depth_buffer, near_m, far_m)
    depth_m[sky] = np.float32(far_m)
    geometry = surface_geometry(depth_m, intrinsics, sky)
    albedo = rgb.transpose(2, 0, 1).astype(np.float32)
    albedo *= np.float32(1.0 / 255.0)
    if renderer == "egl":
        # Light towards the camera: l = -z in the optical frame, so n . l = -n_z.
        albedo /= egl_shading(-geometry.normal[2])[None]
        np.minimum(albedo, 1.0, out=albedo)
    albedo[:, sky] = 0.0
    return RenderBuffers(albedo=albedo, depth_m=depth_m, segmentation=seg, geometry=geometry,
                         renderer=renderer)


def render_view(
    client: int,
    pose: CameraPose,
    intrinsics: Intrinsics,
    near_m: float,
    far_m: float,
    renderer: str,
) -> RenderBuffers:
    """Render the unlit scene of ``client`` from ``pose`` (:func:`render_raw` + :func:`process`)."""
    rgb, depth, seg = render_raw(client, pose, intrinsics, near_m, far_m, renderer)
    return process(rgb, depth, seg, intrinsics, near_m, far_m, renderer)

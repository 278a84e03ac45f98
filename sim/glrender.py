"""OpenGL rendering of a PyBullet scene: the camera's G-buffer in one pass.

PyBullet stays the world (bodies, poses, collisions); this module rasterises what
its bodies show with OpenGL 3.3 through moderngl over headless EGL: Mesa's
llvmpipe on a CPU, the GPU where EGL finds one (the same code). One pass writes,
for every pixel (row 0 at the top, pixel centres sampled as :attr:`Intrinsics.rays`):

* the linear albedo (texture x ``rgbaColor``, trilinear-filtered, 8-bit like
  PyBullet's renderers);
* the unit surface normal in the optical frame, facing the camera, from the
  meshes' own normals (exact, not differenced from depth);
* the depth along the optical axis, metres (``far`` on sky pixels), computed in
  the vertex shader from the optical-frame position (not through the depth buffer);
* the body id, as PyBullet's segmentation gives it for a base link
  (``body + ((link + 1) << 24)`` with link -1); -1 on sky;
* the emitted luminance (cd/m^2 per channel, float) from the emission map of the
  body's texture (:attr:`sim.assets.AssetRegistry.emission`: lit windows, signs,
  LED strips), trilinear-filtered like the albedo, so a window smaller than a
  pixel contributes its area-weighted share; 0 where the texture has none.

The night model (:mod:`sim.nightcam`) lights these buffers; its physics does not
depend on which renderer made them.

Device
------
One EGL context per process (:func:`context`), shared by every renderer in it, so
vectorised envs and sweep workers each have their own. glcontext picks the EGL
device: ``GLCONTEXT_DEVICE_INDEX=N`` selects another one (e.g. a GPU listed
after llvmpipe); :func:`device` (or ``python -m sim.glrender``) names the one in
use, and frame metadata carries it. ``LP_NUM_THREADS`` sets llvmpipe's
rasteriser threads; unless it is set, :func:`context` sets it to 0 (rasterise in
the calling thread: the loop runs one thread per core, and on a shared machine
extra threads only add CPU time). Where no EGL context can be made,
:func:`available` is False, one line is logged, and the camera falls back to
PyBullet's renderers.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numba
import numpy as np
import pybullet as p

from adtrack.errors import InvalidValue
from sim.assets import AssetRegistry, Mesh, box_mesh, cylinder_mesh, ellipsoid_mesh
from sim.render import RenderBuffers, SurfaceGeometry

if TYPE_CHECKING:
    import moderngl

    from sim.camera import CameraPose, Intrinsics

LOG = logging.getLogger(__name__)

_MASK_ON, _MASK_OFF = (True,) * 4, (False,) * 4

#: Side of the square cells, metres, into which large meshes are split so that the
#: cells outside the view frustum are not drawn.
CHUNK_M = 30.0


_VERTEX = """
#version 330
uniform mat4 model;
uniform mat3 world_to_cam;
uniform vec3 cam_pos;
uniform vec4 proj;      // 2 fx / W, 2 cx / W - 1, 2 fy / H, 2 cy / H - 1
uniform vec2 depth_ab;  // clip z = a z + b
in vec3 in_pos;
in vec3 in_normal;
in vec2 in_uv;
out vec3 world_pos;
out vec3 world_normal;
out vec2 uv;
out float depth_m;
void main() {
    vec4 w = model * vec4(in_pos, 1.0);
    world_pos = w.xyz;
    world_normal = mat3(model) * in_normal;
    uv = in_uv;
    vec3 c = world_to_cam * (w.xyz - cam_pos);
    depth_m = c.z;
    gl_Position = vec4(proj.x * c.x + proj.y * c.z, proj.z * c.y + proj.w * c.z,
                       depth_ab.x * c.z + depth_ab.y, c.z);
}
"""

_FRAGMENT = """
#version 330
uniform sampler2D albedo_map;
#if EMISSIVE
uniform sampler2D emission_map;
uniform float emission_scale;  // cd/m^2 of a texel value 1
#endif
uniform vec4 colour;
uniform int body;
uniform mat3 world_to_cam;
uniform vec3 cam_pos;
in vec3 world_pos;
in vec3 world_normal;
in vec2 uv;
in float depth_m;
layout(location = 0) out uvec4 out_packed;  // body + 1, albedo RGBA8, emission halves
layout(location = 1) out vec4 out_normal_depth;
// Half-float bits of v >= 0, truncated (relative error < 2^-10); 0 below 2^-14, 65504 above.
uint half_bits(float v) {
    uint f = floatBitsToUint(v);
    int e = int((f >> 23) & 0xFFu) - 112;
    if (e <= 0) return 0u;
    if (e >= 31) return 0x7BFFu;
    return (uint(e) << 10) | ((f >> 13) & 0x3FFu);
}
void main() {
    vec3 n = normalize(world_normal);
    if (dot(n, cam_pos - world_pos) < 0.0) n = -n;   // the side the camera sees
    uvec4 a = uvec4(clamp(texture(albedo_map, uv) * colour, 0.0, 1.0) * 255.0 + 0.5);
    out_normal_depth = vec4(world_to_cam * n, depth_m);
#if EMISSIVE
    vec3 e = texture(emission_map, uv).rgb * emission_scale;
    uvec2 glow = uvec2(half_bits(e.r) | (half_bits(e.g) << 16), half_bits(e.b));
#else
    uvec2 glow = uvec2(0u);
#endif
    out_packed = uvec4(uint(body + 1), a.r | (a.g << 8) | (a.b << 16) | (a.a << 24), glow);
}
"""


@lru_cache(maxsize=2)
def _context_for(pid: int) -> tuple[moderngl.Context | None, str]:
    """Create process ``pid``'s EGL context; return ``(context, "")`` or ``(None, reason)``."""
    os.environ.setdefault("LP_NUM_THREADS", "0")
    try:
        import moderngl

        # moderngl 5.13's stub types every ``**settings`` value as a dict; backend is a str.
        ctx = moderngl.create_standalone_context(
            backend="egl", require=330)  # type: ignore[arg-type]
        # Dropped GL objects are queued and freed by ctx.gc() while this context is
        # current (at each render), never from a finaliser under another context.
        ctx.gc_mode = "context_gc"
    except Exception as error:  # no libEGL, no device, no GL 3.3: say why and fall back
        reason = f"{type(error).__name__}: {error}".splitlines()[0]
        LOG.warning("OpenGL over EGL unavailable (%s); the camera falls back to PyBullet's "
                    "renderers", reason)
        return None, reason
    return ctx, ""


def _context_or_error() -> tuple[moderngl.Context | None, str]:
    """The context of this process (a forked child makes its own: none survives a fork)."""
    return _context_for(os.getpid())


def available() -> bool:
    """Whether this process can render with OpenGL (an EGL context could be made)."""
    return _context_or_error()[0] is not None


def context() -> moderngl.Context:
    """The process's moderngl context (RuntimeError naming the reason when unavailable)."""
    ctx, reason = _context_or_error()
    if ctx is None:
        raise RuntimeError(f"OpenGL over EGL is unavailable: {reason}")
    return ctx


def device() -> str:
    """The OpenGL device in use, e.g. ``"llvmpipe (LLVM 15.0.6, 256 bits)"``, or "none"."""
    ctx = _context_or_error()[0]
    return "none" if ctx is None else str(ctx.info["GL_RENDERER"])


@lru_cache(maxsize=4)
def _program_for(pid: int, emissive: bool) -> moderngl.Program:
    source = _FRAGMENT.replace("#version 330", f"#version 330\n#define EMISSIVE {int(emissive)}", 1)
    return context().program(vertex_shader=_VERTEX, fragment_shader=source)


def _program(emissive: bool) -> moderngl.Program:
    """The G-buffer shader program of this process's context, with or without emission.

    Draws without an emission map use the program that packs an emission of 0
    without sampling (on llvmpipe the extra texture lookup costs about 1 ms a frame
    at 320x240 where facades fill the view).
    """
    return _program_for(os.getpid(), emissive)


def _uniform(program: moderngl.Program, name: str) -> moderngl.Uniform:
    """``program``'s uniform ``name`` (moderngl types a member lookup as any kind of member)."""
    return cast("moderngl.Uniform", program[name])


def _primitive_mesh(geometry: int, dimensions: tuple[float, ...]) -> Mesh | None:
    """Mesh of a PyBullet primitive visual shape (box, sphere, cylinder, capsule).

    ``dimensions`` as ``getVisualShapeData`` reports them: a box's full extents, a
    sphere's radius, a cylinder's or capsule's length then radius (metres).
    """
    if geometry == p.GEOM_BOX:
        return box_mesh(0.5 * np.asarray(dimensions[:3], dtype=float))
    if geometry == p.GEOM_SPHERE:
        r = dimensions[0]
        return ellipsoid_mesh((r, r, r), (0.5, 0.5), rings=12, segments=24)
    if geometry in (p.GEOM_CYLINDER, p.GEOM_CAPSULE):
        length, r = dimensions[0], dimensions[1]
        return cylinder_mesh(r, length, (0.5, 0.5), segments=24).transformed((0, 0, -length / 2))
    return None


def _read_obj(path: str) -> Mesh:
    """Read an OBJ file as :func:`sim.assets.write_obj` writes it (``v``, ``vt``, ``vn``, ``f``)."""
    v, vt, vn, faces = [], [], [], []
    for line in Path(path).read_text().splitlines():
        head, _, rest = line.partition(" ")
        if head == "v":
            v.append([float(x) for x in rest.split()])
        elif head == "vt":
            vt.append([float(x) for x in rest.split()[:2]])
        elif head == "vn":
            vn.append([float(x) for x in rest.split()])
        elif head == "f":
            faces.append([int(k.split("/")[0]) - 1 for k in rest.split()])
    return Mesh(np.array(v), np.array(vn), np.array(vt), np.array(faces))


def _matrix(position: Sequence[float], quaternion: Sequence[float]) -> np.ndarray:
    """(4, 4) float32 model matrix of a PyBullet pose, column-major ready (transposed)."""
    m = np.eye(4)
    m[:3, :3] = np.reshape(p.getMatrixFromQuaternion(quaternion), (3, 3))
    m[:3, 3] = position
    return m


def _chunks(mesh: Mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sort a mesh's triangles into :data:`CHUNK_M` cells of the mesh's x-y plane.

    Returns the reordered (M * 3,) int32 indices, the (C, 2) first index and index
    count of each cell's run, and the (C, 8, 3) corners of each cell's bounding box.
    """
    tris = np.asarray(mesh.indices, dtype=np.int64)
    centres = mesh.vertices[tris].mean(axis=1)
    cells = np.floor(centres[:, :2] / CHUNK_M).astype(np.int64)
    _, label = np.unique(cells, axis=0, return_inverse=True)
    label = label.ravel()
    order = np.argsort(label, kind="stable")
    tris, label = tris[order], label[order]
    starts = np.flatnonzero(np.r_[True, label[1:] != label[:-1]])
    counts = np.diff(np.r_[starts, len(label)])
    corners = []
    for start, count in zip(starts, counts, strict=True):
        points = mesh.vertices[tris[start:start + count].ravel()]
        lo, hi = points.min(axis=0), points.max(axis=0)
        corners.append([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    ranges = np.stack([3 * starts, 3 * counts], axis=1)
    return tris.astype(np.int32).ravel(), ranges, np.asarray(corners, dtype=float)


def _in_frustum(corners: np.ndarray, model: np.ndarray, pose: CameraPose,
                intrinsics: Intrinsics, near_m: float, far_m: float) -> np.ndarray:
    """(C,) bool: which boxes (C, 8, 3, local frame) may reach the view (conservative).

    A box is out when all its corners lie beyond one plane of the frustum (near,
    far, or one of the four planes through the image borders).
    """
    world = corners @ model[:3, :3].T + model[:3, 3]
    cam = (world - pose.position) @ pose.rotation
    x, y, z = cam[..., 0], cam[..., 1], cam[..., 2]
    left = -intrinsics.cx / intrinsics.fx
    right = (intrinsics.width - intrinsics.cx) / intrinsics.fx
    top = -intrinsics.cy / intrinsics.fy
    bottom = (intrinsics.height - intrinsics.cy) / intrinsics.fy
    out = ((z < near_m).all(axis=1) | (z > far_m).all(axis=1)
           | (x < left * z).all(axis=1) | (x > right * z).all(axis=1)
           | (y < top * z).all(axis=1) | (y > bottom * z).all(axis=1))
    return ~out


@numba.njit(cache=True, nogil=True)
def _unpack(packed: np.ndarray, normal_depth: np.ndarray, half_scale: np.ndarray,
            gx: np.ndarray, gy: np.ndarray, far_m: np.float32, albedo: np.ndarray,
            normal: np.ndarray, position: np.ndarray, depth: np.ndarray,
            segmentation: np.ndarray, sky: np.ndarray,
            emission: np.ndarray) -> None:  # pragma: no cover - compiled
    """Unpack the read-back targets into planes, in one pass.

    ``packed`` (H, W, 4) uint32 holds per pixel the body id + 1 (0 on sky), the
    albedo as four 8-bit unorm bytes (red lowest) and the emission as half floats
    (red | green << 16, blue); ``normal_depth`` (H, W, 4) float32 the normal and the
    depth. ``half_scale`` (32,) float32 is ``2^(e - 25)`` per half-float exponent
    ``e``. They become albedo (3, H, W) in [0, 1], optical-frame normals (3, H, W),
    positions ``(gx z, gy z, z)`` (3, H, W), depth (H, W, ``far`` on sky),
    segmentation (H, W, -1 on sky), the sky mask and emission (3, H, W), cd/m^2.
    Sky pixels get albedo, normal and emission 0 (only the packed target is cleared
    between frames).
    """
    h, w = sky.shape
    scale = np.float32(1.0 / 255.0)
    zero = np.float32(0.0)
    for r in range(h):
        for c in range(w):
            body = np.int32(packed[r, c, 0])
            is_sky = body == 0
            sky[r, c] = is_sky
            segmentation[r, c] = body - 1
            z = far_m if is_sky else normal_depth[r, c, 3]
            depth[r, c] = z
            position[0, r, c] = gx[r, c] * z
            position[1, r, c] = gy[r, c] * z
            position[2, r, c] = z
            rgba = packed[r, c, 1]
            halves = (packed[r, c, 2] & np.uint32(0xFFFF), packed[r, c, 2] >> np.uint32(16),
                      packed[r, c, 3] & np.uint32(0xFFFF))
            for k in range(3):
                byte = (rgba >> np.uint32(8 * k)) & np.uint32(0xFF)
                albedo[k, r, c] = zero if is_sky else np.float32(byte) * scale
                normal[k, r, c] = zero if is_sky else normal_depth[r, c, k]
                half = halves[k]
                mantissa = np.float32(np.uint32(1024) + (half & np.uint32(0x3FF)))
                exponent = half >> np.uint32(10)
                emission[k, r, c] = zero if is_sky or exponent == 0 else \
                    mantissa * half_scale[exponent]


#: ``2^(e - 25)`` for the half-float exponents ``e`` = 0..31 (see :func:`_unpack`).
_HALF_SCALE = np.ldexp(np.float32(1.0), np.arange(32) - 25).astype(np.float32)


@dataclass
class _Draw:
    body: int
    vao: moderngl.VertexArray
    texture: moderngl.Texture
    emission: tuple[moderngl.Texture, float] | None  # 8-bit emission texture and its scale, cd/m^2
    colour: tuple[float, float, float, float]
    local: np.ndarray  # (4, 4) visual frame in the body frame
    buffers: tuple  # the vertex and index buffers the vertex array draws from
    ranges: np.ndarray  # (C, 2) int: first index and index count of each chunk
    corners: np.ndarray  # (C, 8, 3) float: each chunk's bounding-box corners, visual frame
    centres: np.ndarray  # (C, 3) float: each chunk's box centre, visual frame


class GLRenderer:
    """Renders one PyBullet client with OpenGL at one image size.

    Parameters
    ----------
    client : int
        PyBullet client id; every body's visual shapes are drawn (bodies added
        later are picked up on the next render).
    width, height : int
        Image size, pixels.
    assets : AssetRegistry or None
        Mesh data and texture images of the bodies' visual shapes; primitives
        (box, sphere, cylinder, capsule) need none.
    """

    def __init__(self, client: int, width: int, height: int,
                 assets: AssetRegistry | None = None) -> None:
        self.client = client
        self.width, self.height = int(width), int(height)
        self.assets = assets if assets is not None else AssetRegistry({}, {}, {})
        ctx = context()
        self._ctx = ctx
        with ctx:  # current in this thread (PyBullet's EGL plugin may have its own)
            ctx.gc()
            self._allocate()

    def _allocate(self) -> None:
        ctx = self._ctx
        self._programs = (_program(False), _program(True))
        size = (self.width, self.height)
        # Two targets: body id, albedo and emission packed in one RGBA32UI, normal and
        # depth in one RGBA32F (two read-backs a frame).
        self._targets = [ctx.texture(size, 4, dtype="u4"), ctx.texture(size, 4, dtype="f4")]
        self._depth: moderngl.Renderbuffer | None = ctx.depth_renderbuffer(size)
        self._fbo: moderngl.Framebuffer | None = ctx.framebuffer(color_attachments=self._targets,
                                    depth_attachment=self._depth)
        self._white = ctx.texture((1, 1), 4, data=bytes([255, 255, 255, 255]))
        self._gl_emission: dict[int, tuple[moderngl.Texture, float]] = {}
        self._commands = ctx.buffer(reserve=20, dynamic=True)  # sized in _scan
        self._gl_textures: dict[int, moderngl.Texture] = {}
        self._draws: list[_Draw] = []
        self._bodies: tuple[int, ...] = ()
        self._buf_packed = np.empty((self.height, self.width, 4), np.uint32)
        self._buf_nd = np.empty((self.height, self.width, 4), np.float32)

    # -- scene

    def _texture(self, texture_id: int) -> moderngl.Texture:
        if texture_id < 0 or texture_id not in self.assets.textures:
            return self._white
        if texture_id not in self._gl_textures:
            # PyBullet puts v = 1 at the first image row; OpenGL's first row is v = 0.
            image = self.assets.textures[texture_id][::-1]
            h, w = image.shape[:2]
            rgba = np.full((h, w, 4), 255, np.uint8)
            rgba[:, :, :3] = image
            tex = self._ctx.texture((w, h), 4, data=rgba.tobytes())
            tex.build_mipmaps()
            tex.repeat_x = tex.repeat_y = True
            self._gl_textures[texture_id] = tex
        return self._gl_textures[texture_id]

    def _emission_texture(self, texture_id: int) -> tuple[moderngl.Texture, float] | None:
        """``texture_id``'s emission map as an 8-bit texture and its scale, or None.

        Texels hold ``round(255 L / L_max)`` (``L_max`` the map's largest luminance,
        cd/m^2, the returned scale): steps of ``L_max / 255`` (0.6 cd/m^2 for a
        facade whose brightest window is 150 cd/m^2), a quarter of a float map's
        memory.
        """
        emission = self.assets.emission.get(texture_id)
        if emission is None:
            return None
        if texture_id not in self._gl_emission:
            peak = float(emission.max())
            image = emission[::-1]  # v = 1 at the first image row, as for the albedo
            h, w = image.shape[:2]
            rgba = np.zeros((h, w, 4), np.uint8)
            rgba[:, :, :3] = np.round(image * (255.0 / max(peak, 1e-30)))
            tex = self._ctx.texture((w, h), 4, data=rgba.tobytes())
            tex.build_mipmaps()
            tex.repeat_x = tex.repeat_y = True
            self._gl_emission[texture_id] = (tex, peak)
        return self._gl_emission[texture_id]

    def _mesh_of(self, shape: tuple) -> Mesh | None:
        geometry, dimensions, filename = shape[2], shape[3], shape[4]
        if geometry != p.GEOM_MESH:
            return _primitive_mesh(geometry, dimensions)
        name = filename.decode() if isinstance(filename, bytes) else str(filename)
        mesh = self.assets.meshes.get(name)
        if mesh is None and Path(name).is_file():
            mesh = _read_obj(name)
        if mesh is None:
            raise InvalidValue(f"GLRenderer: no mesh data for the visual shape file {name!r}")
        scale = np.asarray(dimensions[:3], dtype=float)
        if np.any(scale != 1.0):
            mesh = Mesh(mesh.vertices * scale, mesh.normals / scale, mesh.uvs, mesh.indices)
        return mesh

    def _scan(self) -> None:
        """(Re)build the draw list from the client's bodies and their visual shapes."""
        cid = self.client
        bodies = tuple(p.getBodyUniqueId(i, physicsClientId=cid)
                       for i in range(p.getNumBodies(physicsClientId=cid)))
        if bodies == self._bodies:
            return
        self._draws = []  # the old objects are freed at the next ctx.gc()
        for body in bodies:
            shapes = p.getVisualShapeData(body, flags=p.VISUAL_SHAPE_DATA_TEXTURE_UNIQUE_IDS,
                                          physicsClientId=cid)
            for shape in shapes:
                if shape[1] != -1:
                    continue  # links other than the base are not used by this world
                mesh = self._mesh_of(shape)
                if mesh is None or len(mesh.indices) == 0:
                    continue
                red, green, blue, alpha = (float(c) for c in shape[7])
                if shape[2] == p.GEOM_SPHERE and shape[3][0] < 1e-3:
                    continue  # sim.assets.hidden_visual: collision-only bodies
                texture_id = self.assets.body_textures.get(body, -1)
                texture = self._texture(texture_id)
                emission = self._emission_texture(texture_id)
                data = np.hstack([mesh.vertices, mesh.normals, mesh.uvs]).astype(np.float32)
                indices, ranges, corners = _chunks(mesh)
                vbo = self._ctx.buffer(data.tobytes())
                ibo = self._ctx.buffer(indices.tobytes())
                vao = self._ctx.vertex_array(self._programs[emission is not None],
                                             [(vbo, "3f 3f 2f", "in_pos", "in_normal", "in_uv")],
                                             index_buffer=ibo, index_element_size=4)
                self._draws.append(_Draw(body, vao, texture, emission, (red, green, blue, alpha),
                                         _matrix(shape[5], shape[6]),
                                         (vbo, ibo), ranges, corners, corners.mean(axis=1)))
        self._bodies = bodies
        most = max((len(draw.ranges) for draw in self._draws), default=1)
        if self._commands.size < 20 * most:
            self._commands = self._ctx.buffer(reserve=20 * most, dynamic=True)

    def _models(self) -> list[np.ndarray]:
        """(4, 4) model matrix of every draw, from its body's pose now."""
        cid = self.client
        poses: dict[int, np.ndarray] = {}
        models = []
        for draw in self._draws:
            if draw.body not in poses:
                pos, quat = p.getBasePositionAndOrientation(draw.body, physicsClientId=cid)
                poses[draw.body] = _matrix(pos, quat)
            models.append(poses[draw.body] @ draw.local)
        return models

    # -- frame

    def render(self, pose: CameraPose, intrinsics: Intrinsics, near_m: float,
               far_m: float) -> RenderBuffers:
        """Render the client's scene from ``pose``: albedo, depth, segmentation, geometry.

        Parameters
        ----------
        pose : CameraPose
        intrinsics : Intrinsics
            Must match the renderer's size.
        near_m, far_m : float
            Clip planes, metres, ``0 < near < far``.

        Returns
        -------
        RenderBuffers
            With ``renderer="gl"``; positions from the depth and the pixel rays,
            normals from the meshes.
        """
        if (intrinsics.width, intrinsics.height) != (self.width, self.height):
            raise InvalidValue(f"GLRenderer renders {self.width}x{self.height}, intrinsics are "
                             f"{intrinsics.width}x{intrinsics.height}")
        fbo = self._fbo
        if fbo is None:
            raise RuntimeError("GLRenderer.render() called after close()")
        with self._ctx:
            self._ctx.gc()
            return self._draw(fbo, pose, intrinsics, near_m, far_m)

    def _draw(self, fbo: moderngl.Framebuffer, pose: CameraPose, intrinsics: Intrinsics,
              near_m: float, far_m: float) -> RenderBuffers:
        self._scan()
        w, h = self.width, self.height
        for prog in self._programs:
            _uniform(prog, "world_to_cam").write(
                np.ascontiguousarray(pose.rotation, np.float32).tobytes())
            _uniform(prog, "cam_pos").value = tuple(float(x) for x in pose.position)
            _uniform(prog, "proj").value = (2.0 * intrinsics.fx / w, 2.0 * intrinsics.cx / w - 1.0,
                                  2.0 * intrinsics.fy / h, 2.0 * intrinsics.cy / h - 1.0)
            _uniform(prog, "depth_ab").value = ((far_m + near_m) / (far_m - near_m),
                                      -2.0 * far_m * near_m / (far_m - near_m))
            _uniform(prog, "albedo_map").value = 0
        _uniform(self._programs[1], "emission_map").value = 1
        ctx = self._ctx
        fbo.use()
        ctx.viewport = (0, 0, w, h)
        ctx.enable(ctx.DEPTH_TEST)
        ctx.disable(ctx.CULL_FACE)
        # Only the packed target (body id 0: sky) and the depth need clearing; _read
        # fills the normal-depth target's sky pixels.
        # (moderngl takes a mask per colour attachment; its stub knows only one mask)
        fbo.color_mask = (_MASK_ON, _MASK_OFF)  # type: ignore[assignment]
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        fbo.color_mask = (_MASK_ON, _MASK_ON)  # type: ignore[assignment]
        # Bodies nearest first, and within each its visible chunks nearest first, so
        # that the depth test rejects hidden fragments before they are shaded; one
        # indirect multi-draw call per body.
        batches = []
        for draw, model in zip(self._draws, self._models(), strict=True):
            seen = np.flatnonzero(_in_frustum(draw.corners, model, pose, intrinsics, near_m,
                                              far_m))
            if seen.size == 0:
                continue
            centres = draw.centres[seen] @ model[:3, :3].T + model[:3, 3]
            distances = np.linalg.norm(centres - pose.position, axis=1)
            order = np.argsort(distances, kind="stable")
            batches.append((float(distances[order[0]]), draw, model, seen[order]))
        batches.sort(key=lambda batch: batch[0])
        for _, draw, model, chunks in batches:
            prog = self._programs[draw.emission is not None]
            _uniform(prog, "model").write(
                np.ascontiguousarray(model.T, dtype=np.float32).tobytes())
            _uniform(prog, "colour").value = draw.colour
            _uniform(prog, "body").value = draw.body
            draw.texture.use(0)
            if draw.emission is not None:
                draw.emission[0].use(1)
                _uniform(prog, "emission_scale").value = draw.emission[1]
            commands = np.zeros((chunks.size, 5), np.uint32)  # count, instances, first, 0, 0
            commands[:, 0] = draw.ranges[chunks, 1]
            commands[:, 1] = 1
            commands[:, 2] = draw.ranges[chunks, 0]
            self._commands.write(commands.tobytes())
            draw.vao.render_indirect(self._commands, count=chunks.size)
        return self._read(fbo, intrinsics, far_m)

    def _read(self, fbo: moderngl.Framebuffer, intrinsics: Intrinsics,
              far_m: float) -> RenderBuffers:
        """Read the targets back and unpack them into planes (see :func:`_unpack`)."""
        fbo.read_into(self._buf_packed, components=4, attachment=0, dtype="u4")
        fbo.read_into(self._buf_nd, components=4, attachment=1, dtype="f4")
        h, w = self.height, self.width
        albedo = np.empty((3, h, w), np.float32)
        normal = np.empty((3, h, w), np.float32)
        position = np.empty((3, h, w), np.float32)
        depth = np.empty((h, w), np.float32)
        segmentation = np.empty((h, w), np.int32)
        sky = np.empty((h, w), np.bool_)
        emission = np.empty((3, h, w), np.float32)
        gx, gy = intrinsics.rays
        _unpack(self._buf_packed, self._buf_nd, _HALF_SCALE, gx, gy, np.float32(far_m), albedo,
                normal, position, depth, segmentation, sky, emission)
        geometry = SurfaceGeometry(position=position, normal=normal, sky=sky)
        return RenderBuffers(albedo=albedo, depth_m=depth, segmentation=segmentation,
                             geometry=geometry, renderer="gl", emission=emission)

    def close(self) -> None:
        """Drop this renderer's GL objects (freed at the context's next collection).

        The 1x1 white texture stays until the renderer itself is dropped.
        """
        self._draws = []
        self._targets, self._gl_textures, self._gl_emission = [], {}, {}
        self._depth = self._fbo = None


if __name__ == "__main__":
    print(f"OpenGL device: {device()}")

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
  (``body + ((link + 1) << 24)`` with link -1); -1 on sky.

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
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pybullet as p

from sim.assets import AssetRegistry, Mesh, box_mesh, cylinder_mesh, ellipsoid_mesh
from sim.render import RenderBuffers, SurfaceGeometry

if TYPE_CHECKING:
    from sim.camera import CameraPose, Intrinsics

LOG = logging.getLogger(__name__)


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
uniform vec4 colour;
uniform int body;
uniform mat3 world_to_cam;
uniform vec3 cam_pos;
in vec3 world_pos;
in vec3 world_normal;
in vec2 uv;
in float depth_m;
layout(location = 0) out vec4 out_albedo;
layout(location = 1) out vec4 out_normal_depth;
layout(location = 2) out int out_body;
void main() {
    vec3 n = normalize(world_normal);
    if (dot(n, cam_pos - world_pos) < 0.0) n = -n;   // the side the camera sees
    out_albedo = texture(albedo_map, uv) * colour;
    out_normal_depth = vec4(world_to_cam * n, depth_m);
    out_body = body + 1;
}
"""


@lru_cache(maxsize=1)
def _context_or_error() -> tuple[object | None, str]:
    """Create the process's EGL context once; return ``(context, "")`` or ``(None, reason)``."""
    os.environ.setdefault("LP_NUM_THREADS", "0")
    try:
        import moderngl

        ctx = moderngl.create_standalone_context(backend="egl", require=330)
        # Dropped GL objects are queued and freed by ctx.gc() while this context is
        # current (at each render), never from a finaliser under another context.
        ctx.gc_mode = "context_gc"
    except Exception as error:  # no libEGL, no device, no GL 3.3: say why and fall back
        reason = f"{type(error).__name__}: {error}".splitlines()[0]
        LOG.warning("OpenGL over EGL unavailable (%s); the camera falls back to PyBullet's "
                    "renderers", reason)
        return None, reason
    return ctx, ""


def available() -> bool:
    """Whether this process can render with OpenGL (an EGL context could be made)."""
    return _context_or_error()[0] is not None


def context():
    """The process's moderngl context (RuntimeError naming the reason when unavailable)."""
    ctx, reason = _context_or_error()
    if ctx is None:
        raise RuntimeError(f"OpenGL over EGL is unavailable: {reason}")
    return ctx


def device() -> str:
    """The OpenGL device in use, e.g. ``"llvmpipe (LLVM 15.0.6, 256 bits)"``, or "none"."""
    ctx = _context_or_error()[0]
    return "none" if ctx is None else str(ctx.info["GL_RENDERER"])


@lru_cache(maxsize=1)
def _program():
    ctx = context()
    return ctx.program(vertex_shader=_VERTEX,
                       fragment_shader=_FRAGMENT)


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


def _matrix(position: object, quaternion: object) -> np.ndarray:
    """(4, 4) float32 model matrix of a PyBullet pose, column-major ready (transposed)."""
    m = np.eye(4)
    m[:3, :3] = np.reshape(p.getMatrixFromQuaternion(quaternion), (3, 3))
    m[:3, 3] = position
    return m


@dataclass
class _Draw:
    body: int
    vao: object
    texture: object
    colour: tuple[float, float, float, float]
    local: np.ndarray  # (4, 4) visual frame in the body frame
    buffers: tuple  # the vertex and index buffers the vertex array draws from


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
        self._program = _program()
        size = (self.width, self.height)
        self._targets = [ctx.texture(size, 4, dtype="f1"), ctx.texture(size, 4, dtype="f4"),
                         ctx.texture(size, 1, dtype="i4")]
        self._depth = ctx.depth_renderbuffer(size)
        self._fbo = ctx.framebuffer(color_attachments=self._targets,
                                    depth_attachment=self._depth)
        self._white = ctx.texture((1, 1), 4, data=bytes([255, 255, 255, 255]))
        self._gl_textures: dict[int, object] = {}
        self._draws: list[_Draw] = []
        self._bodies: tuple[int, ...] = ()
        self._buf_albedo = np.empty((self.height, self.width, 4), np.uint8)
        self._buf_nd = np.empty((self.height, self.width, 4), np.float32)
        self._buf_seg = np.empty((self.height, self.width), np.int32)

    # -- scene

    def _texture(self, texture_id: int):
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

    def _mesh_of(self, shape: tuple) -> Mesh | None:
        geometry, dimensions, filename = shape[2], shape[3], shape[4]
        if geometry != p.GEOM_MESH:
            return _primitive_mesh(geometry, dimensions)
        name = filename.decode() if isinstance(filename, bytes) else str(filename)
        mesh = self.assets.meshes.get(name)
        if mesh is None and Path(name).is_file():
            mesh = _read_obj(name)
        if mesh is None:
            raise ValueError(f"GLRenderer: no mesh data for the visual shape file {name!r}")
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
                rgba = tuple(float(c) for c in shape[7])
                if shape[2] == p.GEOM_SPHERE and shape[3][0] < 1e-3:
                    continue  # sim.assets.hidden_visual: collision-only bodies
                texture = self._texture(self.assets.body_textures.get(body, -1))
                data = np.hstack([mesh.vertices, mesh.normals, mesh.uvs]).astype(np.float32)
                vbo = self._ctx.buffer(data.tobytes())
                ibo = self._ctx.buffer(np.asarray(mesh.indices, dtype=np.int32).tobytes())
                vao = self._ctx.vertex_array(self._program,
                                             [(vbo, "3f 3f 2f", "in_pos", "in_normal", "in_uv")],
                                             index_buffer=ibo, index_element_size=4)
                self._draws.append(_Draw(body, vao, texture, rgba, _matrix(shape[5], shape[6]),
                                         (vbo, ibo)))
        self._bodies = bodies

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
            raise ValueError(f"GLRenderer renders {self.width}x{self.height}, intrinsics are "
                             f"{intrinsics.width}x{intrinsics.height}")
        with self._ctx:
            self._ctx.gc()
            return self._draw(pose, intrinsics, near_m, far_m)

    def _draw(self, pose: CameraPose, intrinsics: Intrinsics, near_m: float,
              far_m: float) -> RenderBuffers:
        self._scan()
        prog = self._program
        w, h = self.width, self.height
        prog["world_to_cam"].write(np.ascontiguousarray(pose.rotation, np.float32).tobytes())
        prog["cam_pos"].value = tuple(float(x) for x in pose.position)
        prog["proj"].value = (2.0 * intrinsics.fx / w, 2.0 * intrinsics.cx / w - 1.0,
                              2.0 * intrinsics.fy / h, 2.0 * intrinsics.cy / h - 1.0)
        prog["depth_ab"].value = ((far_m + near_m) / (far_m - near_m),
                                  -2.0 * far_m * near_m / (far_m - near_m))
        prog["albedo_map"].value = 0
        ctx = self._ctx
        self._fbo.use()
        ctx.viewport = (0, 0, w, h)
        ctx.enable(ctx.DEPTH_TEST)
        ctx.disable(ctx.CULL_FACE)
        self._fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)  # sky: every target 0 (see _read)
        for draw, model in zip(self._draws, self._models(), strict=True):
            prog["model"].write(np.ascontiguousarray(model.T, dtype=np.float32).tobytes())
            prog["colour"].value = draw.colour
            prog["body"].value = draw.body
            draw.texture.use(0)
            draw.vao.render()
        return self._read(intrinsics, far_m)

    def _read(self, intrinsics: Intrinsics, far_m: float) -> RenderBuffers:
        """Read the targets back; sky pixels (cleared to 0, body slot 0) get depth ``far``."""
        fbo = self._fbo
        fbo.read_into(self._buf_albedo, components=4, attachment=0, dtype="f1")
        fbo.read_into(self._buf_nd, components=4, attachment=1, dtype="f4")
        fbo.read_into(self._buf_seg, components=1, attachment=2, dtype="i4")
        segmentation = self._buf_seg - np.int32(1)  # the shader writes body + 1
        sky = segmentation < 0
        albedo = self._buf_albedo[:, :, :3].transpose(2, 0, 1).astype(np.float32)
        albedo *= np.float32(1.0 / 255.0)
        nd = self._buf_nd.transpose(2, 0, 1)
        depth = nd[3].copy()
        np.copyto(depth, np.float32(far_m), where=sky)
        gx, gy = intrinsics.rays
        position = np.empty((3, self.height, self.width), np.float32)
        np.multiply(gx, depth, out=position[0])
        np.multiply(gy, depth, out=position[1])
        position[2] = depth
        geometry = SurfaceGeometry(position=position, normal=np.ascontiguousarray(nd[:3]),
                                   sky=sky)
        return RenderBuffers(albedo=albedo, depth_m=depth, segmentation=segmentation,
                             geometry=geometry, renderer="gl")

    def close(self) -> None:
        """Drop this renderer's GL objects (freed at the context's next collection)."""
        self._draws = []
        self._targets, self._gl_textures = [], {}
        self._depth = self._fbo = self._white = None


if __name__ == "__main__":
    print(f"OpenGL device: {device()}")

"""The moderngl peer: the same scenes drawn by OpenGL (Mesa llvmpipe through EGL).

Used by ``tests/test_raster_peer.py`` and ``bench/render.py``. The GLSL shader
follows texfuse's conventions (SPEC section 9): per-corner UVs with origin
bottom-left (the texture is uploaded with its rows flipped, since GL's row 0 is
the bottom), ``gluPerspective`` clip space, L toward the light, Lambert plus
optional Blinn-Phong, no MSAA. Normals are computed here with numpy, apart from
texfuse's kernels.
"""

from __future__ import annotations

import numpy as np

MAX_LIGHTS = 8

VERTEX = """
#version 330
uniform mat4 mvp;
in vec3 in_pos;
in vec3 in_nrm;
in vec2 in_uv;
out vec3 v_pos;
out vec3 v_nrm;
out vec2 v_uv;
void main() {
    v_pos = in_pos;
    v_nrm = in_nrm;
    v_uv = in_uv;
    gl_Position = mvp * vec4(in_pos, 1.0);
}
"""

FRAGMENT = """
#version 330
uniform sampler2D tex;
uniform vec3 ambient;
uniform vec3 eye;
uniform float specular;
uniform float shininess;
uniform int n_dir;
uniform vec3 dir_l[8];
uniform vec3 dir_c[8];
uniform int n_pt;
uniform vec3 pt_pos[8];
uniform vec3 pt_c[8];
uniform vec3 pt_att[8];
in vec3 v_pos;
in vec3 v_nrm;
in vec2 v_uv;
out vec4 f_color;
void main() {
    vec3 n = normalize(v_nrm);
    vec3 texel = texture(tex, v_uv).rgb;
    vec3 v = normalize(eye - v_pos);
    vec3 diffuse = ambient;
    vec3 spec = vec3(0.0);
    for (int m = 0; m < n_dir + n_pt; m++) {
        vec3 l;
        vec3 c;
        if (m < n_dir) {
            l = dir_l[m];
            c = dir_c[m];
        } else {
            int p = m - n_dir;
            vec3 d = pt_pos[p] - v_pos;
            float dist = length(d);
            l = d / dist;
            c = pt_c[p] / (pt_att[p].x + pt_att[p].y * dist + pt_att[p].z * dist * dist);
        }
        float ndl = dot(n, l);
        if (ndl > 0.0) {
            diffuse += c * ndl;
            if (specular > 0.0) {
                float ndh = max(dot(n, normalize(l + v)), 0.0);
                spec += specular * c * pow(ndh, shininess);
            }
        }
    }
    f_color = vec4(clamp(texel * diffuse + spec, 0.0, 1.0), 1.0);
}
"""


def numpy_normals(vertices, faces):
    """Unit face normals (F, 3) and welded, area-weighted vertex normals (V, 3)."""
    cross = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    length = np.linalg.norm(cross, axis=1, keepdims=True)
    face_n = np.divide(cross, length, out=np.zeros_like(cross), where=length > 0)
    _, weld = np.unique(vertices, axis=0, return_inverse=True)
    weld = weld.ravel()
    acc = np.zeros((weld.max() + 1, 3))
    for k in range(3):
        np.add.at(acc, weld[faces[:, k]], cross)
    vn = acc[weld]
    vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)
    return face_n, vn


class GLPeer:
    """An EGL moderngl context; ``upload`` a mesh once, then ``draw`` it.

    Raises whatever moderngl raises when no context can be made (the callers
    turn that into a skip with the reason).
    """

    def __init__(self):
        import moderngl

        self.moderngl = moderngl
        self.ctx = moderngl.create_standalone_context(backend="egl")
        self.renderer = self.ctx.info["GL_RENDERER"]
        self.prog = self.ctx.program(vertex_shader=VERTEX, fragment_shader=FRAGMENT)
        self._fbo = None

    def upload(self, mesh, shading):
        """Vertex buffer (one vertex per face corner) and texture of a TexturedMesh."""
        v, f = np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces)
        face_n, vert_n = numpy_normals(v, f)
        normals = np.repeat(face_n[:, None, :], 3, axis=1) if shading == "flat" else vert_n[f]
        data = np.concatenate([v[f], normals, mesh.uvs], axis=2).astype(np.float32)
        vbo = self.ctx.buffer(data.tobytes())
        vao = self.ctx.vertex_array(self.prog, [(vbo, "3f 3f 2f", "in_pos", "in_nrm", "in_uv")])
        tex = np.ascontiguousarray(np.flipud(mesh.texture))  # GL row 0 is the bottom: v = 0
        texture = self.ctx.texture((tex.shape[1], tex.shape[0]), 3, tex.tobytes(), alignment=1)
        return {"vao": vao, "vbo": vbo, "texture": texture}

    def release(self, scene):
        for obj in scene.values():
            obj.release()

    def _framebuffer(self, size):
        if self._fbo is None or self._fbo.size != tuple(size):
            if self._fbo is not None:
                self._fbo.release()
            self._fbo = self.ctx.framebuffer(color_attachments=[self.ctx.renderbuffer(size, 4)],
                                             depth_attachment=self.ctx.depth_renderbuffer(size))
        return self._fbo

    def set_state(self, scene, camera, lights, size, sampling="bilinear", wrap="clamp", ambient=0.1,
                  specular=0.0, shininess=32, cull_backfaces=False):
        """Uniforms, texture filter and GL state for one view."""
        from texfuse.lights import DirectionalLight

        mgl = self.moderngl
        width, height = size
        mvp = camera.projection_matrix(width / height) @ camera.view_matrix()
        self.prog["mvp"].write(mvp.T.astype(np.float32).tobytes())  # column-major
        dirs = [l for l in lights if isinstance(l, DirectionalLight)]
        pts = [l for l in lights if not isinstance(l, DirectionalLight)]

        def pad(rows):
            out = np.zeros((MAX_LIGHTS, 3), np.float32)
            if rows:
                out[:len(rows)] = rows
            return out.tobytes()

        self.prog["n_dir"].value = len(dirs)
        self.prog["n_pt"].value = len(pts)
        for name, rows in (("dir_l", [l.to_light for l in dirs]), ("dir_c", [l.color * l.intensity for l in dirs]),
                           ("pt_pos", [l.position for l in pts]), ("pt_c", [l.color * l.intensity for l in pts]),
                           ("pt_att", [l.attenuation for l in pts])):
            if name in self.prog:
                self.prog[name].write(pad(rows))
        self.prog["ambient"].value = tuple(np.broadcast_to(np.asarray(ambient, float), (3,)))
        for name, value in (("eye", tuple(camera.eye)), ("specular", float(specular)),
                            ("shininess", float(shininess))):
            if name in self.prog:
                self.prog[name].value = value
        tex = scene["texture"]
        flt = mgl.LINEAR if sampling == "bilinear" else mgl.NEAREST
        tex.filter = (flt, flt)
        tex.repeat_x = tex.repeat_y = wrap == "repeat"
        tex.use(0)
        self.ctx.enable(mgl.DEPTH_TEST)
        if cull_backfaces:
            self.ctx.enable(mgl.CULL_FACE)
        else:
            self.ctx.disable(mgl.CULL_FACE)

    def draw(self, scene, size, background=(0, 0, 0)):
        """Clear, draw, finish and read back: (H, W, 3) uint8 and the (H, W) bool coverage."""
        fbo = self._framebuffer(size)
        fbo.use()
        bg = np.asarray(background, float) / 255.0
        fbo.clear(bg[0], bg[1], bg[2], 0.0, depth=1.0)
        scene["vao"].render(self.moderngl.TRIANGLES)
        self.ctx.finish()
        width, height = size
        raw = np.frombuffer(fbo.read(components=4, alignment=1), np.uint8).reshape(height, width, 4)
        raw = raw[::-1]  # GL rows are bottom-up
        return raw[:, :, :3].copy(), raw[:, :, 3] > 0

    def render(self, mesh, camera, lights, size, shading="smooth", background=(0, 0, 0), **state):
        """Upload, set the state, draw and release: one image and its coverage."""
        scene = self.upload(mesh, shading)
        try:
            self.set_state(scene, camera, lights, size, **state)
            return self.draw(scene, size, background)
        finally:
            self.release(scene)

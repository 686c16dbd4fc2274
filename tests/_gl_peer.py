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

from naive_raster import naive_corner_normals, naive_normals  # the reference normals, one definition for both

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

# Light counts and the specular switch are compile-time constants (one program per
# combination): llvmpipe runs loops with a uniform bound several times slower.
FRAGMENT = """
#version 330
#define N_DIR {n_dir}
#define N_PT {n_pt}
#define SPECULAR {specular}
uniform sampler2D tex;
uniform vec3 ambient;
uniform vec3 eye;
uniform float specular;
uniform float shininess;
uniform vec3 dir_l[N_DIR + 1];
uniform vec3 dir_c[N_DIR + 1];
uniform vec3 pt_pos[N_PT + 1];
uniform vec3 pt_c[N_PT + 1];
uniform vec3 pt_att[N_PT + 1];
in vec3 v_pos;
in vec3 v_nrm;
in vec2 v_uv;
out vec4 f_color;

void light(vec3 n, vec3 l, vec3 c, vec3 v, inout vec3 diffuse, inout vec3 spec) {{
    float ndl = dot(n, l);
    if (ndl > 0.0) {{
        diffuse += c * ndl;
#if SPECULAR
        float ndh = max(dot(n, normalize(l + v)), 0.0);
        spec += specular * c * pow(ndh, shininess);
#endif
    }}
}}

void main() {{
    vec3 n = normalize(v_nrm);
    vec3 texel = texture(tex, v_uv).rgb;
    vec3 v = normalize(eye - v_pos);
    vec3 diffuse = ambient;
    vec3 spec = vec3(0.0);
    for (int m = 0; m < N_DIR; m++) {{
        light(n, dir_l[m], dir_c[m], v, diffuse, spec);
    }}
    for (int p = 0; p < N_PT; p++) {{
        vec3 d = pt_pos[p] - v_pos;
        float dist = length(d);
        vec3 c = pt_c[p] / (pt_att[p].x + pt_att[p].y * dist + pt_att[p].z * dist * dist);
        light(n, d / dist, c, v, diffuse, spec);
    }}
    f_color = vec4(clamp(texel * diffuse + spec, 0.0, 1.0), 1.0);
}}
"""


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
        self._programs = {}
        self._fbo = None

    def program(self, n_dir, n_pt, specular):
        """The shader program for these light counts (compiled once)."""
        key = (n_dir, n_pt, bool(specular))
        if key not in self._programs:
            self._programs[key] = self.ctx.program(
                vertex_shader=VERTEX, fragment_shader=FRAGMENT.format(n_dir=n_dir, n_pt=n_pt, specular=int(key[2])))
        return self._programs[key]

    def upload(self, mesh, shading, normals=None, crease_angle=30.0):
        """Vertex buffer (one vertex per face corner) and texture of a TexturedMesh.

        ``normals`` (F, 3, 3): the corner normals to draw with (a file's own);
        else the reference normals of ``shading`` with ``crease_angle``.
        """
        v, f = np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces)
        if normals is None:
            face_n, _ = naive_normals(v, f)
            normals = (np.repeat(face_n[:, None, :], 3, axis=1) if shading == "flat"
                       else naive_corner_normals(v, f, crease_angle))
        data = np.concatenate([v[f], normals, mesh.uvs], axis=2).astype(np.float32)
        vbo = self.ctx.buffer(data.tobytes())
        tex = np.ascontiguousarray(np.flipud(mesh.texture))  # GL row 0 is the bottom: v = 0
        texture = self.ctx.texture((tex.shape[1], tex.shape[0]), 3, tex.tobytes(), alignment=1)
        return {"vao": None, "vbo": vbo, "texture": texture}

    def release(self, scene):
        for obj in scene.values():
            if obj is not None:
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
        dirs = [l for l in lights if isinstance(l, DirectionalLight)]
        pts = [l for l in lights if not isinstance(l, DirectionalLight)]
        prog = self.program(len(dirs), len(pts), specular > 0)
        if scene["vao"] is not None:
            scene["vao"].release()
        scene["vao"] = self.ctx.vertex_array(prog, [(scene["vbo"], "3f 3f 2f", "in_pos", "in_nrm", "in_uv")])
        mvp = camera.projection_matrix(width / height) @ camera.view_matrix()
        prog["mvp"].write(mvp.T.astype(np.float32).tobytes())  # column-major

        def pad(rows, length):  # the driver may drop unused trailing elements
            out = np.zeros((max(length, len(rows)), 3), np.float32)
            if rows:
                out[:len(rows)] = rows
            return out[:length].tobytes()

        for name, rows in (("dir_l", [l.to_light for l in dirs]), ("dir_c", [l.color * l.intensity for l in dirs]),
                           ("pt_pos", [l.position for l in pts]), ("pt_c", [l.color * l.intensity for l in pts]),
                           ("pt_att", [l.attenuation for l in pts])):
            if name in prog:
                prog[name].write(pad(rows, prog[name].array_length))
        prog["ambient"].value = tuple(np.broadcast_to(np.asarray(ambient, float), (3,)))
        for name, value in (("eye", tuple(camera.eye)), ("specular", float(specular)),
                            ("shininess", float(shininess))):
            if name in prog:
                prog[name].value = value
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

    def render(self, mesh, camera, lights, size, shading="smooth", background=(0, 0, 0), normals=None,
               crease_angle=30.0, **state):
        """Upload, set the state, draw and release: one image and its coverage."""
        scene = self.upload(mesh, shading, normals, crease_angle)
        try:
            self.set_state(scene, camera, lights, size, **state)
            return self.draw(scene, size, background)
        finally:
            self.release(scene)

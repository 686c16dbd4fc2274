"""Render a mesh file under lights on the CPU (no OpenGL).

Examples:
  texfuse render model.glb -o out.png --light dir:1,-1,-1 --light point:0,2,3
  texfuse render model.obj -o out.png --shading flat --size 1024x768 --per-light

A light is dir:X,Y,Z (travelling along X,Y,Z) or point:X,Y,Z (at X,Y,Z), with
optional :color=R,G,B (0..1) and :intensity=I. Without --light, one light
dir:-1,-1,-1 is used. A model without UVs or texture is drawn in flat grey.
The camera frames the whole model unless --eye is given (write a leading
minus as --eye=-3,2,4).
"""

from __future__ import annotations

import logging

import numpy as np

log = logging.getLogger("texfuse")

DEFAULT_LIGHT = "dir:-1,-1,-1"


def _floats(text, n, name):
    from ..errors import TexfuseError

    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        values = []
    if len(values) != n:
        raise TexfuseError(f"--{name} '{text}' must be {n} numbers separated by commas")
    return values


def add_shading_arguments(parser) -> None:
    """The shading and sampling options ``render`` and ``run`` share (``parser`` may be an argument group)."""
    parser.add_argument("--shading", choices=("smooth", "flat"), default="smooth", help="default smooth")
    parser.add_argument("--sampling", choices=("bilinear", "nearest"), default="bilinear", help="default bilinear")
    parser.add_argument("--wrap", choices=("clamp", "repeat"), default="clamp", help="default clamp")
    parser.add_argument("--ambient", type=float, default=0.1, help="ambient light (default 0.1)")
    parser.add_argument("--specular", type=float, default=0.0, help="Blinn-Phong weight (default 0: off)")
    parser.add_argument("--shininess", type=float, default=32.0, help="Blinn-Phong exponent (default 32)")
    parser.add_argument("--ssaa", type=int, default=1, help="supersampling factor (default 1)")
    parser.add_argument("--cull", action="store_true", help="skip back faces")


def add_arguments(parser) -> None:
    parser.add_argument("model", help="mesh file: OBJ, PLY, STL, OFF, GLB / glTF")
    parser.add_argument("-o", "--output", required=True, help="output image (.png, .jpg, .tif, .bmp)")
    parser.add_argument("--light", action="append", default=None, metavar="SPEC",
                        help=f"a light, repeatable (default {DEFAULT_LIGHT})")
    parser.add_argument("--size", default="1024x1024", help="W x H, default 1024x1024")
    parser.add_argument("--background", default="0,0,0", help="R,G,B in 0..255, default 0,0,0")
    add_shading_arguments(parser)
    parser.add_argument("--texture", help="image to use as the texture (the model must have UVs)")
    parser.add_argument("--eye", help="camera position X,Y,Z (default: framed)")
    parser.add_argument("--target", help="point looked at X,Y,Z (default: the model's centre)")
    parser.add_argument("--fov", type=float, default=45.0, help="vertical field of view in degrees")
    parser.add_argument("--per-light", action="store_true",
                        help="also write one image per light, OUTPUT_light1.png, ... (paper Fig. 11-13)")


def _textured(mesh, texture_path):
    from ..errors import TexfuseError
    from ..mesh import TexturedMesh

    texture = mesh.texture
    if texture_path is not None:
        from ..images import load_images, to_rgb8

        if mesh.uvs is None:
            raise TexfuseError(f"--texture '{texture_path}': model has no UVs to map it with")
        texture = to_rgb8(load_images([texture_path], allow_single=True)[0])
    if mesh.uvs is None or texture is None:
        log.info("render: model has no UVs or texture; drawing it in flat grey")
        return TexturedMesh(mesh.vertices, mesh.faces, np.zeros((len(mesh.faces), 3, 2)),
                            np.full((1, 1, 3), 200, np.uint8))
    return TexturedMesh(mesh.vertices, mesh.faces, mesh.uvs, texture)


def run(args) -> int:
    from .. import load_mesh
    from .._io import check_output_path, image_format, save_image
    from ..camera import Camera
    from ..lights import parse_light
    from ..raster import parse_size, render, render_per_light
    from ._progress import CliProgress

    out = check_output_path(args.output, "output image")
    image_format(out, "output image")
    size = parse_size(args.size)
    lights = [parse_light(spec) for spec in (args.light or [DEFAULT_LIGHT])]
    background = _floats(args.background, 3, "background")
    progress = CliProgress(args.quiet)
    with progress.stage("load mesh"):
        mesh = _textured(load_mesh(args.model), args.texture)
    if args.eye is not None:
        target = _floats(args.target, 3, "target") if args.target else \
            (mesh.vertices.min(axis=0) + mesh.vertices.max(axis=0)) / 2
        eye = np.array(_floats(args.eye, 3, "eye"))
        dist = np.linalg.norm(eye - np.asarray(target)) + np.ptp(mesh.vertices, axis=0).max()
        camera = Camera(eye, target, fov_y_deg=args.fov, near=max(1e-3, dist * 1e-4), far=4 * dist)
    else:
        camera = Camera.frame(mesh, fov_y_deg=args.fov, aspect=size[0] / size[1])
    options = dict(size=size, shading=args.shading, sampling=args.sampling, wrap=args.wrap,
                   ambient=args.ambient, specular=args.specular, shininess=args.shininess,
                   background=background, cull_backfaces=args.cull, ssaa=args.ssaa)
    if args.per_light:
        images = render_per_light(mesh, camera, lights, progress=progress, **options)
        for name, image in images.items():
            if name != "all":
                path = save_image(out.with_name(f"{out.stem}_{name}{out.suffix}"), image)
                log.info("wrote %s", path)
        image = images["all"]
    else:
        image = render(mesh, camera, lights, progress=progress, **options)
    save_image(out, image)
    log.info("wrote %s", out)
    return 0


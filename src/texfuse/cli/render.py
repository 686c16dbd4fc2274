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

from ..params import RenderParams
from ._params import add_run_option, add_stage_options, given_options, specs_of

log = logging.getLogger("texfuse")

DEFAULT_LIGHT = "dir:-1,-1,-1"
#: the image size of ``texfuse render``
RENDER_SIZE = (1024, 1024)


def _floats(text, n, name):
    from ..errors import TexfuseError
    from ..geometry import MAX_COORDINATE

    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        values = []
    if len(values) != n or not all(np.isfinite(values)):
        raise TexfuseError(f"--{name} '{text}' must be {n} finite numbers separated by commas")
    if max(map(abs, values)) > MAX_COORDINATE:  # before numpy overflows on it, with a warning
        raise TexfuseError(f"--{name} '{text}' is too far out (coordinates at most {MAX_COORDINATE:.0e})")
    return values


def add_arguments(parser) -> None:
    parser.add_argument("model", help="mesh file: OBJ, PLY, STL, OFF, GLB / glTF")
    parser.add_argument("-o", "--output", required=True, help="output image (.png, .jpg, .tif, .bmp)")
    group = add_stage_options(parser, "render", RenderParams, defaults={"size": RENDER_SIZE})
    add_run_option(group, "light", DEFAULT_LIGHT)
    parser.add_argument("--texture", help="image to use as the texture (the model must have UVs)")
    parser.add_argument("--eye", help="camera position X,Y,Z (default: framed)")
    parser.add_argument("--target", help="point looked at X,Y,Z, with --eye (default: the model's centre)")
    parser.add_argument("--fov", type=float, default=45.0, help="vertical field of view in degrees (default 45)")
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
                            np.full((1, 1, 3), 200, np.uint8), normals=mesh.normals)
    return TexturedMesh(mesh.vertices, mesh.faces, mesh.uvs, texture, normals=mesh.normals)


def _outputs(out, n_lights, per_light):
    """Every image this command writes."""
    names = [out]
    if per_light:
        names += [out.with_name(f"{out.stem}_light{k + 1}{out.suffix}") for k in range(n_lights)]
    return names


def _camera_options(args):
    """(eye, target) of --eye and --target, None when not given; --fov checked too; before the model loads."""
    from ..errors import TexfuseError

    if args.target is not None and args.eye is None:
        raise TexfuseError("--target needs --eye (without --eye the camera frames the whole model)")
    if not (np.isfinite(args.fov) and 0 < args.fov < 180):
        raise TexfuseError(f"--fov must be a number of degrees in (0, 180), got {args.fov:g}")
    eye = None if args.eye is None else np.array(_floats(args.eye, 3, "eye"))
    target = None if args.target is None else _floats(args.target, 3, "target")
    return eye, target


def run(args) -> int:
    from .. import load_mesh
    from .._io import check_output_path, image_format, save_image
    from ..camera import Camera
    from ..config import light
    from ..outputs import referenced_files, refuse_overwriting_inputs
    from ..raster import render, render_per_light
    from ._progress import CliProgress

    options = given_options(args, specs_of(RenderParams, extra=("light",)))
    lights = [light(spec) for spec in options.pop("light", None) or [DEFAULT_LIGHT]]
    params = RenderParams(**{"size": RENDER_SIZE, **options})
    eye, target = _camera_options(args)
    out = check_output_path(args.output, "output image")
    image_format(out, "output image")
    progress = CliProgress(args.quiet)
    with progress.stage("load mesh"):
        mesh = load_mesh(args.model)
    inputs = [args.model, args.texture, *referenced_files(args.model)]
    for name in _outputs(out, len(lights), args.per_light):
        refuse_overwriting_inputs(name, inputs, "output image")
    mesh = _textured(mesh, args.texture)
    size = params.size
    if eye is not None:
        if target is None:
            target = (mesh.vertices.min(axis=0) + mesh.vertices.max(axis=0)) / 2
        dist = np.linalg.norm(eye - np.asarray(target)) + np.ptp(mesh.vertices, axis=0).max()
        camera = Camera(eye, target, fov_y_deg=args.fov, near=max(1e-3, dist * 1e-4), far=4 * dist)
    else:
        camera = Camera.frame(mesh, fov_y_deg=args.fov, aspect=size[0] / size[1])
    if args.per_light:
        images = render_per_light(mesh, camera, lights, progress=progress, **params.kwargs())
        for name, image in images.items():
            if name != "all":
                path = save_image(out.with_name(f"{out.stem}_{name}{out.suffix}"), image)
                log.info("wrote %s", path)
        image = images["all"]
    else:
        image = render(mesh, camera, lights, progress=progress, **params.kwargs())
    save_image(out, image)
    log.info("wrote %s", out)
    return 0

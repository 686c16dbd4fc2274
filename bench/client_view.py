"""The demo's model as a client sees it: its GLB drawn by OpenGL (Mesa llvmpipe) from the file alone.

The GLB is read with struct and numpy only (``tests/naive_raster.read_glb``: the
file's positions, NORMALs, TEXCOORD_0 and embedded PNG, no texfuse code), and
drawn by the moderngl peer of the tests (``tests/_gl_peer.py``) with the
file's own normals, the way three.js or Blender would shade it. Beside it,
``texfuse.render`` of the same folder's model under the same camera and lights.

Run:  python bench/client_view.py [--folder demo-out] [--picture docs/demo_glb_llvmpipe.png]
Prints how closely the two agree (the share of pixels within 2 levels, the
mean difference) and writes the side-by-side picture.
"""

from __future__ import annotations

import argparse
import io
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def main() -> None:
    from PIL import Image, ImageDraw, ImageFont

    import naive_raster as nr
    import texfuse
    from _gl_peer import GLPeer
    from texfuse.cli import main as cli

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--folder", type=Path, default=None, help="a texfuse output folder (default: run the demo)")
    ap.add_argument("--picture", type=Path, default=None)
    ap.add_argument("--size", type=int, default=512)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.folder
        if folder is None:
            folder = Path(tmp) / "demo"
            assert cli(["demo", "-o", str(folder), "-q"]) == 0
        g = nr.read_glb(folder / "model.glb")
        idx = g["indices"]
        uv = np.column_stack([g["texcoord"][:, 0], 1.0 - g["texcoord"][:, 1]])  # glTF's v runs down
        texture = np.asarray(Image.open(io.BytesIO(g["png"])).convert("RGB"))
        from_file = texfuse.TexturedMesh(g["position"], idx, uv[idx], texture)
        ours_mesh = texfuse.load_mesh(folder / "model.glb")
        size = (args.size, args.size)
        camera = texfuse.Camera.frame(from_file, aspect=1.0)
        lights = [texfuse.raster.parse_light(s) for s in texfuse.config.DEFAULT_LIGHTS]
        textured = texfuse.TexturedMesh(ours_mesh.vertices, ours_mesh.faces, ours_mesh.uvs, ours_mesh.texture,
                                        normals=ours_mesh.normals)
        ours, depth = texfuse.render(textured, camera, lights, size=size, return_depth=True)
        peer = GLPeer()
        theirs, covered = peer.render(from_file, camera, lights, size, normals=g["normal"][idx])
    both = np.isfinite(depth) & covered
    diff = np.abs(ours.astype(int) - theirs.astype(int)).max(axis=2)[both]
    print(f"{folder / 'model.glb'}: {len(idx)} faces, NORMAL {'present' if g['normal'] is not None else 'MISSING'}")
    print(f"llvmpipe from the file's own normals vs texfuse.render: {np.mean(diff <= 2) * 100:.3f} % of "
          f"{both.sum()} pixels within 2 levels, mean difference {diff.mean():.3f} levels; coverage differs at "
          f"{np.mean(np.isfinite(depth) != covered) * 100:.3f} % of the pixels")
    if args.picture is not None:
        font = ImageFont.load_default(size=16)
        sheet = Image.new("RGB", (2 * args.size + 30, args.size + 40), "white")
        draw = ImageDraw.Draw(sheet)
        for k, (img, title) in enumerate(((theirs, "OpenGL (llvmpipe) from model.glb's own normals"),
                                          (ours, "texfuse.render"))):
            x = 10 + k * (args.size + 10)
            sheet.paste(Image.fromarray(img), (x, 32))
            draw.text((x + args.size / 2, 8), title, fill="black", font=font, anchor="ma")
        sheet.save(args.picture)
        print(f"wrote {args.picture}")


if __name__ == "__main__":
    main()

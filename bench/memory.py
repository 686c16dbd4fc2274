"""Peak memory of ``texfuse run`` against ``texfuse.fuse`` on the same inputs (issue 8, item 7).

Each measurement runs in a child process of its own and reads the kernel's
high-water mark of its resident memory (VmHWM), so nothing of another step
counts. The peer is texfuse's own fusion: the whole job (fusion, mapping,
rendering, metrics, report) should cost little more memory than the fusion.

Run:  python bench/memory.py [--size 4096] [--inputs 2]
Prints the peak of each step, the ratio run / fuse, the metrics' peak beside
the segmentation's, and the size of report.html.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, sys, time
import numpy as np
from PIL import Image

def hwm():
    for line in open('/proc/self/status'):
        if line.startswith('VmHWM:'):
            return int(line.split()[1]) / 1024

what, folder, size, k = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
paths = [f"{folder}/in{i}.png" for i in range(k)]
import texfuse

def step(images, out):
    if what == "fuse":
        texfuse.fuse(images)
    elif what == "segment":
        texfuse.segment(texfuse.to_gray(images[0]))
    elif what == "metrics":
        texfuse.fusion_metrics(images, images[0])
    else:
        texfuse.run(images, texfuse.primitive("torus"), out, overwrite=True)

images = texfuse.load_images(paths)
step([im[:48, :48] for im in images], f"{folder}/warm-{what}")  # load every library first: they are not working memory
base = hwm()
t = time.perf_counter()
step(images, f"{folder}/out")
print(json.dumps({"peak": hwm(), "inputs": base, "seconds": time.perf_counter() - t}))
"""


def make_inputs(folder: Path, size: int, k: int) -> None:
    import numpy as np
    from PIL import Image

    from texfuse.data import focus_stack, photo

    tile = photo("astronaut", 512)
    for i, img in enumerate(focus_stack(tile, k)):
        reps = (size // 512 + 1, size // 512 + 1, 1)
        Image.fromarray(np.ascontiguousarray(np.tile(img, reps)[:size, :size])).save(folder / f"in{i}.png",
                                                                                    compress_level=1)


def measure(what: str, folder: Path, size: int, k: int) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, what, str(folder), str(size), str(k)], capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=4096)
    ap.add_argument("--inputs", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        make_inputs(folder, args.size, args.inputs)
        measure("fuse", folder, 64 if args.size > 64 else args.size, args.inputs)  # warm the numba cache
        print(f"== {args.size} x {args.size}, {args.inputs} RGB inputs; peak resident memory (VmHWM) per child ==")
        got = {}
        for what in ("segment", "metrics", "fuse", "run"):
            got[what] = r = measure(what, folder, args.size, args.inputs)
            print(f"{what:<8} peak {r['peak']:8.0f} MiB  (inputs, interpreter and libraries {r['inputs']:6.0f} MiB; "
                  f"working memory {r['peak'] - r['inputs']:6.0f} MiB)  {r['seconds']:6.2f} s")
        work = {k: max(1.0, v["peak"] - v["inputs"]) for k, v in got.items()}
        print(f"ratio run / fuse: peak {got['run']['peak'] / got['fuse']['peak']:.2f} x, "
              f"working memory {work['run'] / work['fuse']:.2f} x; "
              f"metrics / segmentation working memory: "
              f"{work['metrics'] / work['segment']:.2f} x")
        html = folder / "out" / "report.html"
        print(f"report.html: {html.stat().st_size / 2**20:.2f} MiB")


if __name__ == "__main__":
    main()

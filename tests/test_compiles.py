"""What a first run compiles: every kernel and helper once, for one signature.

numba compiles a function again for each new argument type, and a literal
constant is a type of its own (``f(x, 0)`` and ``f(x, j)`` are two compiles):
each costs a first run 30-150 ms. The demo's fusion and mesh side must not
compile any of texfuse's kernels twice, and the kernels the compile-ahead
process compiles by their types (``texfuse._ahead.BACKWARDS``) must be
compiled for the types the run calls them with.
"""

import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1", reason="nothing compiles without the JIT")

SCRIPT = """
import importlib, pkgutil, sys
import numba
import texfuse._kernels as kernels
from texfuse import fuse
from texfuse._ahead import _mesh_side
from texfuse.data import demo_images
from texfuse.lights import parse_light
from texfuse.params import MappingParams, MeshParams, RenderParams
from texfuse.pipeline import DEFAULT_LIGHTS, check_mesh, load_object

mesh = load_object(MeshParams(primitive="torus"))
check_mesh(mesh)
fuse(demo_images(128, 3))
out = sys.stdout
_mesh_side(mesh, MappingParams(), RenderParams(size=(64, 64)), [parse_light(x) for x in DEFAULT_LIGHTS])
sys.stdout = out
used = 0
for info in pkgutil.iter_modules(kernels.__path__):
    module = importlib.import_module(f"texfuse._kernels.{info.name}")
    for name, obj in vars(module).items():
        if isinstance(obj, numba.core.registry.CPUDispatcher) and obj.__module__ == module.__name__:
            used += bool(obj.signatures)
            if len(obj.signatures) > 1:
                print("TWICE", info.name, name, *obj.signatures, sep="\\n    ")
from texfuse._ahead import BACKWARDS, listed_types
for module, name, types in BACKWARDS:  # compiled ahead for the types the run then calls them with
    dispatcher = getattr(importlib.import_module(f"texfuse._kernels.{module}"), name)
    if dispatcher.signatures != [listed_types(types)]:
        print("NOT AS LISTED", module, name, *dispatcher.signatures, sep="\\n    ")
print("USED", used)
"""


def test_the_demo_compiles_each_kernel_for_one_signature(tmp_path):
    # an empty cache: with the kernels loaded from it, their helpers are not compiled, nor checked
    done = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=900,
                          env=dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path), NUMBA_CACHE_DIR=str(tmp_path)))
    assert done.returncode == 0, done.stderr
    assert "TWICE" not in done.stdout, done.stdout
    assert "NOT AS LISTED" not in done.stdout, done.stdout
    assert int(done.stdout.split("USED")[-1]) > 80, done.stdout  # the listing saw the kernels and helpers

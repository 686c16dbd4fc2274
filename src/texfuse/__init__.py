"""texfuse: fuse texture images, map them onto a triangle mesh, render under lights.

The public API of SPEC section 10. Names are imported from their stage module
on first use, so ``import texfuse`` stays light (numba, trimesh and matplotlib
load only when a stage needs them).
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# public name -> module that defines it
_API = {
    "TexfuseError": "errors",
    # stage 0-4: images
    "load_images": "images",
    "to_gray": "images",
    "variance_fuse": "pixel_fusion",
    "segment": "segmentation",
    "Segmentation": "segmentation",
    "glcm_features": "glcm",
    "GLCMFeatures": "glcm",
    "fuse": "fusion",
    "FusionResult": "fusion",
    # stage 5-6: mesh
    "Mesh": "mesh",
    "TexturedMesh": "mesh",
    "load_mesh": "mesh",
    "primitive": "mesh",
    "map_texture": "mapping",
    "MappingReport": "mapping",
    "export_glb": "export",
    "export_obj": "export",
    # stage 7: render
    "Camera": "camera",
    "DirectionalLight": "lights",
    "PointLight": "lights",
    "render": "raster",
}

__all__ = sorted(_API) + ["__version__"]


def __getattr__(name):
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'texfuse' has no attribute '{name}'")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__

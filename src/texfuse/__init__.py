"""texfuse: fuse texture images, map them onto a triangle mesh, render under lights.

The public API of SPEC section 10. Names are imported from their stage module
on first use, so ``import texfuse`` stays light (numba, trimesh and matplotlib
load only when a stage needs them).
"""

from __future__ import annotations

import importlib
import logging

__version__ = "0.1.0"

# the library never prints: its log goes nowhere until the application configures logging
logging.getLogger(__name__).addHandler(logging.NullHandler())

# public name -> module that defines it
_API = {
    "TexfuseError": "errors",
    # stage 0-4: images
    "load_images": "images",
    "to_gray": "images",
    "gray_u8": "images",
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
    "render_per_light": "raster",
    # the whole job, parameters, metrics
    "run": "pipeline",
    "FusionParams": "params",
    "MappingParams": "params",
    "RenderParams": "params",
    "fusion_metrics": "metrics",
    "run_batch": "batch",
    "read_manifest": "batch",
}

#: submodules reachable as attributes after ``import texfuse`` (``texfuse.metrics.qabf``)
_MODULES = ("images", "pixel_fusion", "segmentation", "glcm", "region_fusion", "fusion", "mesh", "charts",
            "mapping", "export", "camera", "lights", "raster", "metrics", "params", "config", "pipeline",
            "baselines", "align", "batch", "geometry")

__all__ = sorted(_API) + ["__version__"]


def __getattr__(name):
    if name in _MODULES:
        return importlib.import_module(f".{name}", __name__)
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'texfuse' has no attribute '{name}'")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__

"""VAO++ (volumetric ambient occlusion, Bokšanský et al., EGSR 2017) for Blender.

The package imports no bpy: ``core`` is pure numpy, ``exr`` and ``cli`` add OpenImageIO
(imported lazily), ``gpu`` and ``blender`` are imported only inside Blender. The extension's
entry point is the repo root's ``__init__.py``.
"""

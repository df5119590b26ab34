# VAO++ (volumetric ambient occlusion) for Blender: extension entry point.
# SPDX-License-Identifier: GPL-3.0-or-later
from .vaopp_addon.blender import register, unregister

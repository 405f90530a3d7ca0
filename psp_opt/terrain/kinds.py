"""The names of the generated terrain kinds, without numpy (the command line's choices).

:func:`psp_opt.terrain.generators.make_terrain` builds each of them; the ``psp`` parser reads
:data:`TERRAIN_KINDS` from here so that ``psp --help`` does not import numpy.
"""

TERRAIN_KINDS = ("flat", "stairs", "convex", "concave", "inclined", "circular")
"""The kinds :func:`psp_opt.terrain.generators.make_terrain` accepts."""

"""Section CFD of the rear wing: the design's multi-element root section over the moving ground,
meshed by gmsh and solved by OpenFOAM's simpleFoam (k-omega SST), forces per element.

``section`` builds the 2-D geometry (the wing's from the lattice's element layout and the STL
export's section shape; NACA 0012 for validation); ``mesh`` the gmsh mesh with its
boundary-layer cells; ``foam`` the OpenFOAM case, the processes and their logs; ``run`` one
cached, convergence-checked run; ``plots`` the pressure plots.  docs/cfd.md has the set-up and
its validation.
"""
from winglap._lazy import exports

_EXPORTS = {
    "Section": ".section",
    "wing_section": ".section",
    "naca0012_section": ".section",
    "contour_section": ".section",
    "outline_from_contour": ".section",
    "MESH_LEVELS": ".mesh",
    "MeshError": ".mesh",
    "CFDError": ".foam",
    "NotConverged": ".run",
    "run_section": ".run",
    "run_design": ".run",
    "openfoam_available": ".foam",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)

"""Regenerate the shipped sample meshes (python meshes/make_meshes.py)."""

from pathlib import Path

import polymech as pm
from polymech import meanfield as mf

HERE = Path(__file__).parent

MESHES = {
    "hexagonal_2x2.vtu": lambda: pm.generate.hexagonal(2, 2),
    "hexagonal_8x8.vtu": lambda: pm.generate.hexagonal(8, 8),
    "hexagonal_32x32.vtu": lambda: pm.generate.hexagonal(32, 32),
    "tilted_8x8_t0.3.vtu": lambda: pm.generate.tilted(8, 8, 0.3),
    "phi_8x8_p4.2_phi2.2.vtu": lambda: pm.generate.phi_lattice(
        8, 8, 2.2, *(float(mf.compatible_shape(4.2, 2.2, -1)[k]) for k in ("h", "w"))),
    "voronoi_100_s1.vtu": lambda: pm.generate.voronoi(100, seed=1),
    "voronoi_1000_s1.vtu": lambda: pm.generate.voronoi(1000, seed=1),
}


def main():
    for name, make in MESHES.items():
        mesh = make().validate()
        pm.write_mesh(mesh, HERE / name)
        print(f"{name}: {mesh.n_cells} cells, {mesh.n_vertices} vertices")


if __name__ == "__main__":
    main()

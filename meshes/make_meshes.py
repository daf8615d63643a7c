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


def voronoi_label_image(n=60, shape=(180, 240), seed=3):
    """A synthetic segmentation: every pixel labelled by its nearest of n random seeds,
    a background band along the top (label 0)."""
    import numpy as np
    from scipy.spatial import cKDTree

    H, W = shape
    rng = np.random.default_rng(seed)
    seeds = rng.uniform([0, 0], [H, W], size=(n, 2))
    ii, jj = np.mgrid[0:H, 0:W]
    _, lab = cKDTree(seeds).query(np.column_stack([ii.ravel() + 0.5, jj.ravel() + 0.5]))
    lab = (lab + 1).reshape(H, W).astype(np.int16)
    lab[:12, :] = 0
    return lab


def main():
    import numpy as np

    from polymech.io.labels import labels_to_mesh

    for name, make in MESHES.items():
        mesh = make().validate()
        pm.write_mesh(mesh, HERE / name)
        print(f"{name}: {mesh.n_cells} cells, {mesh.n_vertices} vertices")
    lab = voronoi_label_image()
    np.save(HERE / "labels_voronoi.npy", lab)
    patch, info = labels_to_mesh(lab)
    pm.write_mesh(patch.validate(), HERE / "patch_from_labels.vtu")
    print(f"patch_from_labels.vtu: {patch.n_cells} cells (dropped {info['dropped']})")


if __name__ == "__main__":
    main()

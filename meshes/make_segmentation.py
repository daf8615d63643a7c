"""Regenerate the shipped segmentation example (python meshes/make_segmentation.py).

``tissue_membrane.png``: a rasterised noisy Voronoi tissue — 250 Lloyd-relaxed cells in
512 × 512 pixels whose boundaries wiggle by ~2 px (a smooth random displacement), drawn as a
binary membrane image (membrane 255, 2 px wide, on cells 0), the style Tissue Analyzer and
EpySeg write. Deterministic (seed 11).
"""

from pathlib import Path

import numpy as np

from polymech.io.synthetic import render, synthetic_tissue

HERE = Path(__file__).parent


def main():
    import imageio.v3 as iio

    from polymech.io.labels import image_to_mesh

    lab = synthetic_tissue(250, (512, 512), seed=11, wiggle=2.0)
    img = (render(lab, "membrane", width=2) * 255).astype(np.uint8)
    iio.imwrite(HERE / "tissue_membrane.png", img)
    mesh, info = image_to_mesh(img)
    print(f"tissue_membrane.png: {img.shape[0]}x{img.shape[1]} px, {mesh.n_cells} cells, "
          f"{mesh.n_vertices} vertices, mean cell area {info['mean_area_px']:.1f} px^2")


if __name__ == "__main__":
    main()

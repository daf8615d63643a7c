import numpy as np
import pytest

import polymech as pm


@pytest.fixture(autouse=True, scope="session")
def _one_blas_thread():
    """Tests are many small problems on a 2-core machine: one BLAS/MKL thread each is faster
    than two fighting (a 280×280 eigh: 0.02 s against 0.6 s under load) and deterministic."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        yield


def random_model(mesh, seed=0, tension=True):
    """Vertex model with random per-cell parameters and (optionally) per-edge tension."""
    rng = np.random.default_rng(seed)
    C = mesh.n_cells
    terms = [pm.AreaElasticity(rng.uniform(0.5, 2.0, C), rng.uniform(0.6, 1.4, C)),
             pm.PerimeterElasticity(rng.uniform(0.05, 1.0, C), rng.uniform(2.0, 4.0, C))]
    if tension:
        terms.append(pm.LineTension(rng.uniform(-0.2, 0.3, mesh.topology.edges.n)))
    return pm.Model(mesh, terms)


def sheared(mesh, F):
    F = np.asarray(F, dtype=float)
    return mesh.with_geometry(mesh.vertices @ F.T, mesh.box @ F.T)


@pytest.fixture
def disordered():
    """A 30-cell periodic Voronoi mesh in a tilted, stretched box."""
    return sheared(pm.generate.voronoi(30, seed=3), [[1.0, 0.3], [0.1, 1.1]])

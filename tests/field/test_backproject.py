import numpy as np
import trimesh

from crosslift.core.geometry import tangent_basis
from crosslift.field.backproject import back_project, gaussian_weights, project_tangent
from crosslift.field.directions import ImageDirections
from crosslift.mesh.load import from_arrays
from crosslift.views.cameras import Camera, canonical_views, look_at
from crosslift.views.raycast import Raycaster


def _sphere():
    s = trimesh.creation.icosphere(3)
    return from_arrays(s.vertices * 2.0 + [1, 2, 3], s.faces)


def test_back_projected_direction_reprojects_onto_image_direction():
    m = _sphere()
    rng = np.random.default_rng(0)
    basis = tangent_basis(m.V, m.F)
    for cam in canonical_views(m.V, 96)[:3]:
        r = Raycaster(m.V, m.F).render(cam)
        # random image directions at every hit pixel
        ang = rng.uniform(0, 2 * np.pi, r.mask.shape)
        dirs = np.where(r.mask, np.exp(1j * ang), 0)
        d = ImageDirections(r.mask.copy(), dirs, np.ones(r.mask.shape), np.ones(r.mask.shape))
        bp = back_project(m.V, m.F, r, d, basis=basis)
        assert len(bp) > 0.9 * r.mask.sum()  # only near-edge-on pixels may drop out
        assert np.allclose(np.abs(bp.tangent), 1)
        pts = r.position[bp.pixels[:, 0], bp.pixels[:, 1]]
        img = project_tangent(cam, pts, bp.faces, bp.tangent, m.V, m.F, basis)
        expect = dirs[bp.pixels[:, 0], bp.pixels[:, 1]]
        cosang = np.real(img * np.conj(expect)) / np.abs(img)
        assert np.all(cosang > 1 - 1e-6)  # same direction, same sense


def test_perspective_matters_for_an_oblique_plane():
    """Orthogonal surface directions are not orthogonal in the image; the Jacobian undoes it."""
    V = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0.0]])
    F = np.array([[0, 1, 2], [0, 2, 3]])
    m = from_arrays(V, F)
    cam = Camera("oblique", 64, 64, 60, 60, 31.5, 31.5, look_at([0, -2.5, 2.0], [0, 0, 0], [0, 0, 1]))
    r = Raycaster(m.V, m.F).render(cam)
    P = r.position[r.mask]
    basis = tangent_basis(m.V, m.F)
    faces = r.face_id[r.mask]
    bx, by, _ = basis
    # world x and y axes as tangent complex numbers, projected to the image
    tx = (bx[faces] @ [1, 0, 0]) + 1j * (by[faces] @ [1, 0, 0])
    ty = (bx[faces] @ [0, 1, 0]) + 1j * (by[faces] @ [0, 1, 0])
    ix = project_tangent(cam, P, faces, tx, m.V, m.F, basis)
    iy = project_tangent(cam, P, faces, ty, m.V, m.F, basis)
    # in the image they are not orthogonal everywhere ...
    cos = np.abs(np.real(ix * np.conj(iy))) / (np.abs(ix) * np.abs(iy))
    assert cos.max() > 0.1
    # ... but back-projecting the image directions recovers orthogonal surface directions
    for target, tang in ((ix, tx), (iy, ty)):
        dirs = np.zeros(r.mask.shape, complex)
        dirs[r.mask] = target / np.abs(target)
        bp = back_project(m.V, m.F, r, ImageDirections(r.mask, dirs, np.ones(r.mask.shape), np.ones(r.mask.shape)),
                          basis=basis)
        assert len(bp) == r.mask.sum()  # pixels come back in np.nonzero order, none dropped
        assert np.allclose(np.real(bp.tangent * np.conj(tang / np.abs(tang))), 1, atol=1e-9)


def test_gaussian_weight_is_one_at_centroid_and_exp_half_at_farthest_vertex():
    V = np.array([[0, 0, 0], [3, 0, 0], [0, 1, 0.0]])
    F = np.array([[0, 1, 2]])
    c = V.mean(0)
    far = V[np.argmax(np.linalg.norm(V - c, axis=1))]
    w = gaussian_weights(V, F, np.array([0, 0]), np.stack([c, far]))
    assert np.isclose(w[0], 1.0) and np.isclose(w[1], np.exp(-0.5))

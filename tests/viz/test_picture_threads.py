"""The views of a picture made in threads give the very picture one thread makes."""

import numpy as np
import trimesh

from crosslift.viz import pictures


def test_threaded_views_make_the_same_pictures(monkeypatch):
    m = trimesh.creation.icosphere(2)
    V, F = np.asarray(m.vertices), np.asarray(m.faces)
    sj = np.linspace(0.8, 1.0, len(F))
    uv = np.random.default_rng(0).random((len(F), 3, 2)) * 4
    power = np.exp(4j * V[F].mean(1)[:, 0])

    def make():
        return (pictures.quad_pictures(V, F, [None, sj], resolution=96)
                + [pictures.checkerboard_picture(V, F, uv, resolution=96),
                   pictures.field_picture(V, F, power, singular_vertices=[0, 5], singular_indices=[1, -1],
                                          resolution=96)])

    monkeypatch.setattr(pictures, "picture_threads", lambda: 1)
    one = make()
    monkeypatch.setattr(pictures, "picture_threads", lambda: 3)
    three = make()
    assert len(one) == 4 and all(a.shape == b.shape and np.array_equal(a, b) for a, b in zip(one, three))
    # the shared lighting and edge visibility give what drawing each picture alone gives
    alone = pictures.quad_picture(V, F, face_values=sj, resolution=96)
    assert np.array_equal(alone, one[1])

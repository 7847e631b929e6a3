"""io.text and io.npz: the tokenizer, the row writer, the fast npz writer."""

from __future__ import annotations

import io

import numpy as np

from crosslift.io.npz import save_npz
from crosslift.io.text import blank_comments, leading_values, parse_numbers, tokens_per_line, write_rows


def test_write_rows_matches_savetxt_across_chunks():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(1000, 3)) * 10.0 ** rng.integers(-8, 8, size=(1000, 1))
    ours, ref = io.StringIO(), io.StringIO()
    write_rows(ours, a, chunk=97)  # several chunks, the last one short
    np.savetxt(ref, a, fmt="%.9g")
    assert ours.getvalue() == ref.getvalue()
    faces = io.StringIO()
    write_rows(faces, np.array([[1, 2, 3, 4]]), fmt="%d", prefix="f ")
    assert faces.getvalue() == "f 1 2 3 4\n"


def test_npz_round_trip_and_np_load(tmp_path):
    arrays = {"V": np.random.default_rng(0).random((50, 3)), "F": np.arange(30).reshape(10, 3),
              "power": np.exp(1j * np.linspace(0, 3, 10)), "n": np.int64(4)}
    p = tmp_path / "a.npz"
    with open(p, "wb") as fh:
        save_npz(fh, **arrays)
    with np.load(p) as d:
        assert sorted(d.files) == sorted(arrays)
        for k, v in arrays.items():
            assert np.array_equal(d[k], v) and d[k].dtype == np.asarray(v).dtype


def test_tokens_comments_and_numbers():
    buf = blank_comments(np.frombuffer(b"1 2 # three\n  4\t5 6\n#only\n", np.uint8))
    ls = np.array([0, 12, 20])
    assert tokens_per_line(buf, ls).tolist() == [2, 3, 0]
    vals = parse_numbers(buf, 5)
    assert vals.tolist() == [1, 2, 4, 5, 6]
    assert leading_values(vals, np.array([2, 3]), 2).tolist() == [[1, 2], [4, 5]]
    assert parse_numbers(np.frombuffer(b"1 x 3", np.uint8), 3) is None

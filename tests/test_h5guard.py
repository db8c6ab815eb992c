"""The checks of an HDF5 file before any read (gesturecli/h5guard.py, issue 29.1 and 29.3).

The campaign (tests/campaign.py: ``... file:`` and ``declared ...`` cases) runs them through the
real CLI; here the rules are checked on their own, against hand-computed sizes.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from gesturecli import h5guard
from gesturecli.errors import InputError


def test_declared_shape_rules():
    sizes: dict[str, int] = {}
    assert h5guard.declared_size_problem("gmm/means", (2, 5), ("K", "D"), sizes) is None
    assert sizes == {"K": 2, "D": 5}
    assert "where the file's other datasets have 2" in h5guard.declared_size_problem(
        "gmm/priors", (3,), ("K",), sizes)
    assert "has 0 dimension(s), expected 1" in h5guard.declared_size_problem("gmm/priors", (), ("K",), {})
    assert "has no dimension(s)" in h5guard.declared_size_problem("x", None, ("K",), {})
    assert "declares 100001 rows in dimension 1, more than the 100000" in h5guard.declared_size_problem(
        "history/source", (100_001,), ("H:source",), {})
    assert h5guard.declared_size_problem("time", (10**12,), ("T",), {}) is None  # T: bounded by memory only
    # each history column is its own symbol: columns of different lengths are left to the reader (exit 4)
    cols: dict[str, int] = {}
    assert h5guard.declared_size_problem("history/a", (3,), ("H:a",), cols) is None
    assert h5guard.declared_size_problem("history/b", (4,), ("H:b",), cols) is None


def test_memory_of_all_datasets_together(tmp_path, monkeypatch):
    p = tmp_path / "d.h5"
    with h5py.File(p, "w") as f:
        f.create_dataset("time", shape=(1000,), dtype=float)
        f.create_dataset("angles", shape=(1000, 16), dtype=float, chunks=(10, 16))
        f.create_dataset("joint_names", data=np.array(["a"] * 16, dtype=h5py.string_dtype()))
    need = 1000 * 8 + 1000 * 16 * 8 + 16 * h5guard.STRING_COST  # 137,600 bytes
    monkeypatch.setenv("GESTURECLI_MAX_MEMORY", str(need))
    with h5guard.open_checked(p, h5guard.DEMO_SCHEMA) as f:
        assert f["time"].shape == (1000,)
    monkeypatch.setenv("GESTURECLI_MAX_MEMORY", str(need - 1))
    with pytest.raises(InputError, match="'joint_names' .* more than the 0.0 GiB allowed with the datasets before it"):
        with h5guard.open_checked(p, h5guard.DEMO_SCHEMA):
            pass


def test_links_and_external_storage(tmp_path):
    (tmp_path / "raw.bin").write_bytes(b"\0" * 64)
    p = tmp_path / "f.h5"
    with h5py.File(p, "w") as f:
        f.create_dataset("a", data=np.arange(3.0))
        f["g/soft"] = h5py.SoftLink("/a")
        f["g/up"] = f["g"]  # a hard-link cycle: visited once
    with h5guard.open_checked(p) as f:
        assert list(f["g/soft"][()]) == [0.0, 1.0, 2.0]
    with h5py.File(p, "a") as f:
        f.create_dataset("ext", shape=(8,), dtype=float, external=[(str(tmp_path / "raw.bin"), 0, 64)])
    with pytest.raises(InputError, match="dataset 'ext' keeps its values in an external file"):
        with h5guard.open_checked(p):
            pass
    p.unlink()
    with h5py.File(p, "w") as f:
        for i in range(h5guard.MAX_LINKS + 1):
            f[f"s{i}"] = h5py.SoftLink("/nowhere")
    with pytest.raises(InputError, match="more than 10000 datasets and groups"):
        with h5guard.open_checked(p):
            pass


def test_truncated_file_is_an_input_error(tmp_path):
    p = tmp_path / "t.h5"
    with h5py.File(p, "w") as f:
        f.create_dataset("a", data=np.arange(1000.0))
    p.write_bytes(p.read_bytes()[:600])
    with pytest.raises(InputError, match="truncated or corrupt"):
        with h5guard.open_checked(p):
            pass

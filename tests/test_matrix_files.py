"""Matrix files a user hands us are bounded before they are read (issue 40): a header that
claims 10¹² entries, an .npz member that inflates past the budget, a Matrix Market header
that claims more entries than its bytes can hold; complex, object and structured arrays
refused, never cast; a FIFO refused before it is opened. And an output never replaces an
input of its own command."""

import io
import os
import zipfile

import numpy as np
import pytest
from click.testing import CliRunner

from rbrc_cosim.cli import cli
from rbrc_cosim.io.matrices import load_mtx, load_npy, load_npz


def _forged_npy(shape, dtype="<f8") -> bytes:
    header = repr({"descr": dtype, "fortran_order": False, "shape": shape}).encode()
    header += b" " * (63 - (len(header) + 10) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header


def test_a_header_that_claims_a_trillion_entries_is_refused(tmp_path):
    (tmp_path / "K.npy").write_bytes(_forged_npy((1_000_000, 1_000_000)) + b"\0" * 64)
    with pytest.raises(ValueError, match="claims 1000000×1000000"):
        load_npy(tmp_path / "K.npy", "structure.stiffness")


def test_a_header_longer_than_its_file_is_refused(tmp_path):
    (tmp_path / "K.npy").write_bytes(_forged_npy((100, 100)) + b"\0" * 64)
    with pytest.raises(ValueError, match="claims 80000 bytes of data, the file holds"):
        load_npy(tmp_path / "K.npy", "structure.stiffness")


@pytest.mark.parametrize("array,needle", [
    (np.eye(3) * (1 + 1j), "complex numbers"),
    (np.array([{"a": 1}], dtype=object), "objects (a pickle)"),
    (np.zeros(3, dtype=[("a", "f8"), ("b", "f8")]), "a structured array"),
])
def test_complex_object_and_structured_arrays_are_refused(tmp_path, array, needle):
    np.save(tmp_path / "K.npy", array, allow_pickle=True)
    with pytest.raises(ValueError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        load_npy(tmp_path / "K.npy", "structure.stiffness")
    np.savez(tmp_path / "m.npz", K=array)
    with pytest.raises(ValueError, match="array 'K'"):
        load_npz(tmp_path / "m.npz", "structure.file")


def test_an_npz_that_inflates_past_the_budget_is_refused_before_inflating(tmp_path,
                                                                          monkeypatch):
    monkeypatch.setenv("RBRC_MAX_EXTRACT_MB", "8")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("K.npy", _forged_npy((1200, 1200)) + bytes(1200 * 1200 * 8))
    (tmp_path / "bomb.npz").write_bytes(buf.getvalue())
    assert (tmp_path / "bomb.npz").stat().st_size < 100_000
    with pytest.raises(ValueError, match="inflates to 11 MB; at most 8 MB"):
        load_npz(tmp_path / "bomb.npz", "structure.file")


def test_a_matrix_market_header_is_checked(tmp_path):
    (tmp_path / "K.mtx").write_text("%%MatrixMarket matrix coordinate real general\n"
                                    "100000 100000 4000000000\n1 1 1.0\n")
    with pytest.raises(ValueError, match="at most"):
        load_mtx(tmp_path / "K.mtx", "structure.stiffness")
    (tmp_path / "C.mtx").write_text("%%MatrixMarket matrix array complex general\n"
                                    "1 1\n1.0 2.0\n")
    with pytest.raises(ValueError, match="complex numbers"):
        load_mtx(tmp_path / "C.mtx", "structure.stiffness")


def test_a_fifo_is_not_read_as_a_matrix(tmp_path):
    os.mkfifo(tmp_path / "K.npy")
    with pytest.raises(ValueError, match="is a FIFO: only regular files are read"):
        load_npy(tmp_path / "K.npy", "structure.stiffness")


def test_an_output_never_replaces_an_input(tmp_path):
    problem = tmp_path / "mine.toml"
    r = CliRunner().invoke(cli, ["example", "show", "four-storey"])
    problem.write_text(r.stdout)
    before = problem.read_bytes()
    r = CliRunner().invoke(cli, ["export", "plant", str(problem), "--out", str(problem)])
    assert r.exit_code == 2 and r.stderr.count("\n") == 1, r.output
    assert "is also this command's input" in r.stderr
    assert problem.read_bytes() == before


def test_an_empty_import_prefix_is_one_line(tmp_path):
    (tmp_path / "f.py").write_text("x = 1\n")
    r = CliRunner().invoke(cli, ["import", "opensees", str(tmp_path / "f.py"), "--out", ""])
    assert r.exit_code == 2 and r.stderr.count("\n") == 1 and "--out" in r.stderr, r.output

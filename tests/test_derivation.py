"""A problem is validated without reading any file, then derived once
(rbrc_cosim.model.derivation): the validated tables are never written to, and the
derived values are those the labels name."""

import tomllib

import numpy as np
import pytest

from rbrc_cosim.errors import ProblemError
from rbrc_cosim.model.derivation import derive
from rbrc_cosim.model.loading import builtin_text, load_problem
from rbrc_cosim.model.problem import Problem

from .frames import frame, problem_text


@pytest.fixture
def frame_data(tmp_path):
    fr = frame(3, 1)
    fr.save(tmp_path / "frame.npz")
    data = tomllib.loads(problem_text(fr))
    data["folder"] = str(tmp_path)
    return fr, data, tmp_path


def test_validation_reads_no_file(frame_data):
    """The matrix file may be missing when the tables are checked; the derivation is what
    reads it, and says which file."""
    fr, data, folder = frame_data
    (folder / "frame.npz").unlink()
    checked = Problem.model_validate(data)
    with pytest.raises((ValueError, ProblemError), match="frame.npz"):
        derive(checked)


def test_the_validated_problem_is_not_written_to(frame_data):
    fr, data, _ = frame_data
    checked = Problem.model_validate(data)
    derived = derive(checked)
    assert checked.structure._model is None
    assert all(s.floor is None for s in checked.sensors)
    assert all(q._weights == () for q in checked.quantities)
    assert derived.structure._model is not None
    roof = fr.node_tag(fr.storeys, 0)
    labels = derived.structure.model.labels
    kept = derived.structure.model.kept
    assert derived.sensors[0].floor == kept.index(labels.index(f"{roof}.ux")) + 1
    top = derived.quantities[fr.storeys - 1]
    i = kept.index(labels.index(f"{roof}.ux"))
    j = kept.index(labels.index(f"{fr.node_tag(fr.storeys - 1, 0)}.ux"))
    assert top.weights == ((i, 1.0), (j, -1.0))


def test_a_shear_buildings_weights_are_its_storeys():
    p = load_problem("four-storey")
    for q in p.quantities:
        if q.kind == "drift":
            i = q.storey - 1
            assert q.weights == (((i, 1.0), (i - 1, -1.0)) if i else ((0, 1.0),))


def test_derived_is_what_the_loader_returns():
    data = tomllib.loads(builtin_text("four-storey"))
    data.setdefault("name", "four-storey")
    a = derive(Problem.model_validate(data))
    b = load_problem("four-storey")
    assert [s.floor for s in a.sensors] == [s.floor for s in b.sensors]
    assert [q.weights for q in a.quantities] == [q.weights for q in b.quantities]
    assert np.isclose(a.dt, b.dt)

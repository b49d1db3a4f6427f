"""Design records' dimensions are named and typed (issue 44, item 4): the Hessian over
(parameter, parameter_b), and a configuration without design parameters has an empty
*string* coordinate, not an empty float one."""

import numpy as np

import rbrc_cosim as r
from rbrc_cosim.designer.record import design_dataset, design_values
from rbrc_cosim.io.records import open_dataset, save_dataset


def test_design_record_dims(tmp_path):
    p = r.load_problem("four-storey")
    d = r.design(p, "C2", check_draws=0, starts=1)
    ds = open_dataset(save_dataset(design_dataset(d), tmp_path / "c2.nc"))
    assert ds["hessian"].dims == ("parameter", "parameter_b")
    assert list(ds["parameter_b"].values) == list(ds["parameter"].values) == p.uncertain
    assert ds.sizes["design_parameter"] == 0
    assert ds["design_parameter"].dtype.kind in "UO"        # names, even when there are none
    assert not any(np.issubdtype(ds[c].dtype, np.floating) and ds.sizes[c] == 0
                   for c in ds.coords if c in ds.dims)
    assert design_values(ds) == {}
    assert float(ds.attrs["dt"]) == p.dt


def test_each_parameter_has_the_unit_of_the_field_that_names_it():
    from rbrc_cosim.model.parameters import parameter_units
    ex1 = r.load_problem("four-storey")
    got = parameter_units(ex1)
    assert got["k_1"] == "s^-2" and got["c_3"] == "s^-1" and set(got) == set(ex1.uncertain)
    amd = parameter_units(r.load_problem("amd-benchmark"))
    assert amd == {"omega_g": "rad s^-1", "zeta_g": "1"}
    # a parameter named by two fields of different units has none
    clash = ex1.model_copy(deep=True)
    clash.structure.damping_per_mass[0] = "k_1"
    assert "k_1" not in parameter_units(clash)

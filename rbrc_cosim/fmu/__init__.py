"""Our FMUs: their variable specifications (:mod:`.specs`) and the reproducible build
(:mod:`.build`). The C sources live in the project's ``fmus/`` folder, shipped inside the
package as ``rbrc_cosim.fmu_sources``."""

from rbrc_cosim.fmu.build import BuildError, build_all, build_fmu
from rbrc_cosim.fmu.specs import (
                    FmuSpec,
                    hydraulic_actuator_spec,
                    linear_state_space_spec,
                    shear_building_spec,
)

__all__ = ["BuildError", "build_fmu", "build_all", "FmuSpec", "hydraulic_actuator_spec",
           "linear_state_space_spec", "shear_building_spec"]

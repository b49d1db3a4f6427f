"""Our FMUs: their variable specifications (:mod:`.specs`) and the reproducible build
(:mod:`.build`). The C sources live in the project's ``fmus/`` folder, shipped inside the
package as ``rbrc_cosim.fmu_sources``."""

__all__ = ["BuildError", "build_fmu", "build_all", "FmuSpec", "hydraulic_actuator_spec",
           "linear_state_space_spec", "shear_building_spec"]


def __getattr__(name):
    """The names above on first use (the CLI names a limit of .specs when it starts,
    without the build's imports)."""
    if name in ("BuildError", "build_fmu", "build_all"):
        from rbrc_cosim.fmu import build
        return getattr(build, name)
    if name in __all__:
        from rbrc_cosim.fmu import specs
        return getattr(specs, name)
    raise AttributeError(f"module 'rbrc_cosim.fmu' has no attribute {name!r}")

"""C sources of the FMUs, shipped inside the package (see rbrc_cosim.fmu.build)."""

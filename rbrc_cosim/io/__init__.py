"""Input and output: atomic writes, netCDF records, rerun recordings."""

"""The general master's hot loop in C (``master_kernel.c``, shipped in the package):
compiled with gcc on first use like our FMUs, cached by the hash of its source, its
flags and the compiler's version, and loaded with ctypes. :mod:`rbrc_cosim.cosim.master`
fills its structures and calls it once per run.

The structures below mirror the C ones field by field.
"""

from __future__ import annotations

import ctypes
import functools

from rbrc_cosim.fmu.kernels import check_layout, compiled_source

SOURCE = "master_kernel.c"
# no fused multiply-add: every product is rounded as Python rounds it
CFLAGS = ("-std=c99", "-O2", "-shared", "-fPIC", "-fvisibility=hidden",
          "-ffp-contract=off")
CALLS = ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep")   # the loop's calls, by number

_p = ctypes.c_void_p
_i32 = ctypes.c_int32
_i64 = ctypes.c_int64
_f64 = ctypes.c_double


class Trace(ctypes.Structure):
    """``trace_t``: the call under way in an isolated run (odd ``seq``), for its watchdog."""

    _fields_ = [("seq", _i64), ("unit", _i32), ("call", _i32), ("t", _f64)]


class Link(ctypes.Structure):
    _fields_ = [("input", _i32), ("source", _i32), ("output", _i32), ("before", _i32),
                ("factor", _f64), ("offset", _f64)]


class Unit(ctypes.Structure):
    _fields_ = [("component", _p), ("set_real", _p), ("get_real", _p), ("do_step", _p),
                ("in_vr", _p), ("out_vr", _p), ("iv", _p), ("buf", _p * 2),
                ("ground", _p), ("ground_of", _p), ("command", _p), ("command_of", _p),
                ("links", _p),
                ("record", _p),
                ("n_in", _i32), ("n_out", _i32), ("n_ground", _i32), ("n_command", _i32),
                ("n_links", _i32), ("inputs_set", _i32), ("late", _i32), ("reeval", _i32),
                ("warnings", _i32), ("warn_call", _i32), ("warn_t", _f64)]


class Run(ctypes.Structure):
    _fields_ = [("units", _p), ("eval_order", _p), ("step_order", _p), ("G", _p),
                ("hist", _p), ("z", _p), ("sensor_unit", _p), ("sensor_out", _p),
                ("floor_unit", _p), ("floor_out", _p), ("ag", _p), ("noise", _p),
                ("measured", _p), ("cmd", _p), ("u", _p), ("K", _i64), ("dt", _f64),
                ("seg_h", _f64 * 2), ("seg_lag", _i32 * 2), ("n_segments", _i32),
                ("d_whole", _i32), ("substeps", _i32), ("n_units", _i32), ("n_eval", _i32),
                ("n_step", _i32), ("n_o", _i32), ("n_lags", _i32), ("n_floors", _i32),
                ("n_u", _i32), ("n_g", _i32),
                ("zq_on", _i32), ("uq_on", _i32), ("limit_on", _i32), ("zq_lsb", _f64),
                ("zq_range", _f64), ("uq_lsb", _f64), ("uq_range", _f64), ("limit", _f64),
                ("divergence_limit", _f64), ("done", _i64), ("diverged_at", _i64),
                ("err_status", _i32), ("err_unit", _i32), ("err_call", _i32),
                ("err_t", _f64), ("trace", _p), ("Ac", _p), ("Bc", _p), ("Cc", _p),
                ("Dc", _p), ("xc", _p), ("xn", _p), ("n_c", _i32), ("dynamic", _i32)]


STRUCTS = {"trace_t": Trace, "link_t": Link, "unit_t": Unit, "run_t": Run}


@functools.lru_cache(maxsize=1)
def master_run():
    """The compiled ``rbrc_master_run(run_t *)`` (built into the cache on first use), its
    structures' layout checked against the mirrors above
    (:func:`~rbrc_cosim.fmu.kernels.check_layout`)."""
    from importlib import resources
    source = resources.files("rbrc_cosim.cosim").joinpath(SOURCE).read_bytes()
    check_layout(STRUCTS, source, "master_kernel")
    fn = compiled_source(source, SOURCE, CFLAGS, "the master's loop").rbrc_master_run
    fn.argtypes = [ctypes.POINTER(Run)]
    fn.restype = ctypes.c_int
    return fn

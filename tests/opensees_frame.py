"""An openseespy script for the tests, written as an engineer would: a plane moment frame
(the geometry of :mod:`tests.frames`), fixed at the base, masses lumped at the floor nodes'
ux, elastic beam-columns. ``script(...)`` writes it; ``transient(...)`` is OpenSees' own
linear response history (Newmark, average acceleration) to compare a co-simulation with."""

from __future__ import annotations

from pathlib import Path

from rbrc_cosim.model.generate import opensees_frame_script, opensees_groups


def opensees_works() -> str | None:
    """None where openseespy imports in a process of its own, else why not (its last line
    of error: it needs the system's libblas3 and liblapack3)."""
    import subprocess
    import sys
    p = subprocess.run([sys.executable, "-c", "import openseespy.opensees"],
                       capture_output=True, text=True, timeout=60)
    return None if p.returncode == 0 else (p.stderr.strip().splitlines() or ["?"])[-1]


def script(path: Path, storeys: int = 10, bays: int = 2, extra: str = "") -> Path:
    """The frame `rbrc example new opensees-frame` ships, with ``extra`` lines after it."""
    path.write_text(opensees_frame_script(storeys, bays) + extra + "\n")
    return path


def column_groups(storeys: int = 10, bays: int = 2) -> dict[str, str]:
    """--group k_j=TAGS: storey j's columns."""
    return dict(g.split("=", 1) for g in opensees_groups(storeys, bays))


def staircase(ag, dt):
    """``ag`` held over each step, as a Path time series' (time, value) corners."""
    import numpy as np
    t = np.repeat(np.arange(len(ag)) * dt, 2)
    t[1::2] += dt * (1 - 1e-6)
    return t, np.repeat(ag, 2)


def newmark(ops, ag, dt, rayleigh, constraints, read):
    """OpenSees' own linear response history of the model built in ``ops``: Newmark
    average acceleration at dt/10, ground acceleration ``ag`` held over each step (as the
    co-simulation holds it), ``read()`` after each step."""
    import numpy as np
    ops.rayleigh(rayleigh[0], rayleigh[1], 0.0, 0.0)
    t, a = staircase(ag, dt)
    ops.timeSeries("Path", 1, "-time", *t.tolist(), "-values", *a.tolist())
    ops.pattern("UniformExcitation", 1, 1, "-accel", 1)
    for cmd, *args in (("constraints", constraints), ("numberer", "Plain"),
                       ("system", "BandGeneral"), ("algorithm", "Linear"),
                       ("integrator", "Newmark", 0.5, 0.25), ("analysis", "Transient")):
        getattr(ops, cmd)(*args)
    out = [read() * 0.0]
    for _ in range(1, len(ag)):
        assert ops.analyze(10, dt / 10) == 0
        out.append(read())
    ops.wipe()
    return np.array(out)


def transient(path: Path, ag, dt_record: float, dt: float, rayleigh: tuple[float, float],
              nodes: list[int], storeys: int = 10, bays: int = 2):
    """OpenSees' linear response history of the script's frame under ground acceleration
    ``ag`` (m/s², at ``dt_record``), Newmark average acceleration at step ``dt``: the
    displacement relative to the ground of each node's ux, per step."""
    import numpy as np
    import openseespy.opensees as ops
    namespace: dict = {}
    exec(compile(path.read_text(), str(path), "exec"), namespace)
    ops.rayleigh(rayleigh[0], rayleigh[1], 0.0, 0.0)
    ops.timeSeries("Path", 1, "-dt", dt_record, "-values", *[float(a) for a in ag])
    ops.pattern("UniformExcitation", 1, 1, "-accel", 1)
    ops.wipeAnalysis()
    ops.constraints("Plain")
    ops.numberer("Plain")
    ops.system("BandGeneral")
    ops.algorithm("Linear")
    ops.integrator("Newmark", 0.5, 0.25)
    ops.analysis("Transient")
    steps = int(round(len(ag) * dt_record / dt))
    out = np.zeros((steps + 1, len(nodes)))
    for k in range(1, steps + 1):
        if ops.analyze(1, dt) != 0:
            raise RuntimeError(f"OpenSees' transient analysis failed at step {k}")
        out[k] = [ops.nodeDisp(n, 1) for n in nodes]
    ops.wipe()
    return out


TORSIONAL = '''import openseespy.opensees as ops

# five storeys of four columns, a rigid diaphragm per floor whose master node carries the
# floor's mass and rotational inertia at an eccentric centre of mass (torsion)
STOREYS, H, LX, LY = 5, 3.0, 6.0, 4.0
E, G = 2.0e11, 8.0e10
A, Iz, Iy, J = 0.02, 2.0e-4, 1.5e-4, 1.0e-4
MASS = 4.0e4
ops.wipe()
ops.model("basic", "-ndm", 3, "-ndf", 6)
corners = [(0, 0), (LX, 0), (LX, LY), (0, LY)]
for f in range(STOREYS + 1):
    for c, (x, y) in enumerate(corners):
        ops.node(100 * f + c + 1, x, y, f * H)
        if f == 0:
            ops.fix(100 * f + c + 1, 1, 1, 1, 1, 1, 1)
for f in range(1, STOREYS + 1):
    m = 100 * f + 99
    ops.node(m, 0.6 * LX, 0.55 * LY, f * H)
    ops.fix(m, 0, 0, 1, 1, 1, 0)
    ops.mass(m, MASS, MASS, 0.0, 0.0, 0.0, MASS * (LX**2 + LY**2) / 12)
    ops.rigidDiaphragm(3, m, *[100 * f + c + 1 for c in range(4)])
ops.geomTransf("Linear", 1, 1.0, 0.0, 0.0)     # columns
ops.geomTransf("Linear", 2, 0.0, 0.0, 1.0)     # beams
tag = 1
for f in range(1, STOREYS + 1):
    for c in range(4):                         # the storey's columns: tags 8(f-1)+1..+4
        ops.element("elasticBeamColumn", tag, 100 * (f - 1) + c + 1, 100 * f + c + 1,
                    A, E, G, J, Iy, Iz, 1)
        tag += 1
    for c in range(4):
        ops.element("elasticBeamColumn", tag, 100 * f + c + 1, 100 * f + (c + 1) % 4 + 1,
                    A, E, G, J, Iy, Iz, 2)
        tag += 1
'''


def torsional_script(path: Path) -> Path:
    """A 3D five-storey frame with rigid diaphragms and eccentric masses."""
    path.write_text(TORSIONAL)
    return path


def torsional_groups() -> dict[str, str]:
    return {f"k_{f}": f"{8 * (f - 1) + 1}-{8 * (f - 1) + 4}" for f in range(1, 6)}


# two active braces in storey 1 of the torsional frame, along x at its two long sides
# (y = 0 and y = LY): a force along x there pushes the diaphragm's master node (199.ux)
# and twists it (199.rz) by -(y - y_m), y_m = 0.55 LY = 2.2 m (`rbrc import opensees
# --actuator`); what the problem adds for them: corner drifts, their forces, two controllers
BRACES = ["brace_s=199.ux+199.rz*2.2", "brace_n=199.ux+199.rz*-1.8"]
BRACED = """
[[quantities]]
name = "drift_y1"
kind = "drift"
dof = "199.uy"
threshold = 0.02

[[quantities]]
name = "corner_s_1"
kind = "drift"
combination = { "199.ux" = 1.0, "199.rz" = 2.2 }
threshold = 0.02

[[quantities]]
name = "corner_n_1"
kind = "drift"
combination = { "199.ux" = 1.0, "199.rz" = -1.8 }
threshold = 0.02

[controllers.CEN]
sensors = ["x_199_ux", "x_199_rz"]
actuators = ["brace_s", "brace_n"]
lags = [0]

[controllers.DEC]
sensors = ["x_199_ux", "x_199_rz"]
actuators = ["brace_s", "brace_n"]
pattern = [[1, 0], [0, 1]]
lags = [0]
"""


def braced_torsional_problem(folder: Path, runner, cli):
    """The torsional frame imported with the two braces, shaken along x and y
    (S0 = 0.002 m² s⁻³ each, brace forces bounded at 200 kN)."""
    path = torsional_script(folder / "frame3d.py")
    groups = [f"--group={k}={v}" for k, v in torsional_groups().items()]
    r = runner.invoke(cli, ["import", "opensees", str(path), *groups, "--sensor", "199.ux",
                            "--sensor", "199.rz", "--drift", "199.ux", "--drift", "299.ux:199.ux",
                            "--ground", "ux,uy",
                            *[f"--actuator={b}" for b in BRACES], "--out",
                            str(folder / "f3")])
    assert r.exit_code == 0, r.output
    text = (folder / "f3.toml").read_text().replace("S0 = 0.01 ", "S0 = 0.002 ").replace(
        "threshold = 1.0e6 ", "threshold = 2.0e5 ")
    (folder / "f3.toml").write_text(text + BRACED)
    return folder / "f3.toml"


def five_drift_problem(folder: Path, runner, cli, at_sigma: float = 3.8):
    """The torsional frame imported with a drift along x at the centre of every storey,
    each threshold at ``at_sigma`` times its σ with the passive AMD at the nominal θ (the
    import writes 4 σ): five correlated drift failure modes (issue 41's case)."""
    import re
    path = torsional_script(folder / "frame3d.py")
    groups = [f"--group={k}={v}" for k, v in torsional_groups().items()]
    drifts = ["--drift=199.ux"] + [f"--drift={f + 1}99.ux:{f}99.ux" for f in range(1, 5)]
    r = runner.invoke(cli, ["import", "opensees", str(path), *groups, "--sensor", "199.ux",
                            *drifts, "--out", str(folder / "f5")])
    assert r.exit_code == 0, r.output
    toml = folder / "f5.toml"

    def scaled(m):
        return f"threshold = {float(m.group(1)) * at_sigma / 4.0:.6g}   # {at_sigma} σ"
    text = re.sub(r"threshold = ([0-9.e+-]+)\s+# ASSUMED: 4 × its σ[^\n]*", scaled,
                  toml.read_text())
    toml.write_text(text)
    return toml

"""A corpus of bad input and faults, run through the CLI as a new user would meet them:
problem-file mutations, bad options, bad CSVs, bad FMUs, bad records, unwritable outputs
and interrupted writes. For each: exit code 2 (1 for a fault that is not the user's), one
line on stderr that names what was wrong, no traceback, no file left half-written, and the
previous output intact."""
import zipfile
from pathlib import Path

import pytest
from click.testing import CliRunner

from rbrc_cosim.cli import cli
from rbrc_cosim.cli.app import is_progress_line
from rbrc_cosim.model.loading import builtin_text

BASE = builtin_text("four-storey")
PREVIOUS = b"the previous output, which a failed run must leave as it was"

# (old, new, words the message must contain): one replacement in the four-storey file
MUTATIONS = [
    ("dt = 0.01 ", "dt = 0.0 ", ["dt", "> 0"]),
    ("dt = 0.01 ", "dt = -0.01 ", ["dt"]),
    ("dt = 0.01 ", "dt = nan ", ["dt", "finite"]),
    ("dt = 0.01 ", "dt = 30.0 ", ["dt", "duration"]),
    ("dt = 0.01 ", 'dt = "fast" ', ["dt"]),
    ("dt = 0.01 ", "dt = 1e-9 ", ["steps"]),
    ("duration = 20.0", "duration = 0.0", ["duration"]),
    ("duration = 20.0", "duration = inf", ["duration", "finite"]),
    ("duration = 20.0", "duration = 1e12", ["steps"]),
    ('kind = "shear-building"', 'kind = "frame"', ["structure"]),
    ("floor_mass = [1.0, 1.0, 1.0, 1.0]", "floor_mass = [1.0, 1.0, 1.0]", ["floor_mass"]),
    ("floor_mass = [1.0, 1.0, 1.0, 1.0]", "floor_mass = [1.0, -1.0, 1.0, 1.0]",
     ["floor_mass[1]"]),
    ("floor_mass = [1.0, 1.0, 1.0, 1.0]", "floor_mass = [1.0, 0.0, 1.0, 1.0]",
     ["floor_mass[1]"]),
    ("floor_mass = [1.0, 1.0, 1.0, 1.0]", "floor_mass = []", ["floor_mass"]),
    ("floor_mass = [1.0, 1.0, 1.0, 1.0]", "floor_mass = [1.0, nan, 1.0, 1.0]",
     ["floor_mass[1]", "finite"]),
    ('stiffness_per_mass = ["k_1", "k_2", "k_3", "k_4"]',
     'stiffness_per_mass = ["k_1", "k_2", "k_3"]', ["stiffness_per_mass"]),
    ('stiffness_per_mass = ["k_1", "k_2", "k_3", "k_4"]',
     'stiffness_per_mass = ["k_1", "k_2", "k_3", "k_9"]', ["k_9", "parameters"]),
    ('stiffness_per_mass = ["k_1", "k_2", "k_3", "k_4"]',
     'stiffness_per_mass = ["k_1", "k_2", "k_3", 1e-300]', ["stiffness_per_mass", "1e-300"]),
    ('stiffness_per_mass = ["k_1", "k_2", "k_3", "k_4"]',
     'stiffness_per_mass = ["k_1", "k_2", "k_3", 1e300]', ["stiffness_per_mass", "1e+300"]),
    ('stiffness_per_mass = ["k_1", "k_2", "k_3", "k_4"]',
     'stiffness_per_mass = ["k_1", "k_2", "k_3", -1.0]', ["stiffness_per_mass", "> 0"]),
    ('damping_per_mass = ["c_1", "c_2", "c_3", "c_4"]',
     'damping_per_mass = ["c_1", "c_2", "c_3", 0.0]', ["damping_per_mass", "> 0"]),
    ("mass_ratio = 0.01", "mass_ratio = 0.0", ["mass_ratio", "> 0"]),
    ("mass_ratio = 0.01", "mass_ratio = -0.5", ["mass_ratio"]),
    ("mass_ratio = 0.01", 'mass_ratio = "mu"', ["mu", "parameters"]),
    ("stiffness_per_mass = 160.0", "stiffness_per_mass = -160.0", ["amd.stiffness_per_mass"]),
    ("damping_per_mass = 2.0 ", "damping_per_mass = nan ", ["amd.damping_per_mass"]),
    ('kind = "ideal"', 'kind = "pneumatic"', ["actuator"]),
    ("force_per_command = 1.0", "force_per_command = 0.0", ["force_per_command"]),
    ("force_per_command = 1.0", "force_per_command = nan", ["force_per_command"]),
    ("force_per_command = 1.0", "force_per_command = -2.0", ["force_per_command"]),
    ("force_per_command = 1.0", "force_per_command = inf", ["force_per_command"]),
    ('kind = "white-noise"', 'kind = "pink-noise"', ["excitation"]),
    ("S0 = 0.01", "S0 = 0.0", ["S0", "> 0"]),
    ("S0 = 0.01", "S0 = -1.0", ["S0"]),
    ("S0 = 0.01", 'S0 = "s0"', ["s0", "parameters"]),
    ("nominal = 1309.3", "nominal = -5.0", ["parameters.k_1.nominal", "-5.0", "> 0"]),
    ("nominal = 1309.3", "nominal = nan", ["nominal", "finite"]),
    ("nominal = 1309.3", "nominal = 1e300", ["k_1", "1e+300"]),
    ("nominal = 1309.3", 'nominal = "big"', ["nominal"]),
    ("actual = 1253.0", "actual = -1253.0", ["k_1.actual"]),
    ("actual = 1253.0", "actual = inf", ["actual", "finite"]),
    ('prior = { kind = "truncated-normal", cov = 0.05, lower = 0.0 }',
     'prior = { kind = "gamma", cov = 0.05 }', ["prior"]),
    ('prior = { kind = "truncated-normal", cov = 0.05, lower = 0.0 }',
     'prior = { kind = "truncated-normal", lower = 0.0 }', ["cov", "sd"]),
    ('prior = { kind = "truncated-normal", cov = 0.05, lower = 0.0 }',
     'prior = { kind = "truncated-normal", cov = -0.05, lower = 0.0 }', ["cov"]),
    ('prior = { kind = "truncated-normal", cov = 0.05, lower = 0.0 }',
     'prior = { kind = "truncated-normal", cov = 0.05, lower = 2000.0 }',
     ["k_1", "prior's bounds"]),
    ('prior = { kind = "truncated-normal", cov = 0.05, lower = 0.0 }',
     'prior = { kind = "truncated-normal", cov = 0.05, lower = 5.0, upper = 1.0 }',
     ["lower", "upper"]),
    ('prior = { kind = "truncated-normal", cov = 0.05, lower = 0.0 }',
     'prior = { kind = "uniform", lower = 0.0 }', ["uniform", "upper"]),
    ('prior = { kind = "truncated-normal", cov = 0.05, lower = 0.0 }',
     'prior = { kind = "lognormal" }', ["lognormal"]),
    ('prior = { kind = "truncated-normal", cov = 0.05, lower = 0.0 }',
     'prior = { kind = "truncated-normal", cov = 0.05, lower = 0.0, shape = 2 }', ["shape"]),
    ('prior = { kind = "truncated-normal", cov = 0.05, lower = 0.0 }',
     'prior = { kind = "truncated-normal", cov = 0.05, lower = 0.0 }\ndesign = '
     '{ lower = 1.0, upper = 2.0 }', ["uncertain", "designed"]),
    ('name = "x_1"\nkind = "displacement"', 'name = "x_1"\nkind = "strain"',
     ["sensors.0.kind", "strain", "displacement"]),
    ("floor = 1\n", "floor = 9\n", ["floor 9"]),
    ("floor = 1\n", "floor = 0\n", ["floor"]),
    ("noise_std = 1.0e-4\n[[sensors]]\nname = \"x_2\"",
     "noise_std = -1.0\n[[sensors]]\nname = \"x_2\"", ["noise_std"]),
    ('name = "x_2"', 'name = "x_1"', ["sensor names", "unique"]),
    ('name = "drift_2"', 'name = "drift_1"', ["quantity names", "unique"]),
    ('name = "drift_2"', 'name = "x_2"', ["quantity and a sensor", "x_2"]),
    ("threshold = 0.02", "threshold = 0.0", ["threshold"]),
    ("threshold = 0.02", "threshold = -0.02", ["threshold"]),
    ("threshold = 0.02", "threshold = nan", ["threshold", "finite"]),
    ('kind = "drift"\nstorey = 1', 'kind = "drift"\nstorey = 7', ["storey", "1..4"]),
    ('kind = "drift"\nstorey = 1', 'kind = "drift"', ["storey"]),
    ('kind = "drift"\nstorey = 1', 'kind = "twist"\nstorey = 1', ["quantities.0.kind"]),
    ('sensors = ["x_4"]\nlags = [0, 1, 2]', 'sensors = ["x_9"]\nlags = [0, 1, 2]',
     ["unknown sensor 'x_9'"]),
    ('sensors = ["x_4"]\nlags = [0, 1, 2]', 'sensors = ["x_4"]\nlags = [0, 1, 1]',
     ["lags", "distinct"]),
    ('sensors = ["x_4"]\nlags = [0, 1, 2]', 'sensors = ["x_4"]\nlags = [0, -1]', ["lags"]),
    ('sensors = ["x_4"]\nlags = [0, 1, 2]', 'sensors = ["x_4"]\nlags = [0, 5000]',
     ["lags", "1000"]),
    ('sensors = ["x_4"]\nlags = [0, 1, 2]', 'sensors = ["x_4"]\nlags = []',
     ["sensors", "lags"]),
    ("paper_gains = [134.58, -26.63, -20.98]", "paper_gains = [134.58, -26.63]",
     ["paper_gains", "2 values"]),
    ("[controllers.C4]", "[controllers.C4]\npaper_parameters = { k_1 = 1.0 }",
     ["paper_parameters", "not a design parameter"]),
    ("[paper]", "[cosim]\ndelay = -1.0\n[paper]", ["delay"]),
    ("[paper]", "[cosim]\ndelay = 1e6\n[paper]", ["delay"]),
    ("[paper]", "[cosim]\nsubsteps = 0\n[paper]", ["substeps"]),
    ("[paper]", "[cosim]\nsubsteps = 100000000\n[paper]", ["substeps"]),
    ("[paper]", "[cosim]\ncommand_bits = 12\n[paper]", ["command_bits", "command_range"]),
    ("[paper]", "[cosim]\ncommand_limit = -3.0\n[paper]", ["command_limit"]),
    ("[paper]", "[cosim]\nanti_aliasing = 0.0\n[paper]", ["anti_aliasing"]),
    ("[paper]", "[cosim]\nwarp = 1\n[paper]", ["warp"]),
    ("[paper]", "[benchmark]\nstochastic_duration = -300.0\n[paper]",
     ["stochastic_duration"]),
    ("dt = 0.01 ", "dt = 0.01 0.02 ", ["not valid TOML"]),
    ("[structure]", "[structure\n", ["not valid TOML"]),
    ("title = ", "colour = 3\ntitle = ", ["colour"]),
]


def _problem(tmp: Path, old: str, new: str) -> Path:
    assert old in BASE, old
    p = tmp / "bad.toml"
    p.write_text(BASE.replace(old, new, 1))
    return p


def run(args: list[str], tmp: Path, code: int = 2, words=(), out: Path | None = None):
    """Run the CLI; check the exit code, one line on stderr with ``words``, no traceback,
    no temporary file left in ``tmp`` and ``out`` (if given) as it was."""
    if out is not None:
        out.write_bytes(PREVIOUS)
    before = set(tmp.rglob("*"))
    r = CliRunner().invoke(cli, [str(a) for a in args])
    # a long command's progress lines (every 5 s where stderr is not a terminal) are not
    # messages: the message is the one line left
    err = "".join(x + "\n" for x in r.stderr.splitlines() if not is_progress_line(x))
    assert r.exit_code == code, (args, r.exit_code, r.output)
    assert "Traceback" not in r.output, (args, r.output)
    assert r.exception is None or isinstance(r.exception, SystemExit), (args, r.exception)
    assert err.count("\n") == 1 and err.startswith(("error:", "internal error:")), (args, err)
    for w in words:
        assert w in err, (args, w, err)
    left = [p for p in set(tmp.rglob("*")) - before if p.name.endswith(".tmp")]
    assert not left, (args, left)
    if out is not None:
        assert out.read_bytes() == PREVIOUS, (args, "the previous output was changed")
    return err


@pytest.mark.parametrize("old,new,words", MUTATIONS, ids=range(len(MUTATIONS)))
def test_problem_file_mutations(tmp_path, old, new, words):
    run(["evaluate", _problem(tmp_path, old, new), "-c", "C3"], tmp_path, 2, words)


# (argv after the command's name, words): {tmp} is the scratch folder, {out} the output that
# must survive, {design} a design record, {run} a run record, {post} a posterior
OPTIONS = [
    (["evaluate", "four-storey", "-c", "C9"], ["unknown controller 'C9'", "C3"]),
    (["evaluate", "four-storey"], ["--controller"]),
    (["evaluate", "four-storey", "-c", "C3", "--gains", "1,2"], ["--gains", "3 free gains"]),
    (["evaluate", "four-storey", "-c", "C3", "--gains", "1,x,2"], ["--gains", "comma"]),
    (["evaluate", "four-storey", "-c", "C3", "--gains", "1,nan,2"], ["--gains", "finite"]),
    (["evaluate", "four-storey", "-c", "C3", "--gains", "1,inf,2"], ["--gains", "finite"]),
    (["evaluate", "four-storey", "-c", "C3", "--gains", ""], ["--gains", "3 free gains"]),
    (["evaluate", "four-storey", "-c", "C3", "--theta", "median"], ["--theta", "median"]),
    (["evaluate", "four-storey", "-c", "C3", "--noise-std", "-1"], ["--noise-std"]),
    (["evaluate", "four-storey", "-c", "C3", "--noise-std", "1e9"], ["--noise-std"]),
    (["evaluate", "four-storey", "-c", "C3", "--noise-std", "abc"], ["--noise-std"]),
    (["evaluate", "no-such-problem", "-c", "C3"], ["no-such-problem", "four-storey"]),
    (["evaluate", "{tmp}", "-c", "C3"], ["neither a built-in problem"]),
    (["evaluate", "four-storey", "--design", "{tmp}/none.nc"], ["--design", "no such file"]),
    (["evaluate", "four-storey", "--design", "{text}"], ["--design", "not a readable"]),
    (["evaluate", "four-storey", "--design", "{run}"], ["--design", "not a design record"]),
    (["evaluate", "amd-benchmark", "--design", "{design}"], ["--design", "four-storey"]),
    (["evaluate", "four-storey", "-c", "C4", "--design", "{design}"], ["--design", "C2"]),
    (["evaluate", "four-storey", "-c", "C3", "--bogus"], ["--bogus"]),
    (["design", "four-storey"], ["--controller"]),
    (["design", "four-storey", "-c", "C9", "--out", "{out}"], ["C9"]),
    (["design", "four-storey", "-c", "C2", "--starts", "0"], ["--starts"]),
    (["design", "four-storey", "-c", "C2", "--seed", "-1"], ["--seed"]),
    (["design", "four-storey", "-c", "C2", "--seed", "99999999999"], ["--seed"]),
    (["design", "four-storey", "-c", "C2", "--out", "{tmp}"], ["--out", "directory"]),
    (["design", "four-storey", "-c", "C2", "--out", "{text}/d.nc"], ["--out", "not a directory"]),
    (["simulate", "four-storey", "-c", "C3", "--out", "{out}"], ["--excitation"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "kobe", "--out", "{out}"],
     ["--excitation", "kobe", "elcentro"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "kanai-tajimi", "--out", "{out}"],
     ["--excitation", "Kanai"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "white", "--duration", "0", "--out",
      "{out}"], ["--duration"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "white", "--duration", "0.001", "--out",
      "{out}"], ["--duration", "one control step"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "white", "--duration", "1e15", "--out",
      "{out}"], ["--duration", "steps"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "white", "--duration", "nan", "--out",
      "{out}"], ["--duration"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "elcentro", "--amplitude", "inf", "--out",
      "{out}"], ["--amplitude"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "elcentro", "--time-scale", "0", "--out",
      "{out}"], ["--time-scale"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "elcentro", "--time-scale", "-1", "--out",
      "{out}"], ["--time-scale"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "white", "--structure", "median",
      "--out", "{out}"], ["--structure"]),
    (["simulate", "amd-benchmark", "-c", "C1", "-e", "elcentro", "--out", "{out}"],
     ["actual", "omega_g"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "white", "--seed", "-3", "--out", "{out}"],
     ["--seed"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "white"], ["--out"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "white", "--out", "{tmp}"], ["--out"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "white", "--out", "{out}", "--rrd",
      "{tmp}"], ["--rrd", "directory"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "white", "--out", "{text}/r.nc"],
     ["--out", "not a directory"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "white", "--structure-fmu", "{text}",
      "--out", "{out}"], ["not an FMU"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "white", "--structure-fmu",
      "{tmp}/none.fmu", "--out", "{out}"], ["does not exist"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "white", "--actuator-fmu", "{emptyzip}",
      "--out", "{out}"], ["not a readable FMU"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "white", "--structure-fmu", "{otherfmu}",
      "--out", "{out}"], ["does not match"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "white", "--structure-fmu", "{truncfmu}",
      "--out", "{out}"], ["FMU"]),
    (["identify", "{tmp}/none.nc", "--problem", "four-storey", "--out", "{out}"],
     ["no such file"]),
    (["identify", "{text}", "--problem", "four-storey", "--out", "{out}"], ["not a run record", "column mapping"]),
    (["identify", "{design}", "--problem", "four-storey", "--out", "{out}"], ["lacks"]),
    (["identify", "{run}", "--problem", "amd-benchmark", "--out", "{out}"], ["four-storey"]),
    (["identify", "{run}", "--problem", "four-storey", "--case", "wild", "--out", "{out}"],
     ["no case 'wild'"]),
    (["identify", "{run}", "--problem", "four-storey", "--likelihood", "magic", "--out",
      "{out}"], ["--likelihood"]),
    (["identify", "{run}", "--problem", "four-storey", "--walkers", "4", "--out", "{out}"],
     ["--walkers", "16"]),
    (["identify", "{run}", "--problem", "four-storey", "--walkers", "0", "--out", "{out}"],
     ["--walkers"]),
    (["identify", "{run}", "--problem", "four-storey", "--steps", "5", "--out", "{out}"],
     ["--steps"]),
    (["identify", "{run}", "--problem", "four-storey", "--steps", "100", "--burn", "100",
      "--out", "{out}"], ["--burn"]),
    (["identify", "{run}", "--problem", "four-storey", "--burn", "-1", "--out", "{out}"],
     ["--burn"]),
    (["identify", "{run}", "--problem", "four-storey", "--out", "{tmp}"], ["--out"]),
    (["identify", "{run}", "--problem", "four-storey", "--checkpoint", "{tmp}", "--out",
      "{out}"], ["--checkpoint"]),
    (["identify", "{run}", "--out", "{out}"], ["--problem"]),
    (["redesign", "four-storey", "-c", "C2", "--posterior", "{tmp}/none.nc", "--out",
      "{out}"], ["no such file"]),
    (["redesign", "four-storey", "-c", "C2", "--posterior", "{design}", "--out", "{out}"],
     ["posterior"]),
    (["redesign", "four-storey", "-c", "C2", "--posterior", "{post}", "--draws", "1",
      "--out", "{out}"], ["--draws"]),
    (["redesign", "four-storey", "-c", "C9", "--posterior", "{post}", "--out", "{out}"],
     ["C9"]),
    (["redesign", "amd-benchmark", "-c", "C1", "--posterior", "{post}", "--out", "{out}"],
     ["four-storey"]),
    (["validate", "four-storey", "-c", "C3", "--samples", "0", "--out", "{out}"],
     ["--samples"]),
    (["validate", "four-storey", "-c", "C3", "--samples", "-5", "--out", "{out}"],
     ["--samples"]),
    (["validate", "four-storey", "-c", "C3", "--warmup", "-1", "--out", "{out}"],
     ["--warmup"]),
    (["validate", "four-storey", "-c", "C3", "--duration", "-1", "--out", "{out}"],
     ["--duration"]),
    (["validate", "four-storey", "-c", "C3", "--workers", "-1", "--out", "{out}"],
     ["--workers"]),
    (["validate", "four-storey", "-c", "C3", "--scheduler", "notanaddress", "--out",
      "{out}"], ["--scheduler", "tcp://"]),
    (["validate", "four-storey", "-c", "C3", "--scheduler", "", "--out", "{out}"],
     ["--scheduler", "tcp://HOST:PORT, got ''"]),
    (["calibrate", "four-storey", "--scheduler", "tcp://host", "--out", "{out}"],
     ["--scheduler", "tcp://HOST:PORT"]),
    (["fragility", "four-storey", "-c", "C3", "--scheduler", " ", "--out", "{out}"],
     ["--scheduler", "tcp://HOST:PORT"]),
    (["validate", "four-storey", "-c", "C3", "--theta", "{tmp}/none.nc", "--out", "{out}"],
     ["no such file"]),
    (["validate", "four-storey", "-c", "C3", "--lyapunov-samples", "-2", "--out", "{out}"],
     ["--lyapunov-samples"]),
    (["benchmark", "four-storey", "-c", "C3"], ["[benchmark]"]),
    (["benchmark", "amd-benchmark", "-c", "C1", "--duration", "-1"], ["--duration"]),
    (["benchmark", "amd-benchmark", "-c", "C1", "--duration", "0"], ["--duration"]),
    (["benchmark", "amd-benchmark", "-c", "C7"], ["C7"]),
    (["benchmark", "amd-benchmark", "-c", "C1", "--duration", "1e12"], ["--duration", "steps"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "elcentro", "--time-scale", "1e12",
      "--out", "{out}"], ["--time-scale", "steps"]),
    (["validate", "four-storey", "-c", "C3", "--duration", "1e9", "--out", "{out}"],
     ["--duration", "per sample"]),
    (["example", "show", "nope"], ["no built-in problem 'nope'"]),
    (["example", "show"], ["NAME"]),
    (["example", "nope"], ["nope"]),
    (["fmus", "build", "--storeys", "0"], ["--storeys"]),
    (["fmus", "build", "--storeys", "x"], ["--storeys"]),
    (["fmus", "build", "--storeys", "100000"], ["--storeys"]),
    (["fmus", "build", "--out", "{text}"], ["--out"]),
    (["view", "{tmp}/none.rrd"], ["no such recording"]),
    (["demo", "--out", "{text}"], ["--out"]),
    (["demo", "--seed", "-1"], ["--seed"]),
    (["nonsense"], ["nonsense"]),
    (["--bogus"], ["--bogus"]),
]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Good records to misuse: a design, a run and a posterior of four-storey; a text
    file, an empty zip, a truncated FMU and another model's FMU."""
    from rbrc_cosim.fmu.build import build_fmu
    from rbrc_cosim.fmu.specs import hydraulic_actuator_spec

    d = tmp_path_factory.mktemp("files")
    ok = CliRunner().invoke
    assert ok(cli, ["design", "four-storey", "-c", "C2", "--out", str(d / "d.nc")]).exit_code == 0
    assert ok(cli, ["simulate", "four-storey", "-c", "C3", "-e", "white", "--duration", "3",
                    "--out", str(d / "run.nc")]).exit_code == 0
    assert ok(cli, ["identify", str(d / "run.nc"), "--problem", "four-storey", "--walkers",
                    "16", "--steps", "20", "--out", str(d / "post.nc")]).exit_code == 0
    (d / "text.txt").write_text("not a record\n")
    with zipfile.ZipFile(d / "empty.fmu", "w"):
        pass
    fmu = build_fmu(hydraulic_actuator_spec())
    (d / "trunc.fmu").write_bytes(Path(fmu).read_bytes()[:2000])
    return {"design": d / "d.nc", "run": d / "run.nc", "post": d / "post.nc",
            "text": d / "text.txt", "emptyzip": d / "empty.fmu", "truncfmu": d / "trunc.fmu",
            "otherfmu": Path(fmu)}


@pytest.mark.parametrize("argv,words", OPTIONS, ids=[" ".join(a[:3]) + f" {i}"
                                                     for i, (a, _) in enumerate(OPTIONS)])
def test_bad_options(tmp_path, files, argv, words):
    out = tmp_path / "previous.nc"
    names = {k: str(v) for k, v in files.items()} | {"tmp": str(tmp_path), "out": str(out)}
    args = [a.format(**names) for a in argv]
    run(args, tmp_path, 2, words, out if "{out}" in argv else None)


def test_view_without_a_display_names_web(tmp_path, monkeypatch):
    """A server or a container (issue 44): one line, exit 2, and the way on."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    rrd = tmp_path / "run.rrd"
    rrd.write_bytes(b"RRF2")                # looked at only once there is a viewer for it
    run(["view", rrd], tmp_path, 2, ["no display", f"rbrc view --web {rrd}"])


# ground-motion CSVs: (content, words)
CSVS = [
    (b"time_s,accel_m_s2\n", ["at least two samples, got 0"]),
    (b"", ["no samples"]),
    (b"# only provenance\n", ["no samples"]),
    (b"time_s,accel_m_s2\n0.0,0.1\n", ["at least two samples, got 1"]),
    (b"0.0,0.1\n", ["at least two samples, got 1"]),
    (b"time_s,accel_m_s2\n0.0,0.1\n0.02\n", ["line 3", "two columns"]),
    (b"time_s,accel_m_s2\n0.0,0.1,5\n0.02,0.2,5\n", ["line 2", "two columns", "got 3"]),
    (b"time_s,accel_m_s2\n0.0,0.1\n0.02,abc\n", ["line 3", "not two numbers"]),
    (b"time_s,accel_m_s2\n0.0,0.1\n0.02,nan\n", ["non-finite", "line 3"]),
    (b"time_s,accel_m_s2\n0.0,0.1\n0.0,0.2\n", ["line 3", "increase"]),
    (b"time_s,accel_m_s2\n0.1,0.1\n0.05,0.2\n", ["line 3", "increase"]),
    (b"\x00\x01\x02binary\xff\xfe", ["binary"]),
    (b"time_s,accel\n0.0,\xe9\n", ["UTF-8"]),
    (b"time;accel\n0.0;0.1\n0.02;0.2\n", ["two columns"]),
    (b"time_s,accel_m_s2\n0.0,1e999\n0.02,0.1\n", ["non-finite"]),
]


@pytest.mark.parametrize("content,words", CSVS, ids=range(len(CSVS)))
def test_bad_ground_motion_csv(tmp_path, content, words):
    csv = tmp_path / "quake.csv"
    csv.write_bytes(content)
    out = tmp_path / "previous.nc"
    run(["simulate", "four-storey", "-c", "C3", "-e", csv, "--out", out], tmp_path, 2,
        words + ["quake.csv"], out)


def test_a_csv_without_header_keeps_its_first_row(tmp_path):
    from rbrc_cosim.cosim.excitation import parse_record
    t, a, _ = parse_record("0.0,0.5\n0.02,0.25\n0.04,0.0\n", "x.csv")
    assert t.tolist() == [0.0, 0.02, 0.04] and a.tolist() == [0.5, 0.25, 0.0]


@pytest.mark.parametrize("content,words", [
    (b"\x00\x01binary problem", ["binary"]),
    (b"title = \"\xe9\xe9\"\n", ["UTF-8"]),
    (b"", ["dt"]),
])
def test_unreadable_problem_files(tmp_path, content, words):
    p = tmp_path / "p.toml"
    p.write_bytes(content)
    run(["evaluate", p, "-c", "C3"], tmp_path, 2, words)


def test_a_failed_write_leaves_the_previous_file_and_no_temporary(tmp_path, monkeypatch):
    """A save that fails half-way (a full disk, say) reports one line and exit 2; the
    previous record stays, and no temporary file is left."""
    import xarray as xr

    def fail(self, path, *a, **k):          # the record is made in memory, then written
        if hasattr(path, "write"):
            path.write(b"half a record")
        else:
            Path(path).write_bytes(b"half a record")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", fail)
    out = tmp_path / "previous.nc"
    run(["design", "four-storey", "-c", "C2", "--out", out], tmp_path, 2,
        ["No space left on device"], out)


def test_an_internal_error_is_one_line_with_exit_code_1(tmp_path, monkeypatch):
    import rbrc_cosim.designer.evaluation as ev

    def broken(*a, **k):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(ev, "evaluate", broken)
    err = run(["evaluate", "four-storey", "-c", "C3"], tmp_path, 1, ["ZeroDivisionError"])
    assert "--debug" in err
    r = CliRunner().invoke(cli, ["--debug", "evaluate", "four-storey", "-c", "C3"])
    assert isinstance(r.exception, ZeroDivisionError)       # --debug: the traceback


def test_stale_temporary_files_of_a_killed_write_are_removed(tmp_path):
    """A process killed while writing leaves its temporary file; the next write to the same
    target removes it (its process is gone), and leaves a live process's alone."""
    import os
    import subprocess
    import sys

    from rbrc_cosim.io.atomic import atomic_path
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True)
    pid = int(dead.stdout)
    stale = tmp_path / f".r.nc.{pid}.abcd1234.tmp"
    live = tmp_path / f".r.nc.{os.getpid()}.efgh5678.tmp"
    stale.write_bytes(b"x" * 1000)
    live.write_bytes(b"y")
    with atomic_path(tmp_path / "r.nc") as tmp:
        Path(tmp).write_text("new")
    assert not stale.exists() and live.exists() and (tmp_path / "r.nc").read_text() == "new"


def test_a_corrupted_cached_fmu_is_rebuilt(tmp_path, monkeypatch):
    from rbrc_cosim.fmu.build import build_fmu, intact
    from rbrc_cosim.fmu.specs import linear_state_space_spec
    monkeypatch.setenv("RBRC_CACHE_DIR", str(tmp_path))
    spec = linear_state_space_spec(1, 1, 1)
    path = build_fmu(spec)
    good = path.read_bytes()
    path.write_bytes(good[:1500])
    assert not intact(path)
    again = build_fmu(spec)
    assert again == path and path.read_bytes() == good and intact(path)


def test_a_checkpoint_of_another_seed_is_refused(tmp_path, files):
    ck = tmp_path / "ck.h5"
    base = ["identify", files["run"], "--problem", "four-storey", "--walkers", "16",
            "--steps", "20", "--checkpoint", ck, "--out", tmp_path / "p.nc"]
    assert CliRunner().invoke(cli, [str(a) for a in base]).exit_code == 0
    run(base + ["--seed", "4"], tmp_path, 2, ["--checkpoint", "seed"])


def test_the_corpus_is_large_enough():
    assert len(MUTATIONS) + len(OPTIONS) + len(CSVS) + 3 + 6 >= 150

"""A seeded mutation fuzzer over every reader and the CLI.

Each case takes a seed file of one format from ../shared/data, mutates it (numbers replaced by
NaN, inf, huge or malformed values, lines deleted or duplicated, names duplicated, bytes changed,
the file cut short, invalid UTF-8...), and runs a target on it in a child process with a time and
a memory limit (`osimcal.sandbox`): the reader, then what a command does with what it read (FK,
IK, a round trip through a writer, the CLI itself). Every case ends in one of:

- ``ok``: the input was accepted and every number in the outputs is finite;
- ``error``: an osimcal error (or a missing-file error) naming the mutated file or an input;
- ``unnamed``: an osimcal error that names no file;
- ``crash``: any other exception, or the child killed by a signal;
- ``hang``: no answer within the time limit;
- ``memory``: more memory than the limit;
- ``garbage``: accepted, with NaN/inf in an output that must be finite.

Cases are reproducible: case i of seed s is always the same input. `run` returns the per-case
records; `table` prints them by format.
"""

from __future__ import annotations

import dataclasses
import os
import random
import re
import shutil
import tempfile
import time
import warnings
from collections import Counter
from pathlib import Path

import numpy as np

from osimcal.sandbox import ChildError, SandboxError, run_limited

TIME_LIMIT_S = 20.0
MEMORY_LIMIT = 2 * 2**30
OUTCOMES = ("ok", "error", "unnamed", "crash", "hang", "memory", "garbage")

SPECIAL = ["nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e308", "-1e308", "1e999", "1e-300", "0", "-0", "-1",
           "2147483648", "99999999999", "abc", "", "1,5", "0x10", "1e", "--1", "\u00e9", "5" * 40]
NAME_RE = re.compile(rb'name="([^"]*)"')
NUMBER_RE = re.compile(rb"(?<![\w.])[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?![\w.])")


# ---- mutators ---------------------------------------------------------------------------------
def _numbers(data: bytes, rng) -> bytes:
    spans = [m.span() for m in NUMBER_RE.finditer(data)]
    return _replace_numbers(data, spans, rng)


def _xml_numbers(data: bytes, rng) -> bytes:
    """Numbers in element text (not in comments, attributes or the XML declaration)."""
    comments = [m.span() for m in re.finditer(rb"<!--.*?-->|<\?.*?\?>", data, re.S)]
    spans = []
    for text in re.finditer(rb">([^<]+)<", data):
        if any(a <= text.start() < b for a, b in comments):
            continue
        spans += [(text.start(1) + m.start(), text.start(1) + m.end()) for m in NUMBER_RE.finditer(text.group(1))]
    return _replace_numbers(data, spans, rng)


def _replace_numbers(data: bytes, spans, rng) -> bytes:
    if not spans:
        return _bytes(data, rng)
    out = bytearray(data)
    for start, end in sorted(rng.sample(spans, min(len(spans), rng.choice([1, 1, 1, 2, 4]))), reverse=True):
        out[start:end] = rng.choice(SPECIAL).encode("utf-8")
    return bytes(out)


def _lines(data: bytes, rng) -> bytes:
    lines = data.split(b"\n")
    if len(lines) < 2:
        return _bytes(data, rng)
    i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
    op = rng.choice(["delete", "duplicate", "swap", "blank"])
    if op == "delete":
        del lines[i]
    elif op == "duplicate":
        lines.insert(i, lines[j])
    elif op == "swap":
        lines[i], lines[j] = lines[j], lines[i]
    else:
        lines[i] = b""
    return b"\n".join(lines)


def _names(data: bytes, rng) -> bytes:
    """One name="..." attribute given the value of another (duplicate names), or emptied."""
    found = list(NAME_RE.finditer(data))
    if len(found) < 2:
        return _numbers(data, rng)
    target, source = rng.sample(found, 2)
    value = source.group(1) if rng.random() < 0.8 else b""
    return data[:target.start(1)] + value + data[target.end(1):]


def _elements(data: bytes, rng) -> bytes:
    """A simple <tag>text</tag> element deleted or its text emptied."""
    found = list(re.finditer(rb"<(\w+)>[^<]*</\1>", data))
    if not found:
        return _lines(data, rng)
    m = rng.choice(found)
    new = b"" if rng.random() < 0.5 else b"<" + m.group(1) + b"></" + m.group(1) + b">"
    return data[:m.start()] + new + data[m.end():]


def _bytes(data: bytes, rng) -> bytes:
    out = bytearray(data)
    if not out:
        return b"\xff"
    for _ in range(rng.choice([1, 1, 2, 8])):
        out[rng.randrange(len(out))] = rng.choice([0x00, 0xFF, 0xC3, 0x80, 0x0A, 0x09, 0x3C, rng.randrange(256)])
    return bytes(out)


def _cut(data: bytes, rng) -> bytes:
    return data[: rng.randrange(max(1, len(data)))]


def _binary(data: bytes, rng) -> bytes:
    """C3D: bytes, 16-bit words or 32-bit floats set to special values, mostly in the header and
    parameter section."""
    out = bytearray(data)
    hot = min(len(out), rng.choice([512, 2048, 8192, len(out)]))
    low = 512 if hot > 600 and rng.random() < 0.6 else 0
    i = rng.randrange(low, max(low + 1, hot - 4))
    kind = rng.choice(["byte", "byte", "word", "float", "four"])
    if kind == "byte":
        out[i] = rng.choice([0, 1, 2, 7, 8, 127, 128, 255, rng.randrange(256)])
    elif kind == "word":
        out[i:i + 2] = rng.choice([b"\xff\xff", b"\x00\x00", b"\xff\x7f", b"\x00\x80", b"\x01\x00"])
    elif kind == "float":
        out[i:i + 4] = rng.choice([np.float32(v).tobytes() for v in (np.nan, np.inf, -np.inf, 1e38, 0.0, -1.0)])
    else:
        out[i:i + 4] = bytes(rng.randrange(256) for _ in range(4))
    return bytes(out)


def unchanged(data: bytes, rng) -> bytes:
    """The seed as it is (to check that a target accepts it)."""
    return data


TEXT_MUTATORS = [_numbers, _numbers, _numbers, _lines, _bytes, _cut]
XML_MUTATORS = [_xml_numbers, _xml_numbers, _xml_numbers, _xml_numbers, _names, _elements, _lines, _bytes, _cut]
BINARY_MUTATORS = [_binary, _binary, _binary, _cut]


# ---- formats: seeds and targets ---------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Format:
    name: str
    seeds: tuple  # paths relative to ../shared/data
    mutators: tuple
    target: str  # name of a function below: target(case_path, data_root, out_dir) -> [output paths]
    suffix: str


def _arrays_finite(label, *arrays):
    for a in arrays:
        a = np.asarray(a, dtype=float)
        if a.size and not np.isfinite(a).all():
            raise GarbageOutput(f"{label}: {int((~np.isfinite(a)).sum())} values are not finite")


class GarbageOutput(Exception):
    """A result accepted with NaN/inf where every number must be finite."""


def _quiet():
    warnings.simplefilter("ignore")


def target_osim(path, data, out):
    from osimcal.model import load_model
    from osimcal.model.write import write_model
    from osimcal.scaling.rules import scale_model

    model = load_model(path)
    q = np.array([model.default_q])
    _arrays_finite("model default pose", model.marker_positions(q) if model.markers else [], q)
    scaled = scale_model(model, {b.name: 1.1 for b in model.bodies})
    return [write_model(scaled, Path(out) / "scaled.osim")]


def target_marker_set(path, data, out):
    from osimcal.model import load_model
    from osimcal.model.write import write_model

    model = load_model(Path(data) / "gait2392" / "gait2392_simbody.osim", markers=path)
    _arrays_finite("markers", model.marker_positions(np.array([model.default_q])))
    return [write_model(model, Path(out) / "with_markers.osim")]


def target_ik_setup(path, data, out):
    from osimcal import cli

    return _cli(cli, ["ik", "--setup", str(path), "-o", str(Path(out) / "ik.mot"), "--errors", str(Path(out) / "e.sto")], out)


def target_scale_setup(path, data, out):
    from osimcal.scaling import run_scale_setup

    run = run_scale_setup(path, output_dir=out)
    return list(run.written)


def target_calibration_setup(path, data, out):
    from osimcal.calibration.setup import check_setup, read_setup

    setup = read_setup(path)
    check_setup(setup, source=path)  # as `osimcal calibrate --setup` checks it
    return []


def target_trc(path, data, out):
    from osimcal import cli

    if Path(path).name.startswith("arm26"):
        return _cli(cli, ["ik", str(Path(data) / "arm26" / "arm26.osim"), str(path), "-o", str(Path(out) / "ik.mot")], out)
    return _cli(cli, ["convert", str(path), "-o", str(Path(out) / "copy.trc")], out)


MOTION_MODELS = {"arm26": "arm26/arm26.osim", "gait10dof18musc": "corpus/opensim-core/formats/gait10dof18musc_subject01.osim"}
"""The model each seed motion poses (by the prefix of its file name): a motion of another model is
bad input (`osimcal.kinematics.motion.coordinates_from_motion`)."""


def target_motion(path, data, out):
    from osimcal import cli

    model = next(m for prefix, m in MOTION_MODELS.items() if Path(path).name.startswith(prefix))
    return _cli(cli, ["fk", str(Path(data) / model), str(path), "-o", str(Path(out) / "fk.trc")], out)


def target_c3d(path, data, out):
    from osimcal import cli

    return _cli(cli, ["convert", str(path), "-o", str(Path(out) / "c3d.trc")], out)


def target_vtp(path, data, out):
    from osimcal.mesh.vtp import read_vtp, write_vtp

    mesh = read_vtp(path)
    _arrays_finite("mesh vertices", mesh.vertices)
    target = Path(out) / "copy.vtp"
    write_vtp(target, mesh)
    return [target]


class CliError(Exception):
    """The CLI returned 2 (bad input): its message is the error."""


def _cli(cli, argv, out):
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(argv)
    if code == 2:
        lines = [line for line in err.getvalue().splitlines() if line.startswith("osimcal: error:")]
        raise CliError(lines[-1] if lines else err.getvalue().strip() or "exit 2")
    if code not in (0, 3):
        raise RuntimeError(f"the CLI returned {code}")
    return sorted(Path(out).rglob("*.*"))


FORMATS = [
    Format("osim", ("arm26/arm26.osim", "leg39/leg39.osim"), tuple(XML_MUTATORS), "target_osim", ".osim"),
    Format("marker set", ("gait2392/gait2392_Scale_MarkerSet.xml",), tuple(XML_MUTATORS), "target_marker_set", ".xml"),
    Format("IK setup", ("arm26/arm26_Setup_InverseKinematics.xml",), tuple(XML_MUTATORS), "target_ik_setup", ".xml"),
    Format("Scale setup", ("@arm26_scale_setup",), tuple(XML_MUTATORS), "target_scale_setup", ".xml"),
    Format("calibration setup", ("@arm26_calibration_setup",), tuple(XML_MUTATORS), "target_calibration_setup", ".xml"),
    Format("trc", ("arm26/arm26_elbow_flex.trc", "corpus/opensim-core/formats/dataWithNaNsOfDifferentCases.trc",
                   "corpus/opensim-core/formats/dataWithEformat.trc", "gait2392/subject01_static.trc"),
           tuple(TEXT_MUTATORS), "target_trc", ".trc"),
    Format("mot/sto", ("arm26/OutputReference/arm26_InverseKinematics.mot",
                       "corpus/opensim-core/formats/gait10dof18musc_ik_CRLF_line_ending.mot"),
           tuple(TEXT_MUTATORS), "target_motion", ".mot"),
    Format("c3d", ("corpus/c3d-vendors/FP_Type3.c3d", "corpus/c3d-vendors/Optotrak.c3d",
                   "corpus/c3d-vendors/read_NOTworking2.c3d", "c3d/ChgtDirection04.c3d"), tuple(BINARY_MUTATORS), "target_c3d", ".c3d"),
    Format("vtp", ("Geometry/treadmill.vtp", "Geometry/pat.vtp", "Geometry/fibula.vtp"), tuple(TEXT_MUTATORS), "target_vtp", ".vtp"),
]


def _generated_seed(name: str, data: Path) -> bytes:
    """Seed setups written for arm26 (inputs named by absolute path, so the mutant can sit anywhere)."""
    arm = data / "arm26"
    if name == "@arm26_scale_setup":
        return f"""<?xml version="1.0" encoding="UTF-8"?>
<OpenSimDocument Version="40000"><ScaleTool name="arm26_subject"><mass>2.5</mass><height>-1</height>
<GenericModelMaker><model_file>{arm / 'arm26.osim'}</model_file></GenericModelMaker>
<ModelScaler><apply>true</apply><scaling_order>measurements</scaling_order>
<MeasurementSet><objects><Measurement name="arm"><apply>true</apply>
<MarkerPairSet><objects><MarkerPair><markers>r_acromion r_humerus_epicondyle</markers></MarkerPair></objects></MarkerPairSet>
<BodyScaleSet><objects><BodyScale name="r_humerus"><axes>X Y Z</axes></BodyScale>
<BodyScale name="r_ulna_radius_hand"><axes>X Y Z</axes></BodyScale></objects></BodyScaleSet></Measurement></objects></MeasurementSet>
<marker_file>{arm / 'arm26_elbow_flex.trc'}</marker_file><time_range>0 0.1</time_range>
<output_model_file>scaled.osim</output_model_file><output_scale_file>scale_set.xml</output_scale_file></ModelScaler>
<MarkerPlacer><apply>true</apply><IKTaskSet><objects>
<IKMarkerTask name="r_acromion"><apply>true</apply><weight>1</weight></IKMarkerTask>
<IKMarkerTask name="r_radius_styloid"><apply>true</apply><weight>2</weight></IKMarkerTask></objects></IKTaskSet>
<marker_file>{arm / 'arm26_elbow_flex.trc'}</marker_file><time_range>0 0.05</time_range>
<output_model_file>placed.osim</output_model_file><output_motion_file>static.mot</output_motion_file>
<max_marker_movement>-1</max_marker_movement></MarkerPlacer></ScaleTool></OpenSimDocument>
""".encode()
    if name == "@arm26_calibration_setup":
        from osimcal.calibration.setup import template

        text = template()
        text = re.sub(r"<model_file>[^<]*</model_file>", f"<model_file>{arm / 'arm26.osim'}</model_file>", text)
        text = re.sub(r"<trial_files>[^<]*</trial_files>", f"<trial_files>{arm / 'arm26_elbow_flex.trc'}</trial_files>", text)
        return text.encode()
    raise KeyError(name)


def seed_bytes(seed: str, data: Path) -> bytes:
    return _generated_seed(seed, data) if seed.startswith("@") else (data / seed).read_bytes()


# ---- running a case ---------------------------------------------------------------------------
def _peak_rss() -> int:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _scan(paths) -> None:
    """Outputs whose numbers must be finite: .mot coordinates, .osim numbers, .trc and .vtp values
    (a .trc may hold 'nan' for missing markers; a marker-error .sto may hold NaN too)."""
    for path in paths:
        path = Path(path)
        if path.suffix == ".mot":
            from osimcal.mocap import read_motion

            table = read_motion(path)
            _arrays_finite(f"{path.name}", table.values, table.times)
        elif path.suffix in (".osim", ".xml"):
            from osimcal.model.document import read_document

            try:
                read_document(path)  # refuses NaN, inf where OpenSim has no use for it, absurd values
            except Exception as exc:  # noqa: BLE001
                raise GarbageOutput(f"{path.name}: {exc}") from None
        elif path.suffix == ".vtp":
            from osimcal.mesh.vtp import read_vtp

            read_vtp(path)  # refuses non-finite points
        elif path.suffix == ".trc":
            from osimcal.mocap import read_trc

            _arrays_finite(f"{path.name}", np.nan_to_num(read_trc(path).positions, nan=0.0))


def _case_child(target: str, path: str, data: str, out: str):
    _quiet()
    outputs = globals()[target](path, data, out)
    _scan(outputs)
    return _peak_rss()


@dataclasses.dataclass
class Case:
    format: str
    seed: str
    index: int
    mutator: str
    outcome: str
    seconds: float
    peak_bytes: int = 0
    detail: str = ""


def _classify_child_error(exc: ChildError, names) -> tuple[str, str]:
    message = exc.message
    if exc.type_name == "GarbageOutput":
        return "garbage", message
    named = any(n and n in message for n in names)
    if exc.osimcal or exc.type_name in ("CliError", "FileNotFoundError", "MeshNotFoundError"):
        return ("error" if named else "unnamed"), message
    deepest = [line for line in exc.trace.splitlines() if "osimcal/" in line and "tests/fuzz" not in line]
    return "crash", f"{exc.type_name}: {message[:200]} [{deepest[-1].strip() if deepest else 'no osimcal frame'}]"


def run_case(fmt: Format, seed: str, index: int, base_seed: int, data: Path, work: Path) -> Case:
    rng = random.Random(f"{base_seed}:{fmt.name}:{seed}:{index}")
    mutator = rng.choice(fmt.mutators)
    content = mutator(seed_bytes(seed, data), rng)
    folder = work / f"case{index}"
    folder.mkdir(parents=True)
    seed_name = Path(seed.lstrip("@")).name
    path = folder / (Path(seed_name).stem + fmt.suffix if seed.startswith("@") else seed_name)
    if not seed.startswith("@"):  # the files beside the seed (a setup's model and trial)
        for companion in (data / seed).parent.iterdir():
            if companion.is_file() and companion.name != seed_name:
                os.symlink(companion, folder / companion.name)
    path.write_bytes(content)
    out = folder / "out"
    out.mkdir()
    start = time.perf_counter()
    peak, detail = 0, ""
    try:
        peak = run_limited(_case_child, (fmt.target, str(path), str(data), str(out)), timeout_s=TIME_LIMIT_S,
                           memory_bytes=MEMORY_LIMIT)
        outcome = "ok"
    except SandboxError as exc:
        outcome = {"timeout": "hang", "memory": "memory"}.get(exc.kind, "crash")
        detail = exc.detail
    except ChildError as exc:
        outcome, detail = _classify_child_error(exc, [path.name, str(data)])
    seconds = time.perf_counter() - start
    shutil.rmtree(folder, ignore_errors=True)
    return Case(fmt.name, seed, index, mutator.__name__.strip("_"), outcome, seconds, peak, detail)


def _plan(n_cases: int, formats) -> list:
    """(format, seed, index) of each case: formats in turn, each format's seeds in turn."""
    return [(formats[i % len(formats)], formats[i % len(formats)].seeds[(i // len(formats)) % len(formats[i % len(formats)].seeds)], i)
            for i in range(n_cases)]


def _run_chunk(chunk, base_seed, data, work):
    return [run_case(fmt, seed, i, base_seed, data, work) for fmt, seed, i in chunk]


def run(n_cases: int, base_seed: int = 0, data: Path | None = None, formats=None, workers: int = 1,
        progress=None) -> list[Case]:
    """`n_cases` cases spread evenly over the formats (and their seeds), from `base_seed`, on
    `workers` processes (each case in its own limited child)."""
    from tests.conftest import SHARED_DATA

    data = Path(data or SHARED_DATA)
    formats = [f for f in FORMATS if formats is None or f.name in formats]
    _preload()
    plan = _plan(n_cases, formats)
    with tempfile.TemporaryDirectory(prefix="osimcal-fuzz-") as work:
        if workers <= 1:
            cases = []
            for fmt, seed, i in plan:
                cases.append(run_case(fmt, seed, i, base_seed, data, Path(work)))
                if progress:
                    progress(cases[-1])
            return cases
        import concurrent.futures
        import multiprocessing

        chunks = [plan[k::workers * 8] for k in range(workers * 8)]
        cases = []
        with concurrent.futures.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as pool:
            for done in pool.map(_run_chunk, chunks, [base_seed] * len(chunks), [data] * len(chunks), [Path(work)] * len(chunks)):
                cases += done
                if progress:
                    for case in done:
                        progress(case)
    return sorted(cases, key=lambda c: c.index)


def _preload():
    """Import what the targets use once, so that each forked case inherits it."""
    import ezc3d  # noqa: F401
    import trimesh  # noqa: F401

    from osimcal import cli  # noqa: F401
    from osimcal.calibration import setup  # noqa: F401
    from osimcal.mesh import vtp  # noqa: F401
    from osimcal.scaling import run_scale_setup  # noqa: F401


def table(cases: list[Case]) -> str:
    """Counts per format and outcome, the slowest case and the largest memory."""
    by = {}
    for c in cases:
        by.setdefault(c.format, Counter())[c.outcome] += 1
    total = Counter(c.outcome for c in cases)
    head = f"{'format':<18}{'cases':>7}" + "".join(f"{o:>9}" for o in OUTCOMES)
    rows = [head, "-" * len(head)]
    for name, counts in list(by.items()) + [("all", total)]:
        rows.append(f"{name:<18}{sum(counts.values()):>7}" + "".join(f"{counts.get(o, 0):>9}" for o in OUTCOMES))
    slowest = max(cases, key=lambda c: c.seconds)
    biggest = max(cases, key=lambda c: c.peak_bytes)
    rows.append(f"slowest case {slowest.seconds:.1f} s ({slowest.format}, {slowest.outcome}); largest child "
                f"{biggest.peak_bytes / 2**20:.0f} MiB ({biggest.format}); limits {TIME_LIMIT_S:g} s, {MEMORY_LIMIT / 2**30:g} GiB")
    return "\n".join(rows)


def failures(cases: list[Case]) -> list[Case]:
    return [c for c in cases if c.outcome not in ("ok", "error")]


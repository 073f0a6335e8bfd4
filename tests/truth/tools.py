"""The two tools run on a synthetic subject's files: OpenSim's ScaleTool (measurement-based
factors, then its marker placer on the static trial) + InverseKinematicsTool on the walk, and
`osimcal calibrate` as a user runs it (its command line, in process)."""

from __future__ import annotations

import contextlib
import io
import os
import time
from pathlib import Path

from lxml import etree

from .cases import Case
from .opensim_io import opensim, quiet_stdout
from .paths import resolve

__all__ = ["run_opensim", "run_osimcal", "OSIMCAL_BOOTSTRAP"]

OSIMCAL_BOOTSTRAP = 20
TEMPLATE = "gait2392/subject01_Setup_Scale.xml"


def _set(parent, path: str, text: str) -> None:
    parent.find(path).text = text


def _measurement_set(case: Case):
    """OpenSim's <MeasurementSet> for `case.measurements` (uniform X Y Z factors per body)."""
    root = etree.Element("MeasurementSet", name=case.name)
    objects = etree.SubElement(root, "objects")
    for name, pairs, bodies in case.measurements:
        m = etree.SubElement(objects, "Measurement", name=name)
        etree.SubElement(m, "apply").text = "true"
        pair_set = etree.SubElement(etree.SubElement(m, "MarkerPairSet"), "objects")
        for a, b in pairs:
            etree.SubElement(etree.SubElement(pair_set, "MarkerPair"), "markers").text = f"{a} {b}"
        body_set = etree.SubElement(etree.SubElement(m, "BodyScaleSet"), "objects")
        for body in bodies:
            etree.SubElement(etree.SubElement(body_set, "BodyScale", name=body), "axes").text = "X Y Z"
    return root


def _marker_tasks(names, weights=None):
    root = etree.Element("IKTaskSet")
    objects = etree.SubElement(root, "objects")
    for n in names:
        task = etree.SubElement(objects, "IKMarkerTask", name=n)
        etree.SubElement(task, "apply").text = "true"
        etree.SubElement(task, "weight").text = str((weights or {}).get(n, 1.0))
    return root


def _replace(parent, old_tag: str, new) -> None:
    old = parent.find(old_tag)
    parent.replace(old, new)


def scale_setup(case: Case, folder: Path, out: Path, truth: dict, static_end: float) -> Path:
    """A ScaleTool setup for the subject in `folder`: subject01_Setup_Scale.xml's (gait2392) or
    `case.measurements` with every static marker at weight 1 in the marker placer (others)."""
    tree = etree.parse(str(resolve(case.scale_setup or TEMPLATE)))
    tool = tree.getroot().find("ScaleTool")
    _set(tool, "mass", f"{case.mass}")
    maker, scaler, placer = tool.find("GenericModelMaker"), tool.find("ModelScaler"), tool.find("MarkerPlacer")
    _set(maker, "model_file", str(resolve(case.model)))
    _set(maker, "marker_set_file", str(resolve(case.marker_set)) if case.marker_set else "Unassigned")
    _set(scaler, "scaling_order", "measurements")
    if case.scale_setup is None:
        _replace(scaler, "MeasurementSet", _measurement_set(case))
        _replace(placer, "IKTaskSet", _marker_tasks(truth["static_markers"]))
    # OpenSim prefixes the setup's folder to these paths, absolute or not: give them relative to it
    static = os.path.relpath(folder / "static.trc", out)
    for element in (scaler, placer):
        _set(element, "marker_file", static)
        _set(element, "time_range", f"0 {static_end}")
    _set(scaler, "output_model_file", "scaled_only.osim")
    _set(scaler, "output_scale_file", "scale_set.xml")
    _set(placer, "output_motion_file", "static_pose.mot")
    _set(placer, "output_model_file", "scaled.osim")
    path = out / "setup_scale.xml"
    tree.write(str(path), xml_declaration=True, encoding="UTF-8")
    return path


def run_opensim(case: Case, folder, truth: dict) -> dict:
    """OpenSim's Scale (measurements + marker placer) and IK of the walk; paths and seconds."""
    osim = opensim()
    folder = Path(folder)
    out = folder / "opensim"
    out.mkdir(exist_ok=True)
    start = time.perf_counter()
    setup = scale_setup(case, folder, out, truth, static_end=1.0)
    with quiet_stdout():
        ok = osim.ScaleTool(str(setup)).run()
    if not ok:
        raise RuntimeError(f"OpenSim's ScaleTool failed on {setup}")
    ik = osim.InverseKinematicsTool(str(resolve(case.ik_setup))) if case.ik_setup else osim.InverseKinematicsTool()
    if not case.ik_setup:
        tasks = osim.IKTaskSet()
        for n in truth["walk_markers"]:
            task = osim.IKMarkerTask()
            task.setName(n)
            task.setWeight(1.0)
            task.setApply(True)
            tasks.cloneAndAppend(task)
        ik.set_IKTaskSet(tasks)
    table = osim.TimeSeriesTableVec3(str(folder / "walk.trc"))
    times = table.getIndependentColumn()
    ik.set_model_file(str(out / "scaled.osim"))
    ik.setMarkerDataFileName(str(folder / "walk.trc"))
    ik.setStartTime(times[0])
    ik.setEndTime(times[-1])
    ik.set_report_errors(False)
    ik.set_results_directory(str(out))
    ik.setOutputMotionFileName(str(out / "walk_ik.mot"))
    with quiet_stdout():
        ok = ik.run()
    if not ok:
        raise RuntimeError(f"OpenSim's IK failed on {folder / 'walk.trc'}")
    return {"model": out / "scaled.osim", "motion": out / "walk_ik.mot", "seconds": time.perf_counter() - start}


def model_height_args(case: Case) -> list[str]:
    """`--model-height H` for a case without meshes: the generic model's extent measured as
    `subject.subject_height` measures the subject's (none for a case with meshes: the calibration
    measures the generic model itself)."""
    import warnings  # noqa: PLC0415

    from osimcal.model import load_model  # noqa: PLC0415
    from osimcal.scaling.uniform import default_pose_extent  # noqa: PLC0415

    if case.geometry is not None:
        return []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        generic = load_model(resolve(case.model), markers=resolve(case.marker_set) if case.marker_set else None)
    return ["--model-height", f"{default_pose_extent(generic, meshes=False):.6f}"]


def run_osimcal(case: Case, folder, truth: dict, *, bootstrap: int = OSIMCAL_BOOTSTRAP, extra=()) -> dict:
    """`osimcal calibrate GENERIC walk.trc --static static.trc ... --bootstrap B -o osimcal/`;
    the exit code, the calibrated model, the walk's IK, calibration.json and seconds."""
    from osimcal.cli import main  # noqa: PLC0415

    folder = Path(folder)
    out = folder / "osimcal"
    args = ["calibrate", str(resolve(case.model)), str(folder / "walk.trc"), "--static", str(folder / "static.trc"),
            "--height", f"{truth['height_m']:.6f}", "--mass", f"{case.mass}", "--bootstrap", str(bootstrap), "-o", str(out)]
    if case.marker_set:
        args += ["--markers", str(resolve(case.marker_set))]
    args += model_height_args(case)
    if out.is_dir() and any(out.iterdir()):  # a kept subject run again replaces its previous run
        args.append("--overwrite")
    args += list(extra)
    start = time.perf_counter()
    log = io.StringIO()
    with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
        try:
            code = main(args)
        except SystemExit as exc:
            code = exc.code
    stem = Path(case.model).stem
    return {"exit_code": code, "model": out / f"{stem}_calibrated.osim", "motion": out / "walk_ik.mot",
            "calibration": out / "calibration.json", "log": log.getvalue(), "seconds": time.perf_counter() - start,
            "args": args}

"""The ScaleTool route: setup files, measurement factors, marker placement, files, CLI."""

from __future__ import annotations

import shutil
import warnings

import numpy as np
import pytest

from osimcal.cli import main
from osimcal.errors import ConfigError, OsimParseError
from osimcal.mocap import read_markers, read_motion
from osimcal.model import load_model
from osimcal.scaling import read_scale_setup, run_scale_setup
from osimcal.scaling.measurements import frame_range
from tests.conftest import require_opensim, shared_path
from tests.scaling.helpers import compare

FILES = ("gait2392_simbody.osim", "gait2392_Scale_MarkerSet.xml", "subject01_static.trc", "subject01_Setup_Scale.xml")
OUTPUTS = ("subject01_scaledOnly.osim", "subject01_scaleSet_applied.xml", "subject01_static_output.mot", "subject01_simbody.osim")


def _copy_case(folder):
    for name in FILES:
        shutil.copy(shared_path("gait2392", name), folder / name)
    return folder / "subject01_Setup_Scale.xml"


@pytest.fixture(scope="module")
def opensim_run(tmp_path_factory):
    """OpenSim 4.6's ScaleTool run on a copy of the gait2392 case: (folder, opensim module)."""
    osim = require_opensim()
    folder = tmp_path_factory.mktemp("opensim_scale")
    setup = _copy_case(folder)
    osim.ScaleTool(str(setup)).run()
    return folder, osim


@pytest.fixture(scope="module")
def ours(tmp_path_factory):
    folder = tmp_path_factory.mktemp("osimcal_scale")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = run_scale_setup(shared_path("gait2392", "subject01_Setup_Scale.xml"), output_dir=folder)
    return folder, run


def test_read_the_20302_setup(shared):
    setup = read_scale_setup(shared("gait2392", "subject01_Setup_Scale.xml"))
    assert setup.name == "subject01" and setup.mass == 72.6
    assert setup.model_file == shared("gait2392", "gait2392_simbody.osim")
    assert setup.scaling_order == ("measurements", "manualScale")
    assert [m.name for m in setup.measurements] == ["torso", "pelvis", "thigh", "shank", "foot"]
    assert setup.measurements[2].pairs == (("R.ASIS", "R.Knee.Lat"), ("L.ASIS", "L.Knee.Lat"))
    assert setup.measurements[2].bodies[0] == ("femur_r", (0, 1, 2))
    np.testing.assert_array_equal(setup.manual_scales["tibia_l"], [0.988523] * 3)
    assert setup.scaler_time_range == (1.0, 2.0) and setup.preserve_mass_distribution
    assert setup.output_marker_file is None  # "Unassigned"
    assert setup.coordinate_file is None  # empty
    assert len(setup.tasks.marker_weights) == 39 and setup.tasks.marker_weights["R.ASIS"] == 1000.0
    assert [t.name for t in setup.tasks.coordinate_tasks][-1] == "lumbar_extension"


def test_read_a_40600_setup_printed_by_opensim(osim, tmp_path, shared):
    tool = osim.ScaleTool()
    tool.setName("s2")
    tool.setSubjectMass(60.0)
    tool.getGenericModelMaker().setModelFileName("sub/model.osim")
    tool.getModelScaler().setMarkerFileName("static.trc")
    tool.getMarkerPlacer().setApply(False)
    path = tmp_path / "setup.xml"
    tool.printToXML(str(path))
    setup = read_scale_setup(path)
    assert setup.name == "s2" and setup.mass == 60.0
    assert setup.model_file == tmp_path / "sub" / "model.osim"
    assert setup.scaler_marker_file == tmp_path / "static.trc"
    assert setup.marker_set_file is None and not setup.placer_apply and setup.output_model_file is None


def test_bad_setups_are_clear_errors(tmp_path, shared):
    text = shared("gait2392", "subject01_Setup_Scale.xml").read_text()
    bad = tmp_path / "bad.xml"
    bad.write_text(text.replace("<mass>      72.60000000 </mass>", "<mass> 0 </mass>"))
    with pytest.raises(OsimParseError, match="mass"):
        read_scale_setup(bad)
    bad.write_text(text.replace("measurements manualScale", "measurements guess"))
    with pytest.raises(OsimParseError, match="guess"):
        read_scale_setup(bad)
    bad.write_text("<OpenSimDocument><IKTool/></OpenSimDocument>")
    with pytest.raises(OsimParseError, match="ScaleTool"):
        read_scale_setup(bad)


def test_frame_range_is_opensims():
    times = np.arange(10) * 0.1
    assert frame_range(times, 0.25, 0.55) == (2, 6)  # last frame <= start, first frame >= end
    assert frame_range(times, 0.2, 0.5) == (2, 5)
    assert frame_range(times, -1.0, 0.05) == (0, 1)
    with pytest.raises(ConfigError, match="no frame"):
        frame_range(times, 2.0, 3.0)


def test_measurement_factors_match_opensim(opensim_run, ours):
    folder, osim = opensim_run
    setup = read_scale_setup(folder / "subject01_Setup_Scale.xml")
    tool = osim.ScaleTool(str(folder / "subject01_Setup_Scale.xml"))  # keep it alive: the scaler is its member
    scaler = tool.getModelScaler()
    model = osim.Model(str(folder / "gait2392_simbody.osim"))
    model.updateMarkerSet(osim.MarkerSet(str(folder / "gait2392_Scale_MarkerSet.xml")))
    state = model.initSystem()
    data = osim.MarkerData(str(folder / "subject01_static.trc"))
    data.convertToUnits(model.getLengthUnits())
    measurements = scaler.getMeasurementSet()
    run = ours[1]
    for i, result in enumerate(run.measurements):
        assert result.name == measurements.get(i).getName() == setup.measurements[i].name
        assert result.factor == pytest.approx(scaler.computeMeasurementScaleFactor(state, model, data, measurements.get(i)), rel=1e-12)
    # the baseline table; manual scales overwrite the thigh and shank measurements
    table = {"pelvis": 1.025, "femur_r": 1.147, "tibia_r": 0.989, "talus_r": 1.114, "calcn_r": 1.027, "toes_r": 1.027, "torso": 1.080}
    for body, value in table.items():
        assert run.factors[body] == pytest.approx([value] * 3, abs=6e-4)


def test_scaled_model_matches_opensims_scaled_only_model(opensim_run, ours):
    errors = compare(load_model(ours[0] / "subject01_scaledOnly.osim"), load_model(opensim_run[0] / "subject01_scaledOnly.osim"))
    assert max(errors.values()) < 1e-9, errors


def test_placed_markers_match_opensim(opensim_run, ours, shared):
    run = ours[1]
    placed = load_model(ours[0] / "subject01_simbody.osim")
    reference = load_model(shared("gait2392", "OutputReference", "subject01_simbody.osim"))
    fresh = load_model(opensim_run[0] / "subject01_simbody.osim")
    for m in placed.markers:
        ref = reference.markers[reference.marker_index(m.name)]
        assert np.linalg.norm(m.location_in_body - ref.location_in_body) < 1e-3, m.name
        new = fresh.markers[fresh.marker_index(m.name)]
        # OpenSim 4.6's assembler stops short along the lumbar joint (torso markers weigh 1,
        # the pelvis 1000): our pose fits at least as well, torso markers differ by up to 11 mm
        limit = 0.015 if fresh.bodies[new.body].name == "torso" else 1e-3
        assert np.linalg.norm(m.location_in_body - new.location_in_body) < limit, m.name
    assert len(run.placement.moved) == 39 and run.placement.rms == pytest.approx(0.0332, abs=1e-3)
    # compare the static-pose IK cost of both poses (OpenSim's states file is in radians)
    table = read_motion(opensim_run[0] / "subject01_static_output.mot")
    q_theirs = run.placement.q.copy()
    for i, c in enumerate(run.scaled.coordinates):
        column = [k for k, name in enumerate(table.columns) if name.endswith(f"/{c.name}/value")]
        q_theirs[i] = table.values[0, column[0]]
    ours, theirs = _cost(run, run.placement.q), _cost(run, q_theirs)
    assert run.placement.objective == pytest.approx(ours, rel=1e-9)  # the objective the summary reports is the real one
    assert ours <= theirs  # measured: 6.04508 against OpenSim 4.6's 6.04829 (4 torso markers placed 1-10 mm apart)
    assert run.placement.placed_objective < 0.01 * run.placement.objective  # moved markers sit on the trial
    assert f"{run.placement.objective:.6g}" in run.summary()


def _cost(run, q):
    setup, model = run.setup, run.scaled
    trial = read_markers(setup.placer_marker_file).between(*setup.placer_time_range)
    x = model.marker_positions(q[None])[0]
    e = trial.positions.mean(axis=0)
    total = sum(w * float(np.sum((x[model.marker_index(n)] - e[trial.index(n)]) ** 2)) for n, w in setup.tasks.marker_weights.items())
    for task in setup.tasks.coordinate_tasks:
        i = model.coordinate_index(task.name)
        value = model.coordinates[i].default_value if task.value_type == "default_value" else task.value
        total += task.weight * (q[i] - value) ** 2
    return total


def test_outputs_are_written_and_load_in_opensim(opensim_run, ours):
    folder, run = ours
    osim = opensim_run[1]
    assert sorted(p.name for p in folder.iterdir()) == sorted(OUTPUTS)
    for name in ("subject01_scaledOnly.osim", "subject01_simbody.osim"):
        osim.Model(str(folder / name)).initSystem()
    motion = read_motion(folder / "subject01_static_output.mot")
    assert motion.n_rows == 1 and motion.times[0] == 1.0
    scale_set = osim.ScaleSet(str(folder / "subject01_scaleSet_applied.xml"))
    assert scale_set.getSize() == len(run.scaled.bodies)


def test_set_defaults_and_markers_missing_from_the_trial(tmp_path, shared):
    setup = _copy_case(tmp_path)
    trc = tmp_path / "subject01_static.trc"
    lines = trc.read_text().splitlines()
    names = lines[3].split("\t")
    drop = names.index("Sternum")
    cut = lambda line, k: "\t".join(v for j, v in enumerate(line.split("\t")) if j not in (k, k + 1, k + 2))  # noqa: E731
    lines[3] = cut(lines[3], drop)
    lines[4] = "\t\t" + "\t".join(f"{a}{i}" for i in range(1, 49) for a in "XYZ")  # renumbered, as OpenSim needs
    lines[2] = lines[2].replace("\t49\t", "\t48\t")
    lines[6:] = [cut(line, drop) for line in lines[6:]]
    trc.write_text("\n".join(lines) + "\n")
    with pytest.warns(Warning, match="Sternum"):
        run = run_scale_setup(setup, output_dir=tmp_path / "out", set_defaults=True)
    placed = load_model(tmp_path / "out" / "subject01_simbody.osim")
    assert "Sternum" in placed.marker_names and "Sternum" in run.placement.kept  # kept, not deleted
    np.testing.assert_allclose([c.default_value for c in placed.coordinates], run.placement.q, atol=1e-15)


@pytest.mark.parametrize("edit,match", [
    (lambda t: t.replace("<markers> R.ASIS L.ASIS </markers>", "<markers> R.ASIS Nose </markers>"), "Nose"),
    (lambda t: t.replace("<time_range>       1.00000000       2.00000000 </time_range>", "<time_range> 7 8 </time_range>"), "no frame"),
])
def test_bad_input_writes_nothing(tmp_path, shared, edit, match):
    setup = _copy_case(tmp_path)
    setup.write_text(edit(setup.read_text()))
    out = tmp_path / "out"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ConfigError, match=match):
            run_scale_setup(setup, output_dir=out)
    assert not out.exists() and not (tmp_path / "subject01_scaledOnly.osim").exists()


def test_cli_setup_and_uniform_routes(tmp_path, shared, capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["scale", "--setup", str(shared("gait2392", "subject01_Setup_Scale.xml")), "-o", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "pelvis" in out and "1.024577" in out and "static pose: 39 markers" in out
    assert (tmp_path / "o" / "subject01_simbody.osim").exists()
    args = ["scale", str(shared("arm26", "arm26.osim")), "--height", "1.8", "--model-height", "1.5", "--mass", "70", "-o"]
    assert main(args + [str(tmp_path / "u.osim")]) == 0
    assert "factor 1.200000" in capsys.readouterr().out
    assert sum(b.mass for b in load_model(tmp_path / "u.osim").bodies) == pytest.approx(70.0)
    assert main(["scale", str(shared("arm26", "arm26.osim")), "--height", "-1", "-o", str(tmp_path / "bad.osim")]) == 2
    assert main(["scale", str(shared("arm26", "arm26.osim")), "--height", "1.8", "--mass", "0", "-o", str(tmp_path / "bad.osim")]) == 2
    assert main(["scale", "--setup", str(shared("gait2392", "subject01_Setup_Scale.xml")), "--height", "1.8"]) == 2
    assert not (tmp_path / "bad.osim").exists()
    assert "error" in capsys.readouterr().err


def test_a_misspelt_element_names_its_line_and_the_known_one(tmp_path, shared):
    """OpenSim ignores <marker_flie> (then scales from no trial); osimcal names file:line."""
    text = shared("gait2392", "subject01_Setup_Scale.xml").read_text()
    bad = tmp_path / "typo.xml"
    for good, typo, parent in (("marker_file", "marker_flie", "ModelScaler"), ("notes", "notse", "ScaleTool"),
                               ("model_file", "model_flie", "GenericModelMaker")):
        bad.write_text(text.replace(f"<{good}>", f"<{typo}>", 1).replace(f"</{good}>", f"</{typo}>", 1))
        line = 1 + bad.read_text().split(f"<{typo}>")[0].count("\n")
        with pytest.raises(OsimParseError, match=rf"typo.xml:{line}: unknown element <{typo}> in <{parent}.*"
                                                 rf"\(did you mean '{good}'\?\)"):
            read_scale_setup(bad)

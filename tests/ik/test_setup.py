"""IK setup files of every version read as OpenSim 4.6 reads them (its InverseKinematicsTool is
the oracle for each setting)."""

from __future__ import annotations

from pathlib import Path

import pytest

from osimcal.errors import OsimParseError
from osimcal.ik.setup import read_ik_setup

_OLD = """<?xml version="1.0" encoding="UTF-8"?>
<OpenSimDocument Version="20201">
  <IKTool name="x">
    <model_file>m.osim</model_file>
    <optimizer_algorithm>ipopt</optimizer_algorithm>
    <IKTaskSet name="t"><objects>
      <IKMarkerTask name="A"><apply>true</apply><weight>2</weight></IKMarkerTask>
      <IKMarkerTask name="B"><apply>false</apply><weight>1</weight></IKMarkerTask>
    </objects></IKTaskSet>
    <IKTrialSet name="trials"><objects>
      <IKTrial name="trial1"><marker_file>a.trc</marker_file><time_range>0.1 0.5</time_range>
        <output_motion_file>o.mot</output_motion_file></IKTrial>
    </objects></IKTrialSet>
  </IKTool>
</OpenSimDocument>
"""


def _opensim_settings(osim, path):
    tool = osim.InverseKinematicsTool(str(path))
    tasks = tool.get_IKTaskSet()
    weights = {tasks.get(i).getName(): tasks.get(i).getWeight() for i in range(tasks.getSize())
               if tasks.get(i).getApply() and tasks.get(i).getConcreteClassName() == "IKMarkerTask"}
    return (tool.get_model_file(), tool.getMarkerDataFileName(), (tool.getStartTime(), tool.getEndTime()),
            tool.get_accuracy(), tool.get_constraint_weight(), tool.getOutputMotionFileName(), weights)


def _ours(path):
    setup = read_ik_setup(path)

    def relative(p):
        return None if p is None else str(Path(p).relative_to(Path(path).parent)).replace("\\", "/")
    return (relative(setup.model_file), relative(setup.marker_file), setup.time_range, setup.accuracy,
            setup.constraint_weight, relative(setup.output_motion_file), setup.tasks.marker_weights)


def _same(ours, theirs):
    """Files, time range, accuracy, constraint weight, output file, marker weights agree."""
    (model, markers, times, accuracy, weight, output, weights) = theirs
    assert ours[:2] == (model, markers) and ours[5] == output and ours[6] == weights
    assert ours[2] == pytest.approx(times) and ours[3] == pytest.approx(accuracy) and ours[4] == weight


@pytest.mark.parametrize("text", [_OLD, "\n".join(_OLD.split("\n")[:1] + _OLD.split("\n")[2:-2]) + "\n"],
                         ids=["OpenSimDocument 20201", "bare IKTool root"])
def test_an_ik_trial_set_is_flattened_as_opensim_does(osim, tmp_path, text):
    path = tmp_path / "setup.xml"
    path.write_text(text)
    _same(_ours(path), _opensim_settings(osim, path))


def test_a_2x_iktool_setup_reads_as_in_opensim(osim, shared):
    path = shared("corpus", "opensim-core", "gait2392_walks", "IKSetup", "subject01_Setup_IK_generic.xml")
    ours = _ours(path)
    _same(ours, _opensim_settings(osim, path))
    assert ours[1] == "../MarkerData/walk_free_01.trc" and len(ours[-1]) == 31


def test_not_an_ik_setup(tmp_path):
    path = tmp_path / "s.xml"
    path.write_text('<OpenSimDocument Version="40000"><ScaleTool name="s"/></OpenSimDocument>')
    with pytest.raises(OsimParseError, match="no <InverseKinematicsTool> element: not an IK setup file"):
        read_ik_setup(path)


def test_a_setup_printed_by_opensim_reads(osim, tmp_path):
    """Every element OpenSim 4.6 writes for an InverseKinematicsTool is one osimcal knows."""
    tool = osim.InverseKinematicsTool()
    tool.setStartTime(0.5)
    tool.setEndTime(1.0)
    path = tmp_path / "setup.xml"
    tool.printToXML(str(path))
    assert read_ik_setup(path).time_range == pytest.approx((0.5, 1.0))


def test_a_misspelt_element_names_its_line_and_the_known_one(osim, tmp_path, shared):
    """OpenSim ignores <time_rnage> and solves the whole trial; osimcal refuses, naming file:line."""
    text = shared("gait2392", "subject01_Setup_IK.xml").read_text()
    assert "<time_range>" in text
    bad = tmp_path / "typo.xml"
    bad.write_text(text.replace("<time_range>", "<time_rnage>").replace("</time_range>", "</time_rnage>"))
    line = 1 + bad.read_text().split("<time_rnage>")[0].count("\n")
    with pytest.raises(OsimParseError, match=rf"typo.xml:{line}: unknown element <time_rnage> in "
                                             r"<InverseKinematicsTool name=\".*\"> \(did you mean 'time_range'\?\)"):
        read_ik_setup(bad)

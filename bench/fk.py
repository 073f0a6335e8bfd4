"""Forward kinematics speed: osimcal (batched) against OpenSim (pose by pose) in one process.

Marker positions of gait2392 (with its marker set) for 10,000 random poses, and positions plus
the marker Jacobian; OpenSim sets each pose and reads every marker's location in ground
(and, for the Jacobian line, computes the station Jacobian of every marker).
Run: python bench/fk.py [n_frames]
"""

from __future__ import annotations

import sys

import numpy as np
from _common import best_of, quiet_opensim, report, require_data

from osimcal.model import load_model
from tests.builders import random_poses


def main(n: int = 10_000) -> None:
    model_path = require_data("gait2392", "gait2392_simbody.osim")
    markers_path = require_data("gait2392", "gait2392_Scale_MarkerSet.xml")
    model = load_model(model_path, markers=markers_path)
    q = random_poses(model, n, seed=0)
    ours_t, ours_x = best_of(lambda: model.marker_positions(q))
    ours_jt, _ = best_of(lambda: model.marker_jacobian(q), repeats=2)

    osim = quiet_opensim()
    om = osim.Model(str(model_path))
    om.updateMarkerSet(osim.MarkerSet(str(markers_path)))
    state = om.initSystem()
    coords = [om.getCoordinateSet().get(name) for name in model.coordinate_names]
    for c in coords:
        c.setLocked(state, False)
    markers = [om.getMarkerSet().get(name) for name in model.marker_names]
    n_os = min(n, 2000)

    def opensim_positions():
        out = np.empty((n_os, len(markers), 3))
        for k in range(n_os):
            for c, v in zip(coords, q[k]):
                c.setValue(state, float(v), False)
            om.realizePosition(state)
            for m, marker in enumerate(markers):
                p = marker.getLocationInGround(state)
                out[k, m] = (p.get(0), p.get(1), p.get(2))
        return out

    theirs_t, theirs_x = best_of(opensim_positions, repeats=1)
    theirs_t *= n / n_os
    err = np.abs(theirs_x - ours_x[:n_os]).max()

    smss = om.getMatterSubsystem()

    def opensim_jacobians():
        J = osim.Matrix()
        for k in range(n_os // 4):
            for c, v in zip(coords, q[k]):
                c.setValue(state, float(v), False)
            om.realizePosition(state)
            for marker in markers:
                smss.calcStationJacobian(state, marker.getParentFrame().getMobilizedBodyIndex(),
                                         marker.get_location(), J)
        return J

    theirs_jt, _ = best_of(opensim_jacobians, repeats=1)
    theirs_jt = theirs_jt * n / (n_os // 4) + theirs_t
    print(f"gait2392, {len(model.markers)} markers, {n} poses (OpenSim timed on {n_os} and scaled); max |difference| {err:.1e} m")
    report("marker positions           ", n, ours_t, theirs_t)
    report("positions + marker Jacobian", n, ours_jt, theirs_jt)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 10_000)

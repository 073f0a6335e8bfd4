"""The truth suite's cases: which generic model, marker set, motion and static pose each synthetic
subject starts from, which markers are moved, and the OpenSim ScaleTool measurements that the
comparator scales with.

Paths are relative to the shared data folder (``../shared/data``) or to the repository (``repo:``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Case", "CASES", "ALL_CASES", "case_named"]


@dataclass(frozen=True)
class Case:
    """One generic model and the protocol its synthetic subjects follow.

    model, marker_set : the generic .osim and the MarkerSet .xml to attach (None: markers inside).
    geometry : the folder of the model's meshes (None: none), for the subject's measured height.
    motion, motion_range : OpenSim coordinates (.mot) of the walk or throw, and the time range used.
    static : how the static pose is made: ("ik", trc, model, (t0, t1)) is OpenSim's IK of a real
        static trial averaged over that range; ("motion", mot, time) a row of a motion; ("default",)
        the model's default pose.
    moved : markers moved 5-20 mm in the subject.
    dynamic_only_absent : markers on the static trial only (not in the walk).
    excluded : model markers no trial has (virtual markers).
    shared_factors : {body: body whose factor it shares} in the subject (a girdle welded to its
        thorax, as the model declares).
    measurements : OpenSim ScaleTool measurements, (name, [(marker, marker), ...], [bodies]).
    scale_setup, ik_setup : the OpenSim setups whose marker-placer and IK tasks are used (None:
        every marker, weight 1).
    free_axes_file : the model's free-axes sidecar (moved markers move along those axes only).
    mass : subject mass (kg).
    """

    name: str
    model: str
    marker_set: str | None
    geometry: str | None
    motion: str
    motion_range: tuple | None
    static: tuple
    moved: tuple
    measurements: tuple
    dynamic_only_absent: tuple = ()
    excluded: tuple = ()
    shared_factors: dict = field(default_factory=dict)
    scale_setup: str | None = None
    ik_setup: str | None = None
    free_axes_file: str | None = None
    mass: float = 75.0


GAIT2392 = Case(
    name="gait2392",
    model="gait2392/gait2392_simbody.osim",
    marker_set="gait2392/gait2392_Scale_MarkerSet.xml",
    geometry="Geometry",
    motion="gait2392/OutputReference/subject01_walk1_ik.mot",
    motion_range=(0.5, 2.5),
    static=("ik", "gait2392/subject01_static.trc", "gait2392/OutputReference/subject01_simbody.osim", (1.0, 1.2)),
    moved=("R.Thigh.Upper", "L.Thigh.Rear", "R.Shank.Upper", "L.Shank.Front", "R.Heel", "V.Sacral", "L.Acromium"),
    dynamic_only_absent=("R.Knee.Lat", "R.Knee.Med", "L.Knee.Lat", "L.Knee.Med",
                         "R.Ankle.Lat", "R.Ankle.Med", "L.Ankle.Lat", "L.Ankle.Med"),
    measurements=(),  # subject01_Setup_Scale.xml's own
    scale_setup="gait2392/subject01_Setup_Scale.xml",
    ik_setup="gait2392/subject01_Setup_IK.xml",
    mass=72.6,
)

LAI2017 = Case(
    name="lai2017",
    model="corpus/opencap/LaiArnoldModified2017_contacts.osim",
    marker_set=None,
    geometry=None,
    motion="corpus/opencap/walking1_videoAndMocap.mot",
    motion_range=None,
    static=("motion", "corpus/opencap/squats1_videoAndMocap.mot", 0.0),
    moved=("r_thigh1_study", "L_thigh3_study", "r_sh1_study", "L_sh2_study", "r_calc_study", "r.PSIS_study",
           "L_shoulder_study"),
    excluded=("RHJC_study", "LHJC_study"),
    measurements=(
        ("pelvis", [("r.ASIS_study", "L.ASIS_study"), ("r.PSIS_study", "L.PSIS_study")], ["pelvis"]),
        ("thigh", [("r.ASIS_study", "r_knee_study"), ("L.ASIS_study", "L_knee_study")],
         ["femur_r", "femur_l", "patella_r", "patella_l"]),
        ("shank", [("r_knee_study", "r_ankle_study"), ("L_knee_study", "L_ankle_study")],
         ["tibia_r", "tibia_l", "talus_r", "talus_l"]),
        ("foot", [("r_calc_study", "r_toe_study"), ("L_calc_study", "L_toe_study")], ["calcn_r", "calcn_l", "toes_r", "toes_l"]),
        ("torso", [("C7_study", "r.PSIS_study"), ("C7_study", "L.PSIS_study")], ["torso"]),
        ("humerus", [("r_shoulder_study", "r_lelbow_study"), ("L_shoulder_study", "L_lelbow_study")], ["humerus_r", "humerus_l"]),
        ("forearm", [("r_lelbow_study", "r_lwrist_study"), ("L_lelbow_study", "L_lwrist_study")],
         ["ulna_r", "ulna_l", "radius_r", "radius_l", "hand_r", "hand_l"]),
    ),
)

WHOLEBODY = Case(
    name="wholebody",
    model="repo:models/osim/wholebody.osim",
    marker_set=None,
    geometry="repo:models/osim/Geometry",
    motion="repo:models/sample/throw1_truth.mot",
    motion_range=None,
    static=("default",),
    moved=("RBWT", "RKNI", "LANE", "RHEE", "C7", "RSHO", "LRAD"),
    shared_factors={"scapula_r": "thorax", "scapula_l": "thorax"},
    free_axes_file="repo:models/osim/wholebody_free_axes.json",
    measurements=(
        ("pelvis", [("RFWT", "LFWT"), ("RBWT", "LBWT")], ["pelvis"]),
        ("thigh", [("RFWT", "RKNE"), ("LFWT", "LKNE")], ["femur_r", "femur_l"]),
        ("shank", [("RKNE", "RANE"), ("LKNE", "LANE")], ["tibia_r", "tibia_l", "talus_r", "talus_l"]),
        ("foot", [("RHEE", "RTOE"), ("LHEE", "LTOE")], ["foot_r", "foot_l"]),
        ("thorax", [("C7", "T10"), ("CLAV", "STRN")], ["thorax", "scapula_r", "scapula_l"]),
        ("head", [("RFHD", "RBHD"), ("LFHD", "LBHD")], ["head"]),
        ("humerus", [("RSHO", "RHUM"), ("LSHO", "LHUM")], ["humerus_r", "humerus_l", "ulna_r", "ulna_l"]),
        ("forearm", [("RHUM", "RWRA"), ("LHUM", "LWRA")], ["radius_r", "radius_l"]),
        ("hand", [("RWRA", "RCAR"), ("LWRA", "LCAR")], ["hand_r", "hand_l"]),
    ),
)

WALK3D = Case(
    name="walk3d",
    model="corpus/opensim-core/walk3d/subject_walk_scaled.osim",
    marker_set=None,
    geometry=None,
    motion="corpus/opensim-core/walk3d/coordinates.sto",
    motion_range=None,
    static=("default",),
    moved=("R.TH1", "L.TH2", "R.SH1", "L.SH2", "R.PSIS", "R.Biceps", "L.Forearm"),
    excluded=("R_HJC", "L_HJC", "MidPSIS", "MidASIS", "MidClavicle", "L.AnkleJoint", "L.KneeJoint", "L.HeelGround",
              "L.MT5Ground", "L.ToeGround", "L.AnkleJointGround", "R.AnkleJoint", "R.KneeJoint", "R.HeelGround",
              "R.MT5Ground", "R.ToeGround", "R.AnkleJointGround"),
    measurements=(
        ("pelvis", [("R.ASIS", "L.ASIS"), ("R.PSIS", "L.PSIS")], ["pelvis"]),
        ("thigh", [("R.ASIS", "R.Knee"), ("L.ASIS", "L.Knee")], ["femur_r", "femur_l", "patella_r", "patella_l"]),
        ("shank", [("R.Knee", "R.Ankle"), ("L.Knee", "L.Ankle")], ["tibia_r", "tibia_l", "talus_r", "talus_l"]),
        ("foot", [("R.Heel", "R.Toe"), ("L.Heel", "L.Toe")], ["calcn_r", "calcn_l", "toes_r", "toes_l"]),
        ("torso", [("R.Shoulder", "R.ASIS"), ("L.Shoulder", "L.ASIS")], ["torso"]),
        ("humerus", [("R.Shoulder", "R.Elbow"), ("L.Shoulder", "L.Elbow")], ["humerus_r", "humerus_l"]),
        ("forearm", [("R.Elbow", "R.Wrist"), ("L.Elbow", "L.Wrist")],
         ["ulna_r", "ulna_l", "radius_r", "radius_l", "hand_r", "hand_l"]),
    ),
)

CASES = {c.name: c for c in (GAIT2392, LAI2017, WHOLEBODY)}
# Cases the bench runs on demand, beyond the suite's (a model the method was not developed on).
ALL_CASES = CASES | {WALK3D.name: WALK3D}


def case_named(name: str) -> Case:
    try:
        return ALL_CASES[name]
    except KeyError:
        raise KeyError(f"no truth case {name!r}; known: {', '.join(ALL_CASES)}") from None

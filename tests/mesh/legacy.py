"""A richer OpenSim 3.x model for conversion tests: `legacy_model_30000` plus display geometry
(one mesh with a transform and scale factors), a wrap cylinder, a muscle with fixed, conditional
and moving path points wrapping over it, a coordinate actuator, a coordinate limit force, a
coordinate coupler constraint and a controller (which the converter drops)."""

from __future__ import annotations

from tests.builders import legacy_model_30000

_GEOMETRY = """<VisibleObject><GeometrySet><objects>
<DisplayGeometry><geometry_file>femur_r.vtp</geometry_file><color>0.5 0.6 0.7</color><transform>0.1 0.2 0.3 0.01 0.02 0.03</transform>
<scale_factors>1.1 1.2 1.3</scale_factors><display_preference>4</display_preference><opacity>0.5</opacity></DisplayGeometry>
<DisplayGeometry><geometry_file>tibia_r.vtp</geometry_file><color>1 1 1</color><transform>0 0 0 0 0 0</transform>
<scale_factors>1 1 1</scale_factors><display_preference>4</display_preference><opacity>1</opacity></DisplayGeometry>
</objects><groups/></GeometrySet><scale_factors>2 2 2</scale_factors><transform>0 0 0 0 0 0</transform></VisibleObject>
<WrapObjectSet><objects><WrapCylinder name="cyl"><xyz_body_rotation>0.1 0 0</xyz_body_rotation><translation>0 -0.3 0</translation>
<active>true</active><quadrant>+x</quadrant><VisibleObject><display_preference>1</display_preference></VisibleObject>
<radius>0.03</radius><length>0.1</length></WrapCylinder></objects><groups/></WrapObjectSet>"""

_SPLINE = "<SimmSpline><x>-2 0 2</x><y>{}</y></SimmSpline>"

_FORCES = f"""<ForceSet><objects>
<Thelen2003Muscle name="mus"><isDisabled>false</isDisabled><min_control>0</min_control><max_control>1</max_control>
<GeometryPath><PathPointSet><objects>
<PathPoint name="mus-P1"><location>0.01 0.5 0</location><body>ground</body></PathPoint>
<PathPoint name="mus-P2"><location>0.02 -0.1 0.01</location><body>b1</body></PathPoint>
<ConditionalPathPoint name="mus-P3"><location>0.03 -0.35 0.0</location><body>b1</body><range>-0.5 1.0</range><coordinate>k</coordinate></ConditionalPathPoint>
<MovingPathPoint name="mus-P4"><location>0 0 0</location><body>b2</body>
<x_location>{_SPLINE.format("0.01 0.02 0.04")}</x_location><x_coordinate>k</x_coordinate>
<y_location>{_SPLINE.format("-0.1 -0.12 -0.1")}</y_location><y_coordinate>k</y_coordinate>
<z_location><Constant><value>0.01</value></Constant></z_location><z_coordinate>k</z_coordinate></MovingPathPoint>
</objects><groups/></PathPointSet>
<PathWrapSet><objects><PathWrap><wrap_object>cyl</wrap_object><method>hybrid</method><range>-1 -1</range></PathWrap></objects><groups/></PathWrapSet>
<VisibleObject name="display"><display_preference>4</display_preference></VisibleObject>
</GeometryPath>
<optimal_force>1</optimal_force><max_isometric_force>1000</max_isometric_force><optimal_fiber_length>0.1</optimal_fiber_length>
<tendon_slack_length>0.2</tendon_slack_length><pennation_angle_at_optimal>0.1</pennation_angle_at_optimal>
<activation_time_constant>0.01</activation_time_constant><deactivation_time_constant>0.04</deactivation_time_constant></Thelen2003Muscle>
<CoordinateActuator name="act_a"><isDisabled>true</isDisabled><coordinate>a</coordinate><optimal_force>50</optimal_force></CoordinateActuator>
<CoordinateLimitForce name="lim_k"><isDisabled>false</isDisabled><coordinate>k</coordinate><upper_stiffness>10</upper_stiffness>
<upper_limit>60</upper_limit><lower_stiffness>10</lower_stiffness><lower_limit>-60</lower_limit><damping>0.1</damping><transition>5</transition></CoordinateLimitForce>
<PointActuator name="push"><isDisabled>false</isDisabled><body>b2</body><point>0 0 0</point><direction>1 0 0</direction></PointActuator>
</objects><groups><ObjectGroup name="all"><objects>mus act_a push</objects></ObjectGroup></groups></ForceSet>
<ControllerSet><objects><PrescribedController name="ctrl"><actuator_list>act_a</actuator_list></PrescribedController></objects></ControllerSet>"""

_CONSTRAINTS = """<ConstraintSet><objects><CoordinateCouplerConstraint name="cc"><isDisabled>false</isDisabled>
<coupled_coordinates_function><LinearFunction><coefficients>0.5 0.1</coefficients></LinearFunction></coupled_coordinates_function>
<independent_coordinate_names>k</independent_coordinate_names><dependent_coordinate_name>b</dependent_coordinate_name>
<scale_factor>1</scale_factor></CoordinateCouplerConstraint></objects></ConstraintSet>"""


def rich_legacy_model() -> str:
    """The 3.x model text (meshes femur_r.vtp and tibia_r.vtp, bare names)."""
    text = legacy_model_30000()
    head = '<Body name="b1"><mass>2</mass><mass_center>0 -0.2 0</mass_center>'
    assert head in text and "<ConstraintSet><objects/></ConstraintSet>" in text
    text = text.replace(head, head + _GEOMETRY)
    return text.replace("<ConstraintSet><objects/></ConstraintSet>", _CONSTRAINTS + _FORCES)

"""osimcal.model.functions against OpenSim 4.6 (values and first derivatives), analytically, and its XML errors."""

from __future__ import annotations

import numpy as np
import pytest
from lxml import etree

from osimcal.errors import OsimParseError, UnsupportedComponentError
from osimcal.model.functions import (
    FUNCTION_TAGS, Constant, GCVSpline, LinearFunction, MultiplierFunction, NaturalCubicSpline,
    PiecewiseConstantFunction, PiecewiseLinearFunction, PolynomialFunction, Sine, SimmSpline, StepFunction,
    find_function, parse_function,
)

RNG = np.random.default_rng(20240611)
FILE = "model.osim"


def fmt(values) -> str:
    return " " + " ".join(repr(float(v)) for v in values)


def knot_sets(sizes=(2, 3, 4, 5, 7, 12, 25), clustered=True):
    """Random (x, y) knot sets: jittered-uniform spacing, plus one with very uneven spacing."""
    out = []
    for n in sizes:
        x = np.cumsum(RNG.uniform(0.2, 1.0, n)) * RNG.uniform(0.1, 2.0) + RNG.uniform(-2, 0)
        out.append((x, RNG.normal(size=n) * RNG.uniform(0.01, 10)))
    if clustered:
        x = np.sort(np.concatenate([[-2.0944, 0.0, 0.00017453, 0.00034907], RNG.uniform(-2, 2, 6)]))
        out.append((x, RNG.normal(size=x.size)))
    return out


def samples(x, n=1000):
    """n random points inside and outside [x0, xn], the knots themselves and points just beside the ends."""
    span = x[-1] - x[0]
    near = [x[0] - 1e-13, x[0] + 1e-13, x[-1] - 1e-13, x[-1] + 1e-13, x[0] - 1e-9, x[-1] + 1e-9]
    return np.concatenate([RNG.uniform(x[0] - 0.5 * span, x[-1] + 0.5 * span, n), x, near])


def derivative_components(osim, f):
    """std::vector<int>{0} in a form this function accepts: several SWIG modules (opensim's
    submodules, ezc3d) register that type, and which wrapper a method takes depends on import
    order; a plain list is converted by SWIG whatever the order."""
    candidates = [list] + [getattr(m, "StdVectorInt", None) for m in (osim.simbody, osim.common, osim.simulation, osim)]
    for cls in candidates:
        if cls is None:
            continue
        try:
            components = cls([0])
            f.calcDerivative(components, osim.Vector(1, 0.0))
            return components
        except TypeError:
            continue
    raise RuntimeError("no StdVectorInt type accepted by calcDerivative")


def opensim_eval(osim, f, xs):
    d0 = derivative_components(osim, f)
    values = np.array([f.calcValue(osim.Vector(1, float(t))) for t in xs])
    derivs = np.array([f.calcDerivative(d0, osim.Vector(1, float(t))) for t in xs])
    return values, derivs


def rel_err(ours, ref) -> float:
    """max |ours - ref| relative to max |ref| (1 when ref is all zero)."""
    return float(np.max(np.abs(ours - ref)) / max(np.max(np.abs(ref)), 1.0 if not np.any(ref) else 0.0))


def assert_matches(osim, ours, theirs, xs, rtol=1e-12, drtol=1e-12):
    v, d = opensim_eval(osim, theirs, xs)
    ev, ed = rel_err(ours(xs), v), rel_err(ours.deriv(xs), d)
    assert ev <= rtol and ed <= drtol, f"{type(ours).__name__}: value error {ev:.3g}, derivative error {ed:.3g}"
    return ev, ed


def os_from_points(osim, cls, x, y):
    f = cls()
    for a, b in zip(x, y):
        f.addPoint(float(a), float(b))
    return f


def os_from_xml(osim, tmp_path, xml: str):
    """An OpenSim Function read from a one-object document (for classes not constructible from Python)."""
    path = tmp_path / "function.xml"
    path.write_text(f'<?xml version="1.0" encoding="UTF-8" ?>\n<OpenSimDocument Version="40600">{xml}</OpenSimDocument>')
    return osim.Function.safeDownCast(osim.OpenSimObject.makeObjectFromFile(str(path)))


def ours_from_xml(xml: str):
    return parse_function(etree.fromstring(xml), FILE)


def one_axis_model(tmp_path, function_xml: str) -> str:
    """A one-body .osim whose CustomJoint translation1 = function(q); returns the file path."""
    axes = "".join(f'<TransformAxis name="{n}"><coordinates></coordinates><axis>{a}</axis></TransformAxis>'
                   for n, a in (("rotation1", "1 0 0"), ("rotation2", "0 1 0"), ("rotation3", "0 0 1")))
    axes += f'<TransformAxis name="translation1"><coordinates>q</coordinates><axis>1 0 0</axis>{function_xml}</TransformAxis>'
    axes += "".join(f'<TransformAxis name="{n}"><coordinates></coordinates><axis>{a}</axis></TransformAxis>'
                    for n, a in (("translation2", "0 1 0"), ("translation3", "0 0 1")))
    text = f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40600"><Model name="m">
<BodySet><objects><Body name="b"><mass>1</mass><mass_center>0 0 0</mass_center><inertia>1 1 1 0 0 0</inertia></Body></objects></BodySet>
<JointSet><objects><CustomJoint name="j"><socket_parent_frame>ground_offset</socket_parent_frame><socket_child_frame>b_offset</socket_child_frame>
<coordinates><Coordinate name="q"><range>-10 10</range></Coordinate></coordinates>
<frames><PhysicalOffsetFrame name="ground_offset"><socket_parent>/ground</socket_parent></PhysicalOffsetFrame>
<PhysicalOffsetFrame name="b_offset"><socket_parent>/bodyset/b</socket_parent></PhysicalOffsetFrame></frames>
<SpatialTransform>{axes}</SpatialTransform></CustomJoint></objects></JointSet></Model></OpenSimDocument>"""
    path = tmp_path / "one_axis.osim"
    path.write_text(text)
    return str(path)


# ----------------------------------------------------------------------------- against OpenSim

@pytest.mark.parametrize("cls", [SimmSpline, PiecewiseLinearFunction, PiecewiseConstantFunction])
def test_knot_functions_match_opensim(osim, cls):
    """Random knot sets, 1000+ points inside/outside, exact knots (bisection ties) and end tolerances."""
    errs = []
    for x, y in knot_sets() + ([(np.array([0.5]), np.array([2.0]))] if cls is PiecewiseConstantFunction else []):
        errs.append(assert_matches(osim, cls(x, y), os_from_points(osim, getattr(osim, cls.tag), x, y), samples(x)))
    print(cls.tag, "max rel errors (value, derivative):", np.max(errs, axis=0))


def _real_splines(path):
    """(owner description, x, y) of every SimmSpline of an .osim file, found through find_function."""
    tree = etree.parse(str(path))
    owners = [(e, None) for e in tree.iter("TransformAxis", "coupled_coordinates_function")]
    owners += [(e, p) for e in tree.iter("MovingPathPoint") for p in ("x_location", "y_location", "z_location")]
    out = []
    for owner, prop in owners:
        f = find_function(owner, path, name=prop)
        if isinstance(f, SimmSpline):
            out.append((f"{owner.tag}:{owner.sourceline}:{prop}", f.x, f.y))
    return out


@pytest.mark.parametrize("model", [("gait2392", "gait2392_simbody.osim"), ("leg39", "leg39.osim")])
def test_real_simmsplines_match_opensim(osim, shared, model):
    splines = _real_splines(shared(*model))
    assert len(splines) >= (4 if model[0] == "gait2392" else 11)
    worst = np.zeros(2)
    for _where, x, y in splines:
        ours = SimmSpline(x, y)
        worst = np.maximum(worst, assert_matches(osim, ours, os_from_points(osim, osim.SimmSpline, x, y), samples(x)))
    print(model[1], len(splines), "SimmSplines, max rel errors:", worst)


def test_simmspline_is_not_scipy_natural_or_not_a_knot(shared):
    """The comparison has teeth: scipy's classic splines differ from SIMM's on the knee data."""
    from scipy.interpolate import CubicSpline
    (_, x, y), = [s for s in _real_splines(shared("gait2392", "gait2392_simbody.osim")) if s[1].size == 12][:1]
    xs = np.linspace(x[0], x[-1], 500)
    for bc in ("natural", "not-a-knot"):
        assert np.max(np.abs(CubicSpline(x, y, bc_type=bc)(xs) - SimmSpline(x, y)(xs))) > 1e-6


def test_real_model_functions_match_opensim(osim, shared):
    """Every TransformAxis and CoordinateCouplerConstraint function of leg39, as OpenSim loads the model."""
    path = shared("leg39", "leg39.osim")
    tree = etree.parse(str(path))
    model = osim.Model(str(path))
    checked = 0
    for i in range(model.getJointSet().getSize()):
        joint = osim.CustomJoint.safeDownCast(model.getJointSet().get(i))
        if joint is None:
            continue
        st = joint.getSpatialTransform()
        for k in range(6):
            ta = st.getTransformAxis(k)
            el, = tree.xpath(f'//CustomJoint[@name="{joint.getName()}"]//TransformAxis[@name="{ta.getName()}"]')
            ours = find_function(el, path)
            if ours is None:  # OpenSim's default: Constant(0) or LinearFunction(1, 0)
                continue
            assert_matches(osim, ours, ta.getFunction(), np.linspace(-4, 4, 101))
            checked += 1
    for i in range(model.getConstraintSet().getSize()):
        c = osim.CoordinateCouplerConstraint.safeDownCast(model.getConstraintSet().get(i))
        el, = tree.xpath(f'//CoordinateCouplerConstraint[@name="{c.getName()}"]/coupled_coordinates_function')
        assert_matches(osim, find_function(el, path), c.getFunction(), np.linspace(-4, 4, 101))
        checked += 1
    assert checked > 20


def test_natural_cubic_spline_is_loaded_as_simmspline(osim, tmp_path):
    """OpenSim 4.6 has no NaturalCubicSpline type: a model's <NaturalCubicSpline> becomes a SimmSpline."""
    for x, y in knot_sets((2, 3, 4, 9)):
        xml = f'<NaturalCubicSpline name="function"><x>{fmt(x)}</x><y>{fmt(y)}</y></NaturalCubicSpline>'
        model = osim.Model(one_axis_model(tmp_path, xml))
        theirs = osim.CustomJoint.safeDownCast(model.getJointSet().get(0)).getSpatialTransform().getTransformAxis(3).getFunction()
        assert theirs.getConcreteClassName() == "SimmSpline"
        ours = ours_from_xml(xml)
        assert isinstance(ours, NaturalCubicSpline) and ours.tag == "NaturalCubicSpline"
        assert_matches(osim, ours, theirs, samples(x, 300))


@pytest.mark.parametrize("half_order", [1, 2, 3, 4])
def test_gcvspline_matches_opensim(osim, tmp_path, half_order):
    """error_variance 0: OpenSim refits on load; we reproduce the interpolating natural spline."""
    worst = np.zeros(2)
    for n in sorted({2 * half_order, 2 * half_order + 1, 10, 20}):
        x = np.linspace(-1, 2, n) + RNG.uniform(-0.3, 0.3, n) * 3 / n
        y = np.sin(2 * x) + 0.2 * RNG.normal(size=n)
        xml = (f'<GCVSpline name="f"><half_order>{half_order}</half_order><error_variance>0</error_variance>'
               f'<x>{fmt(x)}</x><y>{fmt(y)}</y><weights>{fmt(np.ones(n))}</weights><coefficients>{fmt(np.zeros(n))}</coefficients></GCVSpline>')
        xs = samples(x)
        worst = np.maximum(worst, assert_matches(osim, ours_from_xml(xml), os_from_xml(osim, tmp_path, xml), xs, 1e-11, 1e-11))
    print("GCVSpline half_order", half_order, "max rel errors:", worst)


def test_simple_functions_match_opensim(osim, tmp_path):
    xmls = [
        "<Constant><value>-0.0125</value></Constant>",
        "<LinearFunction><coefficients> -1.7 0.004</coefficients></LinearFunction>",
        "<PolynomialFunction><coefficients>0.5 -2 3 5</coefficients></PolynomialFunction>",
        "<PolynomialFunction><coefficients>7</coefficients></PolynomialFunction>",
        "<Sine><amplitude>2</amplitude><omega>3</omega><phase>0.5</phase><offset>1</offset></Sine>",
        "<StepFunction><transition_start_time>0.3</transition_start_time><transition_end_time>1.7</transition_end_time>"
        "<start_value>3</start_value><end_value>-2</end_value></StepFunction>",
        "<StepFunction><transition_start_time>1.5</transition_start_time><transition_end_time>-0.5</transition_end_time>"
        "<start_value>1</start_value><end_value>4</end_value></StepFunction>",
        "<MultiplierFunction><function><SimmSpline><x>-2 -1 0.5 1 2.5</x><y>0.1 0.3 -0.2 0.4 0.0</y></SimmSpline>"
        "</function><scale>0.9</scale></MultiplierFunction>",
        "<MultiplierFunction><function><LinearFunction><coefficients>1 0</coefficients></LinearFunction></function>"
        "<scale>1.1</scale></MultiplierFunction>",
    ]
    xs = RNG.uniform(-4, 4, 1000)
    for xml in xmls:
        assert_matches(osim, ours_from_xml(xml), os_from_xml(osim, tmp_path, xml), xs)


# ----------------------------------------------------------------------------- analytic (no OpenSim)

def test_polynomial_linear_constant_multiplier():
    p = PolynomialFunction([2, 3, 5])
    assert p(np.array(10.0)) == 235.0 and p.deriv(np.array([10.0]))[0] == 43.0
    lin = LinearFunction(2.0, -1.0)
    np.testing.assert_array_equal(lin(np.array([0.0, 1.5])), [-1.0, 2.0])
    np.testing.assert_array_equal(lin.deriv(np.zeros((2, 3))), np.full((2, 3), 2.0))
    assert LinearFunction(1.0, 0.0).is_identity and not lin.is_identity
    c = Constant(0.25)
    assert c(np.zeros((4, 2))).shape == (4, 2) and np.all(c(np.arange(3.0)) == 0.25) and np.all(c.deriv(np.ones(3)) == 0)
    m = MultiplierFunction(lin, 3.0)
    np.testing.assert_array_equal(m(np.array([1.0])), [3.0])
    np.testing.assert_array_equal(m.deriv(np.array([1.0])), [6.0])
    assert Sine(2.0, 3.0, 0.0, 1.0)(np.array(0.0)) == 1.0 and Sine(2.0, 3.0).deriv(np.array(0.0)) == 6.0


def test_simmspline_reproduces_cubics_and_extrapolates_linearly():
    x = np.array([-1.0, -0.2, 0.3, 1.1, 2.0, 3.5])
    cubic = np.poly1d([0.5, -1.0, 2.0, 0.3])
    s = SimmSpline(x, cubic(x))
    xs = np.linspace(x[0], x[-1], 301)
    np.testing.assert_allclose(s(xs), cubic(xs), atol=1e-12)
    np.testing.assert_allclose(s.deriv(xs), cubic.deriv()(xs), atol=1e-11)
    out = np.array([-3.0, 5.0])
    np.testing.assert_allclose(s(out), cubic(x[[0, -1]]) + (out - x[[0, -1]]) * cubic.deriv()(x[[0, -1]]), atol=1e-11)
    np.testing.assert_allclose(s.deriv(out), cubic.deriv()(x[[0, -1]]), atol=1e-11)
    quad = np.poly1d([1.5, -1.0, 0.2])  # 3 knots: exact for quadratics
    three = SimmSpline(x[:3], quad(x[:3]))
    np.testing.assert_allclose(three(np.linspace(-1, 0.3, 50)), quad(np.linspace(-1, 0.3, 50)), atol=1e-12)
    two = SimmSpline([0.0, 2.0], [1.0, 5.0])  # 2 knots: a straight line everywhere
    np.testing.assert_allclose(two(np.array([-1.0, 0.5, 3.0])), [-1.0, 2.0, 7.0])
    assert s(np.ones((3, 4))).shape == (3, 4) and s.deriv(np.ones((3, 4))).shape == (3, 4)


def test_piecewise_and_step_semantics():
    pc = PiecewiseConstantFunction([0.0, 1.0, 2.0], [1.0, 2.0, 5.0])
    np.testing.assert_array_equal(pc(np.array([-1.0, 0.0, 0.5, 1.0, 1.5, 2.0, 3.0])), [1, 1, 1, 2, 2, 5, 5])
    assert not np.any(pc.deriv(np.linspace(-1, 3, 9)))
    pl = PiecewiseLinearFunction([0.0, 1.0, 3.0], [0.0, 1.0, 0.0])
    np.testing.assert_allclose(pl(np.array([-1.0, 0.5, 2.0, 4.0])), [-1.0, 0.5, 0.5, -0.5])
    np.testing.assert_allclose(pl.deriv(np.array([-1.0, 0.5, 2.0, 4.0])), [1.0, 1.0, -0.5, -0.5])
    st = StepFunction(1.0, 2.0, 3.0, 7.0)
    np.testing.assert_allclose(st(np.array([0.0, 1.5, 3.0])), [3.0, 5.0, 7.0])
    np.testing.assert_allclose(st.deriv(np.array([0.0, 1.5, 3.0])), [0.0, 7.5, 0.0])


def test_gcvspline_natural_interpolation():
    x = np.linspace(0.0, 3.0, 9)
    y = np.cos(x)
    g = GCVSpline(2, x, y)
    np.testing.assert_allclose(g(x), y, atol=1e-13)
    h = 1e-4  # natural cubic: zero curvature at the ends, linear beyond
    for end, sgn in ((x[0], 1), (x[-1], -1)):
        p = np.array([end, end + sgn * h, end + 2 * sgn * h])
        assert abs(g(p[0]) - 2 * g(p[1]) + g(p[2])) / h**2 < 1e-3
    np.testing.assert_allclose(g(np.array([5.0])), g(x[-1]) + 2.0 * g.deriv(x[-1]), rtol=1e-12)
    linear = GCVSpline(1, [0.0, 1.0, 2.0], [0.0, 1.0, 3.0])  # degree 1: constant outside, left-closed intervals
    np.testing.assert_allclose(linear(np.array([-1.0, 0.5, 1.5, 4.0])), [0.0, 0.5, 2.0, 3.0], atol=1e-15)
    np.testing.assert_allclose(linear.deriv(np.array([-1.0, 0.0, 1.0, 2.0])), [0.0, 1.0, 2.0, 0.0], atol=1e-12)


def test_arrays_are_read_only_and_constructors_validate():
    s = SimmSpline([0.0, 1.0, 2.0], [0.0, 1.0, 0.0])
    for a in (s.x, s.y, s.b, s.c, s.d, PolynomialFunction([1.0, 2.0]).coefficients):
        with pytest.raises(ValueError):
            a[0] = 5.0
    with pytest.raises(ValueError, match="strictly increasing"):
        SimmSpline([0.0, 2.0, 1.0], [0.0, 1.0, 2.0])
    with pytest.raises(NotImplementedError, match="error_variance"):
        GCVSpline(2, np.arange(6.0), np.zeros(6), error_variance=0.1)


# ----------------------------------------------------------------------------- XML forms and errors

TA4 = """<TransformAxis name="rotation2"><!-- a comment --><coordinates>knee_angle_r</coordinates><axis>1 0 0</axis>
  <!--Transform function-->
  <SimmSpline name="function"><!-- c --><x>  -2.0944 -1.74533
     0.5 </x><y> -0.0032 0.00179 0.004</y></SimmSpline></TransformAxis>"""
TA3 = """<TransformAxis name="r1"><function><LinearFunction><coefficients> 1 0</coefficients></LinearFunction></function>
  <coordinates>q</coordinates><axis>0 0 1</axis></TransformAxis>"""
CCC = """<CoordinateCouplerConstraint name="knee_tx_r"><isEnforced>true</isEnforced><coupled_coordinates_function>
  <SimmSpline><x>0 1 2 3</x><y>0 1 0 2</y></SimmSpline></coupled_coordinates_function></CoordinateCouplerConstraint>"""


def test_find_function_forms():
    f = find_function(etree.fromstring(TA4), FILE)
    assert isinstance(f, SimmSpline) and f.x.tolist() == [-2.0944, -1.74533, 0.5]
    f = find_function(etree.fromstring(TA3), FILE)
    assert isinstance(f, LinearFunction) and f.is_identity
    ccc = etree.fromstring(CCC)
    assert isinstance(find_function(ccc, FILE), SimmSpline)
    assert isinstance(find_function(ccc.find("coupled_coordinates_function"), FILE), SimmSpline)
    assert find_function(etree.fromstring("<TransformAxis><coordinates/><axis>1 0 0</axis></TransformAxis>"), FILE) is None
    assert find_function(etree.fromstring("<TransformAxis><function/></TransformAxis>"), FILE) is None
    assert find_function(None, FILE) is None
    mpp = etree.fromstring('<MovingPathPoint name="p"><x_location><Constant><value>1</value></Constant></x_location>'
                           '<y_location><Constant><value>2</value></Constant></y_location></MovingPathPoint>')
    assert find_function(mpp, FILE, name="y_location").value == 2.0
    for inner in ('<function><Constant><value>2</value></Constant></function>', '<Constant name="function"><value>2</value></Constant>'):
        m = ours_from_xml(f"<MultiplierFunction>{inner}<scale>1.5</scale></MultiplierFunction>")
        assert isinstance(m, MultiplierFunction) and m(np.array(0.0)) == 3.0
    assert FUNCTION_TAGS >= {"Constant", "LinearFunction", "SimmSpline", "MultiplierFunction", "GCVSpline"}
    assert ours_from_xml("<Constant/>").value == 0.0 and ours_from_xml("<LinearFunction/>").is_identity


def _owned(function_xml: str, owner="TransformAxis", name="translation2"):
    """Parse a function placed in a named owner, on line 3 of the document."""
    doc = etree.fromstring(f'<Joint name="j">\n<{owner} name="{name}">\n{function_xml}</{owner}></Joint>')
    return doc.find(owner)


@pytest.mark.parametrize("xml, needle", [
    ('<SimmSpline name="function"><x>0 1 abc</x><y>0 1 2</y></SimmSpline>', "not a list of numbers: '0 1 abc'"),
    ('<SimmSpline name="function"><x>0 1 2</x><y>0 1</y></SimmSpline>', "<x> has 3 values but <y> has 2"),
    ('<SimmSpline name="function"><x>0 2 1</x><y>0 1 2</y></SimmSpline>', "strictly increasing"),
    ('<SimmSpline name="function"><x>0</x><y>0</y></SimmSpline>', "at least 2 knots"),
    ('<PiecewiseLinearFunction name="function"><x></x><y></y></PiecewiseLinearFunction>', "has no <x> values"),
    ('<GCVSpline name="function"><half_order>3</half_order><x>0 1 2 3 4</x><y>0 1 2 3 4</y></GCVSpline>', "at least 6 knots"),
    ('<GCVSpline name="function"><half_order>7</half_order><x>0 1</x><y>0 1</y></GCVSpline>', "half_order"),
    ('<LinearFunction name="function"><coefficients>1 2 3</coefficients></LinearFunction>', "needs 2 number(s), has 3"),
    ('<StepFunction name="function"><transition_start_time>1</transition_start_time>'
     '<transition_end_time>1</transition_end_time></StepFunction>', "must differ"),
    ('<MultiplierFunction name="function"><scale>2</scale></MultiplierFunction>', "no nested <function>"),
])
def test_malformed_functions_raise_parse_error(xml, needle):
    owner = _owned(xml)
    with pytest.raises(OsimParseError) as info:
        find_function(owner, FILE)
    err = info.value
    assert not isinstance(err, UnsupportedComponentError)
    assert needle in err.message, err.message
    assert err.path == FILE and err.line == 3 and "TransformAxis 'translation2'" in err.message
    assert f"<{etree.fromstring(xml).tag}" in err.message and str(err).startswith(f"{FILE}:3:")


@pytest.mark.parametrize("xml", [
    '<ExpressionBasedFunction name="function"><expression>x^2</expression></ExpressionBasedFunction>',
    '<MultivariatePolynomialFunction><coefficients>1 2</coefficients></MultivariatePolynomialFunction>',
    '<function><FancySpline><x>0 1</x></FancySpline></function>',
    '<MultiplierFunction name="function"><function><WeirdFunction/></function></MultiplierFunction>',
])
def test_unknown_function_tags_are_unsupported(xml):
    with pytest.raises(UnsupportedComponentError) as info:
        find_function(_owned(xml, "CoordinateCouplerConstraint", "knee_tx_r"), FILE)
    assert "unsupported function <" in info.value.message and "CoordinateCouplerConstraint 'knee_tx_r'" in info.value.message
    assert info.value.line == 3


def test_gcv_smoothing_is_unsupported():
    xml = ('<GCVSpline name="function"><half_order>2</half_order><error_variance>0.01</error_variance>'
           '<x>0 1 2 3 4</x><y>0 1 0 1 0</y></GCVSpline>')
    with pytest.raises(UnsupportedComponentError, match="error_variance"):
        find_function(_owned(xml), FILE)

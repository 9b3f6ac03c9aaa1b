"""The review scene of a run, for Foxglove's 3D and Plot panels.

Two kinds of topics, written at every communication step beside the instances' own (``/scene``
at every N-th step with ``[log] scene_every = N``: each message the one an every-step log has at
that step; its parts that are the same at every step are encoded once, see
:func:`cosim.runtime.mcaplog.frozen`):

- ``/scene``: ``foxglove.SceneUpdate`` messages (JSON, Foxglove's schema names) in the body frame
  ``B`` (``frame_locked``: the entities turn with B, which ``/tf`` carries):

  * arrows from the origin of B for the sun direction, the magnetic field and the albedo vector,
    true and estimated, each with its own colour and a label at its tip. The true sun and field
    are the orbit's ``sHat_N`` and ``B_N`` turned into B by the truth's ``sigma_BN``; the
    estimated ones the same vectors turned by the filter's ``sigma_BN_est`` (the body-frame
    directions the filter believes in: the angle between the two arrows is the attitude error
    seen along that direction). The true albedo vector is the CSS's ``albedo_B`` (the albedo part
    of the Eq. 25 vector, noise-free), the estimated one the AR estimator's ``albedo_est_B``.
    The sun arrow is 1 m long, the field arrow 0.8 m (a direction), the albedo arrows 1.5 m per
    ampere (0.3 A: 0.45 m).
  * one cone per photodiode for its field of view: apex 0.5 m out along its normal, slant length
    0.35 m, opening the photodiode's half angle (from the constellation the CssAlbedo FMU was
    built with, read from the FMU's resources); coloured by its current over its I_max (dark blue
    at 0, yellow at I_max), and marked when the filter used it (opaque, "used" in its label) or
    not (translucent).

  Which photodiodes the filter used is derived here from what the filter outputs: its update
  takes the photodiodes whose current is positive and whose field of view holds the sun at its
  estimate, less those its field-of-view margin or innovation gate refuse, and it outputs how
  many it took (``css_used``). The scene marks the photodiodes lit at the estimate
  (``sigma_BN_est``, ``sHat_N``) with a positive current when ``css_used`` > 0, and says both
  counts in the label of the constellation ("filter used 6; lit at the estimate 6"). The two
  differ at the steps where the filter refused a lit photodiode (its margin and gate use the
  prior covariance, which it does not output): the marking is the filter's candidate set, not a
  copy of its decisions.

- ``/<filter>/attitude_error``: the attitude error of the estimate about each body axis
  (the rotation vector of [B_est B] in B, deg), its angle, and plus and minus three times the
  filter's own standard deviation about each axis, sqrt(diag(G P G^T)) with P the MRP covariance
  the filter outputs and G its rotation gain (a change d sigma turns B by G d sigma): plotting
  ``error_deg[0]`` against ``plus_3sigma_deg[0]`` and ``minus_3sigma_deg[0]`` shows whether the
  filter's error stays inside its own bounds.

Which instances feed the scene: the scenario's ``[log] scene`` table (``orbit``, ``truth``,
``css``, ``ar``, ``filter``, each an instance name, or ``""`` to leave that part out;
``scene = false`` writes no scene), by default the built-in scenarios' instance names where the
scenario has them. Each part is written when the instances it needs are there: the true vectors
need orbit and truth, the estimated sun and field orbit and filter, the albedo arrows css and ar,
the cones css (and filter for the marks), the attitude error truth and filter.
"""

import io
import math
import tomllib
import zipfile

from fmus.common.attitude import mrp_rotate
from fmus.estimators.attitude_filter import _rotation_gain

from .mcaplog import frozen
from .scenario import ScenarioError

#: the roles of the scene's instances, with the outputs each must have
ROLES = {
    "orbit": ("sHat_N", "B_N"),
    "truth": ("sigma_BN",),
    "css": ("I", "albedo_B"),
    "ar": ("albedo_est_B",),
    "filter": ("sigma_BN_est", "P_sigma_diag", "P_sigma_offdiag", "css_used"),
}

#: the parts of the scene and the roles each needs
PARTS = {
    "true_vectors": ("orbit", "truth"),
    "estimated_vectors": ("orbit", "filter"),
    "true_albedo": ("css",),
    "estimated_albedo": ("ar",),
    "cones": ("css",),
    "attitude_error": ("truth", "filter"),
}

SUN_LENGTH = 1.0            # [m] the sun arrows
FIELD_LENGTH = 0.8          # [m] the field arrows (a direction)
ALBEDO_SCALE = 1.5          # [m/A] the albedo arrows
CONE_OFFSET = 0.5           # [m] a cone's apex from the origin of B, along its normal
CONE_SLANT = 0.35           # [m] a cone's slant length

#: (r, g, b) of the arrows: true and estimated apart
COLOURS = {
    "sun": (1.0, 0.55, 0.0), "sun_est": (1.0, 0.95, 0.35),
    "field": (0.15, 0.35, 1.0), "field_est": (0.55, 0.9, 1.0),
    "albedo": (0.1, 0.7, 0.2), "albedo_est": (0.75, 1.0, 0.45),
}
LABELS = {"sun": "sun (true)", "sun_est": "sun (estimated)", "field": "B field (true)",
          "field_est": "B field (estimated)", "albedo": "albedo (true)",
          "albedo_est": "albedo (estimated)"}


# --- configuration ---------------------------------------------------------------------------
def roles(scenario, outputs, note=None):
    """{role: instance} of the scene for ``scenario``, given ``outputs`` = {instance: [output
    variable names]}. A role named in ``[log] scene`` must name an instance with the outputs it
    needs (ScenarioError otherwise); a role left to its default (the built-in name) is filled
    only where the scenario has such an instance with those outputs (``note(line)`` is told when
    it has the instance but not the outputs). ``{}`` when ``scene = false``."""
    given = scenario.scene
    if given is False:
        return {}
    given = given if isinstance(given, dict) else {}
    out = {}
    for role, needs in ROLES.items():
        name = given.get(role, role)
        explicit = role in given
        if not name:
            continue
        if name not in outputs:
            if explicit:
                raise ScenarioError(f"{scenario.source}: log.scene.{role} = {name!r}: the "
                                    "scenario has no such instance")
            continue
        bases = {v.split("[")[0] for v in outputs[name]}
        missing = [v for v in needs if v not in bases]
        if missing:
            text = (f"log.scene.{role} = {name!r}: instance {name!r} has no output "
                    f"{', '.join(missing)}")
            if explicit:
                raise ScenarioError(f"{scenario.source}: {text}; name an instance of the right "
                                    f"FMU, or \"\" to leave the {role} out of the scene")
            if note is not None:
                note(f"scene: {text}; the parts of the scene that need the {role} are left out")
            continue
        out[role] = name
    return out


def parts(found):
    """The parts of the scene that the roles ``found`` allow."""
    return [p for p, needs in PARTS.items() if all(r in found for r in needs)]


def topics(scenario, outputs):
    """The topics the scene adds to a run of ``scenario`` (``outputs`` as for :func:`roles`):
    ``/scene`` when any part of it is drawn, ``/<filter>/attitude_error`` with truth and filter.
    (The cones need the constellation in the CssAlbedo FMU too, but the albedo arrow that needs
    the same instance keeps ``/scene`` there without them.)"""
    found = roles(scenario, outputs)
    kinds = parts(found)
    out = {"/scene"} if any(k != "attitude_error" for k in kinds) else set()
    if "attitude_error" in kinds:
        out.add(f"/{found['filter']}/attitude_error")
    return out


def constellation_of(fmu_path):
    """The constellation a CssAlbedo FMU was built with (its resources), or None."""
    from fmus.css_albedo.constellation import Constellation
    from fmus.css_albedo.fmu_css_albedo import CONSTELLATION_FILE

    try:
        with zipfile.ZipFile(fmu_path) as z:
            text = z.read(f"resources/{CONSTELLATION_FILE}").decode()
    except (KeyError, OSError, zipfile.BadZipFile):
        return None
    data = tomllib.load(io.BytesIO(text.encode()))
    return Constellation(data.get("photodiode", []), name=data.get("name", ""),
                         source=f"{fmu_path}: resources/{CONSTELLATION_FILE}")


# --- geometry ----------------------------------------------------------------------------------
def _unit(v):
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (v[0] / n, v[1] / n, v[2] / n) if n > 0.0 and math.isfinite(n) else None


def _turn(a, b):
    """{x, y, z, w} of the shortest rotation taking the unit vector ``a`` to the unit ``b``."""
    c = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    if c < -1.0 + 1e-12:            # opposite: half a turn about an axis normal to a
        axis = _unit((a[1], -a[0], 0.0)) or _unit((0.0, a[2], -a[1]))
        return {"x": axis[0], "y": axis[1], "z": axis[2], "w": 0.0}
    x = (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
    n = math.sqrt(x[0] ** 2 + x[1] ** 2 + x[2] ** 2 + (1.0 + c) ** 2)
    return {"x": x[0] / n, "y": x[1] / n, "z": x[2] / n, "w": (1.0 + c) / n}


def _point(v):
    return {"x": v[0], "y": v[1], "z": v[2]}


def _colour(rgb, a=1.0):
    return {"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": a}


_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_X = (1.0, 0.0, 0.0)
_Z = (0.0, 0.0, 1.0)


def arrow(v, length, colour):
    """An ArrowPrimitive from the origin along ``v`` (``length`` [m]); None for a zero or NaN
    vector."""
    u = _unit(v)
    if u is None or not length > 0.0:
        return None, None
    head = min(0.12, 0.3 * length)
    prim = {"pose": {"position": _point((0.0, 0.0, 0.0)), "orientation": _turn(_X, u)},
            "shaft_length": length - head, "shaft_diameter": 0.02, "head_length": head,
            "head_diameter": 0.06, "color": colour}
    return prim, (u[0] * (length + 0.08), u[1] * (length + 0.08), u[2] * (length + 0.08))


def text(at, words, colour, size=14.0):
    return {"pose": {"position": _point(at), "orientation": _IDENTITY}, "billboard": True,
            "font_size": size, "scale_invariant": True, "color": colour, "text": words}


def cone(normal, fov, colour):
    """A CylinderPrimitive drawn as a cone (``top_scale`` 0): apex CONE_OFFSET out along the unit
    ``normal``, opening the half angle ``fov`` [rad] outwards, slant length CONE_SLANT."""
    height = CONE_SLANT * math.cos(min(fov, math.pi / 2))
    radius = CONE_SLANT * math.sin(min(fov, math.pi / 2))
    centre = tuple((CONE_OFFSET + 0.5 * height) * c for c in normal)
    # the cylinder's +z (its top, the apex) points back along the normal, its base outwards
    inward = (-normal[0], -normal[1], -normal[2])
    return {"pose": {"position": _point(centre), "orientation": _turn(_Z, inward)},
            "size": {"x": 2.0 * radius, "y": 2.0 * radius, "z": max(height, 1e-3)},
            "bottom_scale": 1.0, "top_scale": 0.0, "color": colour}


def _recoloured(primitive, colour):
    """A copy of ``primitive`` (its geometry shared) with another colour."""
    out = dict(primitive)
    out["color"] = colour
    return out


def _frozen_parts(primitive, keys):
    """``primitive`` with its parts ``keys`` encoded once (:func:`cosim.runtime.mcaplog.frozen`)."""
    return {k: frozen(v) if k in keys else v for k, v in primitive.items()}


def current_colour(ratio, used):
    """Colour of a cone: dark blue (no current) to yellow (I_max); opaque when used."""
    x = min(1.0, max(0.0, ratio)) if ratio == ratio else 0.0
    rgb = (0.12 + 0.88 * x, 0.15 + 0.7 * x, 0.45 - 0.35 * x)
    return _colour(rgb, 0.85 if used else 0.22)


def entity(t_ns, ident, frame="B", arrows=(), cylinders=(), texts=()):
    """A SceneEntity with every list the schema requires (the unused ones empty)."""
    sec, nsec = divmod(t_ns, 1_000_000_000)
    return {"timestamp": {"sec": sec, "nsec": nsec}, "frame_id": frame, "id": ident,
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": True, "metadata": [],
            "arrows": list(arrows), "cubes": [], "spheres": [], "cylinders": list(cylinders),
            "lines": [], "triangles": [], "texts": list(texts), "models": []}


def used_photodiodes(constellation, sigma_est, sHat_N, currents, count, rows=None):
    """[bool] per photodiode: lit at the estimate (its field of view holds the sun turned into B
    by ``sigma_est``) with a positive current, when the filter says it used any (``count``).
    ``rows``: the constellation's (normals_B, cos_fov) as lists, when the caller keeps them."""
    if not count > 0:
        return [False] * len(constellation)
    s = mrp_rotate(tuple(sigma_est), tuple(sHat_N))
    out = []
    normals, cos_fovs = rows or (constellation.normals_B.tolist(), constellation.cos_fov.tolist())
    for n, cos_fov, current in zip(normals, cos_fovs, currents):
        c = n[0] * s[0] + n[1] * s[1] + n[2] * s[2]
        out.append(bool(current > 0.0 and c > 0.0 and c >= cos_fov))
    return out


def axis_errors(sigma_est, sigma_true, P_diag, P_offdiag):
    """(error (3,) [rad] about each axis of B, angle [rad], 1-sigma (3,) [rad] about each axis) of
    the estimate against the truth, the sigma from the MRP covariance (diagonal, off-diagonal
    (1,2), (1,3), (2,3)). Scalar arithmetic (it runs at every step): the error is the MRP of
    [B_est B] (the MRP difference of the estimate and the truth, on its short rotation) as a
    rotation vector, 4 atan(|s|) s / |s|."""
    e1, e2, e3 = map(float, sigma_est)
    t1, t2, t3 = map(float, sigma_true)
    ee, tt = e1 * e1 + e2 * e2 + e3 * e3, t1 * t1 + t2 * t2 + t3 * t3
    den = 1.0 + tt * ee + 2.0 * (t1 * e1 + t2 * e2 + t3 * e3)
    a, b = (1.0 - tt) / den, (1.0 - ee) / den
    c = 2.0 / den
    s = (a * e1 - b * t1 + c * (e2 * t3 - e3 * t2), a * e2 - b * t2 + c * (e3 * t1 - e1 * t3),
         a * e3 - b * t3 + c * (e1 * t2 - e2 * t1))
    n2 = s[0] * s[0] + s[1] * s[1] + s[2] * s[2]
    if n2 > 1.0:                        # the long way round: its shadow set
        s = (-s[0] / n2, -s[1] / n2, -s[2] / n2)
        n2 = 1.0 / n2
    n = math.sqrt(n2)
    angle = 4.0 * math.atan(n)
    scale = angle / n if n > 1e-300 else 4.0
    vec = (scale * s[0], scale * s[1], scale * s[2])
    d1, d2, d3 = map(float, P_diag)
    o12, o13, o23 = map(float, P_offdiag)
    P = ((d1, o12, o13), (o12, d2, o23), (o13, o23, d3))
    std = []
    for g in _rotation_gain(e1, e2, e3):        # var_i = g_i P g_i^T
        Pg = [P[r][0] * g[0] + P[r][1] * g[1] + P[r][2] * g[2] for r in range(3)]
        std.append(math.sqrt(max(0.0, g[0] * Pg[0] + g[1] * Pg[1] + g[2] * Pg[2])))
    return vec, angle, std


# --- the log ---------------------------------------------------------------------------------
SCENE_SCHEMA_NAME = "foxglove.SceneUpdate"      # the /scene channel's schema

SCENE_SCHEMA = {
    "title": SCENE_SCHEMA_NAME,
    "description": "Entities of the review scene of one communication step (Foxglove's schema "
                   "foxglove.SceneUpdate; albedo-cosim writes arrows, cylinders and texts)",
    "type": "object",
    "properties": {
        "deletions": {"type": "array", "items": {"type": "object"}},
        "entities": {"type": "array", "items": {
            "type": "object", "title": "foxglove.SceneEntity",
            "properties": {
                "timestamp": {"type": "object", "title": "time"},
                "frame_id": {"type": "string"}, "id": {"type": "string"},
                "lifetime": {"type": "object", "title": "duration"},
                "frame_locked": {"type": "boolean"},
                "metadata": {"type": "array"},
                **{k: {"type": "array", "items": {"type": "object", "title": f"foxglove.{t}"}}
                   for k, t in (("arrows", "ArrowPrimitive"), ("cubes", "CubePrimitive"),
                                ("spheres", "SpherePrimitive"),
                                ("cylinders", "CylinderPrimitive"), ("lines", "LinePrimitive"),
                                ("triangles", "TriangleListPrimitive"),
                                ("texts", "TextPrimitive"), ("models", "ModelPrimitive"))}}}},
    },
}


def error_schema(filter_name, truth_name):
    def vec(text):
        return {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3,
                "description": text}
    return {"title": "albedo_cosim.AttitudeError", "type": "object",
            "description": f"attitude error of {filter_name}.sigma_BN_est against "
                           f"{truth_name}.sigma_BN, with the filter's own 3-sigma bounds",
            "properties": {
                "time": {"type": "number", "description": "[s] simulation time"},
                "error_deg": vec("[deg] error of the estimate about each axis of B (rotation "
                                 "vector of [B_est B])"),
                "angle_deg": {"type": "number", "description": "[deg] principal angle of the "
                              "error"},
                "plus_3sigma_deg": vec("[deg] 3 times the filter's standard deviation about "
                                       "each axis of B"),
                "minus_3sigma_deg": vec("[deg] minus 3 times the filter's standard deviation "
                                        "about each axis of B")},
            "required": ["time", "error_deg", "angle_deg", "plus_3sigma_deg", "minus_3sigma_deg"]}


def layout(log, scenario, wiring, fmu_paths, note=None):
    """Register the scene's channels on ``log`` (an McapLog); returns ``write(t_ns, t, values)``
    that writes one step's scene, or None when the scenario has no scene."""
    outputs = wiring["outputs"]
    found = roles(scenario, outputs, note)
    kinds = parts(found)
    constellation = None
    if "cones" in kinds:
        constellation = constellation_of(fmu_paths[found["css"]])
        count = sum(1 for v in outputs[found["css"]] if v.split("[")[0] == "I")
        if constellation is None or len(constellation) != count:
            if note is not None:
                note(f"scene: the constellation of instance {found['css']!r} is not in its FMU's "
                     "resources (or has another number of photodiodes); no cones")
            kinds.remove("cones")
            constellation = None
    if not kinds:
        return None
    return _SceneWriter(log, found, kinds, wiring, constellation).write


#: (key, role, output) of every signal the scene reads
_SOURCES = (("sHat_N", "orbit", "sHat_N"), ("B_N", "orbit", "B_N"), ("sigma", "truth", "sigma_BN"),
            ("sigma_est", "filter", "sigma_BN_est"), ("P_diag", "filter", "P_sigma_diag"),
            ("P_off", "filter", "P_sigma_offdiag"), ("used", "filter", "css_used"),
            ("I", "css", "I"), ("albedo", "css", "albedo_B"),
            ("albedo_est", "ar", "albedo_est_B"))


class _SceneWriter:
    """The channels of one run's scene and the writing of one step (:func:`layout`)."""

    def __init__(self, log, found, kinds, wiring, constellation):
        outputs, index = wiring["outputs"], wiring["index"]
        self.log, self.kinds, self.constellation = log, kinds, constellation
        self.sources = {}
        for key, role, base in _SOURCES:
            if role in found:
                inst = found[role]
                self.sources[key] = (inst, [index[inst][v] for v in outputs[inst]
                                            if v.split("[")[0] == base])
        if any(k != "attitude_error" for k in kinds):
            log.add_channel("/scene", SCENE_SCHEMA_NAME, SCENE_SCHEMA)
        self.error_topic = None
        if "attitude_error" in kinds:
            self.error_topic = f"/{found['filter']}/attitude_error"
            log.add_channel(self.error_topic, "albedo_cosim.AttitudeError",
                            error_schema(found["filter"], found["truth"]))
        c = constellation
        normals = c.normals_B.tolist() if c is not None else []
        self.i_max = c.i_max.tolist() if c is not None else []
        self.names = c.names if c is not None else []
        self.rows = (normals, c.cos_fov.tolist()) if c is not None else None
        # the cones' and their labels' geometry, the arrows' and labels' colours are the same at
        # every step: made and encoded once (frozen: the same text in each message, encoded at
        # set-up rather than at every step)
        self.cones = [_frozen_parts(cone(n, fov, None), ("pose", "size"))
                      for n, fov in zip(normals, c.fov.tolist())] if c is not None else []
        self.tags = [_frozen_parts(text(tuple((CONE_OFFSET + CONE_SLANT + 0.05) * x for x in n),
                                        "", None, 10.0), ("pose",))
                     for n in normals]
        self.colours = {k: frozen(_colour(v)) for k, v in COLOURS.items()}
        self.label_colours = {k: frozen(_colour(v, 0.95)) for k, v in COLOURS.items()}
        grey = (0.9, 0.9, 0.9)
        self.label_on, self.label_off = frozen(_colour(grey, 0.9)), frozen(_colour(grey, 0.5))
        self.summary_colour = frozen(_colour((1.0, 1.0, 1.0)))

    def read(self, values, key):
        inst, where = self.sources[key]
        buf = values[inst]
        return [buf[i] for i in where]

    def write(self, t_ns, t, values, with_scene=True):
        """The scene (when ``with_scene``: ``[log] scene_every`` thins it) and the attitude error
        of the step at ``t_ns`` [ns] = ``t`` [s]."""
        entities = [e for e in (self.vectors(t_ns, values), self.fov(t_ns, values)) if e] \
            if with_scene else None
        if entities:
            self.log.write_topic("/scene", t_ns, {"deletions": [], "entities": entities})
        if self.error_topic is not None:
            self.log.write_topic(self.error_topic, t_ns, self.error(t, values))

    def vectors(self, t_ns, values):
        """The entity of the arrows, or None."""
        kinds, read = self.kinds, self.read
        vectors = []                 # (key, vector in B, length, label)
        if "true_vectors" in kinds or "estimated_vectors" in kinds:
            s_N, B_N = tuple(read(values, "sHat_N")), tuple(read(values, "B_N"))
            for key, sigma, part in (("", "sigma", "true_vectors"),
                                     ("_est", "sigma_est", "estimated_vectors")):
                if part in kinds:
                    att = tuple(read(values, sigma))
                    vectors.append(("sun" + key, mrp_rotate(att, s_N), SUN_LENGTH, None))
                    vectors.append(("field" + key, mrp_rotate(att, B_N), FIELD_LENGTH, None))
        for key, part in (("albedo", "true_albedo"), ("albedo_est", "estimated_albedo")):
            if part in kinds:
                a = read(values, key)
                size = math.sqrt(sum(x * x for x in a))
                vectors.append((key, a, ALBEDO_SCALE * size, f"{LABELS[key]} {size:.3f} A"))
        if not vectors:
            return None
        arrows, texts = [], []
        for key, v, length, label in vectors:
            prim, tip = arrow(v, length, self.colours[key])
            if prim is not None:
                arrows.append(prim)
                texts.append(text(tip, label or LABELS[key], self.label_colours[key]))
        return entity(t_ns, "vectors", arrows=arrows, texts=texts)

    def fov(self, t_ns, values):
        """The entity of the photodiodes' cones, or None."""
        if self.constellation is None:
            return None
        read, sources = self.read, self.sources
        currents = read(values, "I")
        estimate = "sigma_est" in sources
        used_count = read(values, "used")[0] if estimate else 0.0
        used = (used_photodiodes(self.constellation, read(values, "sigma_est"),
                                 read(values, "sHat_N"), currents, used_count, self.rows)
                if estimate and "sHat_N" in sources else [False] * len(self.names))
        cylinders, texts = [], []
        on_off = (self.label_off, self.label_on)
        for shape, tag, imax, name, current, on in zip(self.cones, self.tags, self.i_max,
                                                       self.names, currents, used):
            cylinders.append(_recoloured(shape, current_colour(current / imax, on)))
            label = dict(tag, color=on_off[on])
            label["text"] = f"{name} {current:.3f} A" + (" used" if on else "")
            texts.append(label)
        if estimate:
            texts.append(text((0.0, 0.0, -0.9), f"filter used {used_count:.0f}; lit at the "
                              f"estimate {sum(used)}", self.summary_colour, 12.0))
        return entity(t_ns, "css_fov", cylinders=cylinders, texts=texts)

    def error(self, t, values):
        """The attitude error message of the step at ``t`` [s]."""
        read = self.read
        err, angle, std = axis_errors(read(values, "sigma_est"), read(values, "sigma"),
                                      read(values, "P_diag"), read(values, "P_off"))
        deg = 180.0 / math.pi
        three = [3.0 * deg * float(s) for s in std]
        return {"time": t, "error_deg": [deg * float(e) for e in err], "angle_deg": deg * angle,
                "plus_3sigma_deg": three, "minus_3sigma_deg": [-x for x in three]}


__all__ = ["ROLES", "PARTS", "SCENE_SCHEMA", "roles", "parts", "topics", "layout", "constellation_of",
           "used_photodiodes", "axis_errors", "cone", "arrow"]

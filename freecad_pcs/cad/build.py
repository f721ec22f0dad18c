"""Build ordinary, editable FreeCAD features from sets: sketches plus Part features.

For each enabled set (a PcsSet object or a SET dict of ``docs/result-schema.md``):

==============  ============================================================================
kind            objects made (in group ``Features_set<N>``)
==============  ============================================================================
extrusion       profile sketch, ``Part::Extrusion`` (Base = sketch, DirMode Custom, Dir,
                LengthFwd = length, Solid)
revolve         profile sketch, ``Part::Revolution`` (Source = sketch, Base = axis point,
                Axis, Angle in degrees, Solid)
helical         profile sketch, ``Part::Helix`` (Pitch, Height = pitch x turns, Radius,
                LocalCoord for left-handed, placed on the axis through the path start),
                ``Part::Sweep`` (Sections = [sketch], Spine = helix, Frenet, Solid)
sweep           profile sketch, path ``Part::Feature`` (a B-spline through the path points),
                ``Part::Sweep`` (Frenet off, Solid)
loft            one sketch per profile, ``Part::Loft`` (Sections, Solid, Ruled = params.ruled);
                B-spline sketches unless all profiles are the same primitive (OCC lofts
                edge by edge)
swept_blend     one sketch per profile (as for loft), path, ``Part::Sweep`` (Sections =
                sketches, Solid)
unknown         nothing (reported, skipped)
==============  ============================================================================

``Solid`` is True for closed profiles; an open profile (a partial section) gives a face or
shell, left out of the part. A set that fails is reported in one line through
``FreeCAD.Console.PrintError``, its objects are removed again, and the others are built
(``strict=True`` raises :class:`BuildError` instead). With ``fuse=True`` the ``added`` (and
``unknown``-material) solids are fused (``Part::MultiFuse``) and the ``removed`` ones cut from
them (``Part::Cut``); the result is labelled ``PcsPart``.

Edit a sketch dimension (``sketch.setDatum("Radius", 12)``) or a feature property
(``LengthFwd``, ``Angle``, ``Pitch``...) and recompute: the solid, and the fused part, follow.
"""

from __future__ import annotations

import FreeCAD
import numpy as np
import Part

from freecad_pcs.cad import geometry, objects
from freecad_pcs.cad.geometry import unit, vec
from freecad_pcs.cad.sketch import make_profile_sketch


class BuildError(RuntimeError):
    """A set could not be built; the message names the set and the reason."""


class NothingToBuild(ValueError):
    """A set whose kind has no builder (``unknown``): skipped, not an error."""


def _set_data(item) -> dict:
    if objects.is_set(item):
        return objects.set_dict(item)
    if isinstance(item, dict):
        return item
    raise TypeError(f"not a PcsSet or a set dict: {item!r}")


def build_features(doc, set_objs, fuse: bool = False, strict: bool = False) -> dict:
    """Build features for every enabled set; optionally fuse them into one part.

    Parameters
    ----------
    doc : FreeCAD document
    set_objs : iterable of PcsSet objects or SET dicts
        Disabled sets (``Enabled`` False / ``"enabled": False``) are left out.
    fuse : bool
        Also make the part: fuse the added solids, cut the removed ones.
    strict : bool
        Raise :class:`BuildError` on the first set that fails (inside
        :func:`~freecad_pcs.cad.transaction.transaction` that leaves the document as it was)
        instead of reporting it and going on.

    Returns
    -------
    dict
        ``{set_id: {"sketches": [...], "feature": obj or None, "group": obj or None,
        "objects": [every object made], "error": None or str, "built_as": kind or None},
        "fused": obj or None}``. A set that failed or was skipped has ``feature`` None and
        its reason in ``error``; ``built_as`` differs from the set's kind when a fallback
        was built (:data:`FALLBACKS`).
        ``fused`` is the ``PcsPart`` object (the single solid itself when there is nothing to
        fuse), None without ``fuse`` or when no solid was built.
    """
    out: dict = {"fused": None}
    built = []
    for item in set_objs:
        st = _set_data(item)
        if not st.get("enabled", True):
            continue
        sid = int(st.get("id", 0))
        kind = st.get("kind") or "unknown"
        try:
            entry = build_set(doc, st)
        except NothingToBuild as exc:
            FreeCAD.Console.PrintWarning(f"PCS build: set {sid}: {exc}\n")
            out[sid] = _empty_entry(str(exc))
            continue
        except Exception as exc:  # noqa: BLE001 - one set failing must not stop the others
            message = f"set {sid} ({kind}): {exc}"
            FreeCAD.Console.PrintError(f"PCS build: {message}\n")
            if strict:
                raise BuildError(message) from exc
            out[sid] = _empty_entry(str(exc))
            continue
        out[sid] = entry
        built.append((entry["feature"], st.get("material") or "unknown"))
    if fuse:
        out["fused"] = fuse_features(doc, built, strict=strict)
    return out


def _empty_entry(error):
    return {"sketches": [], "feature": None, "group": None, "objects": [], "error": error,
            "built_as": None}


#: What to build instead when a kind's own feature fails (OCC refuses many multi-section
#: sweeps whose sections are slightly off the path; a loft through them is the paper's
#: Sec. 7.3 reconstruction anyway).
FALLBACKS = {"swept_blend": "loft"}


def build_set(doc, st: dict) -> dict:
    """Build the features of one SET dict; return its entry (see :func:`build_features`).

    Raises :class:`NothingToBuild` for kinds without a builder and any other exception when
    the set cannot be built (its objects are removed first). A kind with a fallback
    (:data:`FALLBACKS`) that fails is built as the fallback; the entry then says so in
    ``"built_as"``.
    """
    kind = st.get("kind") or "unknown"
    if kind not in BUILDERS:
        raise NothingToBuild(f"kind {kind!r}: nothing to build")
    try:
        return _build_as(doc, st, kind)
    except Exception as exc:  # noqa: BLE001 - retried as the fallback, else re-raised
        fallback = FALLBACKS.get(kind)
        if fallback is None:
            raise
        FreeCAD.Console.PrintWarning(
            f"PCS build: set {st.get('id', 0)}: {kind} failed ({exc}); building a {fallback}\n")
        return _build_as(doc, st, fallback)


def _build_as(doc, st: dict, kind: str) -> dict:
    builder = BUILDERS[kind]
    sid = int(st.get("id", 0))
    params = st.get("params") or {}
    made: list = []
    try:
        sketches, feature = builder(doc, sid, params, made)
        feature.Label = f"{feature.Name.split('_set')[0]} (set {sid})"
        group = doc.addObject("App::DocumentObjectGroup", f"Features_set{sid}")
        group.Label = f"Features_set{sid}"
        group.addProperty("App::PropertyInteger", "PcsSetId", "PCS",
                          objects.QT_TRANSLATE_NOOP("App::Property",
                                                    "Id of the set these features were built "
                                                    "from"))
        group.PcsSetId = sid
        objects.set_read_only(group, "PcsSetId")
        group.addObjects(made)
        made.append(group)
        _recompute(doc, made)
        _check(feature, want_solid=bool(getattr(feature, "Solid", False)))
    except BaseException:
        _remove(doc, made)
        raise
    for obj in made:
        if obj is not feature and obj is not group:
            obj.Visibility = False
    return {"sketches": sketches, "feature": feature, "group": group, "objects": made,
            "error": None, "built_as": kind}


def _recompute(doc, objs) -> None:
    try:
        doc.recompute(list(objs))
    except TypeError:  # a FreeCAD without recompute(objs): recompute what is touched
        doc.recompute()


def _remove(doc, objs) -> None:
    for obj in reversed(list(objs)):
        try:
            doc.removeObject(obj.Name)
        except Exception:  # noqa: BLE001 - already gone
            pass


def _check(feature, want_solid: bool) -> None:
    """Raise BuildError unless ``feature`` recomputed to a valid (solid) shape."""
    if not feature.isValid():
        status = feature.getStatusString() if hasattr(feature, "getStatusString") else "error"
        raise BuildError(f"{feature.Label}: {status}")
    shape = feature.Shape
    if shape.isNull():
        raise BuildError(f"{feature.Label}: empty shape")
    if not shape.isValid():
        raise BuildError(f"{feature.Label}: invalid shape")
    if want_solid:
        if not shape.Solids:
            raise BuildError(f"{feature.Label}: no solid made")
        if any(s.Volume <= 0 for s in shape.Solids):
            raise BuildError(f"{feature.Label}: a solid with volume <= 0 (inside out)")


# -- one builder per kind: (doc, set id, params, made list) -> (sketches, feature) ---------


def _profile(params: dict, key: str = "profile") -> dict:
    prof = params.get(key)
    if not isinstance(prof, dict):
        raise ValueError(f"params have no {key!r}")
    return prof


def _sketch(doc, sid, prof, made, suffix=""):
    sk = make_profile_sketch(doc, prof, f"Profile_set{sid}{suffix}")
    made.append(sk)
    return sk


def _primitive_signature(prof: dict):
    prim = prof.get("primitive") or {}
    if prim.get("type") == "circle":
        return ("circle",)
    if prim.get("type") == "polygon":
        return ("polygon",) + tuple(s.get("type") for s in prim.get("segments") or [])
    return None


def _section_profiles(profs: list[dict]) -> list[dict]:
    """Profiles for a loft or a multi-section sweep: compatible edge by edge.

    OCC lofts wires edge by edge: primitives are kept only when every profile is the same
    primitive (all circles, or polygons with the same sequence of lines and arcs); otherwise
    every profile is drawn as one B-spline.
    """
    sigs = {_primitive_signature(p) for p in profs}
    if len(sigs) == 1 and None not in sigs:
        return profs
    return [{**p, "primitive": None} for p in profs]


def _extrusion(doc, sid, params, made):
    prof = _profile(params)
    direction = unit(params.get("direction") or prof["plane"]["normal"], "extrusion direction")
    length = float(params["length"])
    if not length or not np.isfinite(length):
        raise ValueError(f"extrusion length must be non-zero, got {length}")
    if length < 0:
        direction, length = -direction, -length
    sk = _sketch(doc, sid, prof, made)
    ext = doc.addObject("Part::Extrusion", f"Extrusion_set{sid}")
    made.append(ext)
    ext.Base = sk
    ext.DirMode = "Custom"
    ext.Dir = vec(direction)
    ext.LengthFwd = length
    ext.LengthRev = 0.0
    ext.Symmetric = False
    ext.Solid = bool(prof.get("closed", True))
    return [sk], ext


def _revolve(doc, sid, params, made):
    prof = _profile(params)
    axis = unit(params["axis_direction"], "revolve axis")
    angle = float(params.get("angle", 360.0))
    if not angle or not np.isfinite(angle):
        raise ValueError(f"revolve angle must be non-zero, got {angle}")
    angle = max(-360.0, min(360.0, angle))
    sk = _sketch(doc, sid, prof, made)
    rev = doc.addObject("Part::Revolution", f"Revolution_set{sid}")
    made.append(rev)
    rev.Source = sk
    rev.Base = vec(params["axis_point"])
    rev.Axis = vec(axis)
    rev.Angle = angle
    rev.Solid = bool(prof.get("closed", True))
    return [sk], rev


def _set_enum(obj, prop, value, index):
    try:
        setattr(obj, prop, value)
    except (ValueError, TypeError):
        setattr(obj, prop, index)


def _helical(doc, sid, params, made):
    prof = _profile(params)
    axis = unit(params["axis_direction"], "helix axis")
    point = np.asarray(params["axis_point"], dtype=np.float64).reshape(3)
    start = np.asarray(params.get("start") or prof["plane"]["origin"], dtype=np.float64)
    base = point + float((start - point) @ axis) * axis
    radial = start - base
    radius = float(params.get("radius") or np.linalg.norm(radial))
    pitch = abs(float(params["pitch"]))
    turns = float(params.get("turns", 1.0))
    if not (radius > 0 and pitch > 0 and turns > 0):
        raise ValueError(f"helix needs radius, pitch, turns > 0, got {radius}, {pitch}, {turns}")
    x = unit(radial) if np.linalg.norm(radial) > 1e-9 * radius else geometry.perpendicular(axis)
    y = np.cross(axis, x)
    sk = _sketch(doc, sid, prof, made)
    helix = doc.addObject("Part::Helix", f"Helix_set{sid}")
    made.append(helix)
    helix.Pitch = pitch
    helix.Height = pitch * turns
    helix.Radius = radius
    helix.Angle = 0.0
    left = str(params.get("handedness", "right")).lower().startswith("l")
    _set_enum(helix, "LocalCoord", "Left-handed" if left else "Right-handed", int(left))
    helix.Placement = geometry.frame_placement(base, x, y, axis)
    return [sk], _part_sweep(doc, sid, sk, helix, prof, frenet=True, made=made)


def _path(doc, sid, params, made):
    curve = geometry.path_bspline(params["path"])
    path = doc.addObject("Part::Feature", f"Path_set{sid}")
    made.append(path)
    path.Shape = Part.Wire([curve.toShape()])
    return path


def _sweep(doc, sid, params, made):
    prof = _profile(params)
    sk = _sketch(doc, sid, prof, made)
    path = _path(doc, sid, params, made)
    return [sk], _part_sweep(doc, sid, sk, path, prof, frenet=False, made=made)


def _part_sweep(doc, sid, sketch, spine, prof, frenet: bool, made):
    """A Part::Sweep of ``sketch`` along ``spine`` (solid when the profile is closed)."""
    sweep = doc.addObject("Part::Sweep", f"Sweep_set{sid}")
    made.append(sweep)
    sweep.Sections = [sketch]
    sweep.Spine = (spine, [])
    sweep.Solid = bool(prof.get("closed", True))
    sweep.Frenet = frenet
    return sweep


def _profiles(params):
    profs = [p for p in params.get("profiles") or [] if isinstance(p, dict)]
    if len(profs) < 2:
        raise ValueError(f"a loft needs >= 2 profiles, got {len(profs)}")
    return profs


def _loft(doc, sid, params, made):
    profs = _section_profiles(_profiles(params))
    sketches = [_sketch(doc, sid, p, made, f"_{k}") for k, p in enumerate(profs)]
    loft = doc.addObject("Part::Loft", f"Loft_set{sid}")
    made.append(loft)
    loft.Sections = sketches
    loft.Solid = all(bool(p.get("closed", True)) for p in profs)
    loft.Ruled = bool(params.get("ruled", False))
    loft.Closed = False
    return sketches, loft


def _swept_blend(doc, sid, params, made):
    profs = _section_profiles(_profiles(params))
    sketches = [_sketch(doc, sid, p, made, f"_{k}") for k, p in enumerate(profs)]
    path = _path(doc, sid, params, made)
    sweep = doc.addObject("Part::Sweep", f"Sweep_set{sid}")
    made.append(sweep)
    sweep.Sections = sketches
    sweep.Spine = (path, [])
    sweep.Solid = all(bool(p.get("closed", True)) for p in profs)
    sweep.Frenet = False
    return sketches, sweep


#: Builder of each set kind.
BUILDERS = {
    "extrusion": _extrusion,
    "revolve": _revolve,
    "helical": _helical,
    "sweep": _sweep,
    "loft": _loft,
    "swept_blend": _swept_blend,
}


# -- the part -------------------------------------------------------------------------------


def fuse_features(doc, features, strict: bool = False):
    """Fuse the added solids and cut the removed ones; return the part object or None.

    Parameters
    ----------
    features : list of (feature object, material)
        Features without a solid are left out. ``unknown`` material counts as added.

    Returns
    -------
    ``Part::Cut`` (some removed), ``Part::MultiFuse`` (several added), the only added feature
    itself, or None (nothing added; a failed boolean, reported and removed again).
    """
    added = [f for f, m in features if f is not None and m != "removed" and f.Shape.Solids]
    removed = [f for f, m in features if f is not None and m == "removed" and f.Shape.Solids]
    if not added:
        if removed:
            FreeCAD.Console.PrintWarning("PCS build: only removed-material sets: no part made\n")
        return None
    made = []
    try:
        base = _fusion(doc, added, "Fusion", made)
        result = base
        if removed:
            tool = _fusion(doc, removed, "Removed", made)
            result = doc.addObject("Part::Cut", "PcsPart")
            made.append(result)
            result.Base = base
            result.Tool = tool
            _refine(result)
        if made:
            result.Label = "PcsPart"
            _recompute(doc, made)
            _check(result, want_solid=True)
    except Exception as exc:  # noqa: BLE001 - the features stay; the part is reported
        _remove(doc, made)
        FreeCAD.Console.PrintError(f"PCS build: fusing the features failed: {exc}\n")
        if strict:
            raise BuildError(f"fusing the features failed: {exc}") from exc
        return None
    for obj in added + removed + made:
        if obj is not result:
            obj.Visibility = False
    return result


def _fusion(doc, feats, name, made):
    if len(feats) == 1:
        return feats[0]
    fusion = doc.addObject("Part::MultiFuse", name)
    made.append(fusion)
    fusion.Shapes = list(feats)
    _refine(fusion)
    return fusion


def _refine(obj):
    if hasattr(obj, "Refine"):
        obj.Refine = True


def part_shape(result: dict):
    """Return the shape of a :func:`build_features` result: the part, else the built solids."""
    if result.get("fused") is not None:
        return result["fused"].Shape
    solids = []
    for key, entry in result.items():
        if key != "fused" and entry.get("feature") is not None:
            solids.extend(entry["feature"].Shape.Solids)
    return Part.Compound(solids) if solids else None

"""View providers of ``PcsAnalysis`` and ``PcsSet``, and the functions that attach them.

The module path ``freecad_pcs.gui.viewproviders`` and the class names
:class:`ViewProviderPcsAnalysis` and :class:`ViewProviderPcsSet` are written into every .FCStd
file saved from the GUI (``GuiDocument.xml`` stores a view provider proxy's module and class,
and FreeCAD imports them when the file is opened): never rename or move them without leaving
an alias behind.

Attaching::

    from freecad_pcs.gui import viewproviders
    viewproviders.attach(obj)        # one PcsAnalysis / PcsSet; anything else is ignored
    viewproviders.attach_all(doc)    # every PCS object of doc that lacks its view provider

The cad layer's ``make_*`` functions do not import the Gui (they run in ``freecadcmd``), so the
commands attach after creating. Files written without the GUI (``freecad-pcs reconstruct``)
have no view provider proxies: :func:`install_restore_observer` (called when the workbench's
commands load) adopts their PCS objects when such a file is opened.
"""

from __future__ import annotations

import FreeCAD

from freecad_pcs.gui.common import icon_path

#: Line width of an enabled set's sections, in pixels; a disabled set is drawn thinner.
SET_LINE_WIDTH = 3.0
DISABLED_LINE_WIDTH = 1.0
#: How far a disabled set's colour is blended towards grey (0: not at all, 1: grey).
DISABLED_FADE = 0.65
_GREY = (0.72, 0.72, 0.72)


def _proxy_type(obj):
    return getattr(getattr(obj, "Proxy", None), "Type", None)


def set_line_style(vobj, color: str, enabled: bool) -> None:
    """Draw a PcsSet's view ``vobj`` in ``color`` (``'#rrggbb'``), faded when not enabled."""
    from freecad_pcs.cad.geometry import rgb

    try:
        rgb_color = rgb(color)
    except ValueError:
        rgb_color = (0.5, 0.5, 0.5)
    if not enabled:
        rgb_color = tuple(c * (1 - DISABLED_FADE) + g * DISABLED_FADE
                          for c, g in zip(rgb_color, _GREY, strict=True))
    width = SET_LINE_WIDTH if enabled else DISABLED_LINE_WIDTH
    for name, value in (("LineColor", rgb_color), ("PointColor", rgb_color),
                        ("ShapeColor", rgb_color), ("LineWidth", width), ("PointSize", width)):
        if hasattr(vobj, name) and getattr(vobj, name) != value:
            try:
                setattr(vobj, name, value)
            except (TypeError, ValueError, AttributeError):
                pass


def swatch_xpm(color: str, enabled: bool = True, size: int = 16) -> str:
    """Return XPM text of a tree icon: three section rings in the set's colour (faded, with a
    grey border, when the set is disabled)."""
    from freecad_pcs.cad.geometry import rgb

    rgb_color = rgb(color)
    if not enabled:
        rgb_color = tuple(c * (1 - DISABLED_FADE) + g * DISABLED_FADE
                          for c, g in zip(rgb_color, _GREY, strict=True))
    r, g, b = (int(round(c * 255)) for c in rgb_color)
    rows = []
    for y in range(size):
        row = []
        for x in range(size):
            edge = x in (0, size - 1) or y in (0, size - 1)
            ring = y in (3, 4, 7, 8, 11, 12) and 2 <= x <= size - 3
            if edge:
                row.append("#" if enabled else "+")
            else:
                row.append("c" if ring else ".")
        rows.append("".join(row))
    lines = [f"{size} {size} 4 1", ". c #ffffff", "# c #2e3640", "+ c #a0a4a8",
             f"c c #{r:02x}{g:02x}{b:02x}"] + rows
    return "/* XPM */\nstatic char * pcs_set_xpm[] = {\n" + ",\n".join(
        f'"{line}"' for line in lines) + "};\n"


class _Stateless:
    """View providers keep no state of their own: everything is in the document object.

    FreeCAD 0.21+ calls dumps/loads, 0.20 calls __getstate__/__setstate__.
    """

    def dumps(self):
        return None

    def loads(self, state):
        return None

    def __getstate__(self):
        return self.dumps()

    def __setstate__(self, state):
        return self.loads(state)


class ViewProviderPcsAnalysis(_Stateless):
    """View provider proxy of a ``PcsAnalysis``: icon, its sets group as child, double-click
    opens the Choose sets panel."""

    def __init__(self, vobj):
        vobj.Proxy = self
        self.Object = vobj.Object

    def attach(self, vobj):
        self.Object = vobj.Object
        # an empty display mode: the analysis draws nothing itself (its sets do), but with a
        # mode it counts as shown and the tree does not grey it out
        try:
            from pivy import coin

            vobj.addDisplayMode(coin.SoGroup(), "Default")
        except (ImportError, AttributeError, RuntimeError):
            pass

    def getDisplayModes(self, vobj):  # noqa: N802 - FreeCAD's name
        return ["Default"]

    def getDefaultDisplayMode(self):  # noqa: N802 - FreeCAD's name
        return "Default"

    def setDisplayMode(self, mode):  # noqa: N802 - FreeCAD's name
        return mode

    def getIcon(self):  # noqa: N802 - FreeCAD's name
        return icon_path("PCS_Analyze")

    def claimChildren(self):  # noqa: N802 - FreeCAD's name
        obj = getattr(self, "Object", None)
        if obj is None:
            return []
        try:
            from freecad_pcs.cad.make import sets_group

            group = sets_group(obj.Document, obj, create=False)
        except (AttributeError, ReferenceError, RuntimeError):
            return []
        return [group] if group is not None else []

    def updateData(self, obj, prop):  # noqa: N802 - FreeCAD's name
        pass

    def onChanged(self, vobj, prop):  # noqa: N802 - FreeCAD's name
        pass

    def doubleClicked(self, vobj):  # noqa: N802 - FreeCAD's name
        from freecad_pcs.gui.task_sets import open_choose_sets

        open_choose_sets(vobj.Object)
        return True

    def setupContextMenu(self, vobj, menu):  # noqa: N802 - FreeCAD's name
        from PySide import QtGui

        action = QtGui.QAction(QtGui.QIcon(icon_path("PCS_ChooseSets")), "Choose sets...", menu)
        action.triggered.connect(lambda: self.doubleClicked(vobj))
        menu.addAction(action)



class ViewProviderPcsSet(_Stateless):
    """View provider proxy of a ``PcsSet``: its sections drawn in the set's ``Color``, thick
    when enabled, thin and faded when not."""

    def __init__(self, vobj):
        vobj.Proxy = self
        self.Object = vobj.Object
        self._style(vobj)

    def attach(self, vobj):
        self.Object = vobj.Object
        self._style(vobj)

    def _style(self, vobj):
        obj = vobj.Object
        set_line_style(vobj, getattr(obj, "Color", "#808080"), bool(getattr(obj, "Enabled", True)))

    def getIcon(self):  # noqa: N802 - FreeCAD's name
        obj = getattr(self, "Object", None)
        try:
            return swatch_xpm(obj.Color, bool(obj.Enabled))
        except (AttributeError, ReferenceError, ValueError):
            return icon_path("PCS_Set")

    def updateData(self, obj, prop):  # noqa: N802 - FreeCAD's name
        if prop in ("Color", "Enabled", "Shape"):
            vobj = getattr(obj, "ViewObject", None)
            if vobj is not None:
                self._style(vobj)
                if prop != "Shape" and hasattr(vobj, "signalChangeIcon"):
                    vobj.signalChangeIcon()

    def onChanged(self, vobj, prop):  # noqa: N802 - FreeCAD's name
        pass



#: Proxy type of a document object -> its view provider class (the registry ``attach`` uses).
VIEW_PROVIDERS = {
    "PcsAnalysis": ViewProviderPcsAnalysis,
    "PcsSet": ViewProviderPcsSet,
}


def has_view_provider(obj) -> bool:
    """True if ``obj``'s view already has the proxy its type wants."""
    cls = VIEW_PROVIDERS.get(_proxy_type(obj))
    vobj = getattr(obj, "ViewObject", None)
    return cls is not None and vobj is not None and isinstance(getattr(vobj, "Proxy", None), cls)


def attach(obj) -> bool:
    """Give a PcsAnalysis or PcsSet its view provider (no-op without a GUI or for others).

    Returns True when a view provider was attached now.
    """
    if not FreeCAD.GuiUp:
        return False
    cls = VIEW_PROVIDERS.get(_proxy_type(obj))
    vobj = getattr(obj, "ViewObject", None)
    if cls is None or vobj is None or has_view_provider(obj):
        return False
    cls(vobj)
    return True


def attach_all(doc) -> int:
    """Attach view providers to every PCS object of ``doc`` lacking one; return how many."""
    if doc is None:
        return 0
    count = 0
    for obj in doc.Objects:
        if _proxy_type(obj) in VIEW_PROVIDERS:
            try:
                count += attach(obj)
            except Exception as exc:  # noqa: BLE001 - one object must not stop the others
                FreeCAD.Console.PrintWarning(f"{obj.Label}: no PCS view provider: {exc}\n")
    return count


class _RestoreObserver:
    """App document observer: adopt PCS objects of files saved without the GUI.

    FreeCAD 0.21+ tells Python observers when a document finished restoring; 0.20 only that
    one was created (before its objects are read). Either way the adoption waits for the event
    loop: by then the file is read and its view objects exist.
    """

    def slotFinishRestoreDocument(self, doc):  # noqa: N802 - FreeCAD's name
        self._later(doc.Name)

    def slotCreatedDocument(self, doc):  # noqa: N802 - FreeCAD's name
        self._later(doc.Name)

    def _later(self, name):
        from PySide import QtCore

        QtCore.QTimer.singleShot(0, lambda: self._adopt(name))

    @staticmethod
    def _adopt(name):
        doc = FreeCAD.listDocuments().get(name)
        if doc is not None and attach_all(doc):
            show_on_open(doc)


def show_on_open(doc) -> int:
    """In a file saved without the GUI (whose PCS objects were just adopted): show what its
    analyses name in ``PcsShowOnOpen`` (the built part) and hide their sets. FreeCAD's GUI
    opens every object of such a file hidden (it has no view data), so the user would see only
    the sets' sections. Returns how many objects were shown."""
    shown = 0
    for obj in doc.Objects:
        if _proxy_type(obj) != "PcsAnalysis" or "PcsShowOnOpen" not in obj.PropertiesList:
            continue
        names = list(obj.PcsShowOnOpen)
        if not names:
            # nothing was built: the sets are what there is to see
            for other in doc.Objects:
                if _proxy_type(other) == "PcsSet" and other.ViewObject is not None:
                    other.ViewObject.Visibility = True
            continue
        for other in doc.Objects:
            if _proxy_type(other) == "PcsSet" and other.ViewObject is not None:
                other.ViewObject.Visibility = False
        for nm in names:
            o = doc.getObject(nm)
            if o is not None and getattr(o, "ViewObject", None) is not None:
                o.ViewObject.Visibility = True
                shown += 1
    return shown


_OBSERVER: list = []


def install_restore_observer() -> None:
    """Install (once) the observer that attaches view providers to restored documents."""
    if _OBSERVER or not FreeCAD.GuiUp:
        return
    observer = _RestoreObserver()
    FreeCAD.addDocumentObserver(observer)
    _OBSERVER.append(observer)

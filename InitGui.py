# freecad-pcs, Gui side: registers the workbench. Commands are imported lazily in Initialize().
# In FreeCAD 0.20 this file is exec'd without __file__, and names defined at its top level are
# not visible inside methods: so every method imports what it needs itself.
import FreeCADGui


class PcsWorkbench(FreeCADGui.Workbench):
    """Reverse modelling of triangle meshes into parametric sweep features."""

    MenuText = "PCS Reverse"
    ToolTip = "Mesh to parametric sweep features by prominent cross-sections"

    def __init__(self):
        import os

        import freecad_pcs  # the Mod folder (or -M folder) is on sys.path already

        root = os.path.dirname(os.path.dirname(os.path.abspath(freecad_pcs.__file__)))
        self.__class__.Icon = os.path.join(root, "resources", "icons", "PCS_Workbench.svg")
        try:
            # a file written by `freecad-pcs reconstruct` opens with its part shown and its
            # PCS objects adopted, whether or not the workbench was activated first
            from freecad_pcs.gui import viewproviders

            viewproviders.install_restore_observer()
        except Exception:  # noqa: BLE001 - never break FreeCAD's start-up
            pass

    def Initialize(self):
        from freecad_pcs.gui import commands

        self.appendToolbar("PCS", commands.COMMANDS)
        self.appendMenu("PCS", commands.COMMANDS)

    def GetClassName(self):
        return "Gui::PythonWorkbench"


FreeCADGui.addWorkbench(PcsWorkbench())

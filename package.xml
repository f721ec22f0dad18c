<?xml version="1.0" encoding="UTF-8" standalone="no" ?>
<package format="1" xmlns="https://wiki.freecad.org/Package_Metadata">
  <name>freecad-pcs</name>
  <description>Reverse modelling: turns a triangle mesh (scan, STL) into editable, parametric sweep features (sketches plus extrusions, revolutions, sweeps and lofts) from its prominent cross-sections.</description>
  <version>0.1.0</version>
  <date>2026-12-13</date>
  <maintainer email="maintainers@users.noreply.github.com">freecad-pcs maintainers</maintainer>
  <license>LGPL-2.1-or-later</license>
  <url type="repository" branch="main">https://github.com/freecad-pcs/freecad-pcs</url>
  <url type="bugtracker">https://github.com/freecad-pcs/freecad-pcs/issues</url>
  <icon>resources/icons/PCS_Workbench.svg</icon>
  <freecadmin>0.20.0</freecadmin>
  <tag>reverse engineering</tag>
  <tag>mesh</tag>
  <tag>sweep</tag>
  <depend type="internal">part</depend>
  <depend type="internal">sketcher</depend>
  <depend type="internal">mesh</depend>
  <depend type="python">numpy</depend>
  <depend type="python">scipy</depend>
  <depend type="python">scikit-learn</depend>
  <depend type="python">trimesh</depend>
  <depend type="python" optional="true">numba</depend>

  <content>
    <workbench>
      <name>PCS Reverse</name>
      <classname>PcsWorkbench</classname>
      <subdirectory>./</subdirectory>
      <icon>resources/icons/PCS_Workbench.svg</icon>
      <freecadmin>0.20.0</freecadmin>
    </workbench>
  </content>
</package>

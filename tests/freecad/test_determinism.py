"""The same input and seed give the same result: in FreeCAD's Python and in the CLI's, on every
run, whichever loader read the mesh (issue 9: analyze in plain Python found 479 sections, the
same stage inside freecadcmd 478).
"""

import json
import os
import unittest

import Mesh
import numpy as np
from pcs_testing import repo_root

from freecad_pcs.cad import objects
from freecad_pcs.engine import meshprep
from freecad_pcs.engine.pipeline import AnalysisParams, analyze_mesh

MESH = os.path.join(os.path.dirname(repo_root()), "shared", "data", "meshes", "real",
                    "round.stl")


def _stable(result) -> str:
    doc = result.to_dict(include_timings=False)
    doc.get("model", {}).pop("seconds", None)
    doc["mesh"].pop("vertices", None)  # the input's own count: FreeCAD merges, trimesh not
    return json.dumps(doc, sort_keys=True)


class TestSameAnswer(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        if not os.path.exists(MESH):
            raise unittest.SkipTest(f"shared mesh missing: {MESH}") if not os.environ.get(
                "CI") else AssertionError(f"shared mesh missing in CI: {MESH}")
        cls.params = AnalysisParams(n_seeds=200, random_state=3)

    def test_freecad_loader_and_engine_loader_give_the_same_result(self):
        m = Mesh.Mesh(MESH)

        class _Obj:  # what objects.mesh_arrays reads: a Mesh::Feature's Mesh
            Mesh = m

        v1, f1 = objects.mesh_arrays(_Obj)
        v2, f2 = meshprep.load_mesh_arrays(MESH)
        self.assertNotEqual(len(v1), len(v2))  # FreeCAD merges points, trimesh's STL does not
        r1, _ = analyze_mesh((v1, f1), self.params)
        r2, _ = analyze_mesh((v2, f2), self.params)
        self.assertEqual(len(r1.sections), len(r2.sections))
        self.assertEqual(_stable(r1), _stable(r2))

    def test_two_runs_give_the_same_result(self):
        a, _ = analyze_mesh(MESH, self.params)
        b, _ = analyze_mesh(MESH, self.params)
        self.assertEqual(_stable(a), _stable(b))
        self.assertIsNotNone(a.model)
        self.assertGreater(a.model["iou"], 0.9)
        self.assertTrue(np.isfinite(a.model["iou"]))

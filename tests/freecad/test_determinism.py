"""The same input and seed give the same result: in FreeCAD's Python and in the CLI's, on every
run, whichever loader read the mesh (issue 9: analyze in plain Python found 479 sections, the
same stage inside freecadcmd 478).
"""

import json
import os
import re
import unittest

import Mesh
import numpy as np
from pcs_testing import repo_root

from freecad_pcs.cad import objects
from freecad_pcs.engine import meshprep
from freecad_pcs.engine.pipeline import AnalysisParams, analyze_mesh

MESH = os.path.join(os.path.dirname(repo_root()), "shared", "data", "meshes", "real",
                    "round.stl")


#: Below this a number is float noise (round.stl is 5 x 5 x 61 mm): with the two loaders' vertex
#: orders, a zero component of a direction comes out on Debian 13 (numpy 2.2) as -9.9e-37 from
#: one and -9.1e-23 from the other (and fit errors of ~1e-15 differ); Debian 12 (numpy 1.24)
#: gives the same bits for both. Only the loader test tolerates it: two runs must be identical.
NOISE = 1e-9
_TINY = re.compile(r"-?\d+(?:\.\d+)?e-(?:[1-9]\d+)")


def _denoise(obj):
    if isinstance(obj, float):
        return 0.0 if abs(obj) < NOISE else obj
    if isinstance(obj, str):  # a direction printed in a feature's "source"
        return _TINY.sub(lambda m: "0" if abs(float(m.group())) < NOISE else m.group(), obj)
    if isinstance(obj, dict):
        return {k: _denoise(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_denoise(v) for v in obj]
    return obj


def _stable(result, denoise: bool = False) -> str:
    doc = result.to_dict(include_timings=False)
    doc.get("model", {}).pop("seconds", None)
    doc["mesh"].pop("vertices", None)  # the input's own count: FreeCAD merges, trimesh not
    return json.dumps(_denoise(doc) if denoise else doc, sort_keys=True)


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
        self.assertEqual(_stable(r1, denoise=True), _stable(r2, denoise=True))

    def test_two_runs_give_the_same_result(self):
        a, _ = analyze_mesh(MESH, self.params)
        b, _ = analyze_mesh(MESH, self.params)
        self.assertEqual(_stable(a), _stable(b))
        self.assertIsNotNone(a.model)
        self.assertGreater(a.model["iou"], 0.9)
        self.assertTrue(np.isfinite(a.model["iou"]))

"""cad.model inside freecadcmd: the composed model of a real analysis (the engine on the
``plate_boss`` sample) built in one undo step, features left out, old analyses without a model,
the agreement with the mesh, the unexplained-facets mesh and its region of interest.
"""

import json

import numpy as np
from pcs_testing import DocumentTestCase
from test_cad_document import sample_mesh_feature

from freecad_pcs.cad import make, model, objects

SAMPLE = "plate_boss"
SEEDS = 300


class EngineResult:
    """The sample's engine result (with its model), computed once."""

    json = None

    @classmethod
    def analysis(cls, doc):
        mesh_obj, sample = sample_mesh_feature(doc, SAMPLE)
        if cls.json is None:
            analysis = make.make_analysis(doc, mesh_obj, {"Seeds": SEEDS})
            cls.json = analysis.ResultJson
        else:
            analysis = make.make_analysis(doc, mesh_obj, {"Seeds": SEEDS}, result=cls.json)
        doc.recompute()
        return mesh_obj, sample, analysis


def names(doc):
    return sorted(o.Name for o in doc.Objects)


class TestBuildComposed(DocumentTestCase):
    def setUp(self):
        super().setUp()
        self.mesh_obj, self.sample, self.analysis = EngineResult.analysis(self.doc)
        self.features = model.model_features(self.analysis)
        self.assertGreaterEqual(len(self.features), 2, "the plate with a boss has 2 features")

    def test_body_is_one_undo_step(self):
        before = names(self.doc)
        self.doc.UndoMode = 1
        self.doc.clearUndos()
        out = model.build_composed(self.doc, self.analysis)
        built = [e for e in out["features"] if e["ok"]]
        self.assertEqual(len(built), len(self.features))
        self.assertEqual(len(out["bodies"]), 1)
        body = out["bodies"][0]
        self.assertEqual(body.TypeId, "PartDesign::Body")
        self.assertEqual(body.PcsModelOf, self.analysis.Name)
        self.assertEqual(body.PcsModelMode, "body")
        self.assertEqual(model.model_objects(self.doc), [body])
        pads = [o for o in body.Group if o.TypeId == "PartDesign::Pad"]
        self.assertGreaterEqual(len(pads), 1)
        self.assertTrue(body.Shape.isValid())
        self.assertAlmostEqual(body.Shape.Volume / abs(self.sample.mesh.volume), 1.0, delta=0.03)
        self.assertEqual(self.doc.UndoCount, 1)
        self.assertEqual(self.doc.UndoNames[0], model.UNDO_NAME)
        self.doc.undo()
        self.doc.recompute()
        self.assertEqual(names(self.doc), before)

    def test_part_mode(self):
        out = model.build_composed(self.doc, self.analysis, mode="part")
        obj = out["bodies"][0]
        self.assertTrue(obj.TypeId.startswith("Part::"), obj.TypeId)
        self.assertEqual(obj.PcsModelMode, "part")
        self.assertEqual(len(obj.Shape.Solids), 1)
        self.assertAlmostEqual(obj.Shape.Volume / abs(self.sample.mesh.volume), 1.0, delta=0.03)

    def test_exclude_builds_one_fewer(self):
        full = model.build_composed(self.doc, self.analysis)
        volume = full["shape"].Volume
        last = self.features[-1]
        out = model.build_composed(self.doc, self.analysis, exclude=[last["id"]])
        ids = [e["id"] for e in out["features"] if e["ok"]]
        self.assertEqual(len(ids), len(self.features) - 1)
        self.assertNotIn(last["id"], ids)
        if last["role"] == "add":
            self.assertLess(out["shape"].Volume, volume * (1 - 1e-3))
        else:
            self.assertGreater(out["shape"].Volume, volume * (1 + 1e-3))

    def test_every_feature_excluded_is_an_error(self):
        before = names(self.doc)
        with self.assertRaisesRegex(ValueError, "left out"):
            model.build_composed(self.doc, self.analysis,
                                 exclude=[f["id"] for f in self.features])
        self.assertEqual(names(self.doc), before)

    def test_bad_mode(self):
        with self.assertRaisesRegex(ValueError, "mode"):
            model.build_composed(self.doc, self.analysis, mode="sets")

    def test_nothing_buildable_leaves_the_document_unchanged(self):
        result = json.loads(EngineResult.json)
        for bd in result["model"]["bodies"]:
            for ft in bd["features"]:
                ft["length"] = 0.0  # every feature fails its check
        broken = make.make_analysis(self.doc, self.mesh_obj, {"Seeds": SEEDS},
                                    result=json.dumps(result))
        self.doc.recompute()
        before = names(self.doc)
        with self.assertRaisesRegex(ValueError, "could be built"):
            model.build_composed(self.doc, broken)
        self.assertEqual(names(self.doc), before)

    def test_old_result_without_model(self):
        result = json.loads(EngineResult.json)
        result.pop("model")
        old = make.make_analysis(self.doc, self.mesh_obj, {"Seeds": SEEDS},
                                 result=json.dumps(result))
        self.doc.recompute()
        self.assertIsNone(model.analysis_model(old))
        self.assertEqual(model.model_features(old), [])
        self.assertEqual(model.set_gains(old), {})
        before = names(self.doc)
        with self.assertRaisesRegex(ValueError, "no composed model"):
            model.build_composed(self.doc, old)
        self.assertEqual(names(self.doc), before)

    def test_after_runs_inside_the_undo_step(self):
        self.doc.UndoMode = 1
        self.doc.clearUndos()
        seen = []
        model.build_composed(self.doc, self.analysis,
                             after=lambda out: seen.append(len(out["features"])))
        self.assertEqual(seen, [len(self.features)])
        self.assertEqual(self.doc.UndoCount, 1)

    def test_set_gains_from_sources(self):
        result = json.loads(EngineResult.json)
        feats = result["model"]["bodies"][0]["features"]
        feats[0]["source"] = "set 1, outline"
        feats[1]["source"] = "layer, set 1 and set 3"
        named = make.make_analysis(self.doc, self.mesh_obj, {"Seeds": SEEDS},
                                   result=json.dumps(result))
        gains = model.set_gains(named)
        self.assertEqual(sorted(gains), [1, 3])
        self.assertAlmostEqual(gains[1], feats[0]["gain"] + feats[1]["gain"])
        self.assertAlmostEqual(gains[3], feats[1]["gain"])


class TestAgreement(DocumentTestCase):
    def setUp(self):
        super().setUp()
        self.mesh_obj, self.sample, self.analysis = EngineResult.analysis(self.doc)

    def test_agreement_of_the_built_model(self):
        out = model.build_composed(self.doc, self.analysis)
        agree = model.model_agreement(self.mesh_obj, out["shape"])
        self.assertGreater(agree["iou"], 0.95)
        for side in ("mesh_to_model", "model_to_mesh"):
            for key in ("rms", "max", "rms_pct", "max_pct"):
                self.assertGreaterEqual(agree[side][key], 0.0, (side, key))
            self.assertGreaterEqual(agree[side]["max"], agree[side]["rms"])
        self.assertLess(agree["unexplained_share"], 0.05)

    def test_missing_feature_is_unexplained_and_becomes_a_region(self):
        feats = model.model_features(self.analysis)
        boss = [f for f in feats if f["role"] == "add"][-1]
        out = model.build_composed(self.doc, self.analysis, exclude=[boss["id"]])
        agree = model.model_agreement(self.mesh_obj, out["shape"])
        self.assertLess(agree["iou"], 1.0 - 0.5 * boss["gain"])
        faces = agree["unexplained_faces"]
        self.assertGreater(len(faces), 0)
        self.assertGreater(agree["unexplained_share"], 0.02)
        obj = model.make_unexplained_mesh(self.doc, self.mesh_obj, faces)
        self.assertEqual(obj.Mesh.CountFacets, len(set(faces)))
        self.assertEqual(list(obj.PcsSourceFaces), sorted(set(faces)))
        # the copy's facets lie (lifted a little) on the source's
        mv, mf = objects.mesh_arrays(self.mesh_obj)
        cv, cf = objects.mesh_arrays(obj)
        diag = self.mesh_obj.Mesh.BoundBox.DiagonalLength
        np.testing.assert_allclose(cv[cf].mean(axis=1), mv[mf[sorted(set(faces))]].mean(axis=1),
                                   atol=2e-3 * diag)
        source, region = model.source_region(obj)
        self.assertEqual(source, self.mesh_obj)
        self.assertEqual(region, sorted(set(faces)))
        source, region = model.source_region(obj, [0, 2])
        self.assertEqual(region, sorted(set(faces))[:3:2])
        self.assertIsNone(model.source_region(self.mesh_obj))

    def test_no_solid_is_an_error(self):
        import Part

        with self.assertRaises(ValueError):
            model.model_agreement(self.mesh_obj, Part.Shape())
        with self.assertRaises(ValueError):
            model.make_unexplained_mesh(self.doc, self.mesh_obj, [])
        with self.assertRaises(ValueError):
            model.make_unexplained_mesh(self.doc, self.mesh_obj, [10 ** 9])


class TestSolidMeasures(DocumentTestCase):
    def test_placed_copies_are_measured_once_with_the_same_totals(self):
        import FreeCAD
        import Part

        from freecad_pcs.cad.geometry import solid_measures

        screw = Part.makeCylinder(2.0, 10.0).fuse(Part.makeSphere(2.5, FreeCAD.Vector(0, 0, 10)))
        copies = []
        for k in range(4):
            c = Part.Shape(screw)  # the same solid placed elsewhere, as a Link's shape is
            c.Placement = FreeCAD.Placement(FreeCAD.Vector(10 * k, 5, 0),
                                            FreeCAD.Rotation(FreeCAD.Vector(0, 0, 1), 30 * k))
            copies.append(c)
        self.assertTrue(copies[1].isPartner(copies[3]))
        part = Part.Compound([Part.makeBox(30, 3, 2)] + copies)
        volume, area = solid_measures(part)
        self.assertAlmostEqual(volume, part.Volume, delta=1e-9 * part.Volume)
        self.assertAlmostEqual(area, part.Area, delta=1e-9 * part.Area)
        # a reversed copy is not the same solid for the volume (OCC's is negative)
        box = Part.makeBox(10, 10, 10)
        rev = box.reversed()
        rev.Placement = FreeCAD.Placement(FreeCAD.Vector(50, 0, 0), FreeCAD.Rotation())
        both = Part.Compound([box, rev])
        self.assertTrue(box.isPartner(rev))
        self.assertAlmostEqual(solid_measures(both)[0], both.Volume, delta=1e-6)
        # a loose face beside the solids: the whole shape is measured as OCC measures it
        loose = Part.Compound([Part.makeBox(1, 1, 1), Part.makePlane(2, 2)])
        self.assertEqual(solid_measures(loose), (loose.Volume, loose.Area))

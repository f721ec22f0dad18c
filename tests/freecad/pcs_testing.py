"""Shared support of the FreeCAD test tiers (``tests/freecad`` and ``tests/gui``).

Both runners are scripts executed by FreeCAD itself (``freecadcmd`` or the GUI), where pytest is
not at hand: they discover ``test_*.py`` with :mod:`unittest`, print one line per test and the
closing line ``N passed, N failed``, and write the counts to the JSON file named by
``$PCS_TEST_RESULT``. :class:`DocumentTestCase` gives every test a fresh document and closes it
afterwards, like Draft's ``drafttests/test_base.py``.

Not a test module itself (its name does not match ``test_*.py``).
"""

from __future__ import annotations

import json
import os
import re
import sys
import time
import traceback
import unittest

import FreeCAD

HERE = os.path.dirname(os.path.abspath(__file__))


def repo_root() -> str:
    """Return ``$PCS_REPO`` if set, else the repository holding this file."""
    return os.path.abspath(os.environ.get("PCS_REPO") or os.path.dirname(os.path.dirname(HERE)))


def prepare_repo_path() -> str:
    """Put the repository first on ``sys.path`` and the engine's packages on it; return the root."""
    root = repo_root()
    if root not in sys.path:
        sys.path.insert(0, root)
    from freecad_pcs.cad.env import ensure_engine_path

    ensure_engine_path()
    return root


class TerminalStream:
    """Write to the process's real stdout, which FreeCAD's GUI redirects to its report view."""

    def __init__(self):
        self._stream = sys.__stdout__

    def write(self, text):
        if self._stream is not None:
            self._stream.write(text)
        else:
            os.write(1, text.encode("utf-8", "replace"))

    def flush(self):
        if self._stream is not None:
            self._stream.flush()


def with_alternative(result_json):
    """The result with one more alternative clustering: every non-outlier section in one set."""
    doc = json.loads(result_json)
    labels = [-1 if s["outlier"] else 0 for s in doc["sections"]]
    doc["alternatives"] = list(doc.get("alternatives", [])) + [
        {"n_sets": 1, "silhouette": 0.0, "labels": labels}]
    return doc


class DocumentTestCase(unittest.TestCase):
    """A test with a fresh FreeCAD document ``self.doc``, closed again after the test."""

    def setUp(self):
        name = re.sub(r"\W", "_", f"PcsTest_{type(self).__name__}_{self._testMethodName}")
        self.doc = FreeCAD.newDocument(name)
        FreeCAD.setActiveDocument(self.doc.Name)

    def tearDown(self):
        if self.doc.Name in FreeCAD.listDocuments():
            FreeCAD.closeDocument(self.doc.Name)


class RecordingResult(unittest.TextTestResult):
    """A text result that also keeps each test's outcome and duration for the JSON file."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.records = []
        self._started = {}

    def startTest(self, test):
        self._started[test.id()] = time.perf_counter()
        super().startTest(test)

    def _record(self, test, outcome, detail=""):
        start = self._started.pop(test.id(), None)
        duration = 0.0 if start is None else time.perf_counter() - start
        self.records.append(
            {
                "id": test.id(),
                "test": getattr(test, "test_case", test).id(),  # a _SubTest's own test
                "outcome": outcome,
                "seconds": round(duration, 3),
                "detail": detail,
            }
        )

    def addSuccess(self, test):
        super().addSuccess(test)
        self._record(test, "passed")

    def addFailure(self, test, err):
        super().addFailure(test, err)
        self._record(test, "failed", self.failures[-1][1])

    def addError(self, test, err):
        super().addError(test, err)
        self._record(test, "error", self.errors[-1][1])

    def addSkip(self, test, reason):
        super().addSkip(test, reason)
        self._record(test, "skipped", reason)

    def addExpectedFailure(self, test, err):
        super().addExpectedFailure(test, err)
        self._record(test, "passed", "expected failure")

    def addUnexpectedSuccess(self, test):
        super().addUnexpectedSuccess(test)
        self._record(test, "failed", "unexpected success")

    def addSubTest(self, test, subtest, err):
        super().addSubTest(test, subtest, err)
        if err is not None:
            kind = "failed" if issubclass(err[0], test.failureException) else "error"
            self._record(subtest, kind, self._exc_info_to_string(err, test))


def run_tests(start_dir: str, tier: str, stream=None) -> dict:
    """Discover ``test_*.py`` in ``start_dir``, run them, print results; return the summary.

    A module that fails to import counts as a failed test (unittest's ``_FailedTest``), and so
    does an error in ``setUpClass``; a test with failing subtests counts once, as failed.
    """
    stream = stream or TerminalStream()
    began = time.perf_counter()
    loader = unittest.TestLoader()
    # PCS_TEST_PATTERN (e.g. test_body.py) runs one file while developing; CI runs them all
    pattern = os.environ.get("PCS_TEST_PATTERN") or "test_*.py"
    suite = loader.discover(start_dir, pattern=pattern, top_level_dir=start_dir)
    runner = unittest.TextTestRunner(
        stream=stream, verbosity=2, resultclass=RecordingResult, buffer=False
    )
    result = runner.run(suite)
    # One outcome per test, however many of its subtests failed; an error in setUpClass or in
    # a module's import counts as one failed test of its own.
    outcomes = {}
    for record in result.records:
        if record["outcome"] in ("failed", "error"):
            outcomes[record["test"]] = "failed"
        else:
            outcomes.setdefault(record["test"], record["outcome"])
    counts = {key: list(outcomes.values()).count(key) for key in ("passed", "failed", "skipped")}
    summary = {
        "tier": tier,
        **counts,
        "total": len(outcomes),
        "seconds": round(time.perf_counter() - began, 3),
        "freecad_version": ".".join(FreeCAD.Version()[:3]),
        "python_version": sys.version.split()[0],
        "tests": result.records,
    }
    return summary


def closing_line(summary: dict) -> str:
    """Return ``N passed, N failed`` (``, N skipped`` added when some were skipped)."""
    line = f"{summary['passed']} passed, {summary['failed']} failed"
    if summary.get("skipped"):
        line += f", {summary['skipped']} skipped"
    return line


def write_result(summary: dict) -> None:
    """Write ``summary`` as JSON to ``$PCS_TEST_RESULT`` when that variable is set."""
    path = os.environ.get("PCS_TEST_RESULT")
    if not path:
        return
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as handle:
        json.dump(summary, handle, indent=2)
    os.replace(tmp, path)


def finish(summary: dict, stream=None) -> None:
    """Print the closing line, write the result file and end the process (never returns).

    ``os._exit`` because FreeCAD's own exit path returns 0 whatever happened and, for the GUI,
    would keep the event loop running.
    """
    stream = stream or TerminalStream()
    stream.write("\n" + closing_line(summary) + "\n")
    stream.flush()
    code = 0 if summary["failed"] == 0 and summary["total"] > 0 else 1
    try:
        write_result(summary)
    except OSError as exc:
        stream.write(f"cannot write {os.environ.get('PCS_TEST_RESULT')}: {exc}\n")
        code = 1
    stream.flush()
    os._exit(code)


def crash(tier: str, stream=None) -> None:
    """Report the exception being handled as a crashed run (result file says failed) and exit."""
    stream = stream or TerminalStream()
    stream.write(traceback.format_exc())
    summary = {"tier": tier, "passed": 0, "failed": 1, "skipped": 0, "total": 1, "crashed": True}
    try:
        write_result(summary)
    except OSError:
        pass
    stream.write("\n0 passed, 1 failed\n")
    stream.flush()
    os._exit(2)

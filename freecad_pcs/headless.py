"""The whole job without a GUI: mesh in, .FCStd (+ STEP, report, pictures) out.

:func:`run_reconstruct` and :func:`run_demo` are what ``python -m freecad_pcs reconstruct`` and
``... demo`` call. Inside FreeCAD (``freecadcmd`` or the GUI's Python console: ``FreeCAD`` is
imported already) they do the work in this process. From plain Python they find FreeCAD's
command-line binary (:func:`freecad_pcs.cad.env.find_freecadcmd`) and run themselves in it:

- the job's arguments go in a JSON file named by ``$PCS_HEADLESS_JOB``; a small bootstrap
  script (the script is the only argument: ``-M DIR`` before a script crashes freecadcmd 0.20,
  and none is needed because the bootstrap puts the repository on ``sys.path`` itself);
- ``HOME`` (and the XDG folders) point to a fresh temporary folder: FreeCAD writes its
  settings there on every start, and the user's own are never touched;
- freecadcmd's exit status says nothing (0 even when the script raised): the bootstrap writes
  a result file (exit code, error, report) and ends with ``os._exit``; only that file is
  trusted.

Exit codes: 0 success, 1 internal error, 2 bad input or FreeCAD missing (a one-line reason on
stderr).

``PCS_HEADLESS_TIMEOUT`` (seconds) bounds the freecadcmd run; ``PCS_VERBOSE=1`` (or an INFO
root logger) shows freecadcmd's own output and the stages.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
import sys
import tempfile
import time

log = logging.getLogger(__name__)

EXIT_OK, EXIT_INTERNAL, EXIT_BAD_INPUT = 0, 1, 2

#: How far OCC's volume of the part may fall below its tessellation's before the
#: tessellation's is reported instead (:func:`_report`).
VOLUME_DISAGREES = 0.05

#: Environment variable naming the job file of a freecadcmd run.
JOB_ENV = "PCS_HEADLESS_JOB"

INSTALL_HINT = ("FreeCAD's command-line binary (freecadcmd) was not found: install FreeCAD "
                "(Debian/Ubuntu: sudo apt-get install freecad; or `make setup`), or set "
                "PCS_FREECADCMD to the binary")


class BadInput(Exception):
    """A user error (missing file, unreadable mesh, unknown sample): exit status 2."""


# -- public entry points --------------------------------------------------------------------


#: Ways to build the features (``reconstruct --features``).
FEATURE_MODES = ("body", "part", "sets")

#: Builds retried after freecadcmd died inside the geometry kernel, each without the feature
#: it was building.
MAX_BUILD_RETRIES = 4


def run_reconstruct(mesh_path, out_fcstd, step=None, report=None, seeds=500,
                    random_seed=0, features="body", compare_png=None) -> int:
    """Analyse a mesh, build the features, save ``out_fcstd``; return an exit code.

    Parameters
    ----------
    mesh_path : str, a mesh file (STL, OBJ, PLY, OFF)
    out_fcstd : str, the FreeCAD document written
    step : str, optional, also export the part as STEP
    report : str, optional, write report.json (features, agreement with the mesh, sets,
        parameters, timings, volumes)
    seeds, random_seed : int, engine parameters
    features : "body" (PartDesign Body from the composed model, default), "part" (Part
        features with booleans) or "sets" (one feature per enabled set, no composition)
    compare_png : str, optional, a picture of the mesh (unexplained regions red) above the
        built part
    """
    if features not in FEATURE_MODES:
        raise ValueError(f"features must be one of {FEATURE_MODES}, got {features!r}")
    job = {"task": "reconstruct", "mesh": _abs(mesh_path), "out": _abs(out_fcstd),
           "step": _abs(step), "report": _abs(report), "seeds": int(seeds),
           "random_seed": int(random_seed), "features": features,
           "compare_png": _abs(compare_png)}
    return _dispatch(job)


def run_demo(out_dir, sample="tee", seeds=400) -> int:
    """The whole job on a built-in sample part, into ``out_dir``; return an exit code.

    Writes ``<sample>.stl`` (the sample mesh), ``part.FCStd``, ``part.step``, ``report.json``,
    ``result.json`` (the engine's), ``sections.csv`` (resampled sections per set),
    ``sections.png`` (full and partial PCS), ``sets.png`` (the mesh with its sets) and
    ``part.png`` (the built part, drawn from its tessellation with matplotlib: freecadcmd has
    no 3D view).
    """
    job = {"task": "demo", "out_dir": _abs(out_dir), "sample": str(sample),
           "seeds": int(seeds), "random_seed": 0}
    code = _dispatch(job)
    if code == EXIT_OK and os.path.isdir(job["out_dir"]):
        names = ", ".join(sorted(os.listdir(job["out_dir"])))
        print(f"demo outputs in {job['out_dir']}: {names}")
    return code


def _abs(path):
    return None if path is None else os.path.abspath(str(path))


def _verbose() -> bool:
    return os.environ.get("PCS_VERBOSE") == "1" or logging.getLogger().isEnabledFor(logging.INFO)


def _dispatch(job: dict) -> int:
    began = time.perf_counter()
    job["verbose"] = _verbose()
    if "FreeCAD" in sys.modules:
        outcome = run_job_here(job)
    else:
        _exit_cleanly_on_sigterm()
        tmp = tempfile.mkdtemp(prefix="pcs-engine-")
        pre = _prestart(job["mesh"] if job["task"] == "reconstruct" else None) \
            if job["task"] in ("reconstruct", "demo") else None
        try:
            outcome = _run_engine_first(job, tmp)
            if outcome is None:
                outcome = run_job_in_freecadcmd(job, pre)
                pre = None
        finally:
            if pre is not None:
                pre.discard()
            shutil.rmtree(tmp, ignore_errors=True)
    code = int(outcome.get("exit", EXIT_INTERNAL))
    if code != EXIT_OK:
        sys.stderr.write(f"freecad-pcs: {outcome.get('error') or 'failed'}\n")
        return code
    rep = outcome.get("report") or {}
    for warning in rep.get("warnings", []):
        sys.stderr.write(f"freecad-pcs: warning: {warning}\n")
    print(summary_line(rep, time.perf_counter() - began))
    return code


def _exit_cleanly_on_sigterm() -> None:
    """SIGTERM (``timeout``, a job scheduler) becomes SystemExit, so the ``finally`` blocks end
    the freecadcmd children and remove their temporary folders (left behind before)."""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))


def summary_line(rep: dict, seconds: float) -> str:
    """Return the one line printed after a successful run."""
    part = rep.get("part") or {}
    agree = rep.get("agreement") or {}
    feats = rep.get("features")
    links = 0
    if feats is not None:
        built = sum(1 for f in feats if f.get("ok") and f.get("type") != "link")
        links = sum(1 for f in feats if f.get("ok") and f.get("type") == "link")
    else:
        built = sum(1 for s in rep.get("sets", []) if s.get("feature"))
    text = f"{os.path.basename(rep.get('mesh', ''))}: {len(rep.get('sets', []))} sets, "
    text += f"{built} features"
    if links:
        text += f", {links} link{'s' if links != 1 else ''} (a body placed again)"
    if part.get("solids") is not None:
        text += f" ({part['solids']} solid{'s' if part['solids'] != 1 else ''})"
    if part.get("volume") is not None:
        text += f", part volume {part['volume']:.6g}"
    if agree.get("iou") is not None:
        text += f", IoU {agree['iou']:.3f}"
    m2p, p2m = agree.get("mesh_to_model") or {}, agree.get("model_to_mesh") or {}
    if m2p.get("rms") is not None:
        text += (f", deviation RMS {m2p['rms']:.3g} / {p2m.get('rms', float('nan')):.3g} "
                 f"({m2p['rms_pct']:.2f}% / {p2m.get('rms_pct', float('nan')):.2f}% of the "
                 f"diagonal), unexplained {100 * agree.get('unexplained_share', 0):.1f}%")
    return text + f" in {seconds:.1f} s -> {rep.get('out')}"


def _run_engine_first(job: dict, tmp: str) -> dict | None:
    """The engine in this (plain) Python, before FreeCAD starts; None when it went well.

    The same code and libraries as ``analyze`` then give the same result for the same input
    and seed, whichever Python the CLI runs in; and the result outlives a geometry kernel
    crash in freecadcmd (the build is retried from it). Sets ``job["engine_result"]``
    (and, for the demo, writes the sample mesh and points ``job["mesh"]`` at it).
    """
    from freecad_pcs.engine.pipeline import AnalysisParams, analyze_mesh
    from freecad_pcs.engine.types import MeshError

    t = time.perf_counter()
    if job["task"] == "demo":
        from freecad_pcs.engine.samples import make_sample

        try:
            os.makedirs(job["out_dir"], exist_ok=True)
            sample = make_sample(job["sample"])
        except (OSError, ValueError) as exc:
            return {"exit": EXIT_BAD_INPUT, "error": str(exc)}
        mesh_path = os.path.join(job["out_dir"], f"{job['sample']}.stl")
        sample.mesh.export(mesh_path)
        job["sample_written"] = {"volume": float(sample.volume),
                                 "components": [c.name for c in sample.components]}
        job["mesh"] = mesh_path
    elif job["task"] == "reconstruct":
        mesh_path = job["mesh"]
        if not os.path.isfile(mesh_path):
            return {"exit": EXIT_BAD_INPUT, "error": f"mesh file not found: {mesh_path}"}
        for key, what in (("out", "output"), ("step", "STEP"), ("report", "report")):
            try:
                _check_out(job.get(key), what)
            except BadInput as exc:
                return {"exit": EXIT_BAD_INPUT, "error": str(exc)}
        if not str(job["out"]).lower().endswith(".fcstd"):
            return {"exit": EXIT_BAD_INPUT,
                    "error": f"the output must be a .FCStd file: {job['out']}"}
    else:
        return None
    params = AnalysisParams(n_seeds=job["seeds"], random_state=job["random_seed"],
                            compose=job.get("features", "body") != "sets",
                            workers=AnalysisParams.command_line_workers())
    try:
        result, _ = analyze_mesh(mesh_path, params)
    except MeshError as exc:
        return {"exit": EXIT_BAD_INPUT, "error": str(exc)}
    path = os.path.join(tmp, "engine-result.json")
    result.to_json(path, indent=None)
    job["engine_result"] = path
    job["engine_seconds"] = time.perf_counter() - t
    return None


# -- running in freecadcmd ------------------------------------------------------------------

BOOTSTRAP = r'''
# freecad-pcs headless bootstrap, run by freecadcmd (written by freecad_pcs/headless.py).
import json, os, sys, traceback
_done = globals().get("_pcs_done")
if not _done:
    _pcs_done = True
    _job = {}
    try:
        if not os.path.exists(os.environ["PCS_HEADLESS_JOB"]):
            # started before the engine finished: load FreeCAD's modules and ours meanwhile,
            # then wait for the job (or for the parent to end)
            import time as _time
            _ppid = os.getppid()
            try:
                import FreeCAD, Part, Mesh, MeshPart, Sketcher, PartDesign  # noqa: F401
                if os.environ.get("PCS_REPO") and os.environ["PCS_REPO"] not in sys.path:
                    sys.path.insert(0, os.environ["PCS_REPO"])
                from freecad_pcs.cad.env import ensure_engine_path
                ensure_engine_path()
                from freecad_pcs.cad import body, build, make, model, objects  # noqa: F401
                from freecad_pcs import headless  # noqa: F401
                headless.preload_mesh(os.environ.get("PCS_PRELOAD_MESH"))
            except BaseException:
                pass
            while not os.path.exists(os.environ["PCS_HEADLESS_JOB"]):
                if os.getppid() != _ppid:
                    os._exit(0)
                _time.sleep(0.02)
        with open(os.environ["PCS_HEADLESS_JOB"], encoding="utf-8") as _fh:
            _job = json.load(_fh)
        if _job["repo"] not in sys.path:
            sys.path.insert(0, _job["repo"])
        from freecad_pcs.cad.env import ensure_engine_path
        ensure_engine_path()
        from freecad_pcs import headless
        headless.run_job_here(_job)
    except BaseException:
        try:
            with open(_job.get("result") or os.environ["PCS_HEADLESS_JOB"] + ".result", "w",
                      encoding="utf-8") as _fh:
                json.dump({"exit": 1, "error": "bootstrap failed: "
                           + traceback.format_exc().strip().splitlines()[-1],
                           "traceback": traceback.format_exc()}, _fh)
        except BaseException:
            pass
    finally:
        sys.stdout.flush()
        os._exit(0)
'''


def _repo_root() -> str:
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class _Prestarted:
    """A freecadcmd started before the engine ran, loading FreeCAD while the engine works.

    It waits for its job file (:data:`BOOTSTRAP`); :meth:`discard` ends it when there is no
    job after all (bad input, an engine error). On two cores this hides freecadcmd's start
    (about 0.8 s: FreeCAD, Part, PartDesign, Sketcher and our modules) behind the engine.
    """

    def __init__(self, exe: str, mesh: str | None = None):
        self.exe = exe
        self.tmp = tempfile.mkdtemp(prefix="pcs-headless-")
        self.job_path = os.path.join(self.tmp, "job.json")
        self.env = _freecadcmd_env(self.tmp, self.job_path)
        if mesh:  # read while the engine runs (:func:`preload_mesh`)
            self.env["PCS_PRELOAD_MESH"] = mesh
        self.script = _write_bootstrap(self.tmp)
        self.proc = subprocess.Popen(
            [exe, self.script], env=self.env, cwd=self.tmp, stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)

    def discard(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        try:
            self.proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            pass
        shutil.rmtree(self.tmp, ignore_errors=True)


def _prestart(mesh: str | None = None):
    """A :class:`_Prestarted` freecadcmd (reading ``mesh`` early when given), or None (none
    found, or ``PCS_PRESTART=0``)."""
    if os.environ.get("PCS_PRESTART", "1") == "0":
        return None
    from freecad_pcs.cad.env import find_freecadcmd

    exe = find_freecadcmd()
    if exe is None:
        return None
    try:
        return _Prestarted(exe, mesh)
    except OSError as exc:
        log.info("could not start %s early: %s", exe, exc)
        return None


def run_job_in_freecadcmd(job: dict, pre: _Prestarted | None = None) -> dict:
    """Run ``job`` in a freecadcmd child process; return its outcome (the result file).

    ``pre``: a freecadcmd already started (:func:`_prestart`), used for the first attempt.
    """
    from freecad_pcs.cad.env import find_freecadcmd

    exe = pre.exe if pre is not None else find_freecadcmd()
    if exe is None:
        return {"exit": EXIT_BAD_INPUT, "error": INSTALL_HINT}
    job = dict(job)
    skipped = list(job.get("skip_features") or [])
    for attempt in range(MAX_BUILD_RETRIES + 1):
        job["skip_features"] = skipped
        outcome, crashed_on = _run_freecadcmd_once(exe, job, pre)
        pre = None
        if crashed_on is None or attempt == MAX_BUILD_RETRIES:
            if skipped and outcome.get("report") is not None:
                outcome["report"].setdefault("warnings", []).extend(
                    f"{name}: left out, it crashed FreeCAD's geometry kernel" for _, _, name
                    in skipped)
            return outcome
        log.warning("freecadcmd died while building %s; retrying without it", crashed_on[2])
        skipped.append(crashed_on)
    return outcome


def _freecadcmd_env(tmp: str, job_path: str) -> dict:
    """freecadcmd's environment: a private home in ``tmp``, the repo on PYTHONPATH."""
    home = os.path.join(tmp, "home")
    os.makedirs(home, exist_ok=True)
    env = dict(os.environ)
    for name in ("FREECAD_USER_HOME", "FREECAD_USER_DATA", "FREECAD_USER_CONFIG"):
        env.pop(name, None)
    repo = _repo_root()
    env.update({
        JOB_ENV: job_path, "PCS_REPO": repo, "HOME": home,
        "XDG_CONFIG_HOME": os.path.join(home, ".config"),
        "XDG_DATA_HOME": os.path.join(home, ".local", "share"),
        "XDG_CACHE_HOME": os.path.join(home, ".cache"), "MPLBACKEND": "Agg",
        "PYTHONPATH": os.pathsep.join(
            [repo] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]),
    })
    return env


def _write_bootstrap(tmp: str) -> str:
    script = os.path.join(tmp, "pcs_headless_bootstrap.py")
    with open(script, "w", encoding="utf-8") as fh:
        fh.write(BOOTSTRAP)
    return script


def _run_freecadcmd_once(exe, job: dict, pre: _Prestarted | None = None):
    """One freecadcmd run: ``(outcome, crashed_on)``; ``crashed_on`` is ``[body, feature,
    name]`` of the feature being built when the process died without a result, else None.

    With ``pre`` the already started freecadcmd gets the job (its output is captured)."""
    tmp = pre.tmp if pre is not None else tempfile.mkdtemp(prefix="pcs-headless-")
    try:
        job = {**job, "repo": _repo_root(), "result": os.path.join(tmp, "result.json"),
               "progress": os.path.join(tmp, "progress.jsonl")}
        job_path = os.path.join(tmp, "job.json")
        with open(job_path + ".tmp", "w", encoding="utf-8") as fh:
            json.dump(job, fh)
        os.replace(job_path + ".tmp", job_path)  # a prestarted freecadcmd reads it whole
        timeout = os.environ.get("PCS_HEADLESS_TIMEOUT")
        verbose = bool(job.get("verbose"))
        try:
            if pre is not None:
                log.info("job handed to the freecadcmd started early (%s)", exe)
                try:
                    out, _ = pre.proc.communicate(timeout=float(timeout) if timeout else None)
                except subprocess.TimeoutExpired:
                    pre.proc.kill()
                    pre.proc.communicate()
                    raise
                if verbose and out:
                    sys.stderr.write(out.decode("utf-8", "replace"))
                proc = subprocess.CompletedProcess(pre.proc.args, pre.proc.returncode, out)
            else:
                env = _freecadcmd_env(tmp, job_path)
                script = _write_bootstrap(tmp)
                log.info("running %s %s", exe, script)
                proc = subprocess.run(
                    [exe, script], env=env, cwd=tmp, stdin=subprocess.DEVNULL,
                    stdout=None if verbose else subprocess.PIPE,
                    stderr=None if verbose else subprocess.STDOUT,
                    timeout=float(timeout) if timeout else None, check=False)
        except subprocess.TimeoutExpired:
            return {"exit": EXIT_INTERNAL,
                    "error": f"freecadcmd timed out after {timeout} s"}, None
        except OSError as exc:
            return {"exit": EXIT_BAD_INPUT, "error": f"cannot run {exe}: {exc}"}, None
        try:
            with open(job["result"], encoding="utf-8") as fh:
                outcome = json.load(fh)
        except (OSError, ValueError):
            crashed_on = _feature_in_progress(job["progress"])
            if crashed_on is not None:
                return {"exit": EXIT_INTERNAL, "error": f"freecadcmd died while building "
                        f"{crashed_on[2]} (exit {proc.returncode})"}, crashed_on
            tail = ""
            if proc.stdout:
                lines = proc.stdout.decode("utf-8", "replace").strip().splitlines()
                tail = "; ".join(lines[-5:])
            detail = f": {tail}" if tail else ""
            return {"exit": EXIT_INTERNAL,
                    "error": f"{exe} wrote no result (exit {proc.returncode}){detail}"}, None
        if outcome.get("traceback") and verbose:
            sys.stderr.write(outcome["traceback"])
        return outcome, None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _feature_in_progress(path) -> list | None:
    """The feature a build started and did not finish, from its progress file, or None."""
    try:
        with open(path, encoding="utf-8") as fh:
            lines = [json.loads(x) for x in fh if x.strip()]
    except (OSError, ValueError):
        return None
    open_ = {}
    for rec in lines:
        key = (rec.get("body"), rec.get("id"))
        if rec.get("event") == "start":
            open_[key] = rec.get("name") or f"feature {rec.get('id')}"
        else:
            open_.pop(key, None)
    if not open_:
        return None
    (body, fid), name = list(open_.items())[-1]
    return [body, fid, name]


# -- inside FreeCAD -------------------------------------------------------------------------

#: The mesh a prestarted freecadcmd read while the engine ran: ``{path: (file signature,
#: Mesh, arrays, occupancy.MeshSide or None)}`` (one entry, taken by the job).
_PRELOADED: dict = {}


def _file_signature(path: str) -> tuple:
    st = os.stat(path)
    return (st.st_size, st.st_mtime_ns)


def preload_mesh(path: str | None) -> None:
    """In a freecadcmd started before the engine ran: read the job's mesh and its arrays now
    (1.4 s and 0.8 s at 2M faces, on the core the engine's serial stages leave free). Any
    error leaves nothing: the job reads the mesh itself and reports the error."""
    _PRELOADED.clear()
    if not path:
        return
    try:
        import Mesh

        from freecad_pcs.cad import objects

        signature = _file_signature(path)
        mesh = Mesh.Mesh(path)
        if mesh.CountFacets == 0:
            return
        arrays = objects.arrays_of_mesh(mesh)
        _PRELOADED[path] = (signature, mesh, arrays, None)
    except Exception:  # noqa: BLE001 - the job reads the file again and says what is wrong
        _PRELOADED.clear()
        return
    try:
        # the agreement's half that needs only the mesh (5 s at 2M faces)
        from freecad_pcs.engine.occupancy import MeshSide

        _PRELOADED[path] = (signature, mesh, arrays, MeshSide(*arrays))
    except Exception:  # noqa: BLE001 - the agreement then makes it itself
        pass


def _take_preloaded(path: str):
    """``(Mesh, arrays, agreement's mesh side or None)`` read early from ``path`` if the file
    is unchanged since, else ``(None, None, None)``."""
    got = _PRELOADED.pop(path, None)
    if got is None:
        return None, None, None
    signature, mesh, arrays, side = got
    try:
        if _file_signature(path) != signature:
            return None, None, None
    except OSError:
        return None, None, None
    return mesh, arrays, side


def run_job_here(job: dict) -> dict:
    """Run ``job`` in this process (FreeCAD importable); write ``job["result"]`` if named.

    Returns ``{"exit": code, "error": str or None, "report": dict or None}``.
    """
    import traceback

    if job.get("verbose"):
        logging.basicConfig(level=logging.INFO, stream=sys.__stderr__,
                            format="freecad-pcs: %(message)s")
    try:
        if job["task"] == "reconstruct":
            report = reconstruct(job)
        elif job["task"] == "demo":
            report = demo(job)
        else:
            raise BadInput(f"unknown task {job['task']!r}")
        outcome = {"exit": EXIT_OK, "error": None, "report": report}
    except BadInput as exc:
        outcome = {"exit": EXIT_BAD_INPUT, "error": str(exc), "report": None}
    except Exception as exc:  # noqa: BLE001 - the outcome carries it to the caller
        from freecad_pcs.engine.types import MeshError

        if isinstance(exc, MeshError):
            code, error = EXIT_BAD_INPUT, str(exc)
        else:
            code, error = EXIT_INTERNAL, f"internal error: {type(exc).__name__}: {exc}"
        outcome = {"exit": code, "error": error, "report": None,
                   "traceback": traceback.format_exc()}
    if job.get("result"):
        tmp = job["result"] + ".tmp"
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(outcome, fh, indent=1, default=_json_default)
        os.replace(tmp, job["result"])
    return outcome


def _json_default(obj):
    try:
        import numpy as np

        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, np.ndarray):
            return obj.tolist()
    except ImportError:
        pass
    return str(obj)


def _check_out(path, what):
    if path is None:
        return
    folder = os.path.dirname(path) or "."
    if not os.path.isdir(folder):
        raise BadInput(f"{what} folder does not exist: {folder}")


def reconstruct(job: dict, extras: dict | None = None) -> dict:
    """Inside FreeCAD: the reconstruct job; returns the report (also written if asked).

    ``job["engine_result"]`` (a result.json computed before FreeCAD started) is used as is;
    without it the engine runs here. ``job["features"]``: ``body`` (default), ``part`` or
    ``sets`` (see :func:`run_reconstruct`). ``job["skip_features"]``: ``[body, id, name]`` of
    features left out (they crashed an earlier attempt). ``extras`` (demo): ``{"sets_png",
    "sections_png", "part_png", "result_json", "sections_csv"}`` paths.
    """
    import FreeCAD
    import Mesh

    from freecad_pcs.cad import build, make, objects

    extras = extras or {}
    t_all = time.perf_counter()
    timings: dict = {}
    warnings: list = []
    mode = job.get("features") or "body"
    if mode not in FEATURE_MODES:
        raise BadInput(f"features must be one of {', '.join(FEATURE_MODES)}: {mode!r}")
    mesh_path = job["mesh"]
    if not os.path.isfile(mesh_path):
        raise BadInput(f"mesh file not found: {mesh_path}")
    for key, what in (("out", "output"), ("step", "STEP"), ("report", "report")):
        _check_out(job.get(key), what)
    if not str(job["out"]).lower().endswith(".fcstd"):
        raise BadInput(f"the output must be a .FCStd file: {job['out']}")

    t = time.perf_counter()
    mesh, arrays, mesh_side = _take_preloaded(mesh_path)
    try:
        if mesh is None:
            mesh = Mesh.Mesh(mesh_path)
    except Exception as exc:  # noqa: BLE001 - FreeCAD raises Base.FreeCADError and others
        raise BadInput(f"cannot read mesh {mesh_path}: {exc}") from None
    if mesh.CountFacets == 0:
        raise BadInput(f"no triangles in {mesh_path} (empty or unreadable mesh)")
    timings["load"] = time.perf_counter() - t

    doc = FreeCAD.newDocument("PcsReconstruct")
    try:
        mesh_obj = doc.addObject("Mesh::Feature", "Mesh")
        mesh_obj.Mesh = mesh
        mesh_obj.Label = os.path.splitext(os.path.basename(mesh_path))[0]

        t = time.perf_counter()
        log.info("analysing %s (%d facets)", mesh_path, mesh.CountFacets)
        engine_result = None
        if job.get("engine_result"):
            with open(job["engine_result"], encoding="utf-8") as fh:
                engine_result = fh.read()
        analysis = make.make_analysis(doc, mesh_obj, {"Seeds": job["seeds"],
                                                      "RandomSeed": job["random_seed"]},
                                      result=engine_result, arrays=arrays)
        timings["analysis"] = job.get("engine_seconds") or (time.perf_counter() - t)

        t = time.perf_counter()
        set_objs = make.make_sets(doc, analysis)
        timings["sets"] = time.perf_counter() - t

        result = objects.result_dict(analysis)
        t = time.perf_counter()
        built, model_built = None, None
        model = result.get("model")
        if mode != "sets" and model:
            model_built = _build_model_guarded(doc, model, mode, job, warnings)
            shape = model_built["shape"]
            if shape is None or not shape.Solids:
                warnings.append("the composed model gave no solid; building the sets instead")
                model_built = None
        if model_built is None:
            log.info("building features of %d sets", len(set_objs))
            built = build.build_features(doc, set_objs, fuse=True)
            shape = build.part_shape(built)
        else:
            # the sets stay in the document for the user to look at, hidden
            for obj in set_objs:
                if hasattr(obj, "ViewObject") and obj.ViewObject is not None:
                    obj.ViewObject.Visibility = False
        doc.recompute()
        timings["build"] = time.perf_counter() - t
        if shape is None or not shape.Solids:
            shape = None
            warnings.append("no feature could be built; the document holds the analysis and "
                            "its sets only")
        _show_on_open(analysis, model_built, built)

        t = time.perf_counter()
        doc.saveAs(job["out"])
        timings["save"] = time.perf_counter() - t

        if job.get("step"):
            if shape is not None:
                t = time.perf_counter()
                shape.exportStep(job["step"])
                timings["step"] = time.perf_counter() - t
            else:
                warnings.append(f"no part: {job['step']} not written")

        agree = None
        if shape is not None:
            t = time.perf_counter()
            agree, arrays = _agreement(mesh_obj, shape, arrays, mesh_side)
            timings["agreement"] = time.perf_counter() - t
            if job.get("compare_png"):
                from freecad_pcs.engine.plot import plot_comparison

                plot_comparison(*arrays, job["compare_png"], agree["unexplained_faces"],
                                title=f"{mesh_obj.Label}: IoU {agree['iou']:.3f}, "
                                      f"{len(shape.Solids)} solid(s)")

        if extras:
            t = time.perf_counter()
            _extras(extras, analysis, set_objs, built, shape, warnings, model_built)
            timings["extras"] = time.perf_counter() - t
        timings["total"] = time.perf_counter() - t_all
        t = time.perf_counter()
        rep = _report(job, result, set_objs, built, shape, agree, timings, warnings,
                      model_built)
        # after "total": the part's OCC volume and area are integrated here (4.4 s of the
        # counter's run once, outside every figure)
        rep["timings"]["report"] = round(time.perf_counter() - t, 3)
    finally:
        FreeCAD.closeDocument(doc.Name)
    if job.get("report"):
        with open(job["report"], "w", encoding="utf-8") as fh:
            json.dump(rep, fh, indent=1, default=_json_default)
            fh.write("\n")
    return rep


def _show_on_open(analysis, model_built, built) -> None:
    """Name on the analysis what the GUI shows when it opens this file (``PcsShowOnOpen``).

    A file saved here has no view data (no ``GuiDocument.xml``), and FreeCAD's GUI opens every
    object of such a file hidden; the workbench's restore observer shows the part instead of
    the sets (:func:`freecad_pcs.gui.viewproviders.show_on_open`).
    """
    names = []
    if model_built is not None:
        for obj in model_built["bodies"]:
            if obj is not None:
                names.append(obj.Name)
                tip = getattr(obj, "Tip", None)
                if tip is not None:
                    names.append(tip.Name)
    elif built:
        fused = built.get("fused")
        if fused is not None:
            names.append(fused.Name)
        else:
            names += [e["feature"].Name for k, e in built.items()
                      if k != "fused" and e.get("feature") is not None]
    if "PcsShowOnOpen" not in analysis.PropertiesList:
        analysis.addProperty("App::PropertyStringList", "PcsShowOnOpen", "PCS",
                             "Objects the GUI shows when it opens a file saved without it "
                             "(the built part)")
        analysis.setEditorMode("PcsShowOnOpen", 2)  # hidden: bookkeeping, not a parameter
    analysis.PcsShowOnOpen = names


def _build_model_guarded(doc, model: dict, mode: str, job: dict, warnings: list) -> dict:
    """``body.build_model`` with the features of ``job["skip_features"]`` left out and a
    progress file written around every feature (so a crash names the feature)."""
    from freecad_pcs.cad import body as body_builder

    skip = {(int(b), int(i)) for b, i, _ in job.get("skip_features") or []}
    if skip:
        model = {**model, "bodies": [
            {**bd, "features": [ft for ft in bd.get("features", [])
                                if (int(bd.get("id", 0)), int(ft.get("id", -1))) not in skip]}
            for bd in model.get("bodies", [])]}
    progress_path = job.get("progress")

    def on_feature(event, body_id, feature):
        if not progress_path:
            return
        with open(progress_path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps({"event": event, "body": body_id, "id": feature.get("id"),
                                 "name": feature.get("name")}) + "\n")
            fh.flush()
            os.fsync(fh.fileno())

    out = body_builder.build_model(doc, model, mode=mode, on_feature=on_feature)
    for entry in out["features"]:
        if not entry.get("ok"):
            warnings.append(f"{entry.get('name')}: left out ({entry.get('error')})")
    return out


def reported_volume(occ: float, tess: float | None) -> tuple[float, str | None]:
    """``(volume, warning or None)`` of the part: OCC's, or its tessellation's when OCC's is
    more than :data:`VOLUME_DISAGREES` below it. A chordal tessellation lies within its
    tolerance of the faces, so OCC's volume far below it is OCC's error (a loft through eight
    sections: 14 % low); the other way round it may be the chords'."""
    if tess and tess > (1.0 + VOLUME_DISAGREES) * occ:
        return float(tess), (f"OCC gives the part a volume of {occ:.6g}, its tessellation "
                             f"{tess:.6g}: the tessellation's is reported (OCC integrates some "
                             "swept faces poorly)")
    return float(occ), None


def _agreement(mesh_obj, shape, arrays=None, mesh_side=None) -> dict:
    """The engine's agreement figures between the mesh and the built part's tessellation.

    ``arrays``: the mesh's ``(vertices, faces)`` when already read (``objects.mesh_arrays``
    of ``mesh_obj``); ``mesh_side``: the agreement's half made from them before
    (``occupancy.MeshSide``)."""
    from freecad_pcs.cad import deviation, objects
    from freecad_pcs.engine.occupancy import agreement

    import numpy as np

    mv, mf = objects.mesh_arrays(mesh_obj) if arrays is None else arrays
    sv, sf = deviation.shape_triangles(shape)
    agree = agreement(mv, mf, sv, sf, mesh_side=mesh_side)
    # the part's volume from this tessellation: OCC's integration (Shape.Volume) is wrong on
    # some high-degree swept faces (a loft through eight sections: 14 % low)
    if len(sf):
        tri = np.asarray(sv, dtype=np.float64)[np.asarray(sf)]
        agree["model_volume"] = abs(float(np.einsum(
            "ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum()) / 6.0)
    return agree, (mv, mf, sv, sf)


def _extras(extras, analysis, set_objs, built, shape, warnings, model_built=None):
    from freecad_pcs.cad import export, objects

    result = objects.result_of(analysis)
    if extras.get("result_json"):
        result.to_json(extras["result_json"], indent=None)
    if extras.get("sections_csv"):
        export.export_csv(extras["sections_csv"], analysis)
    model = None
    if extras.get("sets_png"):
        from freecad_pcs.engine.plot import plot_sets

        model = objects.working_model(analysis)
        plot_sets(model, result, extras["sets_png"],
                  title=f"{analysis.Mesh.Label}: {len(result.sets)} sets")
    if extras.get("sections_png"):
        from freecad_pcs.engine.plot import plot_pcs

        model = model or objects.working_model(analysis)
        plot_pcs(model, result.sections, extras["sections_png"],
                 title=f"{analysis.Mesh.Label}: {len(result.sections)} PCS")
    if extras.get("part_png"):
        if shape is None:
            warnings.append("no part: part.png not drawn")
        else:
            from freecad_pcs.cad.deviation import shape_triangles
            from freecad_pcs.engine.plot import plot_sections

            from freecad_pcs.cad.geometry import shape_box

            diag = shape_box(shape).DiagonalLength
            v, f = shape_triangles(shape, 2e-3 * diag)
            # the part's edges in dark grey, each feature's profile sketches in its set colour
            curves = [([(p.x, p.y, p.z) for p in e.discretize(Deflection=0.01 * diag)],
                        False, "#333333", 0.6) for e in shape.Edges]
            colors = {obj.SetId: obj.Color for obj in set_objs}
            sketches = []
            if built:
                for key, entry in built.items():
                    if key == "fused" or entry.get("feature") is None:
                        continue
                    sketches += [(sk, colors.get(key, "#1f5fbf")) for sk in entry["sketches"]]
                n_feat = sum(1 for k, e in built.items() if k != "fused" and e.get("feature"))
            else:
                from freecad_pcs.engine.plot import set_color

                ok = [e for e in model_built["features"] if e.get("ok")]
                sketches = [(e["sketch"], set_color(i)) for i, e in enumerate(ok)
                            if e.get("sketch") is not None]
                n_feat = len(ok)
            for sk, color in sketches:
                for e in sk.Shape.Edges:
                    pts = [(p.x, p.y, p.z) for p in e.discretize(Number=64)]
                    curves.append((pts, False, color, 2.0))
            plot_sections(v, f, curves, extras["part_png"], mesh_alpha=0.9,
                          title=f"built part: {n_feat} features, volume {shape.Volume:.5g}")


def _params_summary(params: dict) -> dict:
    out = {}
    for key, value in (params or {}).items():
        if key in ("profile", "profiles", "path", "evidence"):
            continue
        if isinstance(value, (int, float, str, bool)) or (
                isinstance(value, list) and len(value) <= 4
                and all(isinstance(x, (int, float)) for x in value)):
            out[key] = value
    profiles = ([params["profile"]] if isinstance(params.get("profile"), dict) else []) + [
        p for p in params.get("profiles") or [] if isinstance(p, dict)]
    if profiles:
        prims = []
        for p in profiles:
            prim = p.get("primitive") or {}
            entry = {"type": prim.get("type") or "bspline", "closed": bool(p.get("closed"))}
            for k in ("radius", "width", "height", "name"):
                if k in prim:
                    entry[k] = prim[k]
            prims.append(entry)
        out["profiles"] = prims
    if params.get("path"):
        out["path_points"] = len(params["path"])
    return out


def _report(job, result, set_objs, built, shape, agree, timings, warnings,
            model_built=None) -> dict:
    import FreeCAD

    built = built or {}
    sets = []
    for obj in set_objs:
        entry = built.get(obj.SetId) or {}
        feat = entry.get("feature")
        params = json.loads(obj.ParamsJson or "{}")
        sets.append({
            "id": obj.SetId, "kind": obj.Kind, "material": obj.Material,
            "n_sections": obj.SectionCount, "enabled": bool(obj.Enabled),
            "ambiguous_with": list(obj.AmbiguousWith), "color": obj.Color,
            "params": _params_summary(params),
            "feature": feat.Label if feat is not None else None,
            "feature_type": feat.TypeId if feat is not None else None,
            "built_as": entry.get("built_as"),
            "volume": (float(sum(x.Volume for x in feat.Shape.Solids))
                       if feat is not None and feat.Shape.Solids else None),
            "error": entry.get("error"),
        })
    part = None
    if shape is not None:
        from freecad_pcs.cad.geometry import shape_box, solid_measures

        bb = shape_box(shape)
        volume, area = solid_measures(shape)
        part = {"volume": volume, "area": area,
                "solids": len(shape.Solids),
                "valid": True if (model_built or {}).get("valid") else bool(shape.isValid()),
                "bbox": [bb.XMin, bb.YMin, bb.ZMin, bb.XMax, bb.YMax, bb.ZMax]}
        volume, note = reported_volume(part["volume"], (agree or {}).get("model_volume"))
        if note:
            part["volume_occ"], part["volume"] = part["volume"], volume
            warnings.append(note)
        if built.get("fused") is not None:
            part["object"] = built["fused"].Label
        elif model_built is not None:
            part["object"] = [b.Label for b in model_built["bodies"] if b is not None]
    features = None
    if model_built is not None:
        gains = {}
        for bd in (result.get("model") or {}).get("bodies", []):
            alt = (bd.get("alternative") or {}).get("features", [])
            for ft in list(bd.get("features", [])) + list(alt):
                gains[(bd.get("id"), ft.get("id"))] = ft
        features = []
        for entry in model_built["features"]:
            ft = gains.get((entry.get("body"), entry.get("id")), {})
            features.append({
                "id": entry.get("id"), "body": entry.get("body"), "name": entry.get("name"),
                "type": ft.get("type") or entry.get("type"), "role": ft.get("role"),
                "gain": ft.get("gain"),
                "source": ft.get("source"), "ok": bool(entry.get("ok")),
                "error": entry.get("error"),
                "object": entry["object"].Label if entry.get("object") is not None else None,
                "sketch": entry["sketch"].Label if entry.get("sketch") is not None else None,
                "drawn": entry.get("drawn"), "fully_constrained": entry.get("fully_constrained"),
            })
    rep_agree = None
    if agree is not None:
        rep_agree = {k: v for k, v in agree.items() if k != "unexplained_faces"}
        rep_agree["unexplained_faces"] = len(agree.get("unexplained_faces", []))
    model = result.get("model") or {}
    return {
        "mesh": job["mesh"], "out": job["out"], "step": job.get("step"),
        "freecad_version": ".".join(FreeCAD.Version()[:3]),
        "features_mode": job.get("features") or "body",
        "built_from": "model" if model_built is not None else "sets",
        "params": result.get("params", {}), "summary": result.get("summary", {}),
        "model_iou_estimate": model.get("iou"),
        "design_intent": [bd.get("design_intent") for bd in model.get("bodies", [])],
        "residual_rounds": model.get("residual_rounds"),
        "features": features, "sets": sets, "part": part,
        "agreement": rep_agree,
        "timings": {"engine": result.get("timings", {}),
                    **{k: round(v, 3) for k, v in timings.items()}},
        "warnings": warnings,
    }


def demo(job: dict) -> dict:
    """Inside FreeCAD: the demo job (sample mesh written first, then reconstruct + pictures)."""
    from freecad_pcs.engine.samples import make_sample

    out_dir = job["out_dir"]
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise BadInput(f"cannot create {out_dir}: {exc}") from None
    stl = os.path.join(out_dir, f"{job['sample']}.stl")
    written = job.get("sample_written")
    if written is None:
        try:
            sample = make_sample(job["sample"])
        except ValueError as exc:
            raise BadInput(str(exc)) from None
        sample.mesh.export(stl)
        written = {"volume": float(sample.volume),
                   "components": [c.name for c in sample.components]}
    sub = {"task": "reconstruct", "mesh": stl, "out": os.path.join(out_dir, "part.FCStd"),
           "step": os.path.join(out_dir, "part.step"),
           "report": os.path.join(out_dir, "report.json"), "seeds": job["seeds"],
           "random_seed": job.get("random_seed", 0), "features": job.get("features", "body"),
           "engine_result": job.get("engine_result"), "engine_seconds":
               job.get("engine_seconds"), "skip_features": job.get("skip_features"),
           "progress": job.get("progress")}
    extras = {"sets_png": os.path.join(out_dir, "sets.png"),
              "sections_png": os.path.join(out_dir, "sections.png"),
              "part_png": os.path.join(out_dir, "part.png"),
              "result_json": os.path.join(out_dir, "result.json"),
              "sections_csv": os.path.join(out_dir, "sections.csv")}
    rep = reconstruct(sub, extras)
    rep["sample"] = {"name": job["sample"], **written}
    with open(sub["report"], "w", encoding="utf-8") as fh:
        json.dump(rep, fh, indent=1, default=_json_default)
        fh.write("\n")
    return rep

"""One undo transaction per user action: :func:`transaction`.

::

    with transaction(doc, "Build features"):
        build_features(doc, sets, fuse=True)
        doc.recompute()

On success the transaction is committed (one Undo step). On any exception it is aborted, which
undoes everything done inside the block, and the exception propagates: a failure leaves the
document as it was.

Aborting needs the document's undo mode: when ``doc.UndoMode`` is 0 (the default in
``freecadcmd``) it is switched on for the block and back off afterwards (which clears the undo
stack again, as undo mode 0 has none). Inside a transaction that is already open (a GUI
command's own, ``doc.HasPendingTransaction``) no new one is opened: the block joins the outer
one and leaves commit or abort to its owner.

A block that changed nothing leaves no Undo step behind: FreeCAD keeps a transaction name
opened by ``doc.openTransaction`` pending in the application until something changes, and would
file the next unrelated change under it, so the block's own pending name is closed.
"""

from __future__ import annotations

import contextlib


@contextlib.contextmanager
def transaction(doc, name: str):
    """Run the block in one undo transaction ``name`` of ``doc``; abort and re-raise on error."""
    if getattr(doc, "HasPendingTransaction", False):
        yield doc
        return
    undo_mode = doc.UndoMode
    if not undo_mode:
        doc.UndoMode = 1
    doc.openTransaction(name)
    try:
        yield doc
    except BaseException:
        doc.abortTransaction()
        close_pending_transaction(doc, name, abort=True)
        if not undo_mode:
            doc.UndoMode = undo_mode
        raise
    doc.commitTransaction()
    close_pending_transaction(doc, name)
    if not undo_mode:
        doc.UndoMode = undo_mode


def close_pending_transaction(doc, name: str, abort: bool = False) -> None:
    """Close the application's active transaction ``name`` if ``doc`` recorded nothing in it.

    ``abort``: on the error path, so that what the failed block changed in another document
    is undone rather than committed.
    """
    import FreeCAD

    get = getattr(FreeCAD, "getActiveTransaction", None)
    active = get() if get is not None else None
    if active and active[0] == name and not getattr(doc, "HasPendingTransaction", False):
        FreeCAD.closeActiveTransaction(bool(abort), active[1])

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
        if not undo_mode:
            doc.UndoMode = undo_mode
        raise
    doc.commitTransaction()
    if not undo_mode:
        doc.UndoMode = undo_mode

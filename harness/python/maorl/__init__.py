"""MAORL engine from Python: GridWorld, the offline dataset, alignment, runs, snapshots and the value losses.

The functions call the C++ engine (the same code as the `maorl` binary), so
results equal the command line's bit for bit. Engine errors are raised as
ValueError (bad arguments or data) or OSError (files), with the engine's
one-line message. The compiled engine is the submodule `maorl._core`; this
package re-exports all of it, so `import maorl` needs numpy only.
`import maorl.gym` adds the Gymnasium environments (it needs gymnasium).
See docs/python.md.
"""
from . import _core
from ._core import (Box, Discrete, GridWorld, LayoutError, __version__, align, bc_loss, bcq_actions, bcq_q_loss,
                    config_reference, cql_loss, dataset, dqn_targets, isa, mlp_forward, mlp_layout, read_metrics,
                    read_snapshot, resume, run, transition_rows, verify)

__all__ = ["Box", "Discrete", "GridWorld", "LayoutError", "__version__", "align", "bc_loss", "bcq_actions", "bcq_q_loss",
           "config_reference", "cql_loss", "dataset", "dqn_targets", "isa", "mlp_forward", "mlp_layout", "read_metrics",
           "read_snapshot", "resume", "run", "transition_rows", "verify"]

# The classes and functions live in maorl._core, but `maorl` is the name users
# import and pickle by, so help(), repr() and pickle name them maorl.X.
for _name in __all__:
    _value = globals()[_name]
    if isinstance(_value, type) or callable(_value):
        try:
            _value.__module__ = __name__
        except (AttributeError, TypeError):
            pass
del _name, _value

"""FLOPs of whatever runs inside a ``with`` block, for the roofline of ``train_step.py``.

Plain torch only: the authors' venv imports it too (``twin/authors_speed.py``), so both sides
are counted by the same rule: every aten op that ``torch.utils.flop_counter`` has a formula
for (matmuls, convolutions and their backward). A dispatch mode rather than
``FlopCounterMode``, whose module hooks refuse the saliency's ``autograd.grad`` on a leaf.
"""

from __future__ import annotations

from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils.flop_counter import flop_registry


class CountFlops(TorchDispatchMode):
    """``with CountFlops() as c: ...`` then ``c.total``."""

    def __init__(self) -> None:
        super().__init__()
        self.total = 0

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        out = func(*args, **kwargs)
        formula = flop_registry.get(func._overloadpacket)
        if formula is not None:
            self.total += formula(*args, **kwargs, out_val=out)
        return out
